"""Grey-box identification of the robot's physical parameters from a balancing run (issue 26).

Plain Python on numpy arrays (no rclpy, no bags; :mod:`balbot_analysis.identify` reads the bags).
The nonlinear equations of motion of :mod:`balbot_model.dynamics` (eq. 21, with eq. 22-24's
generalized forces) are simulated against the recorded input and compared with the recorded state;
:func:`scipy.optimize.least_squares` adjusts the parameters until they agree.

Two kinds of recording
----------------------
``'torque'``: the twin (sim_node). The input is each wheel's commanded torque (``wheel_torque``);
the wheels get it through a first-order lag of ``drive.actuator_time_constant`` T, then the per-motor
clip to what ±battery voltage drives against back-EMF and to ``drive.torque_limit``/count, as
:class:`balbot_sim.twin.Twin` applies it. Total torque τ0 = Σ_wheels clip(lag_T(τ_w)).

``'voltage'``: the robot and the emulated robot. The input is each wheel's terminal voltage
(``motor_voltage``, what qik_node wrote). It reaches the motor through the lag T (the emulated
robot's model, :class:`balbot_sim.twin.MotorDrivenTwin`), and the motor is quasi-static
(:mod:`balbot_model.motor`, L_a/R_a = 37 µs)::

    τ_w = k_V1 · (lag_T(V_w) − k_e · (φ̇ − θ̇)),   k_V1 = η·N·k_t/R_a,   k_e = N/k_n

so τ0 = k_V · mean_w(lag_T(V_w)) − k_V·k_e·(φ̇ − θ̇) with k_V = count·k_V1 (``torque_per_volt``).

What is fitted, and why nothing else
------------------------------------
The body mass m and the wheel radius R are measured (a scale, a ruler) and fix the scale of the
equations: with them free, M(θ), g(θ) and the torque gain could all be scaled together. The wheels'
mass and inertia and the geared rotor inertia are the prior's (small, and from datasheets).

Both kinds: ``com_height`` L, ``body_inertia`` I (the inertia that enters eq. 12 with mL², about
the centre of mass for the sets' ``inertia_convention: com``), ``rolling_damping`` β_r and
``actuator_time_constant`` T. L and I are separable because m and R are known: L sets the coupling
mRL cos θ and the gravity term mgL sin θ, I + mL² the body's diagonal term.

Torque-driven: also ``bearing_damping`` β_m. The motor constants play no part except through the
battery clip, which a balancing run seldom reaches: they are not fitted.

Voltage-driven: ``torque_per_volt`` k_V and ``relative_damping`` c = k_V·k_e + β_m. With voltage
input and no current measured, back-EMF and bearing damping act on the same φ̇ − θ̇ (eq. 22-23's
hinge term) and are one term: a bag cannot tell them apart (a coast-down with the bridge open would;
it is not part of this). Likewise η, k_t and R_a appear only as η·k_t/R_a. These separations are
refused (:attr:`Fit.refused`), and a parameter set written from the fit carries it in terms that
leave the dynamics identical (:func:`balbot_analysis.parameter_file.identified_document`).

A nuisance parameter is fitted too, and not written: ``pitch_offset``, a constant between the
estimated and the true pitch (IMU mounting, a centre of mass off the body's axis). The gravity term
sees the true pitch, and 0.5° of offset is 3 mN·m of gravity torque, a fifth of lqr_node's default
excitation: left out, it would bias L.

Coordinates and bounds: each physical parameter is fitted as log(p / p_ref), p_ref the prior (a
default scale where the prior is 0), which makes them all of order one, keeps them positive, and
gives relative confidence intervals; the bounds are physical (a factor of 5 on L, 50 on I, 10 on k_V,
1000 on the dampings, 0.1-100 ms on T). The pitch offset is linear, in degrees.

Method: prediction error over short windows, initial states fitted
------------------------------------------------------------------
The body is open-loop unstable (time constant ~0.1 s), so the run is cut into windows of ~0.25 s
(:attr:`FitOptions.window`), each simulated from its own initial state with the recorded input and
compared with the recorded outputs. Each state-sample interval is integrated in ``ceil(interval /
substep)`` RK4 sub-steps (:func:`balbot_model.dynamics.rk4_components`, 1 ms at 200 Hz: the twin's
physics step), the input held between its samples (zero-order hold at its application time) and
the lag run over the whole recorded input first, so each window starts with the lag state the
history gives it. All windows (and all finite-difference perturbations of the Jacobian) are one
batch: the dynamics broadcast.

The compared outputs are θ̇ at the state's samples and ψ = φ − θ, the wheels' angle relative to
the body that the encoders measure, each scaled by its noise level (:data:`FIT_CHANNELS`; θ can be
added back, :attr:`FitOptions.fit_channels`). Not θ by default: kalman_node blends the accelerometer's
tilt into it, and the accelerometer reads the wheel's acceleration R·φ̈ too, which the model does not
simulate. On the twin's bag (sim/state as the truth) the estimator's θ was 9 % short of the true θ
and off by 3.7 mrad RMS, and fitting it took L +4.5 %, β_m +92 %, β_r to its bound; with θ̇ and ψ only
every parameter came within 7 %. The pitch offset then has nothing to act on and is not fitted.

IMU lag (:attr:`FitOptions.imu_lag`): the MPU-6050's DLPF (on the robot, and as a first-order lag of
the datasheet delay on the emulated robot, :mod:`balbot_sim.imu_chip`) delays the gyro, and
kalman_node's θ̇ (the gyro less its bias) and θ (integrating it) with it. The model's θ and θ̇ go
through a first-order lag of that time constant, updated at every sub-step as the emulated chip is
at every physics step, started at the window's initial θ and θ̇ (exact for a lagged gyro, up to a
transient of the lag's length from that start); ψ is not lagged. Left out on the emulated robot's
bag (4.8 ms) it took L +31 % and T +38 %. :data:`balbot_model.dlpf.GYRO_DELAYS` is the datasheet's
table. Not φ̇: kalman_node
low-passes the differenced encoder rate (``wheel_rate_time_constant``, 20 ms), so the recorded φ̇
lags the true one; ψ is the encoder reading itself. ψ is compared at the encoders' own samples
(:attr:`Recording.wheel_time`, from ``joint_states``), the model's ψ interpolated between its
sub-steps, because the state's φ − θ is the last encoder sample the estimator had when the IMU's
came, not the wheel at the state's stamp: with the robot's encoders at 100 Hz it is 0-5 ms old,
and on test_identify's runs (seed 1) fitting that stale ψ took I −38 %, T +44 % (torque-driven)
and k_V −21 %, c −29 % (voltage-driven), where ψ at the encoders' stamps came within 1 %. Without
``joint_states`` the state's ψ is used, which is right only where the encoders are read with the
IMU (the twin).

Each window's initial state [φ, θ, φ̇, θ̇] is fitted too (multiple shooting without continuity
constraints), because the measured ones bias the fit: a 0.1° error in θ₀ grows ninefold within a
window of the unstable body (its pole at +8.9 1/s), and the estimator's low-passed φ̇₀ lags the true
one. Measured on test_identify's synthetic 20 s runs (seed 1), starting each window at the measured
state drove L to its lower bound (−83 %) in both kinds, T to −47 % (torque-driven) and k_V, c to
+340 %, +600 % (voltage-driven): the fit shrinks the unstable mode to hide the initial states'
errors. With the initial states fitted every parameter came within 1 % of the truth.

The initial states are profiled out (variable projection, :meth:`_Problem.evaluate`):
``least_squares`` sees only the global parameters, and each of its evaluations takes a
Gauss-Newton step on every window's initial state (a 4-column least-squares problem per window; the
response is nearly linear in it) and returns the residuals and the Jacobian with those four
directions projected out. One batch of simulations per evaluation gives all of it (the base point,
each global parameter stepped, each initial-state component stepped in all windows at once). The
plain alternative, ``least_squares`` over all parameters with the block-arrow ``jac_sparsity``, was
tried first: its inexact (lsmr) trust-region steps took 200-400 evaluations, minutes, where the
profiled problem takes about 15 (2-4 s for 20 s at 200 Hz on this machine).

Noise levels: a first fit weights each channel by a robust estimate of its sample-to-sample noise;
the second, started from the first, by each channel's residual RMS of the first.

Confidence intervals (95 %): the residuals within a window are correlated (a wrong initial state
or a model error shifts a whole window), so the covariance is the cluster-robust sandwich with
each window one cluster: (J̃ᵀJ̃)⁻¹ (Σ_g J̃_gᵀ r_g r_gᵀ J̃_g) (J̃ᵀJ̃)⁻¹ · G/(G − 1), J̃ the Jacobian of
the global parameters with each window's initial-state directions projected out (the Schur
complement), and the interval ±t(0.975, G − 1) standard errors in the fitted coordinate.

Windows left out. A window is not used where its data cannot be trusted, and the fit says how many:

- a gap in the state (:attr:`FitOptions.max_gap` median periods), a non-finite input;
- a stall of the encoders' (``joint_states``) or the input's stream longer than ``max_gap`` of its
  median period, over the window or the window's length before it (the lag's history). A driver
  that stalled stamps what it then sends late, and the loop runs on stale data meanwhile;
- after a fit, a window whose residual RMS (in noise units) is more than
  :attr:`FitOptions.outlier_ratio` times the median window's: something acted that no topic holds (a
  hand, a bump, the emulated robot's physics running late behind its host). The fit is repeated
  without such windows, until there are none (:data:`_OUTLIER_ROUNDS`), and :attr:`Fit.outliers`
  lists them. A least-squares fit gives a window it cannot follow the most say of all: in one
  excited run of the nominal emulated robot in four (2026-12-20), a host stall silenced the
  encoders for 97 ms, the robot swung to 7° and its drive saturated; 5 windows of 97 carried 88 %
  of the cost at the true parameters and pulled the fit to L +43 %, I −59 %, k_V −48 %. With 20
  windows left out for the stall and 4 as outliers every parameter came within 4.1 %.

The used span: while the experiment's excitation runs (the first to the last non-zero
``excitation`` sample) and the robot is upright: a fall (|θ| beyond :attr:`FitOptions.fall_angle`)
ends it :attr:`FitOptions.fall_margin` before. Less than :attr:`FitOptions.min_duration` of it in all
is refused (:class:`NotIdentifiableError`).
"""

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize
import scipy.stats
from scipy.signal import lfilter

from balbot_model.dlpf import GYRO_DELAYS
from balbot_model.dynamics import PHI, PHI_DOT, THETA, THETA_DOT, WheeledPendulum, rk4_components
from balbot_model.motor import GearedMotor

__all__ = [
    'KINDS',
    'CHANNELS',
    'FIT_CHANNELS',
    'IdentificationError',
    'NotIdentifiableError',
    'Recording',
    'FitOptions',
    'ParameterSpec',
    'FittedValue',
    'PITCH_OFFSET',
    'WindowPrediction',
    'Fit',
    'parameter_specs',
    'refused_separations',
    'usable_span',
    'identify',
    'FITTABLE_CHANNELS',
    'imu_lag_for_dlpf',
]

KINDS = ('torque', 'voltage')
#: Output channels: ψ = φ − θ [rad] (the encoders' wheel angle relative to the body), θ [rad], θ̇ and φ̇ [rad/s].
CHANNELS = ('psi', 'theta', 'theta_dot', 'phi_dot')
#: The channels the fit compares by default: ψ (the encoders) and θ̇ (the gyro less its bias). Not φ̇: the
#: estimator low-passes it; not θ: the estimator blends the accelerometer into it, which reads the wheel's
#: acceleration too (see the module docstring). :attr:`FitOptions.fit_channels` can add θ back.
FIT_CHANNELS = ('psi', 'theta_dot')
#: The channels :attr:`FitOptions.fit_channels` may name (ψ always comes first and is always compared).
FITTABLE_CHANNELS = ('psi', 'theta', 'theta_dot')
_CHANNEL_FLOOR = {'theta': 1e-5, 'theta_dot': 1e-4, 'phi_dot': 1e-3}  # least noise levels [SI] (ψ: the prior's count)
_X0_RATE_SCALE = 0.05  # scale of the fitted initial φ̇ [rad/s], about the encoders' rate noise at 200 Hz
_PITCH_OFFSET_SCALE = math.radians(1.0)  # the offset is fitted in degrees
_PITCH_OFFSET_BOUND = 0.2  # ± [rad]
_GLOBAL_STEP = 1e-6  # finite-difference step in the log coordinates (relative 1e-6)
_STATE_STEP = 1e-3  # ... and in the initial states' (a thousandth of a noise level)
# An initial-state step beyond this many noise levels is repeated from its end (only the first
# evaluation, from the measured states, takes such steps; smaller ones are first-order exact).
_REPEAT_STEP = 10.0
_FIRST_TOLERANCE = 1e-4  # of the first fit, which the second (reweighted) one refines
_TOLERANCE = 1e-8
_LARGEST_EXPONENT = 700.0  # of a reported value's exp(): below float's overflow at 709.8
_OUTLIER_ROUNDS = 4  # fits at most: the first, and up to three with the windows found left out


#: MPU-6050 DLPF_CFG 0-6 → the gyro's delay [s] (register map RM-MPU-6000A rev. 4.2, register 26 CONFIG).


def imu_lag_for_dlpf(dlpf):
    """The measured pitch's lag [s] behind the true one for imu_node's ``dlpf`` (DLPF_CFG 0-6): the gyro's delay.

    kalman_node's pitch integrates the gyro (the robot file trusts it: R x100) and its pitch rate is the
    gyro less its bias, so both lag as the gyro does.
    """
    if isinstance(dlpf, bool) or not isinstance(dlpf, int) or not 0 <= dlpf < len(GYRO_DELAYS):
        raise IdentificationError(f'dlpf must be an integer 0-{len(GYRO_DELAYS) - 1}, got {dlpf!r}')
    return GYRO_DELAYS[dlpf]


class IdentificationError(ValueError):
    """Input the identification cannot work with; the message says why."""


class NotIdentifiableError(IdentificationError):
    """The recordings cannot identify the parameters (no excitation, too short, fallen); the message says why."""


@dataclass
class Recording:
    """One run as arrays, SI, on one clock.

    :param name: what messages call it (the bag's path).
    :param kind: ``'torque'`` or ``'voltage'`` (the module docstring).
    :param state_time: (n,) stamps of the state samples [s].
    :param state: (n, 4) measured [φ, θ, φ̇, θ̇] [rad, rad, rad/s, rad/s].
    :param input_time: (m,) when each input sample took effect [s].
    :param input: (m, wheels) per-wheel torque [N·m] or terminal voltage [V]; a non-finite
        value (an open bridge) makes the windows near it unusable.
    :param excitation_time: (k,) stamps of the excitation samples [s].
    :param excitation: (k, wheels) the excitation added to each wheel [N·m].
    :param wheel_time: :param wheel_angle: the encoders' own samples where recorded (``joint_states``):
        (q,) stamps [s] and ψ, the wheels' mean angle relative to the body [rad]. ψ is then compared
        at them; else at the state's samples (see the module docstring for why that is worse).
    :param input_acts_in_step: an input sample acts from the start of the sub-step its time falls in,
        not from the first sub-step starting at or after it: the twin integrates lazily and, on a
        command, catches up to the last physics step before it and applies it from there, so a command
        arriving during a step acts over that whole step (:meth:`balbot_sim.sim_node.SimNode.on_wheel_torque`).
    """

    name: str
    kind: str
    state_time: np.ndarray
    state: np.ndarray
    input_time: np.ndarray
    input: np.ndarray
    excitation_time: np.ndarray
    excitation: np.ndarray
    wheel_time: np.ndarray = None
    wheel_angle: np.ndarray = None
    input_acts_in_step: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise IdentificationError(f'{self.name}: kind must be one of {KINDS}, got {self.kind!r}')
        self.state_time = np.asarray(self.state_time, dtype=float).reshape(-1)
        self.state = np.asarray(self.state, dtype=float).reshape(-1, 4)
        self.input_time = np.asarray(self.input_time, dtype=float).reshape(-1)
        self.input = _per_wheel(self.input, len(self.input_time))
        self.excitation_time = np.asarray(self.excitation_time, dtype=float).reshape(-1)
        self.excitation = _per_wheel(self.excitation, len(self.excitation_time))
        if len(self.state_time) != len(self.state):
            raise IdentificationError(f'{self.name}: {len(self.state_time)} state stamps for {len(self.state)} states')
        # Stamp order, one sample per stamp (the last of duplicates), finite states only.
        self.state_time, self.state = _ordered(self.state_time, self.state, np.all(np.isfinite(self.state), axis=1))
        self.input_time, self.input = _ordered(self.input_time, self.input, np.isfinite(self.input_time))
        self.excitation_time, self.excitation = _ordered(self.excitation_time, self.excitation,
                                                         np.isfinite(self.excitation_time))
        self.wheel_time = np.zeros(0) if self.wheel_time is None else np.asarray(self.wheel_time, float).reshape(-1)
        self.wheel_angle = np.zeros(0) if self.wheel_angle is None else np.asarray(self.wheel_angle, float).reshape(-1)
        if len(self.wheel_time) != len(self.wheel_angle):
            raise IdentificationError(f'{self.name}: {len(self.wheel_time)} wheel stamps for {len(self.wheel_angle)} '
                                      'wheel angles')
        self.wheel_time, self.wheel_angle = _ordered(self.wheel_time, self.wheel_angle,
                                                     np.isfinite(self.wheel_time) & np.isfinite(self.wheel_angle))


def _per_wheel(values, samples):
    values = np.asarray(values, dtype=float)
    return values.reshape(samples, -1) if values.size else np.zeros((samples, 2))


def _ordered(times, values, keep):
    times, values = times[keep], values[keep]
    order = np.argsort(times, kind='stable')
    times, values = times[order], values[order]
    last = np.append(times[1:] != times[:-1], True)[:len(times)]
    return times[last], values[last]


@dataclass(frozen=True)
class FitOptions:
    """How :func:`identify` cuts, simulates and fits.

    :param window: window length [s]. :param substep: longest RK4 sub-step [s].
    :param free_initial_states: fit each window's initial state (else start at the measured one).
    :param fit_pitch_offset: fit the constant pitch offset (a nuisance, not written).
    :param min_duration: least excited, upright data in all [s].
    :param fall_angle: |θ| that counts as fallen [rad]. :param fall_margin: dropped before a fall [s].
    :param max_gap: a window with a state interval longer than this many median periods is dropped.
    :param pre_roll: input history run through the lag before the span [s].
    :param reweight: refit with each channel weighted by its residual RMS of the first fit.
    :param confidence: of the intervals.
    :param imu_lag: time constant [s] of the first-order lag between the true pitch and pitch rate and
        the measured ones (the IMU's digital low-pass filter; 0: none), see the module docstring.
    :param fit_channels: the compared channels, of :data:`FITTABLE_CHANNELS`; ψ is always compared.
        Without θ the pitch offset has nothing to act on and is not fitted.
    :param outlier_ratio: a window whose residual RMS is more than this many times the median window's,
        after a fit, is left out and the fit repeated (0: keep every window); see the module docstring.
    """

    window: float = 0.25
    substep: float = 0.001
    free_initial_states: bool = True
    fit_pitch_offset: bool = True
    min_duration: float = 10.0
    fall_angle: float = 0.5
    fall_margin: float = 0.25
    max_gap: float = 3.0
    pre_roll: float = 1.0
    reweight: bool = True
    confidence: float = 0.95
    imu_lag: float = 0.0
    fit_channels: tuple = FIT_CHANNELS
    outlier_ratio: float = 3.0

    def __post_init__(self):
        for name in ('window', 'substep', 'min_duration', 'fall_angle', 'max_gap'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise IdentificationError(f'{name} must be a positive number, got {value!r}')
        if not (math.isfinite(self.outlier_ratio) and (self.outlier_ratio == 0.0 or self.outlier_ratio > 1.0)):
            raise IdentificationError(f'outlier_ratio must be 0 (off) or a number > 1, got {self.outlier_ratio!r}')
        if not 0.0 < self.confidence < 1.0:
            raise IdentificationError(f'confidence must be in (0, 1), got {self.confidence!r}')
        if not (isinstance(self.imu_lag, (int, float)) and math.isfinite(self.imu_lag) and self.imu_lag >= 0.0):
            raise IdentificationError(f'imu_lag must be a finite number >= 0 [s], got {self.imu_lag!r}')
        channels = tuple(self.fit_channels)
        if 'psi' not in channels or not set(channels) <= set(FITTABLE_CHANNELS) or len(set(channels)) < 2:
            raise IdentificationError(f'fit_channels must be psi and one or both of theta, theta_dot; got {channels!r}')
        object.__setattr__(self, 'fit_channels', tuple(c for c in FITTABLE_CHANNELS if c in channels))

    @property
    def fits_pitch_offset(self):
        """Whether the pitch offset is fitted: asked for, and θ compared (only θ sees it)."""
        return self.fit_pitch_offset and 'theta' in self.fit_channels


@dataclass(frozen=True)
class ParameterSpec:
    """One fitted physical parameter.

    :param name: its key (``com_height``, ``torque_per_volt``, ...). :param symbol: as printed.
    :param prior: the prior set's value [SI]. :param reference: p_ref of the coordinate log(p/p_ref) [SI].
    :param low: :param high: physical bounds [SI].
    :param unit: the unit it is printed in (the parameter files'); :param scale: SI per that unit.
    """

    name: str
    symbol: str
    prior: float
    reference: float
    low: float
    high: float
    unit: str
    scale: float


@dataclass(frozen=True)
class FittedValue:
    """A fitted parameter: value and interval [SI] (interval None where it sits at a bound)."""

    spec: ParameterSpec
    value: float
    low: float | None
    high: float | None
    at_bound: bool

    @property
    def change(self):
        """Relative change from the prior [-] (None for a prior of 0)."""
        return None if self.spec.prior == 0.0 else self.value / self.spec.prior - 1.0


@dataclass
class WindowPrediction:
    """One recording's windows at the solution, for plots.

    :param time: (G, W + 1) sample times [s]. :param measured: :param predicted: (G, W + 1, 4) the
        :data:`CHANNELS`. :param input_time: :param input: the recording's input, as given.
    """

    name: str
    time: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    input_time: np.ndarray
    input: np.ndarray


@dataclass
class Fit:
    """What :func:`identify` found.

    :param kind: ``'torque'`` or ``'voltage'``. :param parameters: name → :class:`FittedValue`.
    :param pitch_offset: :class:`FittedValue` of the measured pitch's offset from the true one [rad]
        (:data:`PITCH_OFFSET`; None when not fitted).
    :param residual_rms: channel → RMS of predicted − measured [SI], over all windows.
    :param noise: channel → the noise level the final fit weighted it by [SI].
    :param windows: windows used. :param duration: data they cover [s].
    :param spans: (name, start, end [s], note) per recording. :param refused: separations refused, with why.
    :param predictions: :class:`WindowPrediction` per recording, at the solution.
    :param evaluations: residual evaluations of the least-squares fits. :param elapsed: wall time [s].
    :param outliers: (recording name, window start [s], its residual RMS over the median window's) of
        each window left out (:attr:`FitOptions.outlier_ratio`).
    :param stalled: windows left out for a stall of the encoders' or the input's stream.
    """

    kind: str
    parameters: dict
    pitch_offset: object
    residual_rms: dict
    noise: dict
    windows: int
    duration: float
    spans: list
    refused: tuple
    predictions: list = field(repr=False)
    evaluations: int = 0
    elapsed: float = 0.0
    message: str = ''
    channels: tuple = FIT_CHANNELS
    imu_lag: float = 0.0
    outliers: list = field(default_factory=list)
    stalled: int = 0

    def value(self, name):
        return self.parameters[name].value


#: The nuisance parameter: measured pitch − true pitch [rad], printed in degrees (fitted linearly, not in log).
PITCH_OFFSET = ParameterSpec('pitch_offset', 'θ_0', 0.0, _PITCH_OFFSET_SCALE, -_PITCH_OFFSET_BOUND,
                             _PITCH_OFFSET_BOUND, 'deg', math.radians(1.0))


def parameter_specs(robot, kind):
    """The :class:`ParameterSpec` of each parameter fitted for ``kind``, from the prior ``robot`` (SI)."""
    body, drive = robot.body, robot.drive
    torque_per_volt = robot.motor.count * GearedMotor(robot.motor).torque_per_volt_at_stall
    back_emf = GearedMotor(robot.motor).back_emf_per_wheel_speed

    def spec(name, symbol, prior, default, factor, unit, scale, low=None, high=None):
        reference = prior if prior > 0.0 else default
        return ParameterSpec(name, symbol, prior, reference, reference / factor if low is None else low,
                             reference * factor if high is None else high, unit, scale)

    specs = [
        spec('com_height', 'L', body.com_height, 0.05, 5.0, 'mm', 1e-3),
        spec('body_inertia', 'I', body.body_inertia, 1e-3, 50.0, 'g*cm^2', 1e-7),
        spec('rolling_damping', 'β_r', body.rolling_damping, 1e-3, 1e3, 'N*m*s/rad', 1.0),
    ]
    if kind == 'torque':
        specs.append(spec('bearing_damping', 'β_m', body.bearing_damping, 1e-3, 1e3, 'N*m*s/rad', 1.0))
    else:
        specs.append(spec('torque_per_volt', 'k_V', torque_per_volt, 0.01, 10.0, 'mN*m/V', 1e-3))
        specs.append(spec('relative_damping', 'c', torque_per_volt * back_emf + body.bearing_damping, 1e-3, 1e3,
                          'N*m*s/rad', 1.0))
    specs.append(spec('actuator_time_constant', 'T', drive.actuator_time_constant, 0.005, 1.0, 'ms', 1e-3,
                      low=1e-4, high=0.1))
    return specs


def refused_separations(kind):
    """(what, why) of each separation the ``kind`` of recording cannot make."""
    if kind == 'torque':
        return (('terminal_resistance, torque_constant, speed_constant, gear_efficiency',
                 'a torque-driven run applies the commanded torque; the motor constants enter only through the '
                 'battery clip, which a balancing run seldom reaches'),)
    return (
        ('bearing_damping vs speed_constant (back-EMF)',
         'with voltage input and no current measured, both act on the same phi_dot - theta_dot: they are one '
         'damping c = k_V*k_e + beta_m (a coast-down with the bridge open would separate them)'),
        ('gear_efficiency, torque_constant, terminal_resistance',
         'they enter only as k_V = count*eta*N*k_t/R_a'),
    )


def usable_span(recording, options):
    """(start, end [s], note) of the span to fit: excited and upright.

    :raises NotIdentifiableError: no excitation, or none while the robot was upright.
    """
    name = recording.name
    if len(recording.excitation_time) == 0:
        raise NotIdentifiableError(f'{name}: no excitation: the bag has no excitation samples (lqr_node publishes '
                                   'them while it runs an identification experiment)')
    magnitude = np.nan_to_num(np.abs(recording.excitation)).max(axis=1)
    if not magnitude.max() > 0.0:
        raise NotIdentifiableError(f'{name}: no excitation: its amplitude is zero throughout')
    if len(recording.state_time) < 2:
        raise NotIdentifiableError(f'{name}: {len(recording.state_time)} state sample(s); need a recording')
    if len(recording.input_time) == 0:
        raise NotIdentifiableError(f'{name}: no input samples (wheel_torque or motor_voltage)')
    excited = recording.excitation_time[magnitude > 0.0]
    start = max(excited[0], recording.state_time[0])
    end = min(excited[-1], recording.state_time[-1])
    note = ''
    inside = (recording.state_time >= start) & (recording.state_time <= end)
    tilt = np.abs(recording.state[:, THETA])
    fallen = np.flatnonzero(inside & (tilt > options.fall_angle))
    if len(fallen):
        fall_time = recording.state_time[fallen[0]]
        note = (f'the robot fell {fall_time - start:.1f} s into the excitation (|theta| {tilt[fallen[0]]:.2f} rad > '
                f'{options.fall_angle:.2f} rad)')
        end = fall_time - options.fall_margin
    return start, max(start, end), note


def identify(recordings, robot, options=FitOptions()):
    """Fit the parameters of :func:`parameter_specs` to ``recordings`` (all of one kind), from the prior ``robot``.

    :param recordings: :class:`Recording` list.
    :param robot: the prior :class:`~balbot_model.params.RobotParameters`.
    :raises NotIdentifiableError: see :func:`usable_span`; too little data; kinds mixed.
    """
    started = time.perf_counter()
    if not recordings:
        raise IdentificationError('no recordings')
    kinds = sorted({r.kind for r in recordings})
    if len(kinds) > 1:
        by_kind = '; '.join(f"{kind}-driven: {', '.join(r.name for r in recordings if r.kind == kind)}"
                            for kind in kinds)
        raise NotIdentifiableError(f'the recordings are of two kinds ({by_kind}), which are two different robots; '
                                   'fit one kind at a time')
    kind = kinds[0]
    spans = [(r, *usable_span(r, options)) for r in recordings]
    total = sum(end - start for _, start, end, _ in spans)
    if total < options.min_duration:
        each = ', '.join(f'{r.name} {end - start:.1f} s' for r, start, end, _ in spans)
        falls = '; '.join(f'{r.name}: {note}' for r, _, _, note in spans if note)
        if falls:
            raise NotIdentifiableError(f'{falls}: the {total:.1f} s excited and upright before it ({each}) are '
                                       f'less than the {options.min_duration:g} s needed')
        raise NotIdentifiableError(f'too short: {total:.1f} s of excitation ({each}); need at least '
                                   f'{options.min_duration:g} s')
    windows = [_Windows(r, start, end, options) for r, start, end, _ in spans]
    outliers, evaluations = [], 0
    for _ in range(_OUTLIER_ROUNDS):
        problem = _Problem(robot, kind, windows, options)
        result = problem.solve()
        evaluations += result.evaluations
        found = problem.outliers(options.outlier_ratio) if options.outlier_ratio else []
        if not found:
            break
        outliers += [(w.recording.name, float(w.time[i, 0]), ratio) for w, i, ratio in found]
        dropped = {id(w): [i for m, i, _ in found if m is w] for w in windows}
        windows = [w.without(dropped[id(w)]) if dropped[id(w)] else w for w in windows]  # each keeps its stalled count
    result.outliers = sorted(outliers, key=lambda o: (o[0], o[1]))
    result.stalled = sum(w.stalled for w in windows)
    result.evaluations = evaluations
    result.spans = [(r.name, start, end, note) for r, start, end, note in spans]
    result.elapsed = time.perf_counter() - started
    return result


class _Windows:
    """One recording cut into windows, with its input on the sub-step grid."""

    def __init__(self, recording, start, end, options):
        self.recording = recording
        t = recording.state_time
        periods = np.diff(t)
        self.period = float(np.median(periods))
        self.samples = max(2, int(round(options.window / self.period)))  # intervals per window
        self.substeps = max(1, math.ceil(self.period / options.substep - 1e-9))
        first = min(int(np.searchsorted(t, start, side='left')), len(t) - 1)
        last = int(np.searchsorted(t, end, side='right')) - 1  # last state sample inside the span
        W, k = self.samples, self.substeps
        starts = np.arange(first, last - W + 1, W + 1)  # disjoint windows: no sample in two clusters
        self.grid_first = int(np.searchsorted(t, t[first] - options.pre_roll, side='left'))
        self.grid_last = max(last, self.grid_first + 1)
        # Sub-step grid over the state intervals grid_first .. grid_last - 1.
        lengths = periods[self.grid_first:self.grid_last] / k
        begins = t[self.grid_first:self.grid_last, None] + lengths[:, None] * np.arange(k)
        self.step = float(np.median(lengths)) if len(lengths) else self.period / k
        # Held from the first sub-step starting at or after its time, or (input_acts_in_step) from the
        # sub-step its time falls in: the same as held at the sub-step's end.
        at = (begins + lengths[:, None]).ravel() - 2e-9 if recording.input_acts_in_step else begins.ravel()
        inputs = _held(recording.input_time, recording.input, at)
        finite = np.all(np.isfinite(inputs), axis=1)
        # A non-finite input (an open bridge) is 0 for the lag's sake; the windows near it are dropped below.
        self.grid_input = np.where(np.isfinite(inputs), inputs, 0.0)
        # ψ is compared at the encoders' own samples where the recording has them, else at the state's.
        if len(recording.wheel_time):
            psi_time, psi_value = recording.wheel_time, recording.wheel_angle
        else:
            psi_time, psi_value = t, recording.state[:, PHI] - recording.state[:, THETA]
        self.psi_series = psi_value[(psi_time >= start) & (psi_time <= end)]
        self.psi = [_sub_step_samples(t, s, W, k, psi_time, psi_value) for s in starts]
        if len(starts):
            local = (starts - self.grid_first) * k
            self.grid_index = local[:, None] + np.arange(W * k)  # (G, W·k) sub-steps of each window
            intervals = periods[starts[:, None] + np.arange(W)]  # (G, W)
            # A window is usable if its intervals have no gap, its input (and the lag's recent history,
            # as long as the window) is finite, and it has ψ samples enough for its φ₀ and φ̇₀.
            history = np.maximum(self.grid_index[:, :1] - W * k, 0) + np.arange(2 * W * k)
            # A stall of the encoders' or the input's stream, over the window or the lag's history
            # before it, drops it too: a driver that stalled stamps what it sends late.
            begin, finish = t[starts] - options.window, t[starts + W]
            calm = (_no_stall(recording.input_time, begin, finish, options.max_gap)
                    & _no_stall(psi_time, begin, finish, options.max_gap))
            usable = ((intervals.max(axis=1) <= options.max_gap * self.period)
                      & np.all(finite[np.minimum(history, len(finite) - 1)], axis=1)
                      & (np.array([len(p[0]) for p in self.psi]) >= 3))
            self.stalled = int(np.sum(usable & ~calm))
            usable &= calm
            starts, intervals, self.grid_index = starts[usable], intervals[usable], self.grid_index[usable]
            self.substep_length = np.repeat(intervals / k, k, axis=1)  # (G, W·k)
            self.psi = [p for p, keep in zip(self.psi, usable, strict=True) if keep]
        else:
            self.stalled = 0
        self.starts = starts
        rows = starts[:, None] + np.arange(W + 1)
        self.time = t[rows] if len(starts) else np.zeros((0, W + 1))
        self.measured = recording.state[rows] if len(starts) else np.zeros((0, W + 1, 4))

    @property
    def count(self):
        return len(self.starts)

    def without(self, indices):
        """These windows less those at ``indices`` (a shallow copy; the input grid is shared)."""
        keep = np.ones(self.count, dtype=bool)
        keep[list(indices)] = False
        copy = object.__new__(_Windows)
        copy.__dict__.update(self.__dict__)
        copy.starts, copy.grid_index, copy.substep_length = self.starts[keep], self.grid_index[keep], \
            self.substep_length[keep]
        copy.psi = [p for p, k in zip(self.psi, keep, strict=True) if k]
        copy.time, copy.measured = self.time[keep], self.measured[keep]
        return copy

    def lagged(self, time_constants):
        """(E, grid steps, wheels) input after the lag, for E time constants [s].

        The twin's discrete lag: over each sub-step the wheels get y_{s+1} = a·y_s + (1 − a)·u_s,
        a = exp(−h/T), u_s the input held over it (:meth:`balbot_sim.twin.Twin.drive`).
        """
        out = np.empty((len(time_constants),) + self.grid_input.shape)
        for i, constant in enumerate(time_constants):
            decay = math.exp(-self.step / constant)
            out[i] = lfilter([1.0 - decay], [1.0, -decay], self.grid_input, axis=0)
        return out


def _no_stall(times, begins, ends, max_gap):
    """(G,) whether the stream sampled at ``times`` has no interval longer than ``max_gap`` of its median period
    over each [begin, end] (the intervals reaching into it from either side included)."""
    if len(times) < 2:
        return np.ones(len(begins), dtype=bool)
    intervals = np.diff(times)
    limit = max_gap * float(np.median(intervals))
    first = np.clip(np.searchsorted(times, begins, side='right') - 1, 0, len(intervals) - 1)
    last = np.clip(np.searchsorted(times, ends, side='left'), first + 1, len(intervals))
    return np.array([intervals[a:b].max() <= limit for a, b in zip(first, last, strict=True)])


def _sub_step_samples(t, start, samples, substeps, times, values):
    """(index, fraction, value) of the samples ``times`` inside the window of state samples start .. start + samples.

    Each is placed on the window's sub-step grid: between sub-step boundaries ``index`` and
    ``index + 1``, ``fraction`` of the way (the model's ψ is interpolated there).
    """
    lo = np.searchsorted(times, t[start], side='left')
    hi = np.searchsorted(times, t[start + samples], side='right')
    at = times[lo:hi]
    interval = np.clip(np.searchsorted(t, at, side='right') - 1, start, start + samples - 1)
    position = (at - t[interval]) / (t[interval + 1] - t[interval]) * substeps
    sub = np.minimum(np.floor(position), substeps - 1)
    return ((interval - start) * substeps + sub).astype(int), position - sub, values[lo:hi]


def _held(times, values, at):
    """Zero-order hold: the last of ``values`` taking effect at or before each of ``at`` (0 before the first)."""
    index = np.searchsorted(times, at + 1e-9, side='right') - 1
    held = values[np.maximum(index, 0)].copy()
    held[index < 0] = 0.0
    return held


def _channels(states, pitch_offset=0.0):
    """(..., 4) model states → (..., 4) outputs in :data:`CHANNELS` order, as the estimator reports them."""
    phi, theta = states[..., PHI], states[..., THETA] + pitch_offset
    return np.stack([phi - states[..., THETA], theta, states[..., THETA_DOT], states[..., PHI_DOT]], axis=-1)


def _measured_channels(states):
    return np.stack([states[..., PHI] - states[..., THETA], states[..., THETA], states[..., THETA_DOT],
                     states[..., PHI_DOT]], axis=-1)


def _robust_noise(groups, channel, floor):
    """Sample-to-sample noise of a measured channel: MAD of its second differences over √6, at least ``floor`` [SI].

    Where the signal's own curvature dominates (θ̇ under a fast excitation) this is too high; the
    second fit's weights are the residuals' (:meth:`_Problem.solve`).
    """
    if channel == 'psi':
        second = np.concatenate([np.diff(m.psi_series, n=2) for g in groups for m in g.members])
    else:
        index = CHANNELS.index(channel)
        second = np.concatenate([np.diff(g.measured_channels[..., index], n=2, axis=1).ravel() for g in groups])
    if len(second) == 0:
        return floor
    mad = 1.4826 * np.median(np.abs(second - np.median(second)))
    return max(mad / math.sqrt(6.0), floor)


class _Group:
    """The windows of the recordings that share a window's sample and sub-step counts: one simulation batch."""

    def __init__(self, members):
        self.members = members
        self.samples, self.substeps = members[0].samples, members[0].substeps
        self.count = sum(m.count for m in members)
        self.measured = np.concatenate([m.measured for m in members])  # (G, W + 1, 4)
        self.measured_channels = _measured_channels(self.measured)
        self.substep_length = np.concatenate([m.substep_length for m in members])  # (G, W·k)
        # The ψ samples of each window, padded to the most any window has; the padding is masked out.
        samples = [p for m in members for p in m.psi]
        width = max(1, max(len(p[0]) for p in samples))
        self.psi_index = np.zeros((self.count, width), dtype=int)
        self.psi_fraction = np.zeros((self.count, width))
        self.psi_measured = np.zeros((self.count, width))
        self.psi_mask = np.zeros((self.count, width), dtype=bool)
        for g, (index, fraction, value) in enumerate(samples):
            n = len(index)
            self.psi_index[g, :n], self.psi_fraction[g, :n], self.psi_measured[g, :n] = index, fraction, value
            self.psi_mask[g, :n] = True

    def psi_at_samples(self, psi):
        """(E, G, M) the model's ψ at the ψ samples, from ψ at the sub-step boundaries (E, G, W·k + 1)."""
        index = np.broadcast_to(self.psi_index, psi.shape[:1] + self.psi_index.shape)
        before = np.take_along_axis(psi, index, axis=2)
        after = np.take_along_axis(psi, index + 1, axis=2)
        return before + self.psi_fraction * (after - before)

    def applied(self, time_constants):
        """(E, G, W·k, wheels) the input after the lag, one row per time constant."""
        constants, which = np.unique(time_constants, return_inverse=True)
        return np.concatenate([m.lagged(constants)[which][:, m.grid_index] for m in self.members], axis=1)


class _Problem:
    """The least-squares problem: the global parameters, each window's initial state profiled out."""

    def __init__(self, robot, kind, windows, options):
        self.robot, self.kind, self.options = robot, kind, options
        windows = [w for w in windows if w.count > 0]
        if sum(w.count for w in windows) < 3:
            raise NotIdentifiableError('fewer than 3 usable windows in the span (gaps in the state, or an input '
                                       'that is not finite)')
        shapes = sorted({(w.samples, w.substeps) for w in windows})
        self.groups = [_Group([w for w in windows if (w.samples, w.substeps) == shape]) for shape in shapes]
        self.windows = [m for g in self.groups for m in g.members]
        self.specs = parameter_specs(robot, kind)
        self.globals = len(self.specs) + (1 if options.fits_pitch_offset else 0)
        self.free = options.free_initial_states
        self.fit_channels = [CHANNELS.index(c) for c in options.fit_channels]
        # The state channels compared besides ψ, as indices into the state.
        self.state_channels = [{'theta': THETA, 'theta_dot': THETA_DOT}[c] for c in options.fit_channels if c != 'psi']
        self.first_sample = 0 if self.free else 1  # fixed: the first sample is the measured state itself
        self.group_offsets = np.cumsum([0] + [g.count for g in self.groups])
        self.window_count = int(self.group_offsets[-1])
        # Per window: ψ at its ψ samples (padded), then θ and θ̇ at its state samples.
        self.rows_per_window = [g.psi_index.shape[1] + len(self.state_channels) * (g.samples + 1 - self.first_sample)
                                for g in self.groups]
        self.motor = GearedMotor(robot.motor)
        # The least noise level of each channel; ψ's is a count's quantization, which a wheel at rest
        # (second differences all zero) would otherwise take for no noise at all.
        count = 2.0 * math.pi / (robot.sensors.encoder_counts_per_motor_rev * robot.motor.gear_ratio)
        self.floor = {**_CHANNEL_FLOOR, 'psi': count / math.sqrt(12.0)}
        self.noise = {c: _robust_noise(self.groups, c, self.floor[c]) for c in CHANNELS}
        self.deltas = np.zeros((self.window_count, 4))

    # --- coordinates ---------------------------------------------------------------------------------

    def global_bounds(self):
        low = [math.log(s.low / s.reference) for s in self.specs]
        high = [math.log(s.high / s.reference) for s in self.specs]
        if self.options.fits_pitch_offset:
            low.append(-_PITCH_OFFSET_BOUND / _PITCH_OFFSET_SCALE)
            high.append(_PITCH_OFFSET_BOUND / _PITCH_OFFSET_SCALE)
        return np.array(low), np.array(high)

    def global_start(self):
        low, high = self.global_bounds()
        start = [math.log(max(s.prior, s.low) / s.reference) for s in self.specs]
        if self.options.fits_pitch_offset:
            start.append(0.0)
        return np.clip(np.array(start), low + 1e-9, high - 1e-9)

    def physical(self, z):
        """(E, globals) coordinates → {name: (E, 1) SI value}, with 'pitch_offset' [rad]."""
        z = np.atleast_2d(z)
        values = {s.name: (s.reference * np.exp(z[:, i]))[:, None] for i, s in enumerate(self.specs)}
        offset = z[:, len(self.specs)] * _PITCH_OFFSET_SCALE if self.options.fits_pitch_offset else np.zeros(len(z))
        values['pitch_offset'] = offset[:, None]
        return values

    def state_scale(self):
        """Scale of the fitted initial-state deltas: each component's noise level."""
        return np.array([self.noise['psi'], self.noise['theta'], _X0_RATE_SCALE, self.noise['theta_dot']])

    # --- simulation ----------------------------------------------------------------------------------

    def simulate(self, group, values, initial):
        """Model states (E, G, W + 1, 4) at the state samples and ψ (E, G, W·k + 1) at every sub-step boundary
        of ``group``'s windows, from ``initial`` (E, G, 4).

        Eq. 21-24 (:class:`~balbot_model.dynamics.WheeledPendulum`, broadcast over E parameter
        sets × G windows) in RK4 sub-steps, the torque of each sub-step held over it. With
        :attr:`FitOptions.imu_lag`, the θ and θ̇ returned are as the IMU measures them: each through
        a first-order lag updated at every sub-step as the emulated chip's DLPF is at every physics
        step (:mod:`balbot_sim.imu_chip`), started at the window's initial θ and θ̇; φ and φ̇ are the
        true ones, and ψ (the encoders) is not lagged.
        """
        body = dataclasses.replace(
            self.robot.body,
            com_height=values['com_height'],
            body_inertia=values['body_inertia'],
            rolling_damping=values['rolling_damping'],
            # Voltage-driven, the hinge term carries c: back-EMF and β_m act on φ̇ − θ̇ alike (eq. 22-23).
            bearing_damping=values['bearing_damping'] if self.kind == 'torque' else values['relative_damping'],
        )
        dynamics = WheeledPendulum(body)
        applied = group.applied(values['actuator_time_constant'][:, 0])  # (E, G, W·k, wheels)
        if self.kind == 'voltage':
            # τ0 = k_V · mean over the wheels of the lagged voltage; its back-EMF is in c.
            total = values['torque_per_volt'][..., None] * applied.mean(axis=-1)
        else:
            cap = self.robot.drive.torque_limit / self.robot.motor.count
            supply = self.robot.drive.battery_voltage
        state = tuple(np.ascontiguousarray(initial[..., i]) for i in range(4))
        out = np.empty(initial.shape[:2] + (group.samples + 1, 4))
        out[:, :, 0] = initial
        k = group.substeps
        psi = np.empty(initial.shape[:2] + (group.samples * k + 1,))
        psi[:, :, 0] = initial[..., PHI] - initial[..., THETA]
        lag = self.options.imu_lag
        sensed = (state[THETA], state[THETA_DOT])
        for s in range(group.samples * k):
            if self.kind == 'voltage':
                torque = total[:, :, s]
            else:
                # The twin's per-motor clip at the step's start (Twin.motor_limited): ±supply less
                # back-EMF at φ̇ − θ̇, within torque_limit / count; the prior's motor constants.
                relative_speed = (state[PHI_DOT] - state[THETA_DOT])[..., None]
                torque = np.clip(self.motor.clip_torque(applied[:, :, s], supply, relative_speed), -cap, cap)
                torque = torque.sum(axis=-1)
            state = rk4_components(dynamics, state, torque, group.substep_length[:, s])
            psi[:, :, s + 1] = state[PHI] - state[THETA]
            if lag > 0.0:
                blend = -np.expm1(-group.substep_length[:, s] / lag)
                sensed = (sensed[0] + blend * (state[THETA] - sensed[0]),
                          sensed[1] + blend * (state[THETA_DOT] - sensed[1]))
            if (s + 1) % k == 0:
                out[:, :, (s + 1) // k] = np.stack(state, axis=-1)
                if lag > 0.0:
                    out[:, :, (s + 1) // k, THETA] = sensed[0]
                    out[:, :, (s + 1) // k, THETA_DOT] = sensed[1]
        return out, psi

    def initial_states(self, index, values, deltas):
        """(E, G, 4) initial states of group ``index``: measured, less the pitch offset, plus the fitted deltas."""
        group = self.groups[index]
        offset = values['pitch_offset'][:, :, None] * np.array([1.0, 1.0, 0.0, 0.0])  # φ and θ carry it
        initial = group.measured[None, :, 0, :] - offset
        if self.free:
            lo, hi = self.group_offsets[index], self.group_offsets[index + 1]
            initial = initial + deltas[:, lo:hi] * self.state_scale()
        return initial

    def residuals(self, z, deltas, weights):
        """(E, rows) weighted residuals for E global vectors (E, globals) and initial-state deltas (E, windows, 4).

        Per window: ψ at its ψ samples (0 in the padding), then θ and θ̇ at its state samples.
        """
        values = self.physical(z)
        rates = self.state_channels
        out = []
        for index, group in enumerate(self.groups):
            states, psi = self.simulate(group, values, self.initial_states(index, values, deltas))
            psi = (group.psi_at_samples(psi) - group.psi_measured) * group.psi_mask / weights[0]
            predicted = states[:, :, self.first_sample:, rates]
            if THETA in rates:
                predicted[..., rates.index(THETA)] += values['pitch_offset'][:, :, None]
            sampled = (predicted - group.measured[None, :, self.first_sample:, rates]) / weights[1:]
            out.append(np.concatenate([psi, sampled.reshape(sampled.shape[:2] + (-1,))], axis=2).reshape(len(z), -1))
        return np.concatenate(out, axis=1)

    # --- least squares -------------------------------------------------------------------------------

    def evaluate(self, z, weights):
        """(residuals, Jacobian) of the global coordinates ``z``, each window's initial state profiled out.

        Variable projection: one batch simulates the base point, each global coordinate stepped and
        (free) each initial-state component stepped in every window at once (a window's residuals
        depend on its own initial state only). Each window's four initial-state columns B_g give it
        a Gauss-Newton step, and the residuals and the globals' Jacobian A_g are returned with B_g's
        span projected out, r_g − Q_g Q_gᵀ r_g and A_g − Q_g Q_gᵀ A_g (Q_g of the QR of B_g): the
        minimum over the initial state to first order, and its Jacobian (Kaufman's). The initial
        states move to that minimum, where the next evaluation starts (a very large step is
        repeated from there at once).
        """
        P = self.globals
        for _ in range(4):
            batch = np.repeat(z[None, :], 1 + P + (4 if self.free else 0), axis=0)
            batch[1 + np.arange(P), np.arange(P)] += _GLOBAL_STEP
            deltas = np.repeat(self.deltas[None], len(batch), axis=0)
            if self.free:
                deltas[1 + P + np.arange(4), :, np.arange(4)] += _STATE_STEP
            r = self.residuals(batch, deltas, weights)
            A = ((r[1:1 + P] - r[0]) / _GLOBAL_STEP).T
            if not self.free:
                return r[0], A
            B = ((r[1 + P:] - r[0]) / _STATE_STEP).T
            step, residual, jacobian = self.project(r[0], A, B)
            self.deltas = self.deltas + step
            if np.max(np.abs(step)) < _REPEAT_STEP:
                break
        return residual, jacobian

    def project(self, r, A, B):
        """(initial-state steps (windows, 4), projected r, projected A); see :meth:`evaluate`."""
        steps, residuals, jacobians, row = [], [], [], 0
        for group, rows in zip(self.groups, self.rows_per_window, strict=True):
            span = slice(row, row + group.count * rows)
            r_g = r[span].reshape(group.count, rows, 1)
            A_g = A[span].reshape(group.count, rows, -1)
            Q, R = np.linalg.qr(B[span].reshape(group.count, rows, 4))
            Qt = np.swapaxes(Q, 1, 2)
            Qr = Qt @ r_g
            steps.append(-np.linalg.solve(R, Qr)[..., 0])
            residuals.append((r_g - Q @ Qr).reshape(-1))
            jacobians.append((A_g - Q @ (Qt @ A_g)).reshape(group.count * rows, -1))
            row += group.count * rows
        return np.concatenate(steps), np.concatenate(residuals), np.concatenate(jacobians)

    def weights_vector(self):
        return np.array([self.noise[CHANNELS[c]] for c in self.fit_channels])

    def fit_once(self, z0, tolerance=_TOLERANCE):
        weights = self.weights_vector()
        cache = {}

        def residuals(z):
            cache['z'], (r, cache['jacobian']) = z.copy(), self.evaluate(z, weights)
            return r

        def jacobian(z):
            # least_squares asks for the Jacobian where it has just evaluated the residuals.
            if 'z' not in cache or not np.array_equal(cache['z'], z):
                residuals(z)
            return cache['jacobian']

        solution = scipy.optimize.least_squares(
            residuals, z0, jac=jacobian, bounds=self.global_bounds(), method='trf', x_scale=1.0,
            xtol=tolerance, ftol=tolerance, gtol=tolerance, max_nfev=100,
        )
        self.evaluate(solution.x, weights)  # the initial states of the solution, not of the last trial step
        return solution, weights

    def solve(self):
        solution, weights = self.fit_once(self.global_start(), _FIRST_TOLERANCE)
        evaluations = solution.nfev
        if self.options.reweight:
            # Second fit: each channel weighted by its residual RMS in the first, the initial states
            # re-expressed in the new noise levels' scale.
            rms = self.residual_rms(solution.x)
            old_scale = self.state_scale()
            self.noise.update({c: max(rms[c], self.floor[c]) for c in self.options.fit_channels})
            self.deltas = self.deltas * old_scale / self.state_scale()
            solution, weights = self.fit_once(solution.x)
            evaluations += solution.nfev
        self.solution, self.solution_weights = solution, weights
        return self.result(solution, weights, evaluations)

    def predictions(self, z):
        """[(recording's _Windows, predicted, measured channels (G, W + 1, 4), ψ residuals (G, M), mask)] at ``z``."""
        values = self.physical(z[None, :])
        out = []
        for index, group in enumerate(self.groups):
            states, psi = self.simulate(group, values, self.initial_states(index, values, self.deltas[None]))
            predicted = _channels(states[0], values['pitch_offset'][0, 0])
            psi = group.psi_at_samples(psi)[0] - group.psi_measured
            first = 0
            for member in group.members:
                rows = slice(first, first + member.count)
                out.append((member, predicted[rows], group.measured_channels[rows], psi[rows], group.psi_mask[rows]))
                first += member.count
        return out

    def outliers(self, ratio):
        """[(its _Windows, index in it, RMS ratio)] of the windows whose weighted residual RMS at the solution
        is more than ``ratio`` times the median window's."""
        r, _ = self.evaluate(self.solution.x, self.solution_weights)
        rms, where, row = [], [], 0
        for group, rows in zip(self.groups, self.rows_per_window, strict=True):
            per_window = r[row:row + group.count * rows].reshape(group.count, rows)
            counts = group.psi_mask.sum(axis=1) + (rows - group.psi_mask.shape[1])  # the padding is no row
            rms.append(np.sqrt(np.sum(per_window**2, axis=1) / counts))
            where += [(member, i) for member in group.members for i in range(member.count)]
            row += group.count * rows
        rms = np.concatenate(rms)
        relative = rms / np.median(rms)
        return [(member, i, float(relative[j])) for j, (member, i) in enumerate(where) if relative[j] > ratio]

    def residual_rms(self, z):
        """Channel → RMS of predicted − measured [SI]; ψ at the ψ samples, the others at the state samples."""
        squares, count, psi_squares, psi_count = np.zeros(len(CHANNELS)), 0, 0.0, 0
        for _, predicted, measured, psi, mask in self.predictions(z):
            difference = (predicted - measured)[:, self.first_sample:]
            squares += np.sum(difference**2, axis=(0, 1))
            count += difference.shape[0] * difference.shape[1]
            psi_squares += float(np.sum(psi[mask] ** 2))
            psi_count += int(mask.sum())
        rms = dict(zip(CHANNELS, np.sqrt(squares / count).tolist(), strict=True))
        rms['psi'] = math.sqrt(psi_squares / max(psi_count, 1))
        return rms

    def covariance(self, z, weights):
        """Cluster-robust covariance of the global coordinates, each window one cluster (module docstring).

        With the initial states profiled out, A and r are already those of the Schur complement.
        """
        r, A = self.evaluate(z, weights)
        bread = np.zeros((self.globals, self.globals))
        meat = np.zeros_like(bread)
        row = 0
        for group, rows in zip(self.groups, self.rows_per_window, strict=True):
            span = slice(row, row + group.count * rows)
            A_g = A[span].reshape(group.count, rows, -1)
            scores = np.einsum('gnp,gn->gp', A_g, r[span].reshape(group.count, rows))
            bread += np.einsum('gnp,gnq->pq', A_g, A_g)
            meat += scores.T @ scores
            row += group.count * rows
        inverse = np.linalg.pinv(bread)
        clusters = self.window_count
        return inverse @ meat @ inverse * clusters / (clusters - 1), clusters

    def result(self, solution, weights, evaluations):
        z = solution.x
        covariance, clusters = self.covariance(z, weights)
        quantile = scipy.stats.t.ppf(0.5 + self.options.confidence / 2.0, clusters - 1)
        low_bound, high_bound = self.global_bounds()
        fitted = {}
        for i in range(self.globals):
            # At a bound the Jacobian-based interval means nothing: none is given.
            at_bound = bool(solution.active_mask[i] != 0) or not (low_bound[i] + 1e-6 < z[i] < high_bound[i] - 1e-6)
            half = quantile * math.sqrt(max(covariance[i, i], 0.0))
            if i < len(self.specs):
                spec = self.specs[i]
                # An interval of a parameter the data hardly tell spans hundreds of e-folds: kept finite.
                value, low, high = (spec.reference * math.exp(min(z[i] + d, _LARGEST_EXPONENT))
                                    for d in (0.0, -half, half))
            else:
                spec = PITCH_OFFSET
                value, low, high = ((z[i] + d) * _PITCH_OFFSET_SCALE for d in (0.0, -half, half))
            fitted[spec.name] = FittedValue(spec, value, None if at_bound else low, None if at_bound else high,
                                            at_bound)
        offset = fitted.pop(PITCH_OFFSET.name, None)
        predictions = [
            WindowPrediction(w.recording.name, w.time, measured, predicted, w.recording.input_time, w.recording.input)
            for w, predicted, measured, _, _ in self.predictions(z)
        ]
        return Fit(
            kind=self.kind,
            parameters=fitted,
            pitch_offset=offset,
            residual_rms=self.residual_rms(z),
            noise={CHANNELS[c]: float(v) for c, v in zip(self.fit_channels, weights, strict=True)},
            windows=self.window_count,
            duration=float(sum(w.count * w.samples * w.period for w in self.windows)),
            spans=[],
            refused=refused_separations(self.kind),
            predictions=predictions,
            evaluations=evaluations,
            message=str(solution.message),
            channels=self.options.fit_channels,
            imu_lag=self.options.imu_lag,
        )
