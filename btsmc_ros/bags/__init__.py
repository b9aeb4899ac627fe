"""rosbag2 bags without ROS: the recorder's writer, one reader for every tool, btsmc-bag."""
