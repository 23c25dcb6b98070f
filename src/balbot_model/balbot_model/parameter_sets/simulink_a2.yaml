# Appendix A.2, the Simulink initialisation. A.2 mixes degrees and radians;
# every noise figure here is read in degrees (deg^2, deg/s): angle_var =
# 0.2071^2 read as rad^2 would be an 11.9 deg accelerometer error, absurd
# beside §6.1's 0.58 deg, and the script's pi/180 factors only convert
# degree figures. Q_bias = 0.003 is read as (deg/s)^2 on the same grounds.
name: simulink_a2
source: "Ding, Gafford, Kunio: Appendix A.2 (body, noise, KF), Table 2 (motor)"
body:
  mass: {value: 0.45, unit: kg}
  wheel_mass: {value: 0.007, unit: kg}
  wheel_radius: {value: 0.015, unit: m}
  wheel_inertia: {value: 779.2, unit: g*mm^2}      # not in A.2; Table 2's
  rolling_damping: {value: 0.001, unit: N*m*s/rad} # bh
  bearing_damping: {value: 0.001, unit: N*m*s/rad} # bf
  gravity: {value: 9.81, unit: m/s^2}
  inertia_convention: com
  com_height: {value: 0.083, unit: m}
  # Not in A.2: Table 2's body inertia about the COM.
  body_inertia: {value: 13067.6, unit: g*cm^2}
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
  battery_voltage: {value: 6.0, unit: V}
  torque_limit: {value: 0.2, unit: N*m}            # t_sat
  actuator_time_constant: {value: 5, unit: ms}
sensors:
  encoder_counts_per_motor_rev: {value: 512, unit: counts/rev}
  accel_angle_variance: {value: 0.04289041, unit: deg^2}  # angle_var = 0.2071^2
  gyro_rate_offset: {value: 0.0, unit: deg/s}              # A.2 models drift only
  gyro_drift_rate: {value: 0.00016, unit: deg/s^2}         # gyro_drift
  gyro_noise_std: {value: 0.1, unit: deg/s}                # noise_var = (0.1 deg)^2
  imu_height: {value: 0.0, unit: mm}
estimator:
  angle_process_variance: {value: 0.0324, unit: deg^2}     # Q_theta = error_var = (0.18 deg)^2
  bias_process_variance: {value: 0.003, unit: (deg/s)^2}   # Q_bias
  angle_measurement_variance: {value: 0.04289041, unit: deg^2}  # R_theta = angle_var
controller:
  state_weights: {value: [1, 1, 1, 1], unit: "1"}
  input_weight: {value: 1, unit: "1"}
  control_period: {value: 5, unit: ms}             # clock
