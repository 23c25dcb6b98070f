"""identify recovers a mismatched robot's parameters from synthetic balancing runs, and refuses runs it cannot use.

The runs are made here with balbot_model only: the "true" robot (issue 26's mismatched one:
mr_struggles_v1_1 with COM height and body inertia x1.2, terminal resistance x1.3, both dampings x3,
an 8 ms lag instead of 5) balancing under the LQR of the prior's linearization, plus a PRBS
excitation of ±0.03 N·m (total) that switches at most every 5 ms, at 200 Hz with 1 ms RK4
physics, the command applied 2 ms after its sample. What is recorded is what the estimator would
report: θ with 0.1° of white noise, θ̇ with 0.1°/s, the wheel angle relative to the body quantized
to one encoder count (512 x 9.1 per turn), its rate differenced and low-passed at 20 ms as
kalman_node does, φ = ψ + θ and φ̇ = ψ̇ + θ̇, ψ the last encoder reading (the twin reads its
encoders with every IMU sample, the robot's encoder_node at 100 Hz, every other one; joint_states
has each reading at its own stamp). Torque-driven as the twin: each wheel's command through the lag,
then the motor's battery clip. Voltage-driven as the emulated robot: the prior's
motor model turns each torque into a 7-bit duty of 6 V, and the true motor turns the lagged
voltage into torque.

A fit takes 3-5 s here (12-30 s of data), so there are two, of 12 s each: one through the core
(torque-driven, two runs at once), one through the command and a bag (voltage-driven). The
refusals need no fit.
"""

import json
import math
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from balbot_analysis.bag_io import TYPESTORE, BagWriter
from balbot_analysis.identification import (
    FitOptions,
    IdentificationError,
    NotIdentifiableError,
    Recording,
    identify,
    usable_span,
)
from balbot_analysis.identify import main as identify_main
from balbot_analysis.identify import table
from balbot_analysis.parameter_file import identified_document, write_parameter_set
from balbot_controller.lqr_design import design_lqr
from balbot_model import interface, params
from balbot_model.actuator import stall_limited_torque
from balbot_model.dynamics import PHI, PHI_DOT, THETA, THETA_DOT, WheeledPendulum, rk4_components
from balbot_model.linearization import linearize
from balbot_model.motor import GearedMotor

T = TYPESTORE.types
EPOCH_NS = 1_700_000_000 * 1_000_000_000
PRIOR = 'mr_struggles_v1_1'
RATE = 200.0
PHYSICS_STEP = 0.001
DELAY = 0.002  # sample to applied command [s]
# LQR weights (R = 1), stiffer than the robot file's: with those, the voltage-driven true robot, whose motors give
# 1/1.3 of the torque asked for, has 0.46/1.3 N·m/rad of θ stiffness against its gravity's mgL = 0.38, and falls.
WEIGHTS = (1e-4, 0.1, 1e-4, 1e-3)
COUNTS_PER_WHEEL_TURN = 512 * 9.1
THETA_NOISE = math.radians(0.1)
RATE_NOISE = math.radians(0.1)
WHEEL_RATE_TIME_CONSTANT = 0.02  # kalman_node's low-pass on the differenced encoder rate [s]
QIK_STEPS = 127  # 7-bit duty


def true_robot():
    """Issue 26's mismatched robot, made from the prior here (SI entries)."""
    prior = params.load(PRIOR)
    resistance = 1.3 * prior.motor.terminal_resistance
    return params.load(PRIOR, overrides={
        'body.com_height': {'value': 1.2 * prior.body.com_height, 'unit': 'm'},
        'body.body_inertia': {'value': 1.2 * prior.body.body_inertia, 'unit': 'kg*m^2'},
        'body.rolling_damping': {'value': 3 * prior.body.rolling_damping, 'unit': 'N*m*s/rad'},
        'body.bearing_damping': {'value': 3 * prior.body.bearing_damping, 'unit': 'N*m*s/rad'},
        'motor.terminal_resistance': {'value': resistance, 'unit': 'ohm'},
        'motor.stall_current': {'value': prior.drive.battery_voltage / resistance, 'unit': 'A'},
        'drive.actuator_time_constant': {'value': 8.0, 'unit': 'ms'},
    })


def true_values(robot, kind):
    """The fitted quantities of ``robot`` (SI), as identify names them."""
    motor = GearedMotor(robot.motor)
    values = {
        'com_height': robot.body.com_height,
        'body_inertia': robot.body.body_inertia,
        'rolling_damping': robot.body.rolling_damping,
        'actuator_time_constant': robot.drive.actuator_time_constant,
    }
    if kind == 'torque':
        values['bearing_damping'] = robot.body.bearing_damping
    else:
        torque_per_volt = robot.motor.count * motor.torque_per_volt_at_stall
        values['torque_per_volt'] = torque_per_volt
        values['relative_damping'] = torque_per_volt * motor.back_emf_per_wheel_speed + robot.body.bearing_damping
    return values


@dataclass
class Run:
    """A synthetic run: what the bag would hold (SI, seconds from the start) and the truth."""

    kind: str
    time: np.ndarray
    state: np.ndarray  # measured [φ, θ, φ̇, θ̇]
    true_state: np.ndarray
    input_time: np.ndarray
    input: np.ndarray  # per wheel [N·m] or [V]
    command: np.ndarray  # per wheel torque command [N·m] (wheel_torque)
    excited: np.ndarray  # per sample: the experiment runs
    excitation: np.ndarray  # per wheel, per sample [N·m]
    encoder: np.ndarray  # per sample: the encoders were read (joint_states)
    wheel_angle: np.ndarray  # per sample: the last encoder reading ψ [rad]
    wheel_rate: np.ndarray  # per sample: its differenced rate [rad/s]

    @property
    def excitation_time(self):
        return self.time[self.excited]

    def recording(self, name='run', encoders=False):
        """As identify would read it from a bag, ``encoders``: with joint_states."""
        wheels = (self.time[self.encoder], self.wheel_angle[self.encoder]) if encoders else (None, None)
        return Recording(name, self.kind, self.time, self.state, self.input_time, self.input, self.excitation_time,
                         self.excitation[self.excited], *wheels)


def closed_loop(kind, duration=20.0, amplitude=0.03, bit_time=0.005, excite_from=0.5, seed=1, push_at=None,
                robot=None, encoder_every=1, shove=None):
    """Balance ``robot`` (default :func:`true_robot`) for ``duration`` s with a ±``amplitude`` (total) PRBS.

    :param push_at: [s] from then on a growing forward torque on the body topples it (a fallen run).
    :param shove: (from, to [s], force [N]): a push at 0.1 m that nothing records, as a hand's would be.
    :param encoder_every: the encoders are read at every this many state samples (the twin: 1; the robot's
        encoder_node at 100 Hz: 2), and the state holds the last reading, as kalman_node does.
    """
    robot = robot or true_robot()
    prior = params.load(PRIOR)
    rng = np.random.default_rng(seed)
    dynamics = WheeledPendulum(robot.body)
    true_motor, prior_motor = GearedMotor(robot.motor), GearedMotor(prior.motor)
    gain = design_lqr(linearize(WheeledPendulum(prior.body)), WEIGHTS, 1.0).gain
    max_wheel = stall_limited_torque(prior) / 2  # lqr_node's saturation per wheel
    supply = robot.drive.battery_voltage
    cap = robot.drive.torque_limit / 2
    decay = math.exp(-PHYSICS_STEP / robot.drive.actuator_time_constant)
    rate_blend = 1.0 - math.exp(-encoder_every / RATE / WHEEL_RATE_TIME_CONSTANT)
    count = 2 * math.pi / COUNTS_PER_WHEEL_TURN
    steps, samples = round(1.0 / (RATE * PHYSICS_STEP)), round(duration * RATE)
    delay_steps = round(DELAY / PHYSICS_STEP)
    bits = rng.choice([-1.0, 1.0], size=int(duration / bit_time) + 2)
    state = [0.0, 0.0, 0.0, 0.0]
    lagged, command, pending = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
    wheel_rate, last_counts, fallen = 0.0, 0.0, False
    time = np.arange(samples) / RATE
    measured, truth = np.zeros((samples, 4)), np.zeros((samples, 4))
    inputs, commands, excitation = np.zeros((samples, 2)), np.zeros((samples, 2)), np.zeros((samples, 2))
    encoder = np.arange(samples) % encoder_every == 0
    wheel_angles, wheel_rates = np.zeros(samples), np.zeros(samples)
    counts = raw_rate = 0.0
    for i, now in enumerate(time):
        truth[i] = state
        theta = state[THETA] + rng.normal(0.0, THETA_NOISE)
        theta_dot = state[THETA_DOT] + rng.normal(0.0, RATE_NOISE)
        if encoder[i]:
            counts = round((state[PHI] - state[THETA]) / count) * count
            raw_rate = (counts - last_counts) * RATE / encoder_every if i else 0.0
            wheel_rate += rate_blend * (raw_rate - wheel_rate)
            last_counts = counts
        wheel_angles[i], wheel_rates[i] = counts, raw_rate
        measured[i] = (counts + theta, theta, wheel_rate + theta_dot, theta_dot)
        added = amplitude * bits[int((now - excite_from) / bit_time)] if now >= excite_from else 0.0
        excitation[i] = added / 2
        wheel = float(np.clip(-gain @ measured[i] / 2 + added / 2, -max_wheel, max_wheel))
        commands[i] = wheel
        if kind == 'voltage':
            volts = np.clip(prior_motor.voltage_for_torque(wheel, wheel_rate), -supply, supply)
            inputs[i] = round(volts / supply * QIK_STEPS) / QIK_STEPS * supply
        else:
            inputs[i] = wheel
        pending = inputs[i].tolist()
        push = 0.0 if push_at is None or now < push_at else 0.05 * (now - push_at)
        if shove is not None and shove[0] <= now < shove[1]:
            push += 0.1 * shove[2]
        for step in range(steps if not fallen else 0):  # on the floor it stays there
            if step == delay_steps:
                command = pending
            lagged = [command[w] + (lagged[w] - command[w]) * decay for w in range(2)]
            relative = state[PHI_DOT] - state[THETA_DOT]
            if kind == 'voltage':
                torque = sum(true_motor.wheel_torque(v, relative) for v in lagged)
            else:
                low, high = true_motor.torque_limits(supply, relative)
                torque = sum(min(max(min(max(t, low), high), -cap), cap) for t in lagged)
            state = list(rk4_components(dynamics, state, torque, PHYSICS_STEP, push / 0.1, 0.1))
            fallen = abs(state[THETA]) > 1.2
    return Run(kind, time, measured, truth, time + DELAY, inputs, commands, time >= excite_from, excitation, encoder,
               wheel_angles, wheel_rates)


# Tolerances of issue 26: relative error of each fitted value from the true one.
TOLERANCE = {'com_height': 0.05, 'body_inertia': 0.05, 'torque_per_volt': 0.10, 'rolling_damping': 0.30,
             'bearing_damping': 0.30, 'relative_damping': 0.30, 'actuator_time_constant': 0.30}


def joint_state(stamp_ns, names, position=(), velocity=(), effort=()):
    header = T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](*divmod(int(stamp_ns), 1_000_000_000)), '')
    return T['sensor_msgs/msg/JointState'](header, list(names), np.array(position, float),
                                           np.array(velocity, float), np.array(effort, float))


ALL_TOPICS = ('state', 'joint_states', 'wheel_torque', 'motor_voltage', 'excitation')


def write_bag(path, run, topics=ALL_TOPICS):
    """The run as the recorder writes it: each message logged when it would arrive, header stamps as the nodes set them.

    ``state`` is stamped with its IMU sample, ``joint_states`` (the encoders' relative wheel angles and
    rates) with its reading, ``wheel_torque`` and ``excitation`` with the state they answer
    (wheel_torque reaches the recorder ``DELAY`` later, as it reaches the drive), and
    ``motor_voltage`` (voltage-driven runs only) at its serial write, ``DELAY`` after the sample.
    """
    stamps = EPOCH_NS + np.round(run.time * 1e9).astype(np.int64)
    delay_ns = round(DELAY * 1e9)
    topics = [t for t in topics if t != 'motor_voltage' or run.kind == 'voltage']
    wheels = interface.WHEEL_JOINTS
    with BagWriter(path) as bag:
        for topic in topics:
            bag.add_topic(f'/{topic}', 'sensor_msgs/msg/JointState')
        for i, stamp in enumerate(stamps):
            if 'joint_states' in topics and run.encoder[i]:
                bag.write_message('/joint_states', stamp + 300_000,
                                  joint_state(stamp, wheels, [run.wheel_angle[i]] * 2, [run.wheel_rate[i]] * 2))
            if 'state' in topics:
                state = run.state[i]
                bag.write_message('/state', stamp + 500_000, joint_state(stamp, interface.STATE_JOINTS, state[:2],
                                                                         state[2:]))
            if 'excitation' in topics and run.excited[i]:
                bag.write_message('/excitation', stamp + 1_000_000, joint_state(stamp, wheels,
                                                                                effort=run.excitation[i]))
            if 'motor_voltage' in topics:
                bag.write_message('/motor_voltage', stamp + delay_ns + 200_000,
                                  joint_state(stamp + delay_ns, wheels, effort=run.input[i]))
            if 'wheel_torque' in topics:
                bag.write_message('/wheel_torque', stamp + delay_ns, joint_state(stamp, wheels, effort=run.command[i]))
    return path


def assert_recovered(parameters, truth):
    """Each fitted value within its tolerance of the truth, and the truth inside its 95 % interval.

    ``parameters``: name -> (value, low, high) [SI].
    """
    assert set(parameters) == set(truth)
    for name, (value, low, high) in parameters.items():
        assert value == pytest.approx(truth[name], rel=TOLERANCE[name]), name
        assert low <= truth[name] <= high, f'{name}: true {truth[name]:.5g} outside [{low:.5g}, {high:.5g}]'


def test_a_torque_driven_twin_recovers_the_mismatched_robot_from_two_runs_fitted_jointly(tmp_path):
    # Two runs of 6.5 s (6 s excited each: 12 s in all), as two bags would give them, in one fit.
    runs = [closed_loop('torque', duration=6.5, seed=seed) for seed in (1, 2)]
    prior = params.load(PRIOR)
    fit = identify([run.recording(f'run{i}') for i, run in enumerate(runs)], prior)

    assert fit.kind == 'torque'
    truth = true_values(true_robot(), 'torque')
    assert_recovered({n: (v.value, v.low, v.high) for n, v in fit.parameters.items()}, truth)
    assert [span[0] for span in fit.spans] == ['run0', 'run1']
    assert fit.windows == 2 * 23  # 6 s each: 1200 samples, 23 disjoint windows of 51 (0.25 s)
    assert fit.pitch_offset is None  # θ is not compared by default, and only θ sees the offset
    assert fit.channels == ('psi', 'theta_dot') and fit.imu_lag == 0.0
    # The model fits to the noise: θ and θ̇ residuals as the added noise (0.1° and 0.1°/s), ψ about a
    # count's quantization (1.35 mrad / √12 = 0.39 mrad).
    assert fit.residual_rms['theta'] == pytest.approx(THETA_NOISE, rel=0.1)
    assert fit.residual_rms['theta_dot'] == pytest.approx(RATE_NOISE, rel=0.1)
    assert fit.residual_rms['psi'] == pytest.approx(2 * math.pi / COUNTS_PER_WHEEL_TURN / math.sqrt(12), rel=0.2)
    assert [what for what, _ in fit.refused] == ['terminal_resistance, torque_constant, speed_constant, '
                                                 'gear_efficiency']

    # The set it writes loads and has the fitted values (the YAML keeps 6 significant digits).
    _, document = params.load_document(PRIOR)
    values = {n: v.value for n, v in fit.parameters.items()}
    written, notes = identified_document(document, prior, values, 'torque', 'twin_identified', 'test')
    robot = write_parameter_set(written, tmp_path / 'twin.yaml', 'header')
    assert notes == []
    assert robot.body.com_height == pytest.approx(values['com_height'], rel=1e-5)
    assert robot.body.body_inertia == pytest.approx(values['body_inertia'], rel=1e-5)
    assert robot.body.rolling_damping == pytest.approx(values['rolling_damping'], rel=1e-5)
    assert robot.body.bearing_damping == pytest.approx(values['bearing_damping'], rel=1e-5)
    assert robot.drive.actuator_time_constant == pytest.approx(values['actuator_time_constant'], rel=1e-5)
    assert robot.motor == prior.motor and robot.body.mass == prior.body.mass

    text = table(fit, PRIOR, [DELAY, DELAY], ['state', 'state'], ['wrote nothing'], notes)
    assert 'com_height' in text and 'bearing_damping' in text and '95 % interval' in text
    assert 'not identifiable from this bag: terminal_resistance' in text
    assert 'phi_dot' in text and 'not fitted' in text


@pytest.fixture(scope='module')
def voltage_bag(tmp_path_factory):
    # The robot's encoders at 100 Hz: the state's ψ is up to 5 ms old, joint_states has it at its stamp.
    run = closed_loop('voltage', duration=12.5, seed=2, encoder_every=2)
    return write_bag(tmp_path_factory.mktemp('voltage') / 'robot_run', run)


def test_a_voltage_driven_bag_gives_the_mismatched_robot_and_a_set_with_its_dynamics(tmp_path, voltage_bag, capsys):
    out = tmp_path / 'identified.yaml'
    # The synthetic gyro has no DLPF: --imu-lag 0 (the default would be the robot file's 4.8 ms).
    code = identify_main([str(voltage_bag), '--parameter-set', PRIOR, '--out', str(out), '--json', '--imu-lag', '0'])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    result = json.loads(captured.out)

    assert result['kind'] == 'voltage'
    truth = true_values(true_robot(), 'voltage')
    parameters = result['parameters']
    assert_recovered({n: (p['value'], p['low'], p['high']) for n, p in parameters.items()}, truth)
    prior = params.load(PRIOR)
    assert parameters['com_height']['prior'] == prior.body.com_height
    assert result['bags'][0]['input_delay_s'] == 0.0  # motor_voltage is stamped when it acts
    assert result['bags'][0]['psi_from'] == 'joint_states'
    assert set(result['residual_rms']) == {'psi', 'theta', 'theta_dot', 'phi_dot'}
    assert len(result['refused']) == 2

    # The set: the prior's eta, k_t, N, k_n; R_a and beta_m such that k_V and c are the fitted ones.
    robot = params.load(out)
    assert robot.name == f'{PRIOR}_identified'
    assert str(voltage_bag) in robot.source
    motor = GearedMotor(robot.motor)
    assert robot.motor.count * motor.torque_per_volt_at_stall == pytest.approx(
        parameters['torque_per_volt']['value'], rel=1e-5)
    assert (robot.motor.count * motor.torque_per_volt_at_stall * motor.back_emf_per_wheel_speed
            + robot.body.bearing_damping) == pytest.approx(parameters['relative_damping']['value'], rel=1e-5)
    assert robot.motor.stall_current == pytest.approx(robot.drive.battery_voltage / robot.motor.terminal_resistance,
                                                      rel=1e-5)
    for name in ('gear_efficiency', 'torque_constant', 'speed_constant', 'gear_ratio', 'count'):
        assert getattr(robot.motor, name) == getattr(prior.motor, name)
    assert robot.body.com_height == pytest.approx(parameters['com_height']['value'], rel=1e-5)
    assert robot.body.body_inertia == pytest.approx(parameters['body_inertia']['value'], rel=1e-5)
    assert robot.body.rolling_damping == pytest.approx(parameters['rolling_damping']['value'], rel=1e-5)
    assert robot.drive.actuator_time_constant == pytest.approx(parameters['actuator_time_constant']['value'],
                                                               rel=1e-5)
    assert robot.body.mass == prior.body.mass and robot.body.wheel_radius == prior.body.wheel_radius
    plot = tmp_path / 'identified_identification.png'
    assert result['plot'] == str(plot) and plot.stat().st_size > 20_000

    # Written once: a second run without --force refuses before any work.
    assert identify_main([str(voltage_bag), '--parameter-set', PRIOR, '--out', str(out)]) == 1
    assert_one_line(capsys.readouterr(), 'exists already; use --force')


def test_a_shove_nothing_recorded_and_a_drivers_stall_are_left_out_and_the_fit_holds():
    # 7 s of the mismatched twin with the encoders read at every sample. A hand's 0.3 N shove over 3.00-3.15 s
    # is in no topic; the encoders' stream is silent over 4.5-4.6 s and the input's over 5.8-5.88 s, as a
    # driver's that stalled.
    run = closed_loop('torque', duration=7.0, seed=3, shove=(3.0, 3.15, 0.3))
    full = run.recording('run', encoders=True)
    encoder_stall, input_stall = (4.5, 4.6), (5.8, 5.88)

    def outside(times, stall):
        return (times < stall[0]) | (times > stall[1])

    keep_wheels, keep_input = outside(full.wheel_time, encoder_stall), outside(full.input_time, input_stall)
    recording = Recording('run', 'torque', full.state_time, full.state, full.input_time[keep_input],
                          full.input[keep_input], full.excitation_time, full.excitation,
                          full.wheel_time[keep_wheels], full.wheel_angle[keep_wheels])
    truth = true_values(true_robot(), 'torque')
    prior = params.load(PRIOR)
    options = FitOptions(min_duration=6.0)
    window = options.window

    fit = identify([recording], prior, options)
    assert_recovered({n: (v.value, v.low, v.high) for n, v in fit.parameters.items()}, truth)
    # The shove's two windows (from 2.79 s and 3.05 s) are the outliers, and nothing else is.
    assert [round(start, 2) for _, start, _ in fit.outliers] == [2.79, 3.05]
    assert all(ratio > 3.0 for _, _, ratio in fit.outliers)
    # No window used spans a stall, nor has one in the lag's history of a window's length before it.
    starts, ends = fit.predictions[0].time[:, 0], fit.predictions[0].time[:, -1]
    for stall in (encoder_stall, input_stall):
        assert not np.any((starts - window < stall[1]) & (ends > stall[0])), stall
    windows = int((7.0 - 0.5) * RATE) // 52  # disjoint windows of 51 intervals in the 6.5 s excited: 25
    assert 2 <= fit.stalled <= 2 * 4 and fit.windows == windows - 2 - fit.stalled  # at most 4 lost to each stall

    # The same with the rule off: the shove's windows pull the fit past issue 26's tolerances.
    unguarded = identify([recording], prior, FitOptions(min_duration=6.0, outlier_ratio=0.0))
    assert unguarded.outliers == [] and unguarded.windows == fit.windows + 2
    errors = {n: abs(v.value / truth[n] - 1.0) for n, v in unguarded.parameters.items()}
    assert any(errors[n] > TOLERANCE[n] for n in errors), errors


def assert_one_line(captured, phrase):
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('identify: '), captured.err
    assert phrase in lines[0], lines[0]
    assert captured.out == ''


@pytest.fixture(scope='module')
def short_runs():
    """Runs too short or fallen, and one to take topics away from (12 s, cheap to make)."""
    return {
        'good': closed_loop('torque', duration=12.0),
        'short': closed_loop('torque', duration=6.0),
        'silent': closed_loop('torque', duration=12.0, amplitude=0.0),
        'fallen': closed_loop('torque', duration=12.0, push_at=4.0),
    }


@pytest.mark.parametrize('case, run, topics, phrase', [
    ('no_state', 'good', ('wheel_torque', 'excitation'), 'missing topics: state'),
    ('no_input', 'good', ('state', 'excitation'), 'missing topics: wheel_torque (or motor_voltage)'),
    ('none_needed', 'good', ('excitation',), 'missing topics: state, wheel_torque (or motor_voltage)'),
    ('no_excitation', 'good', ('state', 'wheel_torque'), 'no excitation: the bag has no excitation'),
    ('zero_excitation', 'silent', ALL_TOPICS, 'no excitation: its amplitude is zero'),
    ('too_short', 'short', ALL_TOPICS, 'not identifiable: too short: 5.5 s of excitation'),
    ('fallen', 'fallen', ALL_TOPICS, 'the robot fell'),
])
def test_a_run_it_cannot_use_is_refused_in_one_line(tmp_path, short_runs, capsys, case, run, topics, phrase):
    bag = write_bag(tmp_path / case, short_runs[run], topics)
    assert identify_main([str(bag), '--parameter-set', PRIOR, '--out', str(tmp_path / 'out.yaml')]) == 1
    assert_one_line(capsys.readouterr(), phrase)
    assert not (tmp_path / 'out.yaml').exists()


def test_a_fall_is_reported_with_when_and_how_far(short_runs):
    # Pushed from 4 s on (3.5 s into the excitation) by a growing torque, it passes 0.5 rad about a second later.
    with pytest.raises(NotIdentifiableError, match=r'^run: the robot fell \d\.\d s into the excitation \(\|theta\| '
                                                  r'0\.5\d rad > 0\.50 rad\): the \d\.\d s excited and upright before '
                                                  r'it \(run \d\.\d s\) are less than the 10 s needed$'):
        identify([short_runs['fallen'].recording()], params.load(PRIOR))


@pytest.mark.parametrize('arguments, phrase', [
    (['--parameter-set', '/nonexistent/prior.yaml'], '/nonexistent/prior.yaml: cannot read'),
    (['--parameter-set', 'no_such_set'], "no parameter set 'no_such_set'"),
])
def test_a_bad_parameter_set_is_refused_in_one_line(tmp_path, short_runs, capsys, arguments, phrase):
    bag = write_bag(tmp_path / 'bag', short_runs['good'])
    assert identify_main([str(bag), *arguments, '--out', str(tmp_path / 'out.yaml')]) == 1
    assert_one_line(capsys.readouterr(), phrase)


def test_a_bad_bag_is_refused_with_bag_ios_reason(tmp_path, capsys):
    assert identify_main([str(tmp_path / 'nothing_here'), '--parameter-set', PRIOR, '--out',
                          str(tmp_path / 'out.yaml')]) == 1
    assert_one_line(capsys.readouterr(), str(tmp_path / 'nothing_here'))
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(b'not an mcap file')
    assert identify_main([str(broken), '--parameter-set', PRIOR, '--out', str(tmp_path / 'out.yaml')]) == 1
    assert_one_line(capsys.readouterr(), f'{broken}: not an MCAP file')


def test_runs_of_both_kinds_are_refused_as_two_robots(short_runs):
    torque = short_runs['good'].recording('twin')
    voltage = Recording('robot', 'voltage', torque.state_time, torque.state, torque.input_time, torque.input,
                        torque.excitation_time, torque.excitation)
    with pytest.raises(NotIdentifiableError, match=r'two kinds \(torque-driven: twin; voltage-driven: robot\)'):
        identify([torque, voltage], params.load(PRIOR))
    with pytest.raises(IdentificationError, match='kind must be one of'):
        Recording('x', 'current', [], [], [], [], [], [])
    with pytest.raises(IdentificationError, match='window must be a positive number'):
        FitOptions(window=0.0)


def test_python_dash_m_runs_the_command(tmp_path, short_runs):
    bag = write_bag(tmp_path / 'bag', short_runs['good'], ('excitation',))
    done = subprocess.run([sys.executable, '-m', 'balbot_analysis.identify', str(bag), '--parameter-set', PRIOR,
                           '--out', str(tmp_path / 'out.yaml')], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.strip() == f'identify: {bag}: missing topics: state, wheel_torque (or motor_voltage)'


def test_the_span_is_the_excited_and_upright_part():
    t = np.arange(4000) / RATE
    state = np.zeros((len(t), 4))
    state[t >= 15.0, THETA] = 0.6  # on the floor from 15 s
    excited = (t >= 2.0) & (t <= 18.0)
    recording = Recording('fell_late', 'torque', t, state, t, np.zeros((len(t), 2)), t[excited],
                          np.full((excited.sum(), 2), 0.01))
    start, end, note = usable_span(recording, FitOptions())
    assert start == 2.0 and end == pytest.approx(15.0 - FitOptions.fall_margin)
    assert note == 'the robot fell 13.0 s into the excitation (|theta| 0.60 rad > 0.50 rad)'
    # The excitation's zero samples before and after the experiment do not count.
    values = np.where(((t[excited] > 3.0) & (t[excited] < 12.0))[:, None], 0.01, 0.0) * np.ones(2)
    quiet = Recording('quiet_ends', 'torque', t, np.zeros((len(t), 4)), t, np.zeros((len(t), 2)), t[excited],
                      values)
    start, end, note = usable_span(quiet, FitOptions())
    assert (start, end, note) == (pytest.approx(3.005), pytest.approx(11.995), '')


def test_a_relative_damping_below_the_back_emf_is_written_as_no_bearing_damping():
    prior = params.load(PRIOR)
    _, document = params.load_document(PRIOR)
    motor = GearedMotor(prior.motor)
    torque_per_volt = 2 * motor.torque_per_volt_at_stall
    values = {'com_height': 0.07, 'body_inertia': 0.0015, 'rolling_damping': 0.002, 'actuator_time_constant': 0.006,
              'torque_per_volt': torque_per_volt,
              'relative_damping': 0.5 * torque_per_volt * motor.back_emf_per_wheel_speed}
    written, notes = identified_document(document, prior, values, 'voltage', 'low_c', 'test')
    robot = params.from_dict(written)
    assert robot.body.bearing_damping == 0.0
    assert robot.motor.terminal_resistance == pytest.approx(prior.motor.terminal_resistance, rel=1e-5)
    assert len(notes) == 1 and 'bearing_damping is written as 0' in notes[0]


@pytest.mark.parametrize('lag', [-0.001, math.nan, math.inf])
def test_an_imu_lag_that_is_negative_or_not_finite_is_refused(tmp_path, short_runs, capsys, lag):
    with pytest.raises(IdentificationError, match='imu_lag must be a finite number >= 0'):
        FitOptions(imu_lag=lag)
    with pytest.raises(SystemExit):
        identify_main(['bag', '--parameter-set', PRIOR, '--out', str(tmp_path / 'x.yaml'), '--imu-lag', str(lag)])
    assert '--imu-lag' in capsys.readouterr().err


def test_the_imu_lag_default_is_the_datasheet_gyro_delay_of_the_robot_files_dlpf():
    from balbot_analysis.identification import imu_lag_for_dlpf
    from balbot_analysis.identify import robot_file_imu_lag

    assert imu_lag_for_dlpf(3) == 4.8e-3 and imu_lag_for_dlpf(0) == 0.98e-3
    with pytest.raises(IdentificationError, match='dlpf must be an integer 0-6'):
        imu_lag_for_dlpf(7)
    assert robot_file_imu_lag() == 4.8e-3  # the robot file sets imu_node dlpf: 3


def test_fit_channels_must_name_psi_and_a_pitch_channel():
    assert FitOptions(fit_channels=('theta_dot', 'psi', 'theta')).fit_channels == ('psi', 'theta', 'theta_dot')
    assert not FitOptions(fit_channels=('psi', 'theta_dot')).fits_pitch_offset
    for channels in (('theta', 'theta_dot'), ('psi',), ('psi', 'phi_dot')):
        with pytest.raises(IdentificationError, match='fit_channels'):
            FitOptions(fit_channels=channels)
