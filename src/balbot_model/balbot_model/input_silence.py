"""Which inputs of a node have gone silent: the check behind kalman_node's "no imu/data_raw for 0.3 s".

A node that estimates from two streams goes quiet itself when one stops:
no sample, no state, and the controller bridges, then stops. Said only by
the controller ("no state"), the cause stayed hidden. :class:`InputSilence`
names the input instead. Times are the node's steady clock [s]; the node
calls :meth:`check` every ``max_gap / 4``, so a silence is reported at most
a quarter of ``max_gap`` after it exceeds ``max_gap``.

- An input that was heard and then went silent for longer than ``max_gap``
  is *lost*: an ERROR (the loop lost a sensor).
- An input never heard since start-up is *awaited*: a WARN, as while the
  drivers start.
"""

__all__ = ['InputSilence']


class InputSilence:
    """The silence of named inputs against ``max_gap`` [s], from ``started`` [s]."""

    def __init__(self, inputs, max_gap, started):
        self.max_gap = max_gap
        self.started = started
        self.last_heard = dict.fromkeys(inputs)
        self.silent = set()  # inputs reported silent at the last check

    def heard(self, name, now):
        self.last_heard[name] = now

    def check(self, now):
        """Update; returns ``(newly_silent, back)``: the names that went silent and came back since the last check."""
        silent = {name for name, last in self.last_heard.items()
                  if now - (self.started if last is None else last) > self.max_gap}
        newly, back = sorted(silent - self.silent), sorted(self.silent - silent)
        self.silent = silent
        return newly, back

    def lost(self):
        """The inputs heard once and silent now."""
        return sorted(name for name in self.silent if self.last_heard[name] is not None)

    def awaited(self):
        """The inputs never heard since start-up."""
        return sorted(name for name in self.silent if self.last_heard[name] is None)

    def describe(self, name, now):
        """``no imu/data_raw for 0.31 s`` or ``no imu/data_raw since start-up``."""
        last = self.last_heard[name]
        return f'no {name} since start-up' if last is None else f'no {name} for {now - last:.2f} s'
