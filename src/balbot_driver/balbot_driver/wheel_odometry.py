"""Wheel angles and rates from cumulative encoder counts, robust to jumps and reconnects.

The encoders sit on the motors, in the body, so the angle they give is the
wheel's rotation relative to the body, ψ = φ − θ (REFERENCE §1 on §3, eq. 6).
With N counts per motor revolution and a gear ratio n (Table 2: 512 and
9.1), a wheel turn is N·n counts and ψ = 2π · counts / (N·n).

Rates are finite differences of successive readings, smoothed by a
first-order low-pass filter: one count per 10 ms is 0.13 rad/s at 4659.2
counts per wheel turn, so raw differences are coarse.

A change faster than ``max_speed`` allows, or one that departs from the
last interval's rate by more than ``max_acceleration`` allows, is a counter
jump (a corrupted reading, or a board that reset and counts from zero
again). The reading is rejected. The acceleration bound is what catches a
plausible-looking wrong line: ROSArduinoBridge lines carry no checksum, and
a line off by a few hundred counts is well within the speed bound (about
1400 counts per 10 ms sample) but not within what the motor can do to a
free wheel in one sample (about 290 counts of second difference at 100 Hz:
docs/robot.md, "On the robot: drivers"). Smaller errors are indistinguishable from
motion. If the next reading continues from the jumped value, the counter
really restarted: the angle carries on from where it was, and so it does
after :meth:`WheelOdometry.mark_discontinuity` (a reconnect).
"""

import math

import numpy as np


class RejectedReadingError(ValueError):
    """A reading that was not used; ``reason`` is a short snake_case key."""

    def __init__(self, reason, detail):
        super().__init__(f'{reason}: {detail}')
        self.reason = reason


class WheelOdometry:
    """Continuous angles [rad] and filtered rates [rad/s] of the two wheels.

    :param counts_per_rev: encoder counts per wheel revolution [-].
    :param signs: (left, right), +1 or -1, so that forward rolling is positive.
    :param max_speed: fastest plausible wheel speed relative to the body [rad/s].
    :param velocity_time_constant: τ of the rate low-pass filter [s]; 0 = raw differences.
    :param max_acceleration: largest plausible change of that speed [rad/s²]; None: unbounded.
    """

    #: counts a reading may differ beyond max_speed, for latching at the edge of a count
    COUNT_SLACK = 2

    def __init__(self, counts_per_rev, signs=(1, 1), max_speed=200.0, velocity_time_constant=0.02,
                 max_acceleration=None):
        if not counts_per_rev > 0.0:
            raise ValueError(f'counts_per_rev must be > 0, got {counts_per_rev}')
        if any(sign not in (1, -1) for sign in signs) or len(signs) != 2:
            raise ValueError(f'signs must be two of +1/-1, got {signs}')
        if not max_speed > 0.0:
            raise ValueError(f'max_speed must be > 0 rad/s, got {max_speed}')
        if max_acceleration is not None and not max_acceleration > 0.0:
            raise ValueError(f'max_acceleration must be > 0 rad/s², got {max_acceleration}')
        if not velocity_time_constant >= 0.0:
            raise ValueError(f'velocity_time_constant must be >= 0 s, got {velocity_time_constant}')
        self.radians_per_count = 2.0 * math.pi / counts_per_rev * np.asarray(signs, dtype=float)
        self.counts_per_rad = counts_per_rev / (2.0 * math.pi)
        self.max_speed = max_speed
        self.max_acceleration = max_acceleration
        self.last_interval = None  # (counts per second, duration [s]) of the last accepted interval
        self.time_constant = velocity_time_constant
        self.offset = np.zeros(2)  # counts added to the board's counts
        self.last_counts = None
        self.last_time = None
        self.velocity = None
        self.candidate = None  # (counts, time) of a jumped reading awaiting confirmation
        self.carried_position = None  # counts to continue from after a discontinuity
        self.counter_restarts = 0

    def update(self, counts, now):
        """Take a reading of (left, right) board counts at time ``now`` [s].

        :returns: (angles [rad], rates [rad/s]) as arrays, or None for the
            first reading after start or a discontinuity (it only sets the
            baseline: a rate needs two readings).
        :raises RejectedReadingError: ``non_increasing_time`` or ``counter_jump``.
        """
        counts = np.asarray(counts, dtype=float)
        if self.last_counts is None:
            self._set_baseline(counts, now)
            return None
        if now <= self.last_time:
            raise RejectedReadingError('non_increasing_time', f'{now} after {self.last_time}')
        if self._plausible(counts - self.last_counts, now - self.last_time, self.last_interval):
            self.candidate = None
            return self._advance(counts, now)
        if self.candidate is not None and self._plausible(counts - self.candidate[0], now - self.candidate[1],
                                                          self.last_interval):
            self._restart_from_candidate()
            return self._advance(counts, now)
        self.candidate = (counts, now)
        detail = f'{counts - self.last_counts} counts in {now - self.last_time:.4f} s'
        raise RejectedReadingError('counter_jump', detail)

    def mark_discontinuity(self):
        """The board may have reset or the wheels moved unseen (reconnect): continue from here."""
        if self.last_counts is not None:
            self.carried_position = self.last_counts + self.offset
        self.last_counts = self.last_time = self.velocity = self.candidate = self.last_interval = None

    def angles(self):
        """Current angles [rad], or None before the first reading."""
        if self.last_counts is None:
            return None
        return (self.last_counts + self.offset) * self.radians_per_count

    def _plausible(self, delta_counts, dt, previous):
        """Within the speed bound and, after an accepted interval, within the acceleration bound.

        Between the midpoints of the previous interval and this one, (dt_prev + dt) / 2 apart, the
        rate may change by max_acceleration times that; each reading may be off by COUNT_SLACK
        counts, so each of the two rates by COUNT_SLACK / its duration.
        """
        if not np.all(np.abs(delta_counts) <= self.max_speed * dt * self.counts_per_rad + self.COUNT_SLACK):
            return False
        if self.max_acceleration is None or previous is None:
            return True
        previous_rate, previous_dt = previous
        allowed = (self.max_acceleration * self.counts_per_rad * dt * (dt + previous_dt) / 2.0
                   + self.COUNT_SLACK * (1.0 + dt / previous_dt))
        return bool(np.all(np.abs(delta_counts - previous_rate * dt) <= allowed))

    def _set_baseline(self, counts, now):
        if self.carried_position is not None:
            self.offset = self.carried_position - counts
            self.carried_position = None
        self.last_counts, self.last_time = counts, now

    def _restart_from_candidate(self):
        candidate_counts, candidate_time = self.candidate
        self.offset = self.offset + self.last_counts - candidate_counts
        self.last_counts, self.last_time = candidate_counts, candidate_time
        self.velocity = None
        self.candidate = None
        self.last_interval = None
        self.counter_restarts += 1

    def _advance(self, counts, now):
        dt = now - self.last_time
        raw_rate = (counts - self.last_counts) * self.radians_per_count / dt
        self.last_interval = ((counts - self.last_counts) / dt, dt)
        if self.velocity is None or self.time_constant == 0.0:
            self.velocity = raw_rate
        else:
            self.velocity = self.velocity + dt / (self.time_constant + dt) * (raw_rate - self.velocity)
        self.last_counts, self.last_time = counts, now
        return self.angles(), self.velocity.copy()
