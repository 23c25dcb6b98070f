"""The controller's degraded mode: what to send while no fresh state arrives.

Zero torque is not a safe state for a balancing robot: it is a push towards
the ground. So a short gap in the ``state`` stream is bridged, in a bounded
way:

1. for ``hold`` seconds after the last state, the last torque is held;
2. over the next ``ramp`` seconds it is ramped linearly to zero;
3. after that the torque is zero: the chain has been gone longer than the
   robot could balance without it.

Why these bounds: the upright pendulum's unstable pole is λ ≈ 10.3 1/s for
``mr_struggles_v1_1`` (eig of eq. 31's A), a time constant τ = 1/λ ≈ 97 ms
(the tilt doubles in ln 2 · τ ≈ 67 ms). Holding u for hold = 20 ms (0.2 τ,
four 5 ms samples) lets an open-loop error grow by e^0.2 ≈ 1.2×, which the
loop corrects in a sample once states return. The default zero point,
hold + ramp = 50 ms (0.5 τ), is also the Qik's and the twin's command
timeout: past it the robot has drifted far enough that the held torque is no
longer the right one, and a lost controller must not keep driving the wheels.

Plain Python on any monotonic clock [s]: tested without sleeping.
"""

__all__ = ['GapBridge']


class GapBridge:
    """Hold, ramp, then zero the torque across a gap in the state stream.

    :param hold: how long the last torque is held after the last state [s].
    :param ramp: how long it then takes to ramp it to zero [s]; 0 cuts at once.
    """

    def __init__(self, hold, ramp):
        if not hold > 0.0 or not ramp >= 0.0:
            raise ValueError(f'need hold > 0 s and ramp >= 0 s, got hold={hold}, ramp={ramp}')
        self.hold, self.ramp = hold, ramp
        self.last_fed = None  # clock of the last state [s]
        self.last_torque = 0.0

    def feed(self, now, torque):
        """A state arrived at ``now`` [s] and was answered with ``torque`` [N·m]."""
        self.last_fed, self.last_torque = now, torque

    def cut(self):
        """Forget the held torque (disarmed, fallen): the bridge then sends zero."""
        self.last_torque = 0.0

    def age(self, now):
        """Seconds since the last state; infinite before the first."""
        return float('inf') if self.last_fed is None else now - self.last_fed

    def gone(self, now):
        """True once the bridge has run out (or before any state): the torque is zero."""
        return self.age(now) >= self.hold + self.ramp

    def torque(self, now):
        """The torque to send ``now`` [N·m]: held, ramped or zero."""
        age = self.age(now)
        if age <= self.hold:
            return self.last_torque
        if age >= self.hold + self.ramp:
            return 0.0
        return self.last_torque * (1.0 - (age - self.hold) / self.ramp)
