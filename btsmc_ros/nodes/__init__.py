"""rclpy nodes: thin wrappers over btsmc_ros.core (parameters in, messages in, one core call, messages out)."""
