"""lqr_node counts a torque publish that took longer than one control period (the middleware held it).

Runs LqrNode in this process with its publisher replaced by one that advances a
fake monotonic clock by a set time, so no timing goes into the verdict. The
real case is Fast DDS's 1 s interprocess lock timeout (docs/reliability.md).
"""

import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from balbot_model import interface


class FakeMonotonic:
    def __init__(self):
        self.seconds = 100.0

    def __call__(self):
        return self.seconds


@pytest.fixture
def lqr(monkeypatch):
    """An armed LqrNode whose publish takes ``node.publish_takes`` [s] on a fake clock; returns (node, sent)."""
    import rclpy

    if not rclpy.ok():
        rclpy.init()
    from balbot_controller import lqr_node
    from balbot_node import timed_publish

    clock = FakeMonotonic()
    monkeypatch.setattr(timed_publish.time, 'monotonic', clock)
    node, sent = lqr_node.LqrNode(), []
    node.controller.arm()  # autostart is off by default
    node.publish_takes = 0.0

    def publish(data):
        clock.seconds += node.publish_takes
        sent.append(deserialize_message(data, JointState))

    node.torque_pub.publish = publish
    yield node, sent
    node.destroy_node()


def state_message(theta):
    return JointState(name=['wheel', 'pitch'], position=[0.0, theta], velocity=[0.0, 0.0])


def recorded(node):
    node.refresh_diagnostics()
    return node.health.values


def test_a_publish_longer_than_a_period_is_counted_with_its_length(lqr):
    node, sent = lqr
    node.on_state(state_message(0.05))
    node.publish_takes = 1.0  # Fast DDS waiting out a dead process's lock
    node.on_state(state_message(0.05))
    node.publish_takes = 0.5 * node.period
    node.on_state(state_message(0.05))
    assert len(sent) == 3 and sent[1].effort[0] != 0.0  # the stalled torque still went out
    values = recorded(node)
    assert values[interface.KEY_PUBLISH_STALLS] == 1
    assert values[interface.KEY_LONGEST_PUBLISH] == pytest.approx(1.0)


def test_publishes_within_a_period_are_not_stalls(lqr):
    node, sent = lqr
    node.publish_takes = 0.9 * node.period
    for _ in range(5):
        node.on_state(state_message(0.01))
    node.publish_zero()
    values = recorded(node)
    assert len(sent) == 6
    assert values[interface.KEY_PUBLISH_STALLS] == 0
    assert values[interface.KEY_LONGEST_PUBLISH] == 0.0
