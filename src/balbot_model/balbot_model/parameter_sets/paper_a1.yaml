# Appendix A.1: the model behind Table 3. Kept exactly as the paper computed
# it, including eq. 28's axle inertia that eq. 12 counts again (REFERENCE §1).
name: paper_a1
source: "Ding, Gafford, Kunio: Appendix A.1 (body), Table 2 (motor), §6.1 (noise), eq. 35-36, 44-45"
body:
  mass: {value: 513.3, unit: g}                    # m = m1 + m2
  wheel_mass: {value: 7.2, unit: g}                # m_w, both wheels
  wheel_radius: {value: 16.0, unit: mm}            # R
  wheel_inertia: {value: 779.2, unit: g*mm^2}      # I_w = 2 x 389.6
  rolling_damping: {value: 0.01, unit: N*m*s/rad}  # B_r
  bearing_damping: {value: 0.01, unit: N*m*s/rad}  # B_m
  gravity: {value: 9.8, unit: m/s^2}
  inertia_convention: paper_eq28
  head_shaft:                                      # eq. 27-28; Table 3 sweeps shaft_mass
    shaft_mass: {value: 0.0, unit: g}              # m2
    head_height: {value: 40.0, unit: mm}           # L1
    shaft_height: {value: 60.0, unit: mm}          # L2
motor:                                             # Table 2, per motor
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
  # Not in the paper. 6.0 V is the A-Max 16's nominal voltage implied by
  # Table 2 (0.72 A stall x 8.3 ohm); the Qik 2s9v1 accepts 4.5-13.5 V.
  battery_voltage: {value: 6.0, unit: V}
  torque_limit: {value: 0.2, unit: N*m}            # A.2 t_sat
  actuator_time_constant: {value: 5, unit: ms}
sensors:
  encoder_counts_per_motor_rev: {value: 512, unit: counts/rev}
  accel_angle_variance: {value: 0.342, unit: deg^2}  # §6.1 (the paper's "0.540" is the mean)
  gyro_rate_offset: {value: 2.87, unit: deg/s}       # §6.1
  gyro_drift_rate: {value: 0.00016, unit: deg/s^2}   # A.2
  gyro_noise_std: {value: 0.1, unit: deg/s}          # A.2 noise_var = (0.1 deg)^2
  imu_height: {value: 0.0, unit: mm}                 # §2.3.1: between the motors
estimator:
  angle_process_variance: {value: 0.035, unit: deg^2}        # eq. 45 Q_alpha
  bias_process_variance: {value: 0.0007, unit: (deg/s)^2}    # eq. 45 Q_bias
  angle_measurement_variance: {value: 0.342, unit: deg^2}    # eq. 44 R
controller:
  state_weights: {value: [1, 1, 1, 1], unit: "1"}  # eq. 35
  input_weight: {value: 1, unit: "1"}              # eq. 36
  control_period: {value: 5, unit: ms}             # A.2 clock
