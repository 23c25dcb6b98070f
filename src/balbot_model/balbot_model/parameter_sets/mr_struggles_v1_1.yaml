# Mr. Struggles version 1.1 as built (Table 2, §3.1). The Table 2 inertia,
# 13067.6 g*cm^2, is smaller than m*L^2 (20750 g*cm^2), so it is about the
# centre of mass: this set is physically consistent.
name: mr_struggles_v1_1
source: "Ding, Gafford, Kunio: Table 2, §3.1 (body, motor), A.2 (damping), §6.1 (noise), eq. 35-36, 44-45"
body:
  mass: {value: 513, unit: g}
  wheel_mass: {value: 7.2, unit: g}
  wheel_radius: {value: 15.75, unit: mm}           # Table 2: wheel diameter 31.5 mm
  wheel_inertia: {value: 779.2, unit: g*mm^2}
  # The paper gives no damping for the built robot; A.1's 0.01 N*m*s/rad
  # would exceed the motors' stall torque at 6 rad/s. A.2's values are used.
  rolling_damping: {value: 0.001, unit: N*m*s/rad}
  bearing_damping: {value: 0.001, unit: N*m*s/rad}
  gravity: {value: 9.81, unit: m/s^2}
  inertia_convention: com
  com_height: {value: 63.6, unit: mm}
  body_inertia: {value: 13067.6, unit: g*cm^2}
  include_rotor_inertia: true                      # 2 x 9.1^2 x 0.862 g*cm^2 = 143 g*cm^2 at the wheels
motor:
  count: {value: 2, unit: "1"}
  terminal_resistance: {value: 8.3, unit: ohm}
  terminal_inductance: {value: 0.306, unit: mH}
  torque_constant: {value: 5.57, unit: mN*m/A}
  speed_constant: {value: 1720, unit: rpm/V}
  rotor_inertia: {value: 0.862, unit: g*cm^2}
  gear_ratio: {value: 9.1, unit: "1"}
  gear_efficiency: {value: 0.81, unit: "1"}
  stall_current: {value: 0.72, unit: A}
drive:
  # Not in the paper: 6.0 V, the A-Max 16's nominal voltage (0.72 A x 8.3 ohm).
  battery_voltage: {value: 6.0, unit: V}
  torque_limit: {value: 0.2, unit: N*m}
  actuator_time_constant: {value: 5, unit: ms}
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
