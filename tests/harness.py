"""Start balbot nodes as separate OS processes and observe them over DDS.

Tests use :class:`~balbot_sim.processes.NodeProcess` to run a node exactly as
a user would without ros2cli (``python -m <pkg>.<module> --ros-args ...``)
and :class:`Probe`, a :class:`~balbot_node.client.GraphClient` that also
collects what it subscribes to. Waits are :func:`~balbot_node.client.wait_until`
on a condition; a timeout names what was missing.
"""

import threading
import time
from pathlib import Path

from balbot_node.client import GraphClient, wait_until  # noqa: F401  (wait_until re-exported for tests)
from balbot_sim.processes import NodeProcess  # noqa: F401  (re-exported for tests)

ROOT = Path(__file__).resolve().parents[1]
ROBOT_PARAMS = ROOT / 'config' / 'balbot.yaml'


class Probe(GraphClient):
    """The test's node: publishes, subscribes and calls services, spun in a background thread."""

    def __init__(self, name='test_probe'):
        super().__init__(name)
        self.lock = threading.Lock()
        self.messages = {}

    def subscribe(self, topic, message_type, qos=None):
        """Collect ``(receive_time, message)`` for ``topic`` in :attr:`messages`.

        The default is best effort, as the nodes publish, but with a deep queue: a stall of the test
        process (this shared VM pauses for 100-300 ms at times) must not drop what a node did publish.
        """
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        deep_best_effort = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.messages[topic] = []

        def collect(message):
            with self.lock:
                self.messages[topic].append((time.monotonic(), message))

        self.node.create_subscription(message_type, topic, collect, qos or deep_best_effort)

    def received(self, topic):
        with self.lock:
            return list(self.messages[topic])

    def clear(self, topic):
        with self.lock:
            self.messages[topic].clear()

    def wait_for(self, topic, count=1, timeout=20.0):
        """Wait until ``count`` messages arrived on ``topic``; returns them."""
        wait_until(lambda: len(self.received(topic)) >= count, timeout,
                   lambda: f'{len(self.received(topic))}/{count} messages on {topic}')
        return self.received(topic)
