"""Robot parameter sets: loading, validation and conversion to SI.

A parameter set is a YAML file in which every value carries its unit::

    body:
      mass: {value: 513.3, unit: g}

Three sets ship with the package (see :func:`available_sets`):

``paper_a1``
    Appendix A.1, the model behind Table 3 (Q = I4, R = 1, eq. 35-36).
``mr_struggles_v1_1``
    Table 2 and §3.1, the robot as built, with a physically consistent body
    inertia about the centre of mass.
``simulink_a2``
    Appendix A.2, the Simulink model's initialisation.

Loading rejects unknown keys, wrong or missing units, and non-physical values
(non-positive masses and lengths, efficiencies outside (0, 1], ...), with an
error that names the file and the field. A file that is not a regular file
or is over :data:`balbot_model.file_limits.FILE_SIZE_LIMIT` (1 MiB; a set is
about 3 kB) is refused unread: a node's ``parameter_set: /dev/zero`` once
read until a MemoryError (issue 30).
"""

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import yaml

from balbot_model.com import body_from_head_and_shaft
from balbot_model.file_limits import FileRefusedError, read_bytes
from balbot_model.units import to_si

INERTIA_CONVENTIONS = ('com', 'paper_eq28')


class ParameterError(ValueError):
    """A parameter file is malformed; the message names the file and field."""


@dataclass(frozen=True)
class BodyParameters:
    """Rigid-body parameters of eq. 10-12 and eq. 22-24, all SI.

    :param mass: m, body (head and shaft) mass [kg].
    :param wheel_mass: m_w, both wheels together [kg].
    :param wheel_radius: R [m].
    :param com_height: L, axle to body centre of mass [m].
    :param body_inertia: I, the body inertia that enters eq. 12 [kg·m²].
        With ``inertia_convention == 'com'`` it is about the centre of
        mass (physically consistent). With ``'paper_eq28'`` it is eq. 28's
        axle inertia, to which eq. 12 adds mL² a second time; Table 3
        depends on that, so ``paper_a1`` keeps it (REFERENCE §1, A.1).
    :param wheel_inertia: I_w, both wheels together [kg·m²].
    :param rolling_damping: β_r, wheel-to-floor damping [N·m·s/rad].
    :param bearing_damping: β_m, axle (hinge) damping on φ̇ - θ̇ [N·m·s/rad].
    :param gravity: g [m/s²].
    :param geared_rotor_inertia: all motor rotors' inertia reflected to the
        wheel, n·N²·J_rotor [kg·m²]; it spins with φ̇ - θ̇. Zero in the
        paper's own models.
    :param inertia_convention: ``'com'`` or ``'paper_eq28'``, see above.
    """

    mass: float
    wheel_mass: float
    wheel_radius: float
    com_height: float
    body_inertia: float
    wheel_inertia: float
    rolling_damping: float
    bearing_damping: float
    gravity: float
    geared_rotor_inertia: float
    inertia_convention: str


@dataclass(frozen=True)
class MotorParameters:
    """One DC motor with its gearhead (Table 2); the robot has ``count``.

    :param count: number of driven wheels, one motor each [-].
    :param terminal_resistance: R_a [Ω].
    :param terminal_inductance: L_a [H]; its time constant L_a/R_a (37 µs)
        is far below every loop period, so the motor model is quasi-static.
    :param torque_constant: k_t [N·m/A].
    :param speed_constant: k_n [rad/s per V]; back-EMF constant is 1/k_n.
    :param rotor_inertia: J_rotor [kg·m²].
    :param gear_ratio: N, motor turns per wheel turn [-].
    :param gear_efficiency: η in (0, 1] [-].
    :param stall_current: datasheet stall current at nominal voltage [A].
    """

    count: int
    terminal_resistance: float
    terminal_inductance: float
    torque_constant: float
    speed_constant: float
    rotor_inertia: float
    gear_ratio: float
    gear_efficiency: float
    stall_current: float


@dataclass(frozen=True)
class DriveParameters:
    """Power and actuation.

    :param battery_voltage: supply seen by the motor controller [V]. The
        paper does not give it; see each parameter file for the choice.
    :param torque_limit: cap on the total wheel torque τ0 commanded [N·m].
    :param actuator_time_constant: first-order lag between commanded and
        applied torque (the paper's Simulink transfer function, §6.3) [s].
    """

    battery_voltage: float
    torque_limit: float
    actuator_time_constant: float


@dataclass(frozen=True)
class SensorParameters:
    """Sensor resolution and noise (§2.2.3, §6.1, A.2).

    :param encoder_counts_per_motor_rev: encoder counts per motor turn [-].
    :param accel_angle_variance: variance of the accelerometer tilt error
        [rad²] (§6.1: 0.342 deg²).
    :param gyro_rate_offset: gyro zero-rate offset [rad/s] (§6.1: 2.87 °/s).
    :param gyro_drift_rate: slow drift of that offset [rad/s²] (A.2).
    :param gyro_noise_std: white noise of one gyro sample [rad/s] (A.2).
    :param imu_height: IMU above the axle along the body axis [m] (§2.3.1:
        between the motors, so zero).
    """

    encoder_counts_per_motor_rev: float
    accel_angle_variance: float
    gyro_rate_offset: float
    gyro_drift_rate: float
    gyro_noise_std: float
    imu_height: float


@dataclass(frozen=True)
class EstimatorParameters:
    """Kalman filter covariances of eq. 44-45, converted to radians.

    :param angle_process_variance: Q_α per step [rad²].
    :param bias_process_variance: Q_bias per step [(rad/s)²].
    :param angle_measurement_variance: R [rad²].
    """

    angle_process_variance: float
    bias_process_variance: float
    angle_measurement_variance: float


@dataclass(frozen=True)
class ControllerParameters:
    """LQR weights (eq. 35-36) and loop timing.

    :param state_weights: diagonal of Q for x = [φ, θ, φ̇, θ̇] [-].
    :param input_weight: R [-].
    :param control_period: sensor and control period [s] (A.2: 5 ms).
    """

    state_weights: tuple
    input_weight: float
    control_period: float


@dataclass(frozen=True)
class RobotParameters:
    """A whole parameter set."""

    name: str
    source: str
    body: BodyParameters
    motor: MotorParameters
    drive: DriveParameters
    sensors: SensorParameters
    estimator: EstimatorParameters
    controller: ControllerParameters


# section -> field -> (dimension, check). Checks: 'positive', 'non_negative',
# 'fraction' (0 < x <= 1), 'count' (integer >= 1).
_SCHEMA = {
    'body': {
        'mass': ('mass', 'positive'),
        'wheel_mass': ('mass', 'positive'),
        'wheel_radius': ('length', 'positive'),
        'wheel_inertia': ('inertia', 'positive'),
        'rolling_damping': ('rotational_damping', 'non_negative'),
        'bearing_damping': ('rotational_damping', 'non_negative'),
        'gravity': ('acceleration', 'positive'),
        'com_height': ('length', 'positive'),
        'body_inertia': ('inertia', 'positive'),
    },
    'head_shaft': {
        'shaft_mass': ('mass', 'non_negative'),
        'head_height': ('length', 'positive'),
        'shaft_height': ('length', 'positive'),
    },
    'motor': {
        'count': ('dimensionless', 'count'),
        'terminal_resistance': ('resistance', 'positive'),
        'terminal_inductance': ('inductance', 'positive'),
        'torque_constant': ('torque_constant', 'positive'),
        'speed_constant': ('speed_constant', 'positive'),
        'rotor_inertia': ('inertia', 'non_negative'),
        'gear_ratio': ('dimensionless', 'positive'),
        'gear_efficiency': ('dimensionless', 'fraction'),
        'stall_current': ('current', 'positive'),
    },
    'drive': {
        'battery_voltage': ('voltage', 'positive'),
        'torque_limit': ('torque', 'positive'),
        'actuator_time_constant': ('time', 'non_negative'),
    },
    'sensors': {
        'encoder_counts_per_motor_rev': ('resolution', 'positive'),
        'accel_angle_variance': ('angle_variance', 'positive'),
        'gyro_rate_offset': ('angular_rate', 'any'),
        'gyro_drift_rate': ('angular_acceleration', 'any'),
        'gyro_noise_std': ('angular_rate', 'non_negative'),
        'imu_height': ('length', 'any'),
    },
    'estimator': {
        'angle_process_variance': ('angle_variance', 'positive'),
        'bias_process_variance': ('rate_variance', 'positive'),
        'angle_measurement_variance': ('angle_variance', 'positive'),
    },
    'controller': {
        'state_weights': ('dimensionless', 'non_negative'),
        'input_weight': ('dimensionless', 'positive'),
        'control_period': ('time', 'positive'),
    },
}
_TOP_LEVEL = {'name', 'source', 'body', 'motor', 'drive', 'sensors', 'estimator', 'controller'}
_BODY_EXTRA = {'inertia_convention', 'head_shaft', 'include_rotor_inertia'}


def available_sets():
    """Names of the parameter sets shipped with the package."""
    folder = resources.files('balbot_model') / 'parameter_sets'
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith('.yaml'))


def set_path(name):
    """Path of a shipped parameter set."""
    path = resources.files('balbot_model') / 'parameter_sets' / f'{name}.yaml'
    if not path.is_file():
        raise ParameterError(f"no parameter set '{name}'; available: {', '.join(available_sets())}")
    return Path(str(path))


def load(name_or_path, overrides=None):
    """Load a parameter set by shipped name or by file path.

    :param overrides: ``{'section.field': {'value': v, 'unit': u}}`` entries
        applied before validation, e.g. Table 3's shaft-mass sweep.
    """
    path, document = load_document(name_or_path)
    for dotted, entry in (overrides or {}).items():
        *parents, leaf = dotted.split('.')
        target = document
        for key in parents:
            target = target.setdefault(key, {})
        target[leaf] = entry
    return from_dict(document, source=str(path))


def load_document(name_or_path):
    """(path, raw YAML document) of a parameter set, not yet validated.

    A parameter names the file, so it is read with a size limit (:func:`balbot_model.file_limits.read_bytes`).
    """
    text = str(name_or_path)
    path = Path(text) if text.endswith(('.yaml', '.yml')) or '/' in text else set_path(text)
    try:
        return path, yaml.safe_load(read_bytes(path, what='parameter set'))
    except FileRefusedError as error:  # the message names the path and the limit already
        raise ParameterError(str(error)) from error
    except OSError as error:
        raise ParameterError(f'{path}: cannot read: {error}') from error
    except yaml.YAMLError as error:
        raise ParameterError(f'{path}: not valid YAML: {error}') from error


def from_dict(document, source='<dict>'):
    """Validate a parameter document (as parsed from YAML) and convert to SI."""
    reader = _Reader(source)
    if not isinstance(document, dict):
        reader.fail('', 'the file must hold a mapping')
    reader.reject_unknown('', document, _TOP_LEVEL)
    for section in ('body', 'motor', 'drive', 'sensors', 'estimator', 'controller'):
        if not isinstance(document.get(section), dict):
            reader.fail(section, 'missing section')
    motor = MotorParameters(**reader.section('motor', document['motor']))
    motor = MotorParameters(**{**motor.__dict__, 'count': int(motor.count)})
    body = _body(reader, document['body'], motor)
    controller = reader.section('controller', document['controller'])
    if len(controller['state_weights']) != 4:
        reader.fail('controller.state_weights', 'needs four weights, for [phi, theta, phi_dot, theta_dot]')
    controller['state_weights'] = tuple(controller['state_weights'])
    return RobotParameters(
        name=str(document.get('name', Path(source).stem)),
        source=str(document.get('source', '')),
        body=body,
        motor=motor,
        drive=DriveParameters(**reader.section('drive', document['drive'])),
        sensors=SensorParameters(**reader.section('sensors', document['sensors'])),
        estimator=EstimatorParameters(**reader.section('estimator', document['estimator'])),
        controller=ControllerParameters(**controller),
    )


def _body(reader, raw, motor):
    reader.reject_unknown('body', raw, set(_SCHEMA['body']) | _BODY_EXTRA)
    convention = raw.get('inertia_convention')
    if convention not in INERTIA_CONVENTIONS:
        reader.fail('body.inertia_convention', f'must be one of {INERTIA_CONVENTIONS}, got {convention!r}')
    direct = {k: raw[k] for k in ('com_height', 'body_inertia') if k in raw}
    head_shaft = raw.get('head_shaft')
    if head_shaft is not None and direct:
        reader.fail('body', 'give either head_shaft (eq. 27-28) or com_height and body_inertia, not both')
    base = {k: v for k, v in raw.items() if k not in _BODY_EXTRA | {'com_height', 'body_inertia'}}
    values = reader.section('body', base, required=set(_SCHEMA['body']) - {'com_height', 'body_inertia'})
    if head_shaft is not None:
        if not isinstance(head_shaft, dict):
            reader.fail('body.head_shaft', 'must be a mapping')
        parts = reader.section('body.head_shaft', head_shaft, schema=_SCHEMA['head_shaft'])
        if parts['shaft_mass'] > values['mass']:
            reader.fail('body.head_shaft.shaft_mass', 'exceeds the body mass')
        com_height, inertia = body_from_head_and_shaft(
            values['mass'], parts['shaft_mass'], parts['head_height'], parts['shaft_height'], convention
        )
    else:
        direct_values = reader.section('body', direct, required={'com_height', 'body_inertia'})
        com_height, inertia = direct_values['com_height'], direct_values['body_inertia']
    include_rotor = raw.get('include_rotor_inertia', False)
    if not isinstance(include_rotor, bool):
        reader.fail('body.include_rotor_inertia', 'must be true or false')
    rotor = motor.count * motor.gear_ratio**2 * motor.rotor_inertia if include_rotor else 0.0
    return BodyParameters(
        com_height=com_height,
        body_inertia=inertia,
        geared_rotor_inertia=rotor,
        inertia_convention=convention,
        **values,
    )


class _Reader:
    """Reads ``{value, unit}`` entries and names the field in every error."""

    def __init__(self, source):
        self.source = source

    def fail(self, field, message):
        where = f'{self.source}: {field}: ' if field else f'{self.source}: '
        raise ParameterError(where + message)

    def reject_unknown(self, section, raw, known):
        for key in raw:
            if key not in known:
                field = f'{section}.{key}' if section else key
                self.fail(field, f"unknown key (known: {', '.join(sorted(known))})")

    def section(self, name, raw, schema=None, required=None):
        schema = schema if schema is not None else _SCHEMA[name.split('.')[0]]
        required = set(schema) if required is None else required
        self.reject_unknown(name, raw, schema)
        for key in sorted(required - set(raw)):
            self.fail(f'{name}.{key}', 'missing')
        return {key: self.quantity(f'{name}.{key}', raw[key], *schema[key]) for key in raw}

    def quantity(self, field, entry, dimension, check):
        if not isinstance(entry, dict) or set(entry) != {'value', 'unit'}:
            self.fail(field, 'must be {value: ..., unit: ...}')
        value, unit = entry['value'], entry['unit']
        values = value if isinstance(value, list) else [value]
        converted = []
        for item in values:
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                self.fail(field, f'value {item!r} is not a finite number')
            try:
                item = to_si(float(item), str(unit), dimension)
            except ValueError as error:
                self.fail(field, str(error))
            self.check(field, item, check)
            converted.append(item)
        return converted if isinstance(value, list) else converted[0]

    def check(self, field, value, check):
        failures = {
            'positive': value <= 0.0,
            'non_negative': value < 0.0,
            'fraction': not 0.0 < value <= 1.0,
            'count': value < 1 or value != int(value),
            'any': False,
        }
        if failures[check]:
            wanted = {
                'positive': 'must be > 0',
                'non_negative': 'must be >= 0',
                'fraction': 'must be in (0, 1]',
                'count': 'must be a whole number >= 1',
            }[check]
            self.fail(field, f'{wanted}, got {value!r} (SI)')
