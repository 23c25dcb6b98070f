"""identify: the robot's physical parameters from recorded runs, into a parameter set (issue 26).

    identify BAG [BAG ...] --parameter-set NAME|YAML --out FILE.yaml [--window 0.25] [--plot FILE.png]
             [--json] [--force] [--name NAME] [--min-duration 10] [--fall-angle 0.5] [--input-delay S]
             [--imu-lag S]

Each bag is a balancing run during an identification experiment (lqr_node's ``excite``): ``state``
(the estimator's [φ, θ, φ̇, θ̇]), ``excitation`` (the known torque lqr_node added) and the input:
``motor_voltage`` (what qik_node wrote to the motors: the robot or the emulated robot, voltage-driven)
or else ``wheel_torque`` (the twin, torque-driven). ``joint_states``, where recorded, gives the
encoders' wheel angle at the encoders' own stamps; without it ψ = φ − θ comes from ``state``, which
holds the last encoder sample the estimator had: on the robot (encoders at 100 Hz) up to 10 ms old,
which biases the fit badly (the identification module's docstring has the numbers). Record it.
Several bags are fitted jointly, each cut into its own windows; they must be of one kind.
:mod:`balbot_analysis.identification` says what is fitted, what cannot be, and how.

Prints a table (each fitted value in the parameter files' units, its 95 % interval, the prior and the
change, the separations the bags cannot make, the residual RMS per channel), or with ``--json`` the
same as JSON (SI). Writes the prior set with the fit in it (``--out``; loadable by
:func:`balbot_model.params.load`; an existing file is refused unless ``--force``) and a plot of
measured against simulated θ and φ̇ over a stretch of windows (``--plot``, default
``<out stem>_identification.png`` beside it). A run it cannot use gets one line on stderr
(``identify: not identifiable: <why>``, ``identify: <bag>: missing topics: ...``) and exit status 1.

Input timing: a ``motor_voltage`` sample is stamped at its serial write, when it takes effect. A
``wheel_torque`` sample carries the stamp of the state it answers and acts when the twin receives
it, so it is taken to act the median receive delay (recorder log time − stamp) after its stamp;
a median outside 0-50 ms (a replay or simulated time) means the clocks differ, and 0 is used.
``--input-delay`` sets the delay for either kind. The twin integrates lazily: a command that arrives
during a physics step acts over that whole step, so a ``wheel_torque`` sample acts from the start of
the sub-step its time falls in (:attr:`~balbot_analysis.identification.Recording.input_acts_in_step`);
taking it from the next sub-step instead made the input a step late and took T -18 % on the twin.

IMU lag (``--imu-lag``): on the robot and the emulated robot the MPU-6050's DLPF delays the gyro
(and so kalman_node's pitch and pitch rate) by the datasheet's delay for imu_node's ``dlpf``; the
default for a ``motor_voltage`` bag is that delay for the ``dlpf`` of the robot file
(balbot_bringup's config/balbot.yaml, 4.8 ms at ``dlpf: 3``). sim_node's IMU has no filter: 0 for
a ``wheel_torque`` bag.
"""

import argparse
import json
import math
import sys
from datetime import date
from pathlib import Path

import numpy as np
import yaml

from balbot_analysis.bag_io import BagError, read_bag
from balbot_analysis.identification import (
    CHANNELS,
    FitOptions,
    IdentificationError,
    NotIdentifiableError,
    Recording,
    identify,
    imu_lag_for_dlpf,
)
from balbot_analysis.parameter_file import identified_document, write_parameter_set
from balbot_analysis.signals import joint_series
from balbot_model import interface, params

__all__ = ['MAX_RECEIVE_DELAY', 'parse_arguments', 'recording_from_bag', 'receive_delay', 'psi_source', 'table',
           'summary', 'header_text', 'write_plot', 'run', 'main']

TOPIC_STATE = interface.TOPIC_STATE
TOPIC_WHEEL_TORQUE = interface.TOPIC_WHEEL_TORQUE
TOPIC_MOTOR_VOLTAGE = interface.TOPIC_MOTOR_VOLTAGE
TOPIC_EXCITATION = interface.TOPIC_EXCITATION
TOPIC_JOINT_STATES = interface.TOPIC_JOINT_STATES
#: A median wheel_torque receive delay above this [s] means the stamps are on another clock.
MAX_RECEIVE_DELAY = 0.05
#: How each channel's residual RMS is printed: (unit, SI per unit).
_CHANNEL_UNITS = {'psi': ('mrad', 1e-3), 'theta': ('deg', math.radians(1.0)),
                  'theta_dot': ('deg/s', math.radians(1.0)), 'phi_dot': ('rad/s', 1.0)}
_PLOT_WINDOWS = 12  # windows in the plot's stretch (3 s at 0.25 s)


def parse_arguments(argv):
    parser = argparse.ArgumentParser(prog='identify', description=__doc__.split('\n')[0])
    parser.add_argument('bags', type=Path, nargs='+', metavar='BAG', help='bag directory, .mcap or .db3')
    parser.add_argument('--parameter-set', required=True, metavar='NAME|YAML',
                        help='the prior: shipped set name or YAML (mass and wheel radius are its, not fitted)')
    parser.add_argument('-o', '--out', type=Path, required=True, help='parameter set YAML to write')
    parser.add_argument('--name', help='name of the new set (default <prior>_identified)')
    parser.add_argument('--window', type=float, default=FitOptions.window, help='window length [s]')
    parser.add_argument('--plot', type=Path, help='measured vs simulated PNG (default <out stem>_identification.png)')
    parser.add_argument('--json', action='store_true', help='print the result as JSON (SI) instead of the table')
    parser.add_argument('--force', action='store_true', help='replace an existing output file')
    parser.add_argument('--min-duration', type=float, default=FitOptions.min_duration,
                        help='least excited, upright data in all the bags [s]')
    parser.add_argument('--fall-angle', type=float, default=FitOptions.fall_angle,
                        help='|theta| that ends the usable span as a fall [rad]')
    parser.add_argument('--input-delay', type=float,
                        help="from an input sample's stamp to when it acts [s] (default: 0 for motor_voltage, the "
                             'median receive delay for wheel_torque)')
    parser.add_argument('--imu-lag', type=_imu_lag, metavar='SECONDS',
                        help='first-order lag of the measured pitch and pitch rate behind the true ones [s] '
                             "(default: the gyro delay of the robot file's imu_node dlpf for motor_voltage, 0 for "
                             'wheel_torque: the twin has no IMU filter)')
    parser.add_argument('--namespace', default='/', help='namespace the topics were recorded in')
    return parser.parse_args(argv)


def _imu_lag(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number >= 0 [s], got {text}')
    return value


def robot_file_imu_lag(path=None):
    """The gyro delay [s] for the robot file's imu_node ``dlpf`` (balbot_bringup's config/balbot.yaml).

    :raises IdentificationError: the file cannot be found or read, or names no ``dlpf``; ``--imu-lag`` then.
    """
    try:
        if path is None:
            from balbot_node.share import robot_file

            path = robot_file()
        document = yaml.safe_load(Path(path).read_text())
        dlpf = document['/**/imu_node']['ros__parameters']['dlpf']
    except Exception as error:  # noqa: BLE001 - any failure means the same: say so, ask for --imu-lag
        raise IdentificationError(f'cannot read the imu_node dlpf of the robot file ({_one_line(error)}); give '
                                  '--imu-lag') from None
    return imu_lag_for_dlpf(dlpf)


def recording_from_bag(path, namespace='/', input_delay=None):
    """A :class:`~balbot_analysis.identification.Recording` of one bag; times [s] from its first state stamp.

    :raises BagError: unreadable, or missing topics (named).
    """
    wanted = [TOPIC_STATE, TOPIC_WHEEL_TORQUE, TOPIC_MOTOR_VOLTAGE, TOPIC_EXCITATION, TOPIC_JOINT_STATES]
    needed = f'{TOPIC_STATE}, {TOPIC_WHEEL_TORQUE} (or {TOPIC_MOTOR_VOLTAGE})'
    try:
        bag = read_bag(path, topics=wanted, namespace=namespace)
    except BagError as error:
        # read_bag's refusal when none of the wanted topics is there; say which ones are needed.
        if str(error).startswith(f'{Path(path)}: missing topic'):
            raise BagError(f'{path}: missing topics: {needed}') from None
        raise
    state = bag.topic(TOPIC_STATE, namespace)
    voltage = bag.topic(TOPIC_MOTOR_VOLTAGE, namespace)
    torque = bag.topic(TOPIC_WHEEL_TORQUE, namespace)
    missing = ([TOPIC_STATE] if state is None else []) + (
        [f'{TOPIC_WHEEL_TORQUE} (or {TOPIC_MOTOR_VOLTAGE})'] if voltage is None and torque is None else [])
    if missing:
        raise BagError(f'{path}: missing topics: {", ".join(missing)}')
    state = joint_series(state)
    origin = int(state.stamp_ns.min())

    def seconds(stamps):
        return (stamps - origin) * 1e-9

    def wheels(series):
        return np.stack([series.column('effort', joint) for joint in interface.WHEEL_JOINTS], axis=1)

    measured = np.stack([state.column('position', 'wheel'), state.column('position', 'pitch'),
                         state.column('velocity', 'wheel'), state.column('velocity', 'pitch')], axis=1)
    kind = 'voltage' if voltage is not None else 'torque'
    inputs = joint_series(voltage if voltage is not None else torque)
    if input_delay is None:
        input_delay = 0.0 if kind == 'voltage' else receive_delay(inputs)
    excitation = bag.topic(TOPIC_EXCITATION, namespace)
    if excitation is None:
        excitation_time, excitation_values = np.zeros(0), np.zeros((0, len(interface.WHEEL_JOINTS)))
    else:
        series = joint_series(excitation)
        excitation_time, excitation_values = seconds(series.stamp_ns), wheels(series)
    encoders = bag.topic(TOPIC_JOINT_STATES, namespace)
    wheel_time = wheel_angle = None
    if encoders is not None:
        # The encoders' own samples of ψ, at their stamps; the state holds the last one it had.
        series = joint_series(encoders)
        positions = np.stack([series.column('position', joint) for joint in interface.WHEEL_JOINTS], axis=1)
        wheel_time, wheel_angle = seconds(series.stamp_ns), positions.mean(axis=1)
    recording = Recording(str(path), kind, seconds(state.stamp_ns), measured, seconds(inputs.stamp_ns) + input_delay,
                          wheels(inputs), excitation_time, excitation_values, wheel_time, wheel_angle,
                          input_acts_in_step=kind == 'torque')
    return recording, input_delay


def receive_delay(series):
    """Median log time − stamp of a topic [s], or 0 when that says the two are on different clocks."""
    delay = float(np.median(series.log_ns - series.stamp_ns)) * 1e-9
    return delay if 0.0 <= delay <= MAX_RECEIVE_DELAY else 0.0


def _number(value):
    return f'{value:.4g}'


def psi_source(recording):
    """Where a recording's ψ comes from, as the table and the JSON say it."""
    if len(recording.wheel_time):
        return TOPIC_JOINT_STATES
    return f'{TOPIC_STATE} (no {TOPIC_JOINT_STATES}: the last encoder sample the estimator had, up to a period old)'


def table(fit, prior_name, delays, sources, written, notes):
    """The printed report: fitted values, intervals, prior, change, refusals, residuals."""
    lines = [f'identify: {fit.kind}-driven, prior {prior_name}, {len(fit.spans)} bag(s)']
    for (name, start, end, note), delay, psi in zip(fit.spans, delays, sources, strict=True):
        fell = f'; {note}' if note else ''
        lines.append(f'  {name}: {end - start:.1f} s excited and upright ({start:.2f}-{end:.2f} s), input delay '
                     f'{delay * 1e3:.2f} ms, psi from {psi}{fell}')
    lines.append(f'  {fit.windows} windows, {fit.duration:.1f} s, initial states fitted; {fit.evaluations} '
                 f'evaluations in {fit.elapsed:.1f} s; imu lag {fit.imu_lag * 1e3:.2f} ms; compared '
                 f'{", ".join(fit.channels)}')
    if fit.stalled:
        lines.append(f'  left out: {fit.stalled} window(s) across a stall of the encoders or the input (a driver '
                     'that stalled stamps late)')
    if fit.outliers:
        where = ', '.join(f'{start:.2f} s ({ratio:.1f}x)' for _, start, ratio in fit.outliers)
        lines.append(f'  left out: {len(fit.outliers)} window(s) the model cannot follow, residual RMS over the '
                     f'median window\'s: {where}; look at them before trusting the set')
    header = (f'{"parameter":<24} {"symbol":<6} {"unit":<10} {"fitted":>10} {"95 % interval":>22} {"prior":>10} '
              f'{"change":>9}')
    lines += ['', header]
    rows = list(fit.parameters.values()) + ([fit.pitch_offset] if fit.pitch_offset is not None else [])
    for fitted in rows:
        spec = fitted.spec
        interval = ('at its bound' if fitted.at_bound else
                    f'[{_number(fitted.low / spec.scale)}, {_number(fitted.high / spec.scale)}]')
        change = '' if fitted.change is None else f'{100 * fitted.change:+.1f} %'
        name = spec.name if fitted is not fit.pitch_offset else f'{spec.name} (nuisance)'
        lines.append(f'{name:<24} {spec.symbol:<6} {spec.unit:<10} {_number(fitted.value / spec.scale):>10} '
                     f'{interval:>22} {_number(spec.prior / spec.scale):>10} {change:>9}')
    lines.append('')
    lines.append('measured, not fitted: body mass and wheel radius (they fix the scale of the equations)')
    for what, why in fit.refused:
        lines.append(f'not identifiable from this bag: {what}: {why}')
    residuals = ', '.join(f'{c} {fit.residual_rms[c] / _CHANNEL_UNITS[c][1]:.3g} {_CHANNEL_UNITS[c][0]}'
                          for c in CHANNELS if c in fit.channels)
    unfitted = ', '.join(f'{c} {fit.residual_rms[c] / _CHANNEL_UNITS[c][1]:.3g} {_CHANNEL_UNITS[c][0]}'
                         for c in CHANNELS if c not in fit.channels)
    lines.append(f'residual RMS: {residuals} (fitted); {unfitted} (not fitted: the estimator low-passes phi_dot and '
                 'blends the accelerometer into theta)')
    lines += [f'note: {note}' for note in notes]
    lines += written
    return '\n'.join(lines)


def summary(fit, delays, sources, notes):
    """The JSON result (SI)."""

    def entry(fitted):
        return {'value': fitted.value, 'low': fitted.low, 'high': fitted.high, 'prior': fitted.spec.prior,
                'at_bound': fitted.at_bound}

    return {
        'kind': fit.kind,
        'parameters': {name: entry(fitted) for name, fitted in fit.parameters.items()},
        'nuisance': {} if fit.pitch_offset is None else {fit.pitch_offset.spec.name: entry(fit.pitch_offset)},
        'residual_rms': fit.residual_rms,
        'fitted_channels': list(fit.channels),
        'imu_lag_s': fit.imu_lag,
        'noise': fit.noise,
        'refused': [{'what': what, 'why': why} for what, why in fit.refused],
        'bags': [{'bag': name, 'start_s': start, 'end_s': end, 'input_delay_s': delay, 'psi_from': psi, 'note': note}
                 for (name, start, end, note), delay, psi in zip(fit.spans, delays, sources, strict=True)],
        'windows': fit.windows,
        'stalled_windows': fit.stalled,
        'outlier_windows': [{'bag': name, 'start_s': start, 'rms_ratio': ratio} for name, start, ratio in fit.outliers],
        'duration_s': fit.duration,
        'evaluations': fit.evaluations,
        'elapsed_s': fit.elapsed,
        'notes': notes,
    }


def write_plot(fit, path):
    """Measured vs simulated θ and φ̇ over a stretch of windows of the first bag, and the input (PNG)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    prediction = fit.predictions[0]
    count = len(prediction.time)
    first = max(0, count // 2 - _PLOT_WINDOWS // 2)
    chosen = slice(first, min(count, first + _PLOT_WINDOWS))
    time, measured, predicted = prediction.time[chosen], prediction.measured[chosen], prediction.predicted[chosen]
    theta, phi_dot = CHANNELS.index('theta'), CHANNELS.index('phi_dot')
    figure, (tilt, wheel, drive) = plt.subplots(3, 1, figsize=(10, 8), sharex=True, layout='constrained')
    for i in range(len(time)):
        label = (None, None) if i else ('measured', 'simulated from the window start')
        tilt.plot(time[i], np.degrees(measured[i, :, theta]), 'k.', ms=2, label=label[0])
        tilt.plot(time[i], np.degrees(predicted[i, :, theta]), 'r-', lw=1.2, label=label[1])
        wheel.plot(time[i], measured[i, :, phi_dot], 'k.', ms=2, label=label[0] and 'measured (low-passed)')
        wheel.plot(time[i], predicted[i, :, phi_dot], 'r-', lw=1.2, label=label[1])
    inside = (prediction.input_time >= time[0, 0]) & (prediction.input_time <= time[-1, -1])
    unit = 'V' if fit.kind == 'voltage' else 'N·m'
    for w in range(prediction.input.shape[1]):
        drive.step(prediction.input_time[inside], prediction.input[inside, w], where='post', lw=0.8,
                   label=interface.WHEEL_JOINTS[w] if w < len(interface.WHEEL_JOINTS) else None)
    tilt.set_ylabel('θ [deg]')
    wheel.set_ylabel('φ̇ [rad/s]')
    drive.set_ylabel(f'input [{unit}]')
    drive.set_xlabel('time [s]')
    tilt.set_title(f'{Path(prediction.name).name}: {fit.kind}-driven, identified model against the run')
    for axis in (tilt, wheel, drive):
        axis.grid(True)
        axis.legend(fontsize='small', loc='upper right')
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path


def header_text(bags, prior_name, fit, notes):
    lines = [f'Identified by balbot_analysis identify from {", ".join(str(b) for b in bags)} on '
             f'{date.today().isoformat()},',
             f'based on {prior_name}; {fit.kind}-driven, {fit.windows} windows ({fit.duration:.1f} s).']
    for fitted in fit.parameters.values():
        spec = fitted.spec
        interval = 'at its bound' if fitted.at_bound else \
            f'95 % [{_number(fitted.low / spec.scale)}, {_number(fitted.high / spec.scale)}]'
        lines.append(f'{spec.name}: {_number(fitted.value / spec.scale)} {spec.unit} ({interval}; prior '
                     f'{_number(spec.prior / spec.scale)})')
    if fit.kind == 'voltage':
        lines.append('torque_per_volt and relative_damping are carried as motor.terminal_resistance (the prior\'s '
                     'eta, k_t, N) and body.bearing_damping = c - k_V*N/k_n (the prior\'s k_n).')
    lines += [f'Not identifiable from these bags: {what}.' for what, _ in fit.refused]
    lines += [f'Note: {note}' for note in notes]
    return '\n'.join(lines)


def run(arguments):
    """Identify from the bags; returns (fit, text or JSON document, written paths)."""
    if arguments.out.exists() and not arguments.force:
        raise IdentificationError(f'{arguments.out} exists already; use --force to replace it')
    prior_path, prior_document = params.load_document(arguments.parameter_set)
    prior = params.from_dict(prior_document, source=str(prior_path))
    recordings, delays = [], []
    for bag in arguments.bags:
        recording, delay = recording_from_bag(bag, arguments.namespace, arguments.input_delay)
        recordings.append(recording)
        delays.append(delay)
    imu_lag = arguments.imu_lag
    if imu_lag is None:
        # One kind per fit (identify refuses a mix); the first bag's decides the default.
        imu_lag = robot_file_imu_lag() if recordings[0].kind == 'voltage' else 0.0
    options = FitOptions(window=arguments.window, min_duration=arguments.min_duration,
                         fall_angle=arguments.fall_angle, imu_lag=imu_lag)
    sources = [psi_source(r) for r in recordings]
    fit = identify(recordings, prior, options)
    prior_name = prior_document.get('name', prior_path.stem) if isinstance(prior_document, dict) else prior.name
    name = arguments.name or f'{prior_name}_identified'
    source = f'identify ({fit.kind}-driven): {", ".join(str(b) for b in arguments.bags)}; prior {prior_name}'
    values = {key: fitted.value for key, fitted in fit.parameters.items()}
    document, notes = identified_document(prior_document, prior, values, fit.kind, name, source)
    robot = write_parameter_set(document, arguments.out, header_text(arguments.bags, prior_name, fit, notes))
    plot = arguments.plot or arguments.out.with_name(arguments.out.stem + '_identification.png')
    write_plot(fit, plot)
    written = [f'wrote {arguments.out} (set {robot.name}); plot {plot}']
    if arguments.json:
        result = summary(fit, delays, sources, notes)
        result.update({'parameter_set': str(arguments.out), 'name': robot.name, 'plot': str(plot)})
        return fit, json.dumps(result, indent=2)
    return fit, table(fit, prior_name, delays, sources, written, notes)


def _one_line(error):
    return ' '.join(str(error).split())  # a YAML error spans lines


def main(argv=None):
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    try:
        _, text = run(arguments)
    except NotIdentifiableError as error:
        print(f'identify: not identifiable: {_one_line(error)}', file=sys.stderr)
        return 1
    except (BagError, ValueError) as error:  # ValueError covers ParameterError and IdentificationError
        print(f'identify: {_one_line(error)}', file=sys.stderr)
        return 1
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
