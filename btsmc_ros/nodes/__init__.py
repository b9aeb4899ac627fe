"""rclpy nodes: parameters in, messages in, one call into btsmc_ros.core, messages out."""
