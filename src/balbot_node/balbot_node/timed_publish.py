"""A loop node's publish, timed: one that the middleware held longer than a control period is counted and logged.

Fast DDS can hold a writer inside its publish: 333 ms when a new reader's shared-memory port is opened, up
to 1 s when a process died inside a shared-memory write (docs/reliability.md). Meanwhile the loop stands
still, so lqr_node (``wheel_torque``) and kalman_node (``state``) each count theirs in diagnostics
(:data:`~balbot_model.interface.KEY_PUBLISH_STALLS`, :data:`~balbot_model.interface.KEY_LONGEST_PUBLISH`) and
log each one.
"""

import time

from balbot_model import interface

__all__ = ['TimedPublisher']


class TimedPublisher:
    """``publisher.publish``, timed against ``period``.

    :param publisher: an rclpy publisher (of a message or of its serialized bytes).
    :param period: the control period [s]: a publish longer than this held the loop.
    :param logger: the node's logger (one WARN per stall).
    """

    def __init__(self, publisher, period, logger):
        self.publisher, self.period, self.logger = publisher, period, logger
        self.stalls = 0
        self.longest = 0.0  # of the stalled publishes [s]

    def publish(self, message):
        started = time.monotonic()
        self.publisher.publish(message)
        took = time.monotonic() - started
        if took > self.period:
            self.stalls += 1
            self.longest = max(self.longest, took)
            self.logger.warning(f'publishing {self.publisher.topic_name} took {took:.3f} s: the middleware held '
                                'the loop')

    def record(self, health):
        """The counts into a :class:`~balbot_model.health.Health`."""
        health.record(interface.KEY_PUBLISH_STALLS, self.stalls)
        health.record(interface.KEY_LONGEST_PUBLISH, self.longest)
