"""
ROS-free numeric core: plain numpy, used by every node, test, benchmark and report.

Conventions (REP-103): SI units, angles in radians, world frame ``odom``.
State ``q = [x, y, theta]`` (m, m, rad), command ``u = [v, omega]`` (m/s, rad/s),
disturbance ``f = [f1, f2, f3]`` (m/s, m/s, rad/s) in the world frame.
"""
