"""Counters of rejected inputs and faults, for a node's diagnostics.

Every node keeps one :class:`Health`. It counts what it rejected, by reason,
and holds its current fault, if any. The ROS adapter turns
:meth:`Health.summary` into a ``diagnostic_msgs/DiagnosticStatus``; the
level numbers are DiagnosticStatus's (OK 0, WARN 1, ERROR 2, STALE 3).
"""

from collections import Counter

OK, WARN, ERROR, STALE = 0, 1, 2, 3


class Health:
    """Rejection counts and the current fault of one node or device."""

    def __init__(self):
        self.rejected = Counter()
        self.values = {}
        self.fault = None
        self.fault_level = OK

    def reject(self, reason):
        """Count one rejected input; ``reason`` is a short snake_case key."""
        self.rejected[reason] += 1

    def set_fault(self, message, level=ERROR):
        """Report a standing fault (device absent, stale input, ...)."""
        self.fault, self.fault_level = message, level

    def clear_fault(self):
        self.fault, self.fault_level = None, OK

    def record(self, key, value):
        """A value to report as is (a rate, a latency, a state)."""
        self.values[key] = value

    @property
    def total_rejected(self):
        return sum(self.rejected.values())

    def summary(self):
        """(level, message, [(key, text), ...]) for a DiagnosticStatus."""
        if self.fault is not None:
            level, message = self.fault_level, self.fault
        elif self.rejected:
            level, message = WARN, f'{self.total_rejected} inputs rejected'
        else:
            level, message = OK, 'ok'
        pairs = [(f'rejected_{reason}', str(count)) for reason, count in sorted(self.rejected.items())]
        pairs += [(key, _text(value)) for key, value in sorted(self.values.items())]
        return level, message, pairs


def _text(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def to_diagnostic_status(health, name, hardware_id=''):
    """A ``diagnostic_msgs/DiagnosticStatus`` for ``health``.

    Imported lazily: the message package is the only ROS piece here, and
    everything else in balbot_model runs without ROS.
    """
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    level, message, pairs = health.summary()
    return DiagnosticStatus(
        level=bytes([level]),
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=key, value=value) for key, value in pairs],
    )
