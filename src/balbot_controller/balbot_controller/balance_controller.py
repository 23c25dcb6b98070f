"""The balance control law: u = −Kx with saturation, arming and a fall latch.

Plain Python; :mod:`balbot_controller.lqr_node` is its ROS adapter. K comes
from :func:`balbot_controller.lqr_design.design_lqr` (python-control sign,
u = −Kx). The output is τ0, the total wheel torque of eq. 22-23 [N·m].

Another law can take −Kx's place (``law``: mpc_node's
:class:`balbot_controller.mpc.MpcLaw`); arming, the fall latch and the
saturation stay the same.
"""

import math
from dataclasses import dataclass

import numpy as np

from balbot_model.dynamics import THETA

DEFAULT_FALL_ANGLE = math.radians(45.0)  # SaltyBot's cut-off; teeterbot uses 60°, Balboa 70°


@dataclass(frozen=True)
class ControlOutput:
    """:param torque: τ0 to apply [N·m]. :param saturated: clipped at max_torque.
    :param reason: why the torque is zero when it is forced to be, else ''."""

    torque: float
    saturated: bool
    reason: str


class BalanceController:
    """Arming, fall detection and the saturated LQR law.

    :param gain: K, shape (4,), for u = −Kx.
    :param max_torque: |τ0| limit [N·m].
    :param fall_angle: |θ| beyond which the robot has fallen [rad]; the
        controller disarms and stays disarmed until :meth:`arm`.
    :param law: instead of −Kx, an object with ``torque(state, stamp)`` → τ0
        [N·m] and ``reset()`` (called on arming: the motors start from rest);
        ``gain`` is then what diagnostics show of it.
    """

    def __init__(self, gain, max_torque, fall_angle=DEFAULT_FALL_ANGLE, law=None):
        self.set_law(gain, law)
        self.max_torque = max_torque
        self.fall_angle = fall_angle
        self.armed = False
        self.fallen = False

    def set_gain(self, gain):
        """−Kx with this K from now on."""
        self.set_law(gain, None)

    def set_law(self, gain, law):
        """``law`` (None: −Kx) from now on; ``gain`` is K, shape (4,), or what diagnostics show of the law."""
        gain = np.asarray(gain, dtype=float).reshape(-1 if law is not None else 4)
        if not np.all(np.isfinite(gain)):
            raise ValueError(f'gain must be finite, got {gain}')
        self.gain, self.law = gain, law

    def arm(self):
        """Enable control; this also clears a fall latch."""
        self.armed = True
        self.fallen = False
        if self.law is not None:
            self.law.reset()

    def disarm(self):
        self.armed = False

    def detect_fall(self, state):
        return abs(state[THETA]) > self.fall_angle

    def compute(self, state, added=0.0, stamp=None):
        """τ0 for state x = [φ, θ, φ̇, θ̇] (sampled at ``stamp`` [s]): −Kx + ``added`` (an excitation [N·m]),
        saturated."""
        state = np.asarray(state, dtype=float)
        if not np.all(np.isfinite(state)):
            return ControlOutput(0.0, False, 'state_not_finite')
        if self.detect_fall(state):
            self.fallen = True
            self.armed = False
        if self.fallen:
            return ControlOutput(0.0, False, 'fallen')
        if not self.armed:
            return ControlOutput(0.0, False, 'disarmed')
        law = -float(self.gain @ state) if self.law is None else self.law.torque(state, stamp)
        wanted = law + added
        torque = min(max(wanted, -self.max_torque), self.max_torque)
        return ControlOutput(torque, torque != wanted, '')
