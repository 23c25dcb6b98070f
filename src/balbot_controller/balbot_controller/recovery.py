"""Recovery from a tilt under the motors' limits: criterion, recovery angle and map (§6.3, §7).

The closed loop runs on the batch simulator of :mod:`balbot_model.batch_sim`:
nonlinear model, u = −Kx sampled and held at the control rate on the true
state, the drive's cap and lag, and two geared A-Max 16 motors clipped by
battery voltage and back-EMF.

*Recovers*, precisely: starting from x(0) = [0, θ0, 0, θ̇0] the robot has not
fallen (|θ| < 90°), and over the final ``dwell`` seconds of the ``horizon``
(defaults: the last 1 s of 5 s) every control sample has |θ| ≤ 1° **and** the
drive delivers the commanded torque (neither cap nor motor clip active). The
second half rules out the bang-bang limit cycle: a loop that keeps its torque
pinned at the limits may hover near upright, but it is not regulating and is
counted as *unsettled*, with its residual amplitude reported.

*Recovery angle*: for tilts θ̇0 = 0, the largest tested θ0 such that every
tested tilt at or below it recovers, with the next tested tilt above it
failing; the gap is at most ``tolerance``. It is found by bisection
generalised to several points per round (multisection), vectorised over
controllers and supply voltages. The loop is odd-symmetric (x → −x), so only
positive tilts are searched.
"""

import math
from dataclasses import dataclass

import numpy as np

from balbot_model.batch_sim import BatchSimulator
from balbot_model.dynamics import THETA, THETA_DOT

RECOVERED, UNSETTLED, FELL = 0, 1, 2
OUTCOME_NAMES = ('recovered', 'unsettled', 'fell')
DEFAULT_MAX_TILT = math.radians(45.0)
DEFAULT_TOLERANCE = math.radians(0.05)


@dataclass(frozen=True)
class RecoveryCriterion:
    """What counts as recovered (module docstring).

    :param band: |θ| that counts as upright [rad] (1°).
    :param horizon: simulated time [s].
    :param dwell: final stretch of the horizon that must be upright and unsaturated [s].
    """

    band: float = math.radians(1.0)
    horizon: float = 5.0
    dwell: float = 1.0

    def __post_init__(self):
        if not 0.0 < self.dwell < self.horizon:
            raise ValueError(f'need 0 < dwell < horizon, got dwell={self.dwell} s, horizon={self.horizon} s')
        if not 0.0 < self.band < math.pi / 2:
            raise ValueError(f'band must be in (0, pi/2) rad, got {self.band}')

    def judge(self, result):
        """(outcome codes, residual amplitude max|θ| over the dwell [rad]) per robot."""
        final = result.times >= result.times[-1] - self.dwell - 1e-12
        tilt = np.abs(result.tilts[final])
        amplitude = tilt.max(axis=0)
        upright = amplitude <= self.band
        regulating = ~result.saturated[final[1:]].any(axis=0)
        codes = np.full(tilt.shape[1], UNSETTLED)
        codes[upright & regulating] = RECOVERED
        codes[result.fallen] = FELL
        return codes, amplitude


@dataclass(frozen=True)
class RecoveryAngles:
    """Result of :func:`recovery_angles`, one entry per controller [rad].

    :param angle: largest tested tilt with every tested tilt up to it recovering.
    :param first_failure: the tested tilt just above it that did not recover
        (``max_tilt`` itself recovered if this is NaN).
    """

    angle: np.ndarray
    first_failure: np.ndarray


def tilt_starts(tilts, rates=None):
    """Initial states [0, θ0, 0, θ̇0], shape (N, 4)."""
    tilts = np.asarray(tilts, dtype=float).ravel()
    starts = np.zeros((tilts.size, 4))
    starts[:, THETA] = tilts
    if rates is not None:
        starts[:, THETA_DOT] = np.asarray(rates, dtype=float).ravel()
    return starts


def recovers(simulator, gains, tilts, criterion, battery_voltage=None):
    """Outcome codes for start tilts ``tilts`` (θ̇0 = 0), one simulation each."""
    result = simulator.run(tilt_starts(tilts), gains, criterion.horizon, battery_voltage)
    return criterion.judge(result)[0]


def recovery_angles(
    simulator,
    gains,
    criterion,
    battery_voltage=None,
    max_tilt=DEFAULT_MAX_TILT,
    tolerance=DEFAULT_TOLERANCE,
    points_per_round=7,
    accept=RECOVERED,
):
    """Recovery angle of each controller (module docstring), by vectorised multisection.

    Round 1 tests ``points_per_round`` tilts evenly up to ``max_tilt``; each
    later round tests as many evenly inside the bracket [last recovered, first
    failed], until it is narrower than ``tolerance``. With one point per round
    this is plain bisection.

    :param gains: K for u = −Kx, shape (C, 4) or (4,); or one policy (:meth:`BatchSimulator.run`).
    :param battery_voltage: supply [V], scalar or shape (C,).
    :param max_tilt: largest tilt tried [rad].
    :param tolerance: bracket width at which to stop [rad].
    :param points_per_round: tilts per controller per round [-].
    :param accept: worst outcome that still counts; ``UNSETTLED`` gives the
        largest tilt from which the robot does not fall.
    """
    policy = gains if callable(gains) else None  # one controller that is not a gain (BatchSimulator.run)
    gains = np.zeros((1, 4)) if policy else np.atleast_2d(np.asarray(gains, dtype=float))
    count = gains.shape[0]
    voltage = None if battery_voltage is None else np.broadcast_to(np.asarray(battery_voltage, float), (count,))
    low = np.zeros(count)
    high = np.full(count, max_tilt)
    high_tested = np.zeros(count, dtype=bool)
    fractions = np.arange(1, points_per_round + 1) / points_per_round
    while True:
        tilts = low[:, None] + (high - low)[:, None] * fractions[None, :]
        per_robot = np.repeat(np.arange(count), points_per_round)
        codes = recovers(
            simulator,
            policy or gains[per_robot],
            tilts.ravel(),
            criterion,
            None if voltage is None else voltage[per_robot],
        ).reshape(count, points_per_round)
        failed = codes > accept
        any_failed = failed.any(axis=1)
        first = np.where(any_failed, failed.argmax(axis=1), points_per_round)
        rows = np.arange(count)
        padded = np.concatenate([low[:, None], tilts], axis=1)
        new_low = padded[rows, first]
        new_high = np.where(any_failed, tilts[rows, np.minimum(first, points_per_round - 1)], high)
        high_tested |= any_failed
        low, high = new_low, new_high
        if np.all(high - low <= tolerance):
            break
        fractions = np.arange(1, points_per_round + 1) / (points_per_round + 1)
    return RecoveryAngles(angle=low, first_failure=np.where(high_tested, high, np.nan))


def recovery_map(simulator, gain, tilts, rates, criterion, battery_voltage=None):
    """Outcome codes and residual amplitude over a tilt × tilt-rate grid, shape (rates, tilts)."""
    tilt_grid, rate_grid = np.meshgrid(tilts, rates)
    result = simulator.run(tilt_starts(tilt_grid, rate_grid), gain, criterion.horizon, battery_voltage)
    codes, amplitude = criterion.judge(result)
    return codes.reshape(tilt_grid.shape), amplitude.reshape(tilt_grid.shape)


@dataclass
class Setting:
    """One simulator configuration and the search resolution used with it."""

    robot: object
    criterion: RecoveryCriterion
    control_period: float
    delay_samples: int = 0
    motor_limits: bool = True
    actuator_lag: bool = True
    physics_step: float = 1e-3
    max_tilt: float = DEFAULT_MAX_TILT
    tolerance: float = DEFAULT_TOLERANCE
    points_per_round: int = 7

    def simulator(self, control_period=None, delay_samples=None):
        """A :class:`BatchSimulator` for this setting, optionally at another rate or delay."""
        return BatchSimulator(
            self.robot,
            control_period=control_period or self.control_period,
            physics_step=self.physics_step,
            delay_samples=self.delay_samples if delay_samples is None else delay_samples,
            motor_limits=self.motor_limits,
            actuator_lag=self.actuator_lag,
        )

    def angles(self, simulator, gains, battery_voltage=None):
        """Recovery angles [rad] of ``gains`` at this setting's search resolution."""
        return recovery_angles(
            simulator, gains, self.criterion, battery_voltage, self.max_tilt, self.tolerance, self.points_per_round
        ).angle

    @property
    def lag(self):
        """Actuator lag in effect [s]."""
        return self.robot.drive.actuator_time_constant if self.actuator_lag else 0.0
