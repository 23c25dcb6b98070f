"""Helpers for the driver node tests (no tests here): waiting, diagnostics, a steady publisher."""

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy

DIAGNOSTICS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def wait_until(predicate, timeout=15.0, what='condition'):
    """Poll ``predicate`` until it returns something truthy; that value, or AssertionError."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f'{what} not reached within {timeout} s')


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
    """Wait for a status of ``node_name`` for which ``predicate(status)`` holds; returns it."""

    def matching():
        status = latest_status(probe, node_name)
        return status if status is not None and predicate(status) else None

    return wait_until(matching, timeout, what)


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
