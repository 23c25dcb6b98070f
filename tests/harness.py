"""Start balbot nodes as separate OS processes and observe them over DDS.

Tests use :class:`~balbot_sim.processes.NodeProcess` to run a node exactly as
a user would without ros2cli (``python -m <pkg>.<module> --ros-args ...``)
and :class:`Probe`, an rclpy node in the test process, to publish, subscribe
and call services.
"""

import os
import threading
import time
from pathlib import Path

from balbot_sim.processes import NodeProcess  # noqa: F401  (re-exported for tests)

ROOT = Path(__file__).resolve().parents[1]
ROBOT_PARAMS = ROOT / 'config' / 'balbot.yaml'


class Probe:
    """A test-side rclpy node spun in a background thread."""

    def __init__(self, name='test_probe'):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(f'{name}_{os.getpid()}')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.messages = {}
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self._running and self.rclpy.ok():
            self.executor.spin_once(timeout_sec=0.05)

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
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            messages = self.received(topic)
            if len(messages) >= count:
                return messages
            time.sleep(0.02)
        raise TimeoutError(f'{len(self.received(topic))}/{count} messages on {topic} within {timeout} s')

    def call(self, service_type, name, request, timeout=20.0):
        client = self.node.create_client(service_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {name} not available')
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        if not future.done():
            raise TimeoutError(f'service {name} did not answer')
        return future.result()

    def close(self):
        self._running = False
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
