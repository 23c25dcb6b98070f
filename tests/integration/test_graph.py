"""The node graph: compatible QoS on every stream, bursts read whole, and ros2-run-style scripts."""

import os
import signal
import subprocess
import time
import warnings
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

from balbot_model import interface
from balbot_model.shutdown import STOP_DEADLINE
from balbot_node.client import wait_until
from harness import imu_message, wheels_message

STREAMS = ['imu/data_raw', 'joint_states', 'state', 'wheel_torque', 'sim/state', 'imu/data']


def endpoints(probe, topic, timeout=30.0):
    """(publishers, subscriptions) on ``topic`` once both sides are discovered."""
    name = '/' + topic

    def discovered():
        publishers = [p for p in probe.node.get_publishers_info_by_topic(name) if 'probe' not in p.node_name]
        subscriptions = [s for s in probe.node.get_subscriptions_info_by_topic(name) if 'probe' not in s.node_name]
        if publishers and (subscriptions or topic in ('sim/state', 'imu/data')):
            return publishers, subscriptions
        return None

    return wait_until(discovered, timeout, f'publishers and subscriptions on {topic}')


def test_every_stream_has_compatible_sensor_data_qos(nodes, probe):
    nodes('balbot_sim.sim_node')
    nodes('balbot_estimator.kalman_node')
    nodes('balbot_controller.lqr_node')
    for topic in STREAMS:
        publishers, subscriptions = endpoints(probe, topic)
        for endpoint in publishers + subscriptions:
            assert endpoint.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT, (topic, endpoint.node_name)
            assert endpoint.qos_profile.durability == DurabilityPolicy.VOLATILE, (topic, endpoint.node_name)


SCRIPTS = [('balbot_sim', 'sim_node'), ('balbot_estimator', 'kalman_node'), ('balbot_controller', 'lqr_node')]


def test_installed_scripts_run_where_ros2_run_looks(tmp_path, probe):
    """The three loop nodes from the scripts colcon installs, started together; each stops on SIGTERM."""
    prefix = Path(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0]).parent
    running = {}
    try:
        for package, executable in SCRIPTS:
            script = prefix / package / 'lib' / package / executable
            assert script.is_file(), f'ros2 run looks for {script}'
            log = tmp_path / f'{executable}.log'
            running[f'{executable}_script'] = (subprocess.Popen(
                [str(script), '--ros-args', '-r', f'__node:={executable}_script'], stdout=log.open('w'),
                stderr=subprocess.STDOUT), log)

        def missing():
            for process, log in running.values():
                assert process.poll() is None, log.read_text()
            return set(running) - set(probe.node_names())

        wait_until(lambda: not missing(), 60.0, lambda: f'nodes {missing()} not discovered')
    finally:
        for process, _ in running.values():
            process.send_signal(signal.SIGTERM)
    patience = STOP_DEADLINE + 5.0
    for name, (process, log) in running.items():
        try:
            status = process.wait(patience)
        except subprocess.TimeoutExpired:
            process.kill()
            raise AssertionError(f'{name} still running {patience:g} s after SIGTERM:\n{log.read_text()}') from None
        assert status == 0, log.read_text()
        assert 'Traceback' not in log.read_text(), name
        if 'after the stop signal' in log.read_text():  # the deadline ended a hung teardown: say where it hung
            warnings.warn(f'{name}: {log.read_text()}', stacklevel=1)


BURST = 30  # samples published back to back: more than sensor-data's depth of 5, less than STREAM_DEPTH


def stopped(process):
    """True once the kernel has stopped ``process`` (SIGSTOP delivered: state T in /proc)."""
    return Path(f'/proc/{process.pid}/stat').read_text().rsplit(')', 1)[1].split()[0] == 'T'


def test_a_stalled_reader_loses_no_sample_of_a_burst(nodes, probe):
    """kalman_node and lqr_node, stopped while BURST samples arrive, estimate and answer every one.

    SIGSTOP is the stall a loaded machine gives a process (the samples queue meanwhile); with the
    sensor-data depth of 5 all but the last five of the burst would be lost at each reader.
    """
    assert interface.QOS_SENSOR_DATA['depth'] < BURST < interface.STREAM_DEPTH
    kalman = nodes('balbot_estimator.kalman_node', params={'calibration_samples': 0}).process
    lqr = nodes('balbot_controller.lqr_node', params={'autostart': True}).process
    probe.subscribe('state', JointState)
    probe.subscribe('wheel_torque', JointState)
    burst_qos = QoSProfile(depth=2 * BURST, reliability=ReliabilityPolicy.BEST_EFFORT)
    imu = probe.node.create_publisher(Imu, interface.TOPIC_IMU_RAW, burst_qos)
    wheels = probe.node.create_publisher(JointState, interface.TOPIC_JOINT_STATES, burst_qos)
    wait_until(lambda: imu.get_subscription_count() and wheels.get_subscription_count()
               and probe.node.count_subscribers(interface.TOPIC_STATE) >= 2
               and probe.node.count_publishers(interface.TOPIC_WHEEL_TORQUE) >= 1, 30.0,
               'kalman_node on imu/data_raw and joint_states, lqr_node on state and wheel_torque')

    def stamps(topic):
        return {(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in probe.received(topic)}

    def key(seconds):
        stamp = imu_message(seconds).header.stamp
        return stamp.sec, stamp.nanosec

    def publish(seconds):
        wheels.publish(wheels_message(seconds, angle=0.0))
        imu.publish(imu_message(seconds))
        return key(seconds)

    def now():
        return probe.node.get_clock().now().nanoseconds * 1e-9

    sent, deadline = set(), time.monotonic() + 30.0
    while not stamps('wheel_torque') & sent:  # stamped now, as a driver does, until lqr_node answers one
        # (discovery between kalman_node and lqr_node can take seconds on a loaded machine)
        assert time.monotonic() < deadline, (f'lqr_node answered none of {len(sent)} paced samples in 30 s '
                                             f'({len(stamps("state"))} states from kalman_node)')
        seconds = now()
        sent.add(publish(seconds))
        time.sleep(0.005)

    # The burst goes on from the last paced stamp: a longer gap (max_sample_gap) would restart the filter.
    # 5 ms apart, as a 200 Hz sensor samples them: kalman_node rejects samples closer than half that
    # (min_sample_spacing), which only a second writer can send.
    burst_stamps = [seconds + (k + 1) * 0.005 for k in range(BURST)]

    def missing(topic):
        have = stamps(topic)
        return [k for k, seconds in enumerate(burst_stamps) if key(seconds) not in have]

    try:
        for process in (kalman, lqr):
            process.send_signal(signal.SIGSTOP)
        wait_until(lambda: stopped(kalman) and stopped(lqr), 5.0, 'kalman_node and lqr_node stopped')
        for seconds in burst_stamps:
            publish(seconds)
        kalman.send_signal(signal.SIGCONT)  # first alone: its states queue at the stopped lqr_node
        wait_until(lambda: not missing('state'), 15.0,
                   lambda: f'kalman_node estimated no state for burst samples {missing("state")} of {BURST}')
        lqr.send_signal(signal.SIGCONT)
        wait_until(lambda: not missing('wheel_torque'), 15.0,
                   lambda: f'lqr_node answered no state of burst samples {missing("wheel_torque")} of {BURST}')
    finally:
        for process in (kalman, lqr):
            process.send_signal(signal.SIGCONT)
