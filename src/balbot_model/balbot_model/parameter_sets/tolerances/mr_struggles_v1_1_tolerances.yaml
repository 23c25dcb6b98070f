# Mr. Struggles v1.1 as built, under stated tolerances: the distributions that
# balbot_controller.robustness draws mr_struggles_v1_1's parameters from
# (docs/robustness.md). Not a parameter set itself, hence this subfolder:
# balbot_model.params.available_sets() lists only parameter_sets/*.yaml.
#
# Each entry names a field of the parameter set as section.field and gives its
# bounds as {value, unit} in a unit of that field (balbot_model.units), one
# unit throughout the entry. Every drawn set is built and validated by
# balbot_model.params.from_dict, and so is the set at each end of every
# support, so a bound outside a field's physical range is refused up front.
#
# Kinds:
#   uniform      low, high: every value between equally likely.
#   log_uniform  low, high (both > 0): uniform in log(value), for factors.
#   normal       mean, std, truncated to [low, high] (a normal's own support
#                is unbounded, and masses and lengths must stay > 0).
#
# The "±" tolerances below are taken as uniform over the band (a build
# tolerance, not a measured spread: nothing says values near nominal are more
# likely). Fields not listed keep their nominal value; among them the speed
# constant, so a drawn torque constant no longer equals the back-EMF constant
# 1/k_n exactly, as on a motor whose magnet and winding vary separately.
parameter_set: mr_struggles_v1_1
parameters:
  body.com_height:              # 63.6 mm ± 5 mm
    kind: uniform
    low: {value: 58.6, unit: mm}
    high: {value: 68.6, unit: mm}
  body.mass:                    # 513 g ± 5 %
    kind: uniform
    low: {value: 487.35, unit: g}
    high: {value: 538.65, unit: g}
  body.wheel_mass:              # 7.2 g ± 5 % (both wheels)
    kind: uniform
    low: {value: 6.84, unit: g}
    high: {value: 7.56, unit: g}
  body.body_inertia:            # 13067.6 g*cm^2 ± 10 % (about the centre of mass)
    kind: uniform
    low: {value: 11760.84, unit: g*cm^2}
    high: {value: 14374.36, unit: g*cm^2}
  motor.terminal_resistance:    # 8.3 ohm ± 10 %
    kind: uniform
    low: {value: 7.47, unit: ohm}
    high: {value: 9.13, unit: ohm}
  motor.torque_constant:        # 5.57 mN*m/A ± 5 %
    kind: uniform
    low: {value: 5.2915, unit: mN*m/A}
    high: {value: 5.8485, unit: mN*m/A}
  drive.battery_voltage:        # 6 V nominal; 5.4-6.6 V between a flat and a fresh pack
    kind: uniform
    low: {value: 5.4, unit: V}
    high: {value: 6.6, unit: V}
  body.rolling_damping:         # 0.001 N*m*s/rad x [0.5, 2]: A.2's value is a guess (mr_struggles_v1_1)
    kind: log_uniform
    low: {value: 0.0005, unit: N*m*s/rad}
    high: {value: 0.002, unit: N*m*s/rad}
  body.bearing_damping:         # 0.001 N*m*s/rad x [0.5, 2], drawn independently of the rolling damping
    kind: log_uniform
    low: {value: 0.0005, unit: N*m*s/rad}
    high: {value: 0.002, unit: N*m*s/rad}
  drive.actuator_time_constant: # 5 ms nominal; 3-8 ms (issue 26's perturbed robot has 8 ms)
    kind: uniform
    low: {value: 3, unit: ms}
    high: {value: 8, unit: ms}
