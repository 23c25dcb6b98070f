"""A calibrated balbot_model parameter set: the base set with §6.1's fitted noise.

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
