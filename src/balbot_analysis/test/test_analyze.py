"""analyze on synthetic bags written with the rosbags writer, whose every number is known by construction."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from balbot_analysis.analysis import AnalysisOptions, analyse, inferred_max_torque, outcome
from balbot_analysis.bag_io import TYPESTORE, BagWriter, qos_profile, read_bag
from balbot_model import params

T = TYPESTORE.types
EPOCH_NS = 1_700_000_000 * 1_000_000_000
RATE = 200.0
DURATION = 6.0
LATENCY_NS = 3_000_000  # every torque reaches the recorder 3 ms after its sensor sample
MAX_TORQUE = 0.02  # per wheel [N*m]
WHEEL_RADIUS = 0.01575
DROPPED = (300, 301, 302, 700)  # imu/data_raw samples the "network" lost


def header(stamp_ns, frame=''):
    return T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](*divmod(int(stamp_ns), 1_000_000_000)), frame)


def vector(x, y, z):
    return T['geometry_msgs/msg/Vector3'](float(x), float(y), float(z))


def imu(stamp_ns, gyro, accel, pitch=None, pitch_variance=0.0, bias_variance=0.0):
    orientation_covariance = np.zeros(9)
    if pitch is None:
        quaternion, orientation_covariance[0] = (0.0, 0.0, 0.0, 1.0), -1.0
    else:
        quaternion = (0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2))
        orientation_covariance[4] = pitch_variance
    rate_covariance = np.zeros(9)
    rate_covariance[4] = bias_variance
    return T['sensor_msgs/msg/Imu'](
        header(stamp_ns, 'imu_link'),
        T['geometry_msgs/msg/Quaternion'](*quaternion),
        orientation_covariance,
        vector(*gyro),
        rate_covariance,
        vector(*accel),
        np.zeros(9),
    )


def joints(stamp_ns, names, position=(), velocity=(), effort=()):
    return T['sensor_msgs/msg/JointState'](
        header(stamp_ns), list(names), np.array(position, float), np.array(velocity, float), np.array(effort, float)
    )


class Run:
    """A 6 s balancing run at 200 Hz: θ decays from 5° as a damped cosine, after ``hold`` s held at 5°."""

    def __init__(self, seed=1, hold=0.0, late_while_held=()):
        rng = np.random.default_rng(seed)
        self.hold = hold
        self.late_while_held = set(late_while_held)  # samples whose torque is logged 250 ms late
        self.t = np.arange(int((hold + DURATION) * RATE)) / RATE
        free = np.maximum(self.t - hold, 0.0)
        self.theta = math.radians(5.0) * np.exp(-free / 0.4) * np.cos(2 * math.pi * 1.5 * free)
        self.phi = 4.0 * (1.0 - np.exp(-free / 0.5))  # the wheels roll 4 rad forward
        self.rates = np.stack([np.gradient(self.phi, self.t), np.gradient(self.theta, self.t)], axis=1)
        self.rates[self.t < hold] = 0.0  # a held twin reports exactly zero rates
        self.kalman_error = rng.normal(0.0, math.radians(0.2), len(self.t))
        self.accel_error = rng.normal(math.radians(0.5), math.radians(0.6), len(self.t))
        self.torque = np.clip(-1.0 * self.theta, -MAX_TORQUE, MAX_TORQUE)  # saturates while |θ| > 1.15°
        self.stamps = EPOCH_NS + np.round(self.t * 1e9).astype(np.int64)
        self.pitch_variance = 1e-4 / (1.0 + 50 * self.t) + 1e-6
        self.bias_variance = 1e-5 / (1.0 + 10 * self.t) + 1e-7

    def write(self, path, storage):
        best_effort = [qos_profile('best_effort', depth=5)]
        with BagWriter(path, storage) as bag:
            for topic, msgtype in (
                ('/imu/data_raw', 'Imu'),
                ('/imu/data', 'Imu'),
                ('/sim/state', 'JointState'),
                ('/state', 'JointState'),
                ('/wheel_torque', 'JointState'),
            ):
                bag.add_topic(topic, f'sensor_msgs/msg/{msgtype}', best_effort)
            for i, stamp in enumerate(self.stamps):
                observed = self.theta[i] + self.accel_error[i]
                estimate = self.theta[i] + self.kalman_error[i]
                if i not in DROPPED:
                    accel = 9.81 * np.array([-math.sin(observed), 0.0, math.cos(observed)])
                    bag.write_message('/imu/data_raw', stamp + 200_000, imu(stamp, (0, 0.05, 0), accel))
                bag.write_message(
                    '/sim/state',
                    stamp + 100_000,
                    joints(stamp, ('wheel', 'pitch'), (self.phi[i], self.theta[i]), self.rates[i]),
                )
                bag.write_message(
                    '/state',
                    stamp + 1_000_000,
                    joints(stamp, ('wheel', 'pitch'), (self.phi[i] + 0.01, estimate), (0, 0)),
                )
                bag.write_message(
                    '/imu/data',
                    stamp + 1_000_000,
                    imu(stamp, (0, 0, 0), (0, 0, 9.81), estimate, self.pitch_variance[i], self.bias_variance[i]),
                )
                torque = self.torque[i]
                bag.write_message(
                    '/wheel_torque',
                    stamp + LATENCY_NS + (250_000_000 if i in self.late_while_held else 0),
                    joints(stamp, ('left_wheel_joint', 'right_wheel_joint'), effort=(torque, torque)),
                )

    def settling_time(self, band):
        outside = np.flatnonzero(np.abs(self.theta) > band)
        return self.t[outside[-1] + 1] - self.hold


def options(**overrides):
    values = {
        'wheel_radius': WHEEL_RADIUS,
        'max_torque': MAX_TORQUE,
        'max_torque_source': 'given',
        'settle_band': math.radians(1.0),
    }
    return AnalysisOptions(**{**values, **overrides})


@pytest.fixture(scope='module')
def run():
    return Run()


@pytest.mark.parametrize('storage', ['sqlite3', 'mcap'])
def test_analysis_numbers_match_the_construction(tmp_path, run, storage):
    run.write(tmp_path / 'run', storage)
    bag = read_bag(tmp_path / 'run')
    assert bag.storage == storage and bag.closed_cleanly
    summary = analyse(bag, options()).summary

    tilt = summary['tilt']
    assert tilt['source'] == 'sim/state'
    assert tilt['max_abs_theta_rad'] == pytest.approx(math.radians(5.0), abs=1e-12)
    assert tilt['settling_time_s'] == pytest.approx(run.settling_time(math.radians(1.0)), abs=1e-9)
    settled = run.t >= run.settling_time(math.radians(1.0))
    assert tilt['rms_theta_after_settling_rad'] == pytest.approx(np.sqrt(np.mean(run.theta[settled] ** 2)), rel=1e-9)
    assert tilt['wheel_travel_max_m'] == pytest.approx(WHEEL_RADIUS * (run.phi.max() - run.phi[0]), rel=1e-9)
    assert tilt['wheel_path_length_m'] == pytest.approx(WHEEL_RADIUS * (run.phi[-1] - run.phi[0]), rel=1e-9)

    # The run starts at the first non-zero torque: the first sample.
    saturated = np.abs(run.torque) >= MAX_TORQUE
    assert 0.05 < saturated.mean() < 0.5
    assert summary['saturation']['saturated_share'] == pytest.approx(saturated.mean(), abs=1e-12)
    assert summary['saturation']['max_abs_effort_nm'] == pytest.approx(MAX_TORQUE)

    estimator = summary['estimator']
    kept = np.setdiff1d(np.arange(len(run.t)), DROPPED)
    assert estimator['kalman_rmsd_rad'] == pytest.approx(np.sqrt(np.mean(run.kalman_error**2)), rel=1e-6)
    assert estimator['accel_rmsd_rad'] == pytest.approx(np.sqrt(np.mean(run.accel_error[kept] ** 2)), rel=1e-6)
    assert estimator['accel_samples'] == len(kept)
    assert estimator['final_pitch_variance_rad2'] == pytest.approx(run.pitch_variance[-1])

    latency = summary['latency']
    for key in ('sensor_to_torque_p50_s', 'sensor_to_torque_p99_s', 'sensor_to_torque_max_s'):
        assert latency[key] == pytest.approx(LATENCY_NS * 1e-9, abs=1e-9)

    streams = summary['streams']
    assert streams['/imu/data_raw']['dropped'] == len(DROPPED)
    assert streams['/imu/data_raw']['max_gap_s'] == pytest.approx(4 / RATE)
    assert streams['/sim/state']['dropped'] == 0
    assert streams['/sim/state']['rate_hz'] == pytest.approx(RATE, rel=1e-9)
    assert streams['/state']['count'] == len(run.t)


def test_analyze_command_writes_summary_and_plots(tmp_path, run):
    run.write(tmp_path / 'run', 'sqlite3')
    result = subprocess.run(
        [
            sys.executable,
            '-m',
            'balbot_analysis.analyze',
            str(tmp_path / 'run'),
            '--max-torque',
            str(MAX_TORQUE),
            '--parameter-set',
            'mr_struggles_v1_1',
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    output = tmp_path / 'run_analysis'
    summary = json.loads((output / 'summary.json').read_text())
    assert summary['tilt']['max_abs_theta_rad'] == pytest.approx(math.radians(5.0))
    assert summary['options']['max_torque_source'] == 'given'
    for name in ('fig12_response', 'fig17_kalman', 'fig19_covariance', 'torque', 'overview'):
        assert (output / f'{name}.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    markdown = (output / 'summary.md').read_text()
    assert '| max \\|θ\\| | 5.000° |' in markdown
    assert '5.000°' in result.stdout


def test_max_torque_is_inferred_as_the_controller_does():
    robot = params.load('mr_struggles_v1_1')
    # Both A-Max 16 at stall on 6 V through 9.1:1 at 81 %: 2 x 0.81 x 9.1 x 5.57e-3 x 6 / 8.3, below the 0.2 cap.
    per_wheel = 0.81 * 9.1 * 5.57e-3 * 6.0 / 8.3
    assert inferred_max_torque(robot) == pytest.approx(per_wheel, rel=1e-12)


def test_run_start_and_settling_follow_the_torque(tmp_path, run):
    run.write(tmp_path / 'run', 'mcap')
    summary = analyse(read_bag(tmp_path / 'run'), options(start=1.0)).summary
    after = run.t >= 1.0
    assert summary['tilt']['max_abs_theta_rad'] == pytest.approx(np.abs(run.theta[after]).max())
    assert summary['tilt']['samples'] == after.sum()


def test_run_starts_when_the_held_twin_is_released(tmp_path):
    """The controller already pushes against the hand; the run starts when the twin moves."""
    held = Run(hold=1.0, late_while_held=range(150, 200))  # a backlog answered late, before the release
    held.write(tmp_path / 'held', 'mcap')
    summary = analyse(read_bag(tmp_path / 'held'), options()).summary
    released = held.t >= 1.0
    assert summary['options']['run_start_s'] == pytest.approx(1.0)  # the first non-zero rate
    assert summary['tilt']['settling_time_s'] == pytest.approx(held.settling_time(math.radians(1.0)))
    assert summary['tilt']['samples'] == released.sum()
    saturated = np.abs(held.torque[released]) >= MAX_TORQUE
    assert summary['saturation']['saturated_share'] == pytest.approx(saturated.mean())
    latency = summary['latency']  # the run's answers only, as lqr_node's own figures since it was enabled
    assert latency['samples'] == released.sum()
    assert latency['sensor_to_torque_max_s'] == pytest.approx(LATENCY_NS * 1e-9, abs=1e-9)


def test_estimate_only_bag_uses_state_and_skips_rmsd(tmp_path, run):
    with BagWriter(tmp_path / 'robot', 'mcap') as bag:
        bag.add_topic('/state', 'sensor_msgs/msg/JointState')
        for i, stamp in enumerate(run.stamps):
            bag.write_message('/state', stamp, joints(stamp, ('wheel', 'pitch'), (run.phi[i], run.theta[i]), (0, 0)))
    summary = analyse(read_bag(tmp_path / 'robot'), options()).summary
    assert summary['tilt']['source'] == 'state'
    assert summary['tilt']['max_abs_theta_rad'] == pytest.approx(math.radians(5.0))
    assert 'no ground truth' in summary['estimator']['rmsd_skipped']
    assert 'no wheel_torque' in summary['saturation']['skipped']


def test_diagnostics_are_counted_per_node(tmp_path, run):
    """Every node sends its own DiagnosticArray at 1 Hz; mixed on one topic they must not look like drops."""
    status = T['diagnostic_msgs/msg/DiagnosticStatus']
    with BagWriter(tmp_path / 'diag', 'mcap') as bag:
        bag.add_topic('/state', 'sensor_msgs/msg/JointState')
        bag.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')
        for i, stamp in enumerate(run.stamps):
            bag.write_message('/state', stamp, joints(stamp, ('wheel', 'pitch'), (run.phi[i], run.theta[i]), (0, 0)))
        for second in range(6):
            for offset, node in ((0, 'sim_node'), (300_000_000, 'kalman_node')):
                if (second, node) == (3, 'kalman_node'):
                    continue  # one report lost
                stamp = EPOCH_NS + second * 1_000_000_000 + offset
                report = T['diagnostic_msgs/msg/DiagnosticArray'](header(stamp), [status(0, node, 'ok', '', [])])
                bag.write_message('/diagnostics', stamp, report)
    streams = analyse(read_bag(tmp_path / 'diag'), options()).summary['streams']
    assert streams['/diagnostics [sim_node]']['count'] == 6
    assert streams['/diagnostics [sim_node]']['rate_hz'] == pytest.approx(1.0)
    assert streams['/diagnostics [sim_node]']['dropped'] == 0
    assert streams['/diagnostics [kalman_node]']['dropped'] == 1


@pytest.mark.parametrize(('worst_deg', 'settling', 'result'), [
    (3.0, 1.2, 'balanced'), (45.0, 1.2, 'fell'), (89.9, None, 'fell'), (8.0, None, 'did_not_settle')])
def test_the_outcome_says_whether_the_run_balanced_fell_or_did_not_settle(worst_deg, settling, result):
    verdict = outcome({'max_abs_theta_rad': math.radians(worst_deg), 'settling_time_s': settling}, options())
    assert verdict['result'] == result
    assert verdict['reason'].startswith(result.replace('_', ' ') + ':')
