"""Tilt estimation quality on identical simulated data with the paper's noise (issue 6, part 2).

    ./balbot run python bench/bench_estimator.py [--seeds 5] [--out bench/results/estimator.json]

The twin (:class:`balbot_sim.twin.Twin`, 1 kHz RK4) and its sensor models
(:class:`balbot_sim.sensors.ImuModel`, ``EncoderModel``: §6.1 accelerometer
tilt variance 0.342 deg², 2.87 °/s gyro offset, A.2 drift and noise) make one
recording per scenario and seed at 200 Hz, and every estimator replays the
same samples:

* **Kalman, robot file**: :class:`balbot_estimator.balance_state.BalanceStateEstimator`
  around :class:`~balbot_estimator.tilt_kalman.TiltKalman` with
  ``config/balbot.yaml``'s kalman_node variances, 100-sample gyro calibration;
* **Kalman, paper eq. 44-45**: the same with R = 0.342 deg²,
  Q = diag(0.035 deg², 0.0007 (deg/s)²) (the parameter set's values);
* **complementary (imu_tools)**: ``bench/complementary_filter.py`` with
  imu_tools' defaults (gain_acc 0.01, bias_alpha 0.01, bias estimation and
  adaptive gain on);
* **raw accelerometer**: θ_acc = atan2(−a_x, a_z) of each sample.

Scenarios, each held still for 1 s first (the gyro calibration):

* **balancing**: the closed loop in-process, controller = lqr_node's law with
  the robot file's weights fed by the robot-file Kalman, from 5°, pushed with
  the A.2 disturbance (0.15 N for 0.1 s at 0.1 m) forward at 4 s and back at
  10 s, 20 s in all: the accelerometer also reads the wheels' acceleration;
* **tilt**: the body turned by hand, θ = 5° sin(2π·0.5 Hz·t), wheels still:
  the accelerometer sees only gravity.

RMSD is over the samples after the hold, against the twin's true θ.
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np
import yaml
from complementary_filter import PitchComplementaryFilter
from machine import machine_description

from balbot_controller.balance_controller import BalanceController
from balbot_controller.lqr_design import design_lqr
from balbot_controller.lqr_node import default_max_torque
from balbot_estimator.balance_state import BalanceStateEstimator
from balbot_estimator.tilt_kalman import TiltKalman
from balbot_model import params
from balbot_model.dynamics import WheeledPendulum
from balbot_model.health import Health
from balbot_model.imu_axes import ImuAxes
from balbot_model.linearization import linearize
from balbot_node.share import robot_file
from balbot_sim.sensors import EncoderModel, ImuModel
from balbot_sim.twin import Push, Twin

ROOT = Path(__file__).resolve().parents[1]
RATE = 200.0  # Hz, the paper's 5 ms clock
PHYSICS_STEP = 0.001  # s
HOLD = 1.0  # s held still before the motion starts
START_TILT = math.radians(5.0)
PUSHES = ((4.0, 0.15), (10.0, -0.15))  # (s after release, N): the A.2 disturbance, forward then back
PUSH_DURATION, PUSH_HEIGHT = 0.1, 0.1  # s, m
BALANCE_TIME = 20.0  # s after release
TILT_AMPLITUDE, TILT_FREQUENCY, TILT_TIME = math.radians(5.0), 0.5, 20.0  # rad, Hz, s
ESTIMATORS = ('kalman_robot_file', 'kalman_paper', 'complementary_imu_tools', 'raw_accelerometer')


def robot_file_parameters(node):
    """The ros__parameters of ``node`` in config/balbot.yaml."""
    document = yaml.safe_load(robot_file().read_text())
    return document['/**' if node == '**' else f'/**/{node}']['ros__parameters']


def kalman_estimator(robot, variances):
    """kalman_node's estimator: TiltKalman in BalanceStateEstimator, with 100-sample calibration."""
    kalman = TiltKalman(*variances, robot.controller.control_period)
    return BalanceStateEstimator(kalman, ImuAxes(), Health(), calibration_samples=100)


def robot_file_variances():
    kalman = robot_file_parameters('kalman_node')
    return (kalman['angle_process_variance'], kalman['bias_process_variance'],
            kalman['angle_measurement_variance'])


def paper_variances(robot):
    estimator = robot.estimator
    return (estimator.angle_process_variance, estimator.bias_process_variance,
            estimator.angle_measurement_variance)


class Recording:
    """The samples every estimator replays: stamp [s], gyro, accel, wheel angle/rate, true θ, moving."""

    def __init__(self):
        self.rows = []

    def add(self, stamp, rate, accel, wheel, truth, moving):
        self.rows.append((stamp, rate, accel, wheel, truth, moving))


def record_balancing(robot, seed):
    """Closed loop in-process: hold, release, two pushes; the robot-file Kalman feeds the controller."""
    twin = Twin(robot, [0.0, START_TILT, 0.0, 0.0], PHYSICS_STEP)
    imu = ImuModel(robot.sensors, robot.body.wheel_radius, robot.body.gravity, np.random.default_rng(seed))
    encoder = EncoderModel(robot.sensors.encoder_counts_per_motor_rev * robot.motor.gear_ratio)
    estimator = kalman_estimator(robot, robot_file_variances())
    lqr = robot_file_parameters('lqr_node')
    gain = design_lqr(linearize(WheeledPendulum(robot.body)), lqr['state_weights'], lqr['input_weight']).gain
    controller = BalanceController(gain, default_max_torque(robot))
    controller.arm()
    recording, command = Recording(), np.zeros(2)
    steps_per_sample = round(1.0 / (RATE * PHYSICS_STEP))
    pushes = list(PUSHES)
    for sample in range(round((HOLD + BALANCE_TIME) * RATE)):
        time = sample / RATE
        if twin.held and time >= HOLD:
            twin.release()
        if pushes and time >= HOLD + pushes[0][0]:
            twin.start_push(Push(pushes.pop(0)[1], PUSH_DURATION, PUSH_HEIGHT))
        rate, accel = imu.read(twin.state, twin.accelerations, twin.time)
        wheel = encoder.read(twin.state, twin.time)
        recording.add(twin.time, rate, accel, wheel, float(twin.state[1]), not twin.held)
        estimator.on_wheels(twin.time, [wheel[0]] * 2, [wheel[1]] * 2)
        state = estimator.on_imu(twin.time, rate, accel)
        torque = controller.compute(state.vector()).torque if state is not None else 0.0
        command = np.full(2, torque / 2.0)
        for _ in range(steps_per_sample):
            twin.step(command)
    if twin.fallen:
        raise RuntimeError(f'the twin fell in the balancing recording (seed {seed})')
    return recording


def record_tilt(robot, seed):
    """The body turned by hand through θ = A sin(2πft) after the hold, wheels still."""
    imu = ImuModel(robot.sensors, robot.body.wheel_radius, robot.body.gravity, np.random.default_rng(seed))
    encoder = EncoderModel(robot.sensors.encoder_counts_per_motor_rev * robot.motor.gear_ratio)
    recording = Recording()
    omega = 2.0 * math.pi * TILT_FREQUENCY
    for sample in range(round((HOLD + TILT_TIME) * RATE)):
        time = sample / RATE
        moving = time >= HOLD
        phase = omega * (time - HOLD) if moving else 0.0
        theta = TILT_AMPLITUDE * math.sin(phase) if moving else 0.0
        theta_dot = TILT_AMPLITUDE * omega * math.cos(phase) if moving else 0.0
        theta_ddot = -TILT_AMPLITUDE * omega**2 * math.sin(phase) if moving else 0.0
        state = np.array([0.0, theta, 0.0, theta_dot])
        rate, accel = imu.read(state, (0.0, theta_ddot), time)
        recording.add(time, rate, accel, encoder.read(state, time), theta, moving)
    return recording


def replay(recording, robot):
    """Every estimator's θ for every sample (NaN while one has no estimate yet)."""
    kalmans = {'kalman_robot_file': kalman_estimator(robot, robot_file_variances()),
               'kalman_paper': kalman_estimator(robot, paper_variances(robot))}
    complementary = PitchComplementaryFilter(gain_acc=0.01, bias_alpha=0.01, do_bias_estimation=True,
                                             do_adaptive_gain=True)
    axes = ImuAxes()
    estimates = {name: [] for name in ESTIMATORS}
    previous = None
    for stamp, rate, accel, wheel, _, _ in recording.rows:
        for name, estimator in kalmans.items():
            estimator.on_wheels(stamp, [wheel[0]] * 2, [wheel[1]] * 2)
            state = estimator.on_imu(stamp, rate, accel)
            estimates[name].append(state.theta if state is not None else math.nan)
        dt = stamp - previous if previous is not None else 0.0
        estimates['complementary_imu_tools'].append(complementary.update(rate, accel, dt))
        estimates['raw_accelerometer'].append(axes.accel_tilt(accel))
        previous = stamp
    return {name: np.array(values) for name, values in estimates.items()}


def rmsd_degrees(recording, estimates):
    truth = np.array([row[4] for row in recording.rows])
    moving = np.array([row[5] for row in recording.rows])
    result = {}
    for name, values in estimates.items():
        error = values[moving] - truth[moving]
        if np.any(np.isnan(error)):
            raise RuntimeError(f'{name} has no estimate for part of the motion')
        result[name] = math.degrees(math.sqrt(float(np.mean(error**2))))
    result['true_tilt_rms'] = math.degrees(math.sqrt(float(np.mean(truth[moving] ** 2))))
    return result


def summarize(per_seed):
    """Mean, min and max over seeds of every estimator's RMSD [deg]."""
    keys = per_seed[0].keys()
    return {key: {'mean': round(float(np.mean([s[key] for s in per_seed])), 4),
                  'min': round(float(np.min([s[key] for s in per_seed])), 4),
                  'max': round(float(np.max([s[key] for s in per_seed])), 4)} for key in keys}


def verdict(summary):
    kalman, complementary = summary['kalman_robot_file']['mean'], summary['complementary_imu_tools']['mean']
    raw = summary['raw_accelerometer']['mean']
    return {'kalman_at_or_below_complementary': kalman <= complementary,
            'kalman_at_most_a_third_of_raw': kalman <= raw / 3.0,
            'kalman_over_raw': round(kalman / raw, 3), 'kalman_over_complementary': round(kalman / complementary, 3)}


def print_table(results):
    print(f'{"scenario":>10} ' + ' '.join(f'{name:>24}' for name in ESTIMATORS) + '   (tilt RMSD, deg, mean [min-max])')
    for scenario, result in results.items():
        summary = result['rmsd_deg']
        cells = [f'{summary[n]["mean"]:.3f} [{summary[n]["min"]:.3f}-{summary[n]["max"]:.3f}]' for n in ESTIMATORS]
        print(f'{scenario:>10} ' + ' '.join(f'{cell:>24}' for cell in cells))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=5, help='noise seeds per scenario')
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'estimator.json')
    args = parser.parse_args(argv)
    robot = params.load(robot_file_parameters('**')['parameter_set'])
    results = {}
    for scenario, record in (('balancing', record_balancing), ('tilt', record_tilt)):
        per_seed = []
        for seed in range(args.seeds):
            recording = record(robot, seed)
            per_seed.append(rmsd_degrees(recording, replay(recording, robot)))
        summary = summarize(per_seed)
        results[scenario] = {'rmsd_deg': summary, 'goals': verdict(summary)}
    document = {'machine': machine_description(), 'rate_hz': RATE, 'seeds': args.seeds,
                'variances_rad2': {'kalman_robot_file': robot_file_variances(),
                                   'kalman_paper': paper_variances(robot)},
                'results': results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(document, indent=2) + '\n')
    print_table(results)
    for scenario, result in results.items():
        print(f'{scenario}: {result["goals"]}')
    print(f'[bench_estimator] wrote {args.out}')
    return document


if __name__ == '__main__':
    main()
