# Waypoints for reference.type: path (x, y in m, odom frame), for robots with no planner:
#   reference: {type: path, waypoints_file: /path/to/this.yaml, speed: 0.3}
# The reference starts at the first waypoint (put the robot there), rounds the corners
# (reference.corner_radius), keeps within reference.speed, reference.accel and
# reference.lateral_accel, and comes to rest at the last one; the controller then publishes
# goal_reached (std_msgs/Bool, latched) and zero velocity. A CSV of x,y lines works too.
# This one: an L of 2 m + 2 m (the robot zoo's path row).
waypoints:
  - [0.0, 0.0]
  - [2.0, 0.0]
  - [2.0, 2.0]
