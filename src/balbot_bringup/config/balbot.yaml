# The robot's one parameter file, for every balbot node:
#   ros2 run balbot_sim sim_node --ros-args --params-file config/balbot.yaml
# "/**" reaches every node; "/**/<node>" only that node, in any namespace.
/**:
  ros__parameters:
    # A parameter set shipped in balbot_model (paper_a1, mr_struggles_v1_1,
    # simulink_a2) or a path to a parameter YAML (e.g. one from calibrate).
    parameter_set: mr_struggles_v1_1

# The loop's nodes (twin or drivers, estimator, controller) run under
# SCHED_FIFO with their memory locked, so that other work on the machine
# cannot delay the loop (docs/robot.md, "Real-time scheduling"). Without the
# privilege a node runs on at normal priority and says so in its
# diagnostics (key "realtime").
/**/sim_node:
  ros__parameters:
    realtime_priority: 50

# Tuned for the motors the robot has (see docs/paper.md, "Why the real robot
# balanced only within ±2°"). The paper's Q = I4, R = 1 asks for ~100x the torque two
# A-Max 16 give at 6 V and chatters between the limits; these weights keep
# the loop linear for small tilts.
/**/lqr_node:
  ros__parameters:
    realtime_priority: 50
    state_weights: [0.000001, 0.001, 0.00001, 0.00001]   # [phi, theta, phi_dot, theta_dot]
    input_weight: 1.0

# mpc_node (controller:=mpc) in lqr_node's place: the same weights, as the plan's stage costs.
/**/mpc_node:
  ros__parameters:
    realtime_priority: 50
    state_weights: [0.000001, 0.001, 0.00001, 0.00001]
    input_weight: 1.0

# The paper's R = 0.342 deg^2 is the accelerometer's static error (§6.1). In
# motion the accelerometer also reads the wheel acceleration R*phi_ddot, tens
# of degrees at each torque reversal, so the filter trusts the gyro more:
# R x100, Q_angle /100. Values in rad^2 and (rad/s)^2.
/**/kalman_node:
  ros__parameters:
    realtime_priority: 50
    angle_process_variance: 1.0662e-07    # 0.00035 deg^2 per 5 ms
    bias_process_variance: 2.1324e-07     # 0.0007 (deg/s)^2 per 5 ms (eq. 45)
    angle_measurement_variance: 1.04179e-02  # 34.2 deg^2

# Hardware drivers (balbot_driver): on the robot they replace sim_node. Only
# what depends on the wiring is here; see docs/robot.md, "On the robot: drivers".
/**/imu_node:
  ros__parameters:
    realtime_priority: 50
    bus: 1                  # /dev/i2c-1, the Raspberry Pi's GPIO 2/3 header bus
    address: 104            # 0x68 with AD0 low (105 = 0x69 with AD0 high)
    gyro_range: 250         # deg/s: 131 LSB/(deg/s), as in the paper (§2.2.3)
    accel_range: 2          # g
    dlpf: 3                 # 44 Hz accel / 42 Hz gyro low-pass
    sample_rate_divider: 0  # the chip samples at 1 kHz; imu_node reads at 1/control_period
    calibration_samples: 0  # kalman_node averages the gyro offset at start-up
/**/encoder_node:
  ros__parameters:
    realtime_priority: 50
    port: /dev/ttyACM0      # Arduino with ROSArduinoBridge firmware (or a udev name, e.g. /dev/balbot_encoders)
    baud: 57600
    rate: 100.0             # Hz
    left_sign: 1            # flip to -1 if rolling forward counts down
    right_sign: 1
    startup_delay: 2.0      # s: an Arduino resets when its port opens
/**/qik_node:
  ros__parameters:
    realtime_priority: 50
    port: /dev/serial0      # Raspberry Pi UART on GPIO 14/15 (or /dev/ttyAMA0)
    baud: 38400
    protocol: compact
    crc: false              # true when the CRC jumper is fitted
    left_motor: M0
    left_sign: 1            # flip to -1 if a positive torque drives that wheel backward
    right_sign: 1
    pwm_mode: 1             # 8-bit, 15.7 kHz
    serial_timeout: 0.262   # s: the Qik stops the motors if this host goes quiet
    cmd_timeout: 0.05       # s: stale wheel_torque brakes

# The emulated robot (balbot_sim emulator_node, robot.launch.yaml emulate:=true)
# stands in for the robot itself, so it gets the loop's priority too. Its
# wiring defaults are the robot described above: left wheel on M0, both
# motors and encoders turning forward with positive speeds and counts, the
# IMU's x forward and z up.
/**/emulator_node:
  ros__parameters:
    realtime_priority: 50
