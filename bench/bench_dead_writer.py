"""How often a SIGKILLed publisher stalls the loop for Fast DDS's 1 s lock timeout (docs/reliability.md).

    ./balbot run python bench/bench_dead_writer.py [--kills 40] [--out bench/results/dead_writer.json]

lqr_node runs armed. A stand-in estimator publishes level ``state`` messages
as fast as it can, so that a SIGKILL almost always lands inside a publish; it
is started and killed ``--kills`` times per case. An observer reads
``wheel_torque`` (and lqr_node's diagnostics) in two cases, alternated kill by
kill:

* **reads state**: the observer also reads ``state``, so the killed process
  was writing to a reader that lqr_node writes to as well (a recorder, viz_node);
* **torque only**: it does not (the kill test's probe).

Per kill it reports the longest gap in the ``wheel_torque`` the observer
received in the 2 s around the kill, and whether lqr_node counted a publish
longer than a period (``publish_stalls``). A gap of a second is Fast DDS
waiting out the dead process's interprocess lock. The count is the result;
a gap is not a timing verdict.
"""

import argparse
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from machine import machine_description
from sensor_msgs.msg import JointState

from balbot_model import interface
from balbot_node.client import GraphClient, wait_until
from balbot_node.processes import NodeProcess
from balbot_node.qos import DIAGNOSTICS

FLOODING_ESTIMATOR = """
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node('flooding_estimator')
publisher = node.create_publisher(JointState, 'state', qos_profile_sensor_data)
message = JointState(name=['wheel', 'pitch'], position=[0.0, 0.0], velocity=[0.0, 0.0])
while True:
    message.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(message)
"""
CASES = ('reads_state', 'torque_only')
STALL_GAP = 0.5  # s: a gap this long in wheel_torque is no scheduling hiccup (the control period is 5 ms)


class Observer(GraphClient):
    def __init__(self):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        super().__init__('dead_writer_observer')
        self.lock = threading.Lock()
        self.torques, self.stalls = [], []  # receive times; (receive time, publish_stalls)
        self.deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(JointState, interface.TOPIC_WHEEL_TORQUE, self.on_torque, self.deep)
        self.node.create_subscription(DiagnosticArray, interface.TOPIC_DIAGNOSTICS, self.on_diagnostics, DIAGNOSTICS)
        self.state_subscription = None

    def on_torque(self, message):
        with self.lock:
            self.torques.append(time.monotonic())

    def on_diagnostics(self, array):
        for status in array.status:
            if status.name.startswith('lqr_node'):
                reported = {pair.key: pair.value for pair in status.values}
                with self.lock:
                    self.stalls.append((time.monotonic(), int(reported[interface.KEY_PUBLISH_STALLS])))

    def read_state(self, on):
        if on and self.state_subscription is None:
            self.state_subscription = self.node.create_subscription(JointState, interface.TOPIC_STATE,
                                                                    lambda message: None, self.deep)
        elif not on and self.state_subscription is not None:
            self.node.destroy_subscription(self.state_subscription)
            self.state_subscription = None

    def torques_between(self, start, end):
        with self.lock:
            return [t for t in self.torques if start <= t <= end]

    def stalls_after(self, moment):
        with self.lock:
            return next((count for t, count in self.stalls if t > moment), None)


def reported_stalls(observer, since):
    """lqr_node's ``publish_stalls`` in the first diagnostics received after ``since`` (monotonic [s])."""
    def missing():
        with observer.lock:
            statuses = sum(t > since for t, _ in observer.stalls)
            torques = sum(t > since for t in observer.torques)
        return f'lqr_node diagnostics (since then {statuses} statuses and {torques} torques received)'

    wait_until(lambda: observer.stalls_after(since) is not None, 10.0, missing)
    return observer.stalls_after(since)


def kill_once(observer, reads_state):
    """Start the flooding estimator, wait for lqr_node's answers to it, SIGKILL it; returns the kill's figures."""
    observer.read_state(reads_state)
    started = time.monotonic()
    estimator = subprocess.Popen([sys.executable, '-c', FLOODING_ESTIMATOR])
    try:
        wait_until(lambda: len(observer.torques_between(started + 0.5, float('inf'))) > 50, 30.0,
                   'lqr_node answering the flooding estimator')
        before = reported_stalls(observer, time.monotonic() - 1.5)
    finally:
        killed = time.monotonic()
        estimator.send_signal(signal.SIGKILL)
        estimator.wait()
    after = reported_stalls(observer, killed + 1.5)
    received = observer.torques_between(killed - 0.1, killed + 1.5)
    gap = max((b - a for a, b in zip(received, received[1:], strict=False)), default=float('inf'))
    return {'torque_gap': gap, 'publish_stalls': after - before}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--kills', type=int, default=40, help='kills per case')
    parser.add_argument('--out', type=Path, default=Path(__file__).parent / 'results' / 'dead_writer.json')
    arguments = parser.parse_args()
    controller = NodeProcess('balbot_controller.lqr_node', params={'autostart': True})
    observer = Observer()
    kills = {case: [] for case in CASES}
    try:
        for index in range(arguments.kills * len(CASES)):
            case = CASES[index % len(CASES)]
            kills[case].append(kill_once(observer, case == 'reads_state'))
            print(case, kills[case][-1], flush=True)
    finally:
        observer.close()
        controller.stop()
    summary = {case: {'kills': len(rows),
                      'torque_gaps_over_0.5_s': sum(row['torque_gap'] > STALL_GAP for row in rows),
                      'kills_lqr_node_counted_a_publish_stall': sum(row['publish_stalls'] > 0 for row in rows),
                      'longest_torque_gap': max(row['torque_gap'] for row in rows)}
               for case, rows in kills.items()}
    result = {'machine': machine_description(), 'command': ' '.join(sys.argv), 'summary': summary, 'kills': kills}
    arguments.out.parent.mkdir(parents=True, exist_ok=True)
    arguments.out.write_text(json.dumps(result, indent=2) + '\n')
    print(json.dumps(summary, indent=2))


if __name__ == '__main__':
    main()
