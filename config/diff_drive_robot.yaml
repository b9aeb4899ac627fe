# Example: the controller alone on a real robot driven by ros2_control's
# diff_drive_controller (Jazzy), which takes geometry_msgs/TwistStamped on cmd_vel.
#
#   ros2 run btsmc_ros controller --ros-args --params-file config/diff_drive_robot.yaml \
#     -r odom:=/diff_drive_controller/odom -r cmd_vel:=/diff_drive_controller/cmd_vel
#
# Every parameter not set here keeps its value from config/recommended.yaml.
controller:
  ros__parameters:
    cmd_vel_stamped: true        # diff_drive_controller's use_stamped_vel is on in Jazzy
    frame_id: odom               # must match the odometry's header.frame_id
    child_frame_id: base_link
    expected_rate: 50.0          # the odometry rate of diff_drive_controller (publish_rate)
    odom_timeout: 0.3            # s without odometry -> zero velocity
    observer:
      source: internal           # no observer node: the learning observer runs inside
    reference:
      source: internal           # no reference node: follow this trajectory
      type: circle               # from the robot's start pose (0, 0, 0) heading +x
      center: [0.0, 1.0]
      radius: 1.0
      phase: -1.5707963
      omega: 0.2                 # 0.2 m/s along the circle
    switching:
      # Implicit switching removes the error in one sample, which assumes the robot applies
      # a new velocity within that sample. With acceleration limits (here, or the robot's
      # own limiter) it cannot, and tracking fails (measured: errors of ~1 m at 50 Hz).
      # A boundary layer the robot can follow works: 0.2 m gives a 5 1/s linear gain.
      mode: sat
      phi: 0.2
    limits:                      # the robot's, not the paper's
      v_max: 0.5
      omega_max: 1.5
      a_max: 1.0
      alpha_max: 3.0
