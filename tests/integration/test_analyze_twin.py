"""A live twin run, recorded by recorder_node and analysed by analyze, checked twice.

Four processes over DDS: sim_node, kalman_node, lqr_node and recorder_node.

1. The bag holds what went over the wire: the probe in the test subscribes
   to the same topics, and what it received is in the bag, value for value.
2. analyze's numbers equal those the test computes itself from the bag's
   messages (read with rosbags directly, its own stamp joins, release
   detection and accelerometer angle), on the same samples.
"""

import json
import math
import signal
import subprocess
import sys
from collections import defaultdict

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import Imu, JointState

from balbot_controller.lqr_node import default_max_torque
from balbot_model import params
from balbot_node.client import wait_until
from balbot_node.readiness import ReadinessMonitor

FREE = 6.0  # s of free run recorded after the release
ROBOT = params.load('mr_struggles_v1_1')  # config/balbot.yaml's parameter_set
# Best effort like the recorder, with room to absorb a busy moment in the test process.
PROBE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)


def stamp_ns(message):
    return message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec


def rms(values):
    return math.sqrt(np.mean(np.square(values)))


@pytest.fixture
def twin_run(nodes, probe, tmp_path):
    """Record one twin run; returns (bag path, {topic: probe messages})."""
    for topic, kind in (
        ('sim/state', JointState),
        ('state', JointState),
        ('wheel_torque', JointState),
        ('imu/data_raw', Imu),
    ):
        probe.subscribe(topic, kind, PROBE_QOS)
    bag = tmp_path / 'twin'
    recorder = nodes('balbot_analysis.recorder_node', params={'output': str(bag), 'discovery_period': 0.2})
    nodes('balbot_estimator.kalman_node')
    nodes('balbot_controller.lqr_node', params={'autostart': True})
    graph = probe.node
    wait_until(
        lambda: graph.count_subscribers('imu/data_raw') >= 2 and graph.count_subscribers('state') >= 2,
        30,
        'kalman_node and lqr_node subscribed',
    )
    sim = nodes('balbot_sim.sim_node', params={'initial_state': [0.0, math.radians(1.0), 0.0, 0.0], 'seed': 3})
    wait_until(
        lambda: all(graph.count_subscribers(t) >= 2 for t in ('sim/state', 'wheel_torque', 'imu/data_raw')),
        30,
        'recorder subscribed to the twin',
    )
    monitor = ReadinessMonitor(probe)
    monitor.wait(60.0, [recorder, sim])
    monitor.close()
    assert probe.trigger('sim/release').success
    released = stamp_ns(probe.received('sim/state')[-1][1])

    def recorded_long_enough():
        truth = probe.received('sim/state')
        return stamp_ns(truth[-1][1]) - released > FREE * 1e9

    wait_until(recorded_long_enough, 60, f'{FREE} s of sim/state after the release')
    sim.stop()  # what the recorder had not yet written is outside [first, last] of the bag below
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    return bag, {t: probe.received(t) for t in ('sim/state', 'state', 'wheel_torque', 'imu/data_raw')}


def read_with_rosbags(bag):
    """{topic without leading slash: [(log time ns, message)]}, straight from rosbags."""
    topics = defaultdict(list)
    with AnyReader([bag]) as reader:
        for connection, log_time, raw in reader.messages():
            topics[connection.topic.lstrip('/')].append((log_time, reader.deserialize(raw, connection.msgtype)))
    return topics


def samples(messages, field):
    """{(stamp, values)} of a JointState field, comparable between rclpy and rosbags messages."""
    return {(stamp_ns(m), tuple(float(v) for v in getattr(m, field))) for _, m in messages}


def test_recorded_twin_run_analysis_matches_the_test(twin_run, tmp_path):
    bag, seen = twin_run
    result = subprocess.run(
        [sys.executable, '-m', 'balbot_analysis.analyze', str(bag), '-o', str(tmp_path / 'out')],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert summary['bag']['closed_cleanly']
    for name in ('fig12_response', 'fig17_kalman', 'fig19_covariance', 'torque', 'overview'):
        assert (tmp_path / 'out' / f'{name}.png').exists()
    recorded = read_with_rosbags(bag)

    # 1. What the probe received live while the recorder was subscribed is in the bag, with the same values.
    for topic, field in (
        ('sim/state', 'position'),
        ('sim/state', 'velocity'),
        ('state', 'position'),
        ('wheel_torque', 'effort'),
    ):
        kept = samples(recorded[topic], field)
        first, last = min(s for s, _ in kept), max(s for s, _ in kept)
        live = {(s, v) for s, v in samples(seen[topic], field) if first <= s <= last}
        assert len(live) > 500
        assert len(live & kept) >= 0.99 * len(live), f'{topic}: {len(live - kept)} of {len(live)} live samples missing'

    # 2. The test's own numbers from the bag. The release: the first sim/state sample with a non-zero rate.
    truth = sorted(((stamp_ns(m), m) for _, m in recorded['sim/state']), key=lambda pair: pair[0])
    stamps = np.array([s for s, _ in truth])
    phi, theta = (np.array([m.position[i] for _, m in truth]) for i in (0, 1))
    release = stamps[np.argmax([any(m.velocity) for _, m in truth])]
    free = stamps >= release
    assert (stamps[-1] - release) * 1e-9 > FREE - 0.5

    tilt = summary['tilt']
    assert tilt['source'] == 'sim/state'
    assert tilt['max_abs_theta_rad'] == pytest.approx(np.abs(theta[free]).max(), rel=1e-12)
    travel = ROBOT.body.wheel_radius * np.abs(phi[free] - phi[free][0]).max()
    assert tilt['wheel_travel_max_m'] == pytest.approx(travel, rel=1e-9)

    # Estimator and raw-accelerometer RMSD against the truth, joined on identical stamps.
    truth_theta = dict(zip(stamps, theta, strict=True))
    kalman = [m.position[1] - truth_theta[stamp_ns(m)] for _, m in recorded['state'] if stamp_ns(m) in truth_theta]
    raw = [
        math.atan2(-m.linear_acceleration.x, m.linear_acceleration.z) - truth_theta[stamp_ns(m)]
        for _, m in recorded['imu/data_raw']
        if stamp_ns(m) in truth_theta
    ]
    assert len(kalman) > 500 and len(raw) > 500
    estimator = summary['estimator']
    assert estimator['kalman_rmsd_rad'] == pytest.approx(rms(kalman), rel=0.01)
    assert estimator['accel_rmsd_rad'] == pytest.approx(rms(raw), rel=0.01)

    # Saturation at the controller's own limit, split over two wheels, over the control law's outputs in the
    # run: the torques that answer a state sample (not the degraded mode's between states).
    limit = default_max_torque(ROBOT) / ROBOT.motor.count
    assert summary['options']['max_torque_per_wheel_nm'] == pytest.approx(limit)
    answered = {stamp_ns(m) for _, m in recorded['state']}
    efforts = [m.effort for _, m in recorded['wheel_torque'] if stamp_ns(m) >= release and stamp_ns(m) in answered]
    saturated = [any(abs(e) >= limit - 1e-9 for e in effort) for effort in efforts]
    assert summary['saturation']['samples'] == len(efforts) > 500
    assert summary['saturation']['saturated_samples'] == sum(saturated)
    assert summary['saturation']['saturated_share'] == pytest.approx(np.mean(saturated), abs=1e-12)

    # Latency of the run's torques that answer a state sample: log time minus the carried stamp.
    delays = [(log - stamp_ns(m)) * 1e-9 for log, m in recorded['wheel_torque']
              if stamp_ns(m) >= release and stamp_ns(m) in answered]
    latency = summary['latency']
    assert latency['samples'] == len(delays)
    assert latency['sensor_to_torque_p50_s'] == pytest.approx(np.median(delays), rel=1e-9)
    assert latency['sensor_to_torque_max_s'] == pytest.approx(max(delays), rel=1e-9)
    assert 0.0 < latency['sensor_to_torque_p50_s'] <= latency['sensor_to_torque_p99_s'] < 1.0
    # lqr_node's own figures, from its last diagnostics: every state it answered since it started.
    assert latency['controller_samples'] > 500
    assert 0.0 < latency['controller_p50_s'] <= latency['controller_p99_s'] <= latency['controller_max_s'] < 1.0

    streams = summary['streams']
    assert streams['/sim/state']['count'] == len(recorded['sim/state'])
    assert streams['/sim/state']['period_s'] == pytest.approx(ROBOT.controller.control_period, rel=0.01)
