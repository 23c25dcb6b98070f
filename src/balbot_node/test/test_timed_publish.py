"""balbot_node.timed_publish: a publish held longer than a period is counted, logged and still sent."""

import pytest

from balbot_model import interface
from balbot_model.health import Health
from balbot_node import timed_publish


class FakePublisher:
    topic_name = '/state'

    def __init__(self, clock):
        self.clock, self.sent, self.takes = clock, [], 0.0

    def publish(self, message):
        self.clock[0] += self.takes
        self.sent.append(message)


class Logger:
    def __init__(self):
        self.warnings = []

    def warning(self, text):
        self.warnings.append(text)


def test_only_a_publish_longer_than_a_period_counts_and_each_is_logged(monkeypatch):
    clock = [100.0]
    monkeypatch.setattr(timed_publish.time, 'monotonic', lambda: clock[0])
    publisher, logger = FakePublisher(clock), Logger()
    timed = timed_publish.TimedPublisher(publisher, 0.005, logger)
    for takes in (0.004, 0.333, 0.0049, 0.02):
        publisher.takes = takes
        timed.publish(b'x')
    health = Health()
    timed.record(health)
    assert len(publisher.sent) == 4  # a stalled message still went out
    assert health.values[interface.KEY_PUBLISH_STALLS] == 2
    assert health.values[interface.KEY_LONGEST_PUBLISH] == pytest.approx(0.333)
    assert logger.warnings == ['publishing /state took 0.333 s: the middleware held the loop',
                               'publishing /state took 0.020 s: the middleware held the loop']
