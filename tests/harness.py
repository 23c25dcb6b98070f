"""Start balbot nodes as separate OS processes and observe them over DDS.

Tests use :class:`~balbot_node.processes.NodeProcess` to run a node exactly as
a user would without ros2cli (``python -m <pkg>.<module> --ros-args ...``)
and :class:`Probe`, a :class:`~balbot_node.client.GraphClient` that also
collects what it subscribes to. Waits are :func:`~balbot_node.client.wait_until`
on a condition; a timeout names what was missing.
"""

import math
import threading
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu, JointState

from balbot_model import interface
from balbot_node.client import GraphClient, wait_until
from balbot_node.processes import NodeProcess  # noqa: F401  (re-exported for tests)
from balbot_node.qos import DIAGNOSTICS as DIAGNOSTICS_QOS
from balbot_node.share import robot_file

ROOT = Path(__file__).resolve().parents[1]
ROBOT_PARAMS = robot_file()


class Probe(GraphClient):
    """The test's node: publishes, subscribes and calls services, spun in a background thread."""

    def __init__(self, name='test_probe'):
        super().__init__(name)
        self.lock = threading.Lock()
        self.messages = {}
        self.sequence_numbers = {}

    def subscribe(self, topic, message_type, qos=None):
        """Collect ``(receive_time, message)`` for ``topic`` in :attr:`messages`.

        The default is best effort, as the nodes publish, but with a deep queue: a stall of the test
        process (this shared VM pauses for 100-300 ms at times) must not drop what a node did publish.
        Each message's DDS publication sequence number goes to :meth:`publication_numbers`.
        """
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        deep_best_effort = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.messages[topic] = []
        self.sequence_numbers[topic] = []

        def collect(message, info):
            with self.lock:
                self.messages[topic].append((time.monotonic(), message))
                self.sequence_numbers[topic].append(info['publication_sequence_number'])

        self.node.create_subscription(message_type, topic, collect, qos or deep_best_effort)

    def received(self, topic):
        with self.lock:
            return list(self.messages[topic])

    def publication_numbers(self, topic):
        """The writer's sequence number of each message in :meth:`received`, in the same order.

        One writer numbers its messages 1, 2, 3, ...: in arrival order they only grow (best effort may
        skip some). Numbers that fall back came from a second writer.
        """
        with self.lock:
            return list(self.sequence_numbers[topic])

    def clear(self, topic):
        with self.lock:
            self.messages[topic].clear()
            self.sequence_numbers[topic].clear()

    def wait_for(self, topic, count=1, timeout=20.0):
        """Wait until ``count`` messages arrived on ``topic``; returns them."""
        wait_until(lambda: len(self.received(topic)) >= count, timeout,
                   lambda: f'{len(self.received(topic))}/{count} messages on {topic}')
        return self.received(topic)


# --- diagnostics and steady publishing ------------------------------------------
def watch_diagnostics(probe):
    probe.subscribe('diagnostics', DiagnosticArray, qos=DIAGNOSTICS_QOS)


def latest_status(probe, node_name):
    """The newest DiagnosticStatus whose name starts with ``node_name``, or None."""
    for _, message in reversed(probe.received('diagnostics')):
        for status in message.status:
            if status.name.startswith(node_name):
                return status
    return None


def level(status):
    return status.level[0] if isinstance(status.level, bytes) else int(status.level)


def values(status):
    return {pair.key: pair.value for pair in status.values}


def wait_for_status(probe, node_name, predicate, timeout=15.0, what='diagnostics'):
    """Wait for a status of ``node_name`` for which ``predicate(status)`` holds; returns it.

    A timeout names ``what`` and the last status seen, so it says how far the node got.
    """

    def matching():
        status = latest_status(probe, node_name)
        return status if status is not None and predicate(status) else None

    def missing():
        status = latest_status(probe, node_name)
        seen = 'none' if status is None else f'level {level(status)}, {status.message!r}, {values(status)}'
        return f'{what}; last {node_name} status: {seen}'

    return wait_until(matching, timeout, missing)



def wait_for_count(probe, node_name, key, at_least, timeout=15.0):
    """Wait until the diagnostics value ``key`` of ``node_name`` (a count) is ``at_least``; returns the status."""
    return wait_for_status(probe, node_name, lambda s: int(values(s).get(key, 0)) >= at_least, timeout,
                           f'{node_name} counting {at_least} x {key}')

class SteadyPublisher:
    """Publishes ``make()`` on ``topic`` at ``rate`` from a thread until stopped; remembers each send time."""

    def __init__(self, probe, message_type, topic, make, rate=100.0, qos=None):
        from rclpy.qos import qos_profile_sensor_data

        self.publisher = probe.node.create_publisher(message_type, topic, qos or qos_profile_sensor_data)
        self.make, self.period = make, 1.0 / rate
        self.sent = []
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        while self._running:
            try:
                self.publisher.publish(self.make())
            except Exception:  # the probe was closed under us (a failing test's teardown)
                return
            self.sent.append(time.monotonic())
            time.sleep(self.period)

    def stop(self):
        """Stop publishing; returns the time of the last message sent."""
        self._running = False
        self._thread.join(timeout=2.0)
        return self.sent[-1] if self.sent else None


# --- hand-made samples ----------------------------------------------------------
def imu_message(seconds, rate_y=0.0, accel=(0.0, 0.0, 9.81)):
    """An IMU sample stamped ``seconds``: at rest and level unless told otherwise."""
    message = Imu()
    message.header.stamp.sec, message.header.stamp.nanosec = int(seconds), int((seconds % 1) * 1e9)
    message.angular_velocity.y = rate_y
    message.linear_acceleration.x, message.linear_acceleration.y, message.linear_acceleration.z = accel
    return message


def wheels_message(seconds, angle=0.2):
    """Both wheels at ``angle`` [rad], at rest, stamped ``seconds``."""
    message = JointState()
    message.header.stamp.sec, message.header.stamp.nanosec = int(seconds), int((seconds % 1) * 1e9)
    message.name = ['left_wheel_joint', 'right_wheel_joint']
    message.position = [angle, angle]
    message.velocity = [0.0, 0.0]
    return message


# --- the closed loop: watching it, waiting on it, on the twin's own clock --------
def stamp(message):
    """A message's header stamp [s]."""
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def watch_loop(probe, estimate=True):
    """Subscribe to everything the loop tests look at.

    :param estimate: also ``state``. A test that SIGKILLs the estimator leaves it out: Fast DDS's
        shared-memory locks time out only after 1 s (docs/reliability.md), and a kill inside
        the estimator's write to this probe would stall the probe, and every other writer to it,
        lqr_node included, for that long.
    """
    topics = [('sim/state', JointState), ('imu/data_raw', Imu), ('wheel_torque', JointState)]
    for topic, kind in topics + ([('state', JointState)] if estimate else []):
        probe.subscribe(topic, kind)
    probe.subscribe('diagnostics', DiagnosticArray, qos=DIAGNOSTICS_QOS)


def wait_for_loop(probe, processes, state_topic='state', timeout=60.0, wheels=interface.HARDWARE_SIM):
    """Until the controller is in the loop, by the one readiness contract (balbot_node.readiness).

    :param wheels: the hardware id of the node that applies the torques: sim_node's, or qik_node's
        (``interface.HARDWARE_DRIVE``) on the robot's graph.
    """
    from balbot_node.readiness import LoopReadiness, ReadinessMonitor

    monitor = ReadinessMonitor(probe, state_topic, LoopReadiness(estimator=state_topic == 'state', wheels=wheels))
    try:
        monitor.wait(timeout, processes)
    finally:
        monitor.close()


def twin_time(probe):
    """Stamp of the newest ground-truth sample [s]: the twin's own clock, to wait on."""
    truth = probe.received('sim/state')
    return stamp(truth[-1][1]) if truth else float('-inf')


def run_twin_for(probe, seconds):
    """Until the twin's stamps have advanced ``seconds`` past now; returns the stamp it started from."""
    start = twin_time(probe)
    wait_until(lambda: twin_time(probe) >= start + seconds, 10.0 * seconds + 20.0, f'{seconds} s more of sim/state')
    return start


def wait_for_live_loop(probe, max_age=0.05, state_topic='state'):
    """Until the controller's input ``state_topic`` and ``wheel_torque`` both arrived within ``max_age`` [s]
    (watch_loop's subscriptions): released inside a stall of the host (docs/robot.md, "Real-time
    scheduling"), the twin starts without its controller."""
    def age(topic):
        received = probe.received(topic)
        return time.monotonic() - received[-1][0] if received else math.inf

    wait_until(lambda: max(age(state_topic), age('wheel_torque')) <= max_age, 10.0,
               lambda: f'{state_topic} and wheel_torque within {max_age} s (ages {age(state_topic):.3f}, '
                       f'{age("wheel_torque"):.3f} s)')


def release_push_and_wait(probe, balance_time=7.0, push_after=3.0, state_topic='state'):
    """Release the held twin once the loop runs, push it once, let it balance; returns the release stamp."""
    wait_for_live_loop(probe, state_topic=state_topic)
    assert probe.trigger('sim/release').success
    released = twin_time(probe)
    run_twin_for(probe, push_after)
    assert probe.trigger('sim/push').success
    run_twin_for(probe, balance_time - push_after)
    return released


def truth_after(probe, since):
    """(stamp, θ) rows of the ground truth from ``since`` on."""
    rows = [(stamp(m), m.position[1]) for _, m in probe.received('sim/state') if stamp(m) >= since]
    return np.array(rows)


STALL_KEYS = ('state_gaps', 'bridged_outputs', 'publish_stalls', 'physics_overruns', 'samples_missed')


def loop_report(probe):
    """What each node last reported of stalls and rejections: for the message of a failed loop test."""
    reported = {}
    for _, message in probe.received('diagnostics'):
        for status in message.status:
            counts = {key: value for key, value in values(status).items()
                      if key in STALL_KEYS or key.startswith('rejected_')}
            reported[status.name.split(':')[0]] = counts
    return '; '.join(f'{name}: {counts}' for name, counts in sorted(reported.items()) if counts) or 'no diagnostics'


def assert_balanced(truth, balance_time, probe=None):
    """The ground truth ``truth`` (truth_after) stayed up and ended upright; a failure names the loop's stalls."""
    report = f'; {loop_report(probe)}' if probe is not None else ''
    assert truth[-1, 0] - truth[0, 0] > balance_time - 1.0, 'the twin stopped publishing' + report
    worst = np.abs(truth[:, 1]).argmax()
    assert abs(truth[worst, 1]) < math.radians(45.0), (
        f'the twin fell ({math.degrees(truth[worst, 1]):.0f} deg {truth[worst, 0] - truth[0, 0]:.2f} s after the '
        f'release){report}')
    assert abs(truth[-1, 1]) < math.radians(1.0), f'ended at {math.degrees(truth[-1, 1]):.2f} deg{report}'
