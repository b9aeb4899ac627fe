# Recommended preset: tuned so the paper's claims hold at 100 Hz with implicit switching.
# Standard ROS 2 params file: `--ros-args --params-file config/recommended.yaml`.
# Also the defaults of every tuning parameter (btsmc_ros/core/params.py reads this file).
# Units: SI, radians (REP-103).
/**:
  ros__parameters:
    observer:
      type: proposed        # proposed | tlo | none
      # k1 = 1 removes the fixed-point bias f_hat = f / (1 + L (1 - k1) / (K2 + K3)).
      L: [10.0, 10.0, 10.0]
      K2: [2.0, 2.0, 2.0]
      K3: [1.0, 1.0, 1.0]
      k1: 1.0
      frame: world          # world (the paper) | body
      calm_gain: 1.0        # share of K2, K3 while the innovations look like noise
      calm_at_goal: false   # at calm_gain while a path's goal is held
      load_z: [1.0, 1.0, 1.0]  # innovation mean (its std devs) up to which learning is calm
      load_hold: 0.0        # s over which the share falls back to calm_gain (0: at once)
      load_hold_paths: false  # and on a path too
      fast_gain: 1.0        # loaded share x this behind a quick servo (1: off)
      fast_samples: 10.0    # delay + speed lag (odometry periods) up to which it holds
    gain:
      law: barrier          # barrier | classic (ASMC baseline) | fixed
      adaptation_rate: 1000.0
      K_a0: 10.0
      F: 0.05
      eps: 0.05
      barrier: definite     # definite | semidefinite
      K_max: 1000.0
      freeze_when_limited: false
    switching:
      mode: implicit        # implicit | sign | sat
      phi: 0.01
      max_slope: 0.0
    control:
      theta_d: full         # full (the paper) | smooth
      state: measured       # measured | estimate
      blend: 0.0
      heading_blend: 1.0
      reverse: true         # smooth form: drive backwards rather than turn round
      split: false          # smooth form: f_hat along the heading into v only
      along_floor: 0.0      # smooth form: heading direction kept >= this share of the speed
      stop_fade: 0.0        # smooth form, on a path: sideways correction fades below this speed
      k_p: 0.0
      k_lat_lag: 0.0        # s: k_lat (-1 = k_p) lowered toward k_p as delay + turn lag grow
      k_lat_paths: false    # k_lat on a path only, k_p across a trajectory
      k_i: 0.0              # integral sliding surface (0: the paper's s = e)
      i_max: 0.3            # m, bound on the integral shift
      k_i_path: -1.0        # k_i on a path (-1 = k_i)
      i_state: measured     # the integral of the pose as measured (filtered: less its noise)
      k_theta: 0.0
    progress:               # the reference's time (progress.py); off: on the clock
      enable: false
      free: 0.3             # share of gain.eps below which lagging does not slow it
      keep_time: 1.0        # ... while the wheels can keep up and catch up (net of f_hat)
      r_min: 0.3            # rate when eps behind: never a standstill
      release: 2.0          # s at r_min, carried 2 eps off the curve -> on the clock
      headroom: 0.9         # share of v_max, omega_max the reference may ask for
      r_max: 1.2            # to catch up
      catch_up: 0.5         # 1/s of rate per second behind
      rate: 2.0             # 1/s^2: largest change of the rate
      warn_lag: 2.0         # s behind schedule before /diagnostics says WARN
    compensation:           # the robot's command path as the controller models it
      delay: 0.0            # s between cmd_vel and the wheels
      predict: pose         # pose | feedforward | auto: what the law takes that delay ahead
      lag: 0.0              # time constant of v through the servos (s)
      lag_omega: -1.0       # of omega (s); negative: the same as lag
      fit_lag: false        # fit both lags online from the odometry
      fit_delay: false      # and the delay
      fit_warmup: 2.0       # s of driving the fits take in before they move anything
    theta_d_rate:
      method: filter        # filter | levant | analytic | none
      time_constant: 0.02
      lipschitz: 50.0
    limits:                 # 0 disables; the paper scenario needs |v| up to about 5.5 m/s
      v_max: 0.0
      omega_max: 0.0
      a_max: 0.0
      alpha_max: 0.0
    controller:
      type: barrier_smc     # barrier_smc | kanayama | kanayama_ff | kanayama_i
    kanayama:
      k_x: 5.0
      k_y: 25.0
      k_th: 10.0
      # kanayama_i: gains scheduled for a bandwidth, integral action (the strong baseline)
      bandwidth: 2.5
      zeta: 0.7
      k_i: 2.0
      i_max: 0.3
      speed_floor: 0.1
    reference:
      type: paper           # paper | line | circle | lemniscate
      t0: 0.0
      start: [0.0, 0.0]
      heading: 0.0
      speed: 0.5
      center: [0.0, 0.0]
      radius: 2.0
      omega: 0.25
      phase: 0.0
      size: 2.0
    sim:
      rate: 100.0
      duration: 60.0
      initial_pose: [-2.0, 2.0, 0.0]
      max_step: 0.001
      odom_noise_std: [0.0, 0.0, 0.0]
      odometry: pose        # pose (true pose + noise) | wheels (dead-reckoned, as
                            # diff_drive_controller; needs robot.model diff_drive)
      encoder_ticks: 0      # counts per wheel revolution for wheels (0 = exact)
      gyro_yaw: false       # wheels: heading from a gyro (the true yaw) instead
      seed: 0
    robot:                  # the simulated robot (sim_robot, offline runs)
      model: unicycle       # unicycle | diff_drive
      delay: 0
      wheel_radius: 0.1
      track: 0.5
      radius_error: [0.0, 0.0]
      track_error: 0.0
      mass: 22.6
      inertia: 0.8
      servo_time_constant: 0.0
      torque_max: 0.0
      lateral_damping: 0.0
    push:                   # a push on the diff drive (world frame)
      force: [0.0, 0.0, 0.0]
      start: 0.0
      end: 0.0
    disturbance:
      type: paper           # paper | none | constant | step | sinusoid | noise
      start: 30.0
      end: 0.0
      value: [0.0, 0.0, 0.0]
      amplitude: [0.0, 0.0, 0.0]
      frequency: [0.0, 0.0, 0.0]
      phase: [0.0, 0.0, 0.0]
      offset: [0.0, 0.0, 0.0]
      std: [0.0, 0.0, 0.0]
      cutoff_hz: 1.0
      seed: 0
