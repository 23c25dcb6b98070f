"""The node graph: compatible QoS on every stream, and ros2-run-style scripts."""

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

STREAMS = ['imu/data_raw', 'joint_states', 'state', 'wheel_torque', 'sim/state', 'imu/data']


def endpoints(probe, topic, timeout=30.0):
    """(publishers, subscriptions) on ``topic`` once both sides are discovered."""
    name = '/' + topic
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        publishers = [p for p in probe.node.get_publishers_info_by_topic(name) if 'probe' not in p.node_name]
        subscriptions = [s for s in probe.node.get_subscriptions_info_by_topic(name) if 'probe' not in s.node_name]
        if publishers and (subscriptions or topic in ('sim/state', 'imu/data')):
            return publishers, subscriptions
        time.sleep(0.2)
    raise TimeoutError(f'no endpoints on {topic}')


def test_every_stream_has_compatible_sensor_data_qos(nodes, probe):
    nodes('balbot_sim.sim_node', params={'hold_time': -1.0})
    nodes('balbot_estimator.kalman_node')
    nodes('balbot_controller.lqr_node')
    for topic in STREAMS:
        publishers, subscriptions = endpoints(probe, topic)
        for endpoint in publishers + subscriptions:
            assert endpoint.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT, (topic, endpoint.node_name)
            assert endpoint.qos_profile.durability == DurabilityPolicy.VOLATILE, (topic, endpoint.node_name)


@pytest.mark.parametrize(('package', 'executable'), [('balbot_sim', 'sim_node'), ('balbot_estimator', 'kalman_node'),
                                                     ('balbot_controller', 'lqr_node')])
def test_installed_script_runs_where_ros2_run_looks(package, executable, tmp_path, probe):
    prefix = Path(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0]).parent
    script = prefix / package / 'lib' / package / executable
    assert script.is_file(), f'ros2 run looks for {script}'
    log = open(tmp_path / 'node.log', 'w')
    process = subprocess.Popen([str(script), '--ros-args', '-r', f'__node:={executable}_script'], stdout=log,
                               stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 30.0
    while f'{executable}_script' not in probe.node.get_node_names() and time.monotonic() < deadline:
        assert process.poll() is None, (tmp_path / 'node.log').read_text()
        time.sleep(0.2)
    time.sleep(0.5)  # past start-up, spinning
    process.send_signal(signal.SIGTERM)
    assert process.wait(10) == 0
    assert 'Traceback' not in (tmp_path / 'node.log').read_text()
