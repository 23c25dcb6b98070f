"""Parameter sets written by the analysis tools: calibrate's noise (§6.1) and identify's physics (issue 26).

The file has the schema of the shipped sets (every value ``{value, unit}``)
and loads with :func:`balbot_model.params.load`, so the estimator and the sim
take it as ``parameter_set: /path/to/file.yaml``. Values are written in the
paper's units (deg, deg/s, deg²); loading converts them to SI.

Changed from the base set:

- ``sensors.gyro_rate_offset``: pitch-axis (y) zero-rate offset;
- ``sensors.gyro_noise_std``: pitch-axis rate noise;
- ``sensors.accel_angle_variance`` and ``estimator.angle_measurement_variance``
  (R): variance of the accelerometer angle error;
- ``estimator.angle_process_variance`` (Q_angle): variance of the gyro angle
  error.

``estimator.bias_process_variance`` (Q_bias) stays the base set's: the paper
tuned it in simulation, it cannot be measured on a still robot.

:func:`identified_document` carries a fit of :mod:`balbot_analysis.identification`
into the prior set, in the units of the shipped sets (mm, g*cm^2, N*m*s/rad,
ms, ohm, A), so that the set's dynamics are the fitted ones.
"""

import copy
import math

import yaml

from balbot_model import params


def calibrated_document(base_document, calibration, name, source):
    """The base set's raw YAML document with the calibration applied (not yet validated)."""
    document = copy.deepcopy(base_document)
    document['name'] = name
    document['source'] = source
    gyro_y_offset = math.degrees(calibration.gyro_offset[1])
    gyro_y_noise = math.degrees(calibration.gyro_noise_std[1])
    accel_variance = calibration.accel_angle_error.variance * math.degrees(1.0) ** 2
    gyro_variance = calibration.gyro_angle_error.variance * math.degrees(1.0) ** 2
    sensors, estimator = document['sensors'], document['estimator']
    sensors['gyro_rate_offset'] = _entry(gyro_y_offset, 'deg/s')
    sensors['gyro_noise_std'] = _entry(gyro_y_noise, 'deg/s')
    sensors['accel_angle_variance'] = _entry(accel_variance, 'deg^2')
    estimator['angle_measurement_variance'] = _entry(accel_variance, 'deg^2')
    estimator['angle_process_variance'] = _entry(gyro_variance, 'deg^2')
    return document


def identified_document(base_document, robot, values, kind, name, source):
    """The prior set's raw YAML document with an identification's fit in it (not yet validated).

    :param base_document: the prior's document (:func:`balbot_model.params.load_document`).
    :param robot: the prior, loaded (:class:`~balbot_model.params.RobotParameters`).
    :param values: fitted values [SI] by name (:func:`balbot_analysis.identification.parameter_specs`).
    :param kind: ``'torque'`` or ``'voltage'``.
    :returns: (document, notes): notes say what the set could not carry exactly.

    Both kinds: ``body.com_height``, ``body.body_inertia`` (given directly: a ``head_shaft``
    description of the prior is dropped), ``body.rolling_damping`` and
    ``drive.actuator_time_constant``. Torque-driven also ``body.bearing_damping``. Voltage-driven,
    the fit's k_V and c are written in terms that leave the dynamics identical: η, k_t, N and k_n stay
    the prior's, ``motor.terminal_resistance`` = count·η·N·k_t / k_V, ``motor.stall_current`` =
    battery / R_a (as the shipped sets have it), and ``body.bearing_damping`` = c − k_V·N/k_n. A c
    below the back-EMF's share k_V·N/k_n cannot be a damping ≥ 0: it is written as 0 and a note
    says so.
    """
    document = copy.deepcopy(base_document)
    document['name'] = name
    document['source'] = source
    body, motor, drive = document['body'], document['motor'], document['drive']
    body.pop('head_shaft', None)  # params refuses head_shaft beside com_height and body_inertia
    body['com_height'] = _entry(values['com_height'] * 1e3, 'mm')
    body['body_inertia'] = _entry(values['body_inertia'] * 1e7, 'g*cm^2')
    body['rolling_damping'] = _entry(values['rolling_damping'], 'N*m*s/rad')
    drive['actuator_time_constant'] = _entry(values['actuator_time_constant'] * 1e3, 'ms')
    notes = []
    if kind == 'torque':
        body['bearing_damping'] = _entry(values['bearing_damping'], 'N*m*s/rad')
        return document, notes
    prior = robot.motor
    torque_per_volt = values['torque_per_volt']
    resistance = prior.count * prior.gear_efficiency * prior.gear_ratio * prior.torque_constant / torque_per_volt
    back_emf = torque_per_volt * prior.gear_ratio / prior.speed_constant
    bearing = values['relative_damping'] - back_emf
    if bearing < 0.0:
        notes.append(f'the fitted relative damping c = {values["relative_damping"]:.4g} N*m*s/rad is below the '
                     f"back-EMF's k_V*k_e = {back_emf:.4g} N*m*s/rad; bearing_damping is written as 0, so the set's "
                     'relative damping is the back-EMF alone')
        bearing = 0.0
    motor['terminal_resistance'] = _entry(resistance, 'ohm')
    motor['stall_current'] = _entry(robot.drive.battery_voltage / resistance, 'A')
    body['bearing_damping'] = _entry(bearing, 'N*m*s/rad')
    return document, notes


def write_parameter_set(document, path, header):
    """Validate ``document`` as balbot_model would, then write it with ``header`` as a comment.

    :raises balbot_model.params.ParameterError: the result is not a valid set
        (e.g. a fitted variance of zero).
    """
    params.from_dict(document, source=str(path))
    comment = ''.join(f'# {line}\n' if line else '#\n' for line in header.splitlines())
    path.write_text(comment + yaml.dump(document, Dumper=_QuantityDumper, sort_keys=False, allow_unicode=True))
    return params.load(path)


def _entry(value, unit):
    return {'value': float(f'{value:.6g}'), 'unit': unit}


class _QuantityDumper(yaml.SafeDumper):
    """Writes ``{value, unit}`` entries on one line, as the shipped sets do."""

    def represent_dict(self, data):
        flow = set(data) == {'value', 'unit'}
        return self.represent_mapping('tag:yaml.org,2002:map', data, flow_style=flow or None)


_QuantityDumper.add_representer(dict, _QuantityDumper.represent_dict)
