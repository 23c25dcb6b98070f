"""twin_traffic: the twin graph's message mix without the twin, for bench_recorder.

Two roles, each its own process (``python -m bench.twin_traffic --ros-args -p role:=...``):

* ``publish``: publishes what sim_node, kalman_node and lqr_node publish
  while the twin balances, at ``rate`` Hz: per tick ``joint_states``,
  ``imu/data_raw`` and ``sim/state`` (sim_node), then ``state`` and
  ``imu/data`` (kalman_node), then ``wheel_torque`` (lqr_node), with the
  nodes' types and ``qos_profile_sensor_data``, each stamped with the
  system clock; plus three DiagnosticArray per second (one per node,
  reliable, depth 10). It waits until every topic has a subscriber (prints
  ``matched``), then until SIGUSR1, publishes for ``duration`` s, prints
  ``done`` with its counts as JSON and idles until SIGINT/SIGTERM. Publishing
  needs no executor: a plain loop on absolute deadlines.
* ``sink``: the baseline. Subscribes to the same topics with ``raw=True`` and
  the QoS recorder_node would pick for these publishers (best effort or
  reliable, depth 1000), spins on rclpy's EventsExecutor with
  ``balbot_model.shutdown.spin_until_stopped`` as recorder_node does, and
  does nothing with a message but count it; prints ``received`` with the
  counts as JSON when stopped.
"""

import json
import signal
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import Imu, JointState

from balbot_model.interface import STATE_JOINTS, WHEEL_JOINTS
from balbot_model.shutdown import spin_until_stopped, stop_on_signals, stop_requested

DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: (topic, type) in the order of one tick, grouped by the node that publishes them.
GROUPS = (
    (('joint_states', JointState), ('imu/data_raw', Imu), ('sim/state', JointState)),
    (('state', JointState), ('imu/data', Imu)),
    (('wheel_torque', JointState),),
)
SENSOR_TOPICS = tuple(topic for group in GROUPS for topic in group)
DIAGNOSTIC_SOURCES = ('sim_node', 'kalman_node', 'lqr_node')
GROUP_GAP = 0.0003  # s between one node's messages and the next's (the hops' latency)
SINK_DEPTH = 1000  # recorder_node.QUEUE_DEPTH


def _imu():
    message = Imu()
    message.header.frame_id = 'imu_link'
    message.orientation_covariance[0] = -1.0
    message.linear_acceleration.z = 9.81
    message.angular_velocity.y = 0.01
    return message


def _joints(names, effort=False):
    message = JointState(name=list(names))
    if effort:
        message.effort = [0.01, 0.01]
    else:
        message.position, message.velocity = [0.1, 0.02], [0.3, 0.04]
    return message


def _messages():
    return {
        'joint_states': _joints(WHEEL_JOINTS),
        'imu/data_raw': _imu(),
        'sim/state': _joints(STATE_JOINTS),
        'state': _joints(STATE_JOINTS),
        'imu/data': _imu(),
        'wheel_torque': _joints(WHEEL_JOINTS, effort=True),
    }


def _diagnostics(source):
    values = [KeyValue(key=key, value='12345') for key in ('samples', 'published', 'rejected', 'late', 'missed')]
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=f'{source}: bench', message='ok',
                              hardware_id=source, values=values)
    return DiagnosticArray(status=[status])


class Publisher(Node):
    def __init__(self):
        super().__init__('twin_traffic_publisher')
        self.rate = self.declare_parameter('rate', 200.0).value
        self.duration = self.declare_parameter('duration', 10.0).value
        self.publishers_ = {topic: self.create_publisher(kind, topic, qos_profile_sensor_data)
                            for topic, kind in SENSOR_TOPICS}
        self.diagnostics = self.create_publisher(DiagnosticArray, 'diagnostics', DIAGNOSTICS_QOS)
        self.messages = _messages()
        self.diagnostic_messages = [_diagnostics(source) for source in DIAGNOSTIC_SOURCES]
        self.counts = dict.fromkeys([topic for topic, _ in SENSOR_TOPICS] + ['diagnostics'], 0)

    def matched(self):
        return all(p.get_subscription_count() >= 1 for p in [*self.publishers_.values(), self.diagnostics])

    def publish_tick(self):
        now = time.time_ns()
        for index, group in enumerate(GROUPS):
            if index:
                time.sleep(GROUP_GAP)
            for topic, _ in group:
                message = self.messages[topic]
                message.header.stamp.sec, message.header.stamp.nanosec = divmod(now, 1_000_000_000)
                self.publishers_[topic].publish(message)
                self.counts[topic] += 1

    def run(self):
        ticks = round(self.rate * self.duration)
        start = time.monotonic()
        next_diagnostics = start
        for tick in range(ticks):
            if stop_requested():
                return
            delay = start + tick / self.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.publish_tick()
            if time.monotonic() >= next_diagnostics:
                next_diagnostics += 1.0
                for message in self.diagnostic_messages:
                    self.diagnostics.publish(message)
                    self.counts['diagnostics'] += 1
        elapsed = time.monotonic() - start
        print(f'done {json.dumps({"counts": self.counts, "seconds": round(elapsed, 3)})}', flush=True)


class Sink(Node):
    def __init__(self):
        super().__init__('twin_traffic_sink')
        self.counts = {}
        best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SINK_DEPTH,
                                 reliability=ReliabilityPolicy.BEST_EFFORT)
        reliable = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SINK_DEPTH,
                              reliability=ReliabilityPolicy.RELIABLE)
        for topic, kind, qos in [*((t, k, best_effort) for t, k in SENSOR_TOPICS),
                                 ('diagnostics', DiagnosticArray, reliable)]:
            self.counts[topic] = 0
            self.create_subscription(kind, topic, self.counter(topic), qos, raw=True)

    def counter(self, topic):
        counts = self.counts

        def count(raw):
            counts[topic] += 1

        return count


def main(args=None):
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop_on_signals()
    node = Node('twin_traffic_role')
    role = node.declare_parameter('role', 'publish').value
    node.destroy_node()
    try:
        if role == 'sink':
            sink = Sink()
            spin_until_stopped(EventsExecutor(), sink, rclpy.ok)
            print(f'received {json.dumps(sink.counts)}', flush=True)
        elif role == 'publish':
            publisher = Publisher()
            started = []
            signal.signal(signal.SIGUSR1, lambda *_: started.append(True))
            while not publisher.matched() and not stop_requested():
                time.sleep(0.05)
            print('matched', flush=True)
            while not started and not stop_requested():
                time.sleep(0.01)
            if started:
                publisher.run()
            while not stop_requested():
                time.sleep(0.05)
        else:
            sys.exit(f"twin_traffic: role must be 'publish' or 'sink', got {role!r}")
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
