# Mr. Struggles version 1.1 as it may really be: mr_struggles_v1_1 with its
# centre of mass 20 % higher (63.6 -> 76.32 mm), its body inertia about the
# centre of mass 20 % higher (13067.6 -> 15681.1 g*cm^2), its motors'
# terminal resistance 30 % higher (8.3 -> 10.79 ohm, the stall current with
# it), its rolling damping x3 (0.001 -> 0.003 N*m*s/rad) and an actuator lag
# of 8 ms instead of 5: issue 26's mismatched robot, but for the bearing
# damping. Tripled too, it made the shipped controller fall on the emulated
# robot (2 of 2 runs), and a robot that cannot balance cannot be identified
# while balancing; it stays A.2's 0.001. Give it to the robot emulator
# (emulated_parameter_set, ./balbot twin --emulated-robot
# --emulator-parameter-set mr_struggles_v1_1_perturbed) while the nodes keep
# mr_struggles_v1_1: the model is then wrong about the robot, as the paper's
# was (§7).
name: mr_struggles_v1_1_perturbed
source: "mr_struggles_v1_1, perturbed: COM height x1.2, body inertia x1.2, terminal resistance x1.3, rolling damping x3, actuator lag 8 ms"
body:
  mass: {value: 513, unit: g}
  wheel_mass: {value: 7.2, unit: g}
  wheel_radius: {value: 15.75, unit: mm}           # Table 2: wheel diameter 31.5 mm
  wheel_inertia: {value: 779.2, unit: g*mm^2}
  rolling_damping: {value: 0.003, unit: N*m*s/rad}  # A.2's x3
  bearing_damping: {value: 0.001, unit: N*m*s/rad}  # A.2's (x3 falls, above)
  gravity: {value: 9.81, unit: m/s^2}
  inertia_convention: com
  com_height: {value: 76.32, unit: mm}
  body_inertia: {value: 15681.1, unit: g*cm^2}
  include_rotor_inertia: true                      # 2 x 9.1^2 x 0.862 g*cm^2 = 143 g*cm^2 at the wheels
motor:
  count: {value: 2, unit: "1"}
  terminal_resistance: {value: 10.79, unit: ohm}
  terminal_inductance: {value: 0.306, unit: mH}
  torque_constant: {value: 5.57, unit: mN*m/A}
  speed_constant: {value: 1720, unit: rpm/V}
  rotor_inertia: {value: 0.862, unit: g*cm^2}
  gear_ratio: {value: 9.1, unit: "1"}
  gear_efficiency: {value: 0.81, unit: "1"}
  stall_current: {value: 0.556, unit: A}                   # 6 V / 10.79 ohm
drive:
  # Not in the paper: 6.0 V, the A-Max 16's nominal voltage (0.72 A x 8.3 ohm).
  battery_voltage: {value: 6.0, unit: V}
  torque_limit: {value: 0.2, unit: N*m}
  actuator_time_constant: {value: 8, unit: ms}
sensors:
  encoder_counts_per_motor_rev: {value: 512, unit: counts/rev}
  accel_angle_variance: {value: 0.342, unit: deg^2}
  gyro_rate_offset: {value: 2.87, unit: deg/s}
  gyro_drift_rate: {value: 0.00016, unit: deg/s^2}
  gyro_noise_std: {value: 0.1, unit: deg/s}
  imu_height: {value: 0.0, unit: mm}
estimator:
  angle_process_variance: {value: 0.035, unit: deg^2}
  bias_process_variance: {value: 0.0007, unit: (deg/s)^2}
  angle_measurement_variance: {value: 0.342, unit: deg^2}
controller:
  state_weights: {value: [1, 1, 1, 1], unit: "1"}
  input_weight: {value: 1, unit: "1"}
  control_period: {value: 5, unit: ms}
