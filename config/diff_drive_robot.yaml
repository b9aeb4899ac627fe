# The real-robot preset: the controller alone on a differential drive, e.g. one driven by
# ros2_control's diff_drive_controller (Jazzy), which takes geometry_msgs/TwistStamped.
#
#   ros2 run btsmc_ros controller --ros-args --params-file config/diff_drive_robot.yaml \
#     -r odom:=/diff_drive_controller/odom -r cmd_vel:=/diff_drive_controller/cmd_vel
#
# Every parameter not set here keeps its value from config/recommended.yaml.
# The law (docs/method.md, measured in docs/robustness.md): learning-observer feed-forward
# learned in the robot's frame, its part along the heading into the speed and only its
# sideways part into the desired heading, the along-track error in the speed (not in the
# heading), a signed speed along the heading, a boundary layer whose slope the robot can
# follow, a stiffer gain across a path where the robot's fitted response allows it, the
# adaptive barrier gain frozen while a command is limited, and the pose predicted over
# the commands still in flight.
/**:
  ros__parameters:
    cmd_vel_stamped: true        # diff_drive_controller's use_stamped_vel is on in Jazzy
    frame_id: odom               # must match the odometry's header.frame_id
    child_frame_id: base_link
    expected_rate: 50.0          # the odometry rate of diff_drive_controller (publish_rate)
    odom_timeout: 0.5            # s without odometry -> zero velocity (diff_drive_controller
                                 # stops on its own after cmd_vel_timeout, 0.5 s by default)
    observer:
      source: internal           # no observer node: the learning observer runs inside
      # Per-sample gains, tuned at 50 Hz with one sample of command delay: a slow observer
      # that also filters the odometry noise for the law (control.state). L = 3 1/s damps
      # the learning loop enough for servos up to 300 ms (2 1/s rang on 250 ms ones).
      L: [3.0, 3.0, 3.0]
      K2: [0.1, 0.1, 0.1]
      K3: [0.05, 0.05, 0.05]
      k1: 1.0
      frame: body                # a wheel servo's speed loss is along the heading
      calm_gain: 0.25            # a quarter of K2, K3 while the innovations look like
                                 # noise: learning the noise moved the robot (docs/method.md)
      calm_at_goal: true         # and always while a goal is held: at rest on a slow PI
                                 # servo the learning loop rang (docs/method.md 6a)
      load_z: [2.0, 1.0, 1.0]    # along the heading the innovation's mean must stand 2
                                 # std devs out (not 1) before learning speeds up: noise
                                 # read as a load there jolted the speed (method.md 2)
      load_hold: 0.5             # s: once a load is seen the share falls back to calm over
                                 # 0.5 s, not at once (a push that turns in the body frame
                                 # kept it switching; method.md 2); not on a path,
      load_hold_paths: false     # where it rang at the corners on slow PI servos
      fast_gain: 1.5             # a load learned 1.5x faster while the fitted delay +
      fast_samples: 10.0         # speed lag is within 10 periods (0.2 s at 50 Hz; 1x by
                                 # 12.5): a push that changes round a lemniscate was learned
                                 # late; behind slower servos it rang; not on a path
                                 # (method.md 2)
    reference:
      source: internal           # no reference node: follow this trajectory
      type: circle               # from the robot's start pose (0, 0, 0) heading +x
      center: [0.0, 1.0]
      radius: 1.0
      phase: -1.5707963
      omega: 0.2                 # 0.2 m/s along the circle
      goal_hold: heading         # a path's goal held along its last leg, heading included
      goal_steer: 300.0          # s/m^2: ... and aimed back onto the leg as it moves along
    control:
      theta_d: smooth            # heading from feed-forward, f_hat and k_p s only
      state: measured            # the observer's prediction lags a load that changes
      split: true                # f_hat along the heading into v, sideways into theta_d
      along_floor: 0.5           # ahead of the reference: slow down, do not turn away
      stop_fade: 0.2             # m/s: at a path's ends the heading turns to the path, not
                                 # to a few mm of error it has no travel left to remove
      k_p: 1.5                   # 1/s
      k_lat: 2.0                 # 1/s across a path: arrive without the corner's offset
      k_lat_paths: true          # (on a trajectory k_p: k_lat cost the pushed circles)
      k_lat_lag: 0.2             # s: k_lat down to k_p as the turn's delay + lag (as
                                 # fitted) passes 0.1 s (2 rang behind a 300 ms servo)
      k_i: 2.0                   # 1/s: integral sliding surface, s = e + k_i int e
      k_i_path: 1.0              # 1/s on a path: 1.5 and up rang at a held goal
      i_state: filtered          # integrate the pose less the odometry's white noise
      i_max: 0.3                 # m
      k_theta: 2.0               # 1/s: a slow servo turns late; a stiffer loop rings
    theta_d_rate:
      method: analytic           # from the reference's derivatives: nothing differenced
    switching:
      mode: sat
      phi: 0.05
      max_slope: 2.0             # 1/s: the layer widens as the gain grows
    gain:
      law: barrier
      adaptation_rate: 10.0
      K_a0: 1.0
      F: 0.05
      eps: 0.05
      K_max: 2.0
      freeze_when_limited: true  # anti-windup
    progress:
      enable: true               # too fast a trajectory is followed late, on the curve
    compensation:                # the robot's command path, as far as you know it
      delay: 0.02                # s from cmd_vel to the wheels (one 50 Hz sample)
      predict: auto              # the whole pose predicted that far ahead up to 0.03 s;
                                 # beyond, the heading, and the position the share of
                                 # the way that has predicted best (method.md 6.8)
      lag: 0.05                  # s, wheel servo time constant of v
      lag_omega: 0.05            # s, of omega (btsmc-identify measures both)
      fit_lag: true              # and fit both while driving: a slower servo than these
                                 # made the loop ring (docs/method.md 6.7)
      fit_delay: true            # and the delay: 160 ms of it against these 20 ms set
                                 # the heading ringing (docs/method.md 6.7)
      fit_warmup: 2.0            # s of driving before either fit moves anything
    limits:                      # the robot's, not the paper's
      v_max: 0.5
      omega_max: 1.5
      a_max: 1.0
      alpha_max: 3.0
