"""Closed-loop simulation of many robots at once, with the motors' limits.

What one call integrates, for N initial conditions in parallel (numpy arrays
with a leading axis of N; :class:`~balbot_model.dynamics.WheeledPendulum`
broadcasts over it):

* the nonlinear equations of motion (eq. 21-24 as corrected in
  :mod:`balbot_model.dynamics`), classical RK4 at a physics step that divides
  the control period;
* a digital state-feedback controller u = −K x (K for u = −Kx, as
  :func:`balbot_controller.lqr_design.design_lqr` returns it), sampled at the
  control period and held in between (zero-order hold), on the true state —
  no estimator;
* an optional delay of n control samples between sampling and applying (the
  first n samples apply zero torque: the motors start at rest);
* the actuator chain of :mod:`balbot_model.actuator`: the torque cap, the
  first-order lag (integrated exactly inside each RK4 stage) and the per-motor
  voltage/back-EMF clip of :class:`~balbot_model.motor.GearedMotor`.
  ``motor_limits=False`` removes cap and clip (the paper's simulation, §6.3);
  ``actuator_lag=False`` removes the lag.

A robot whose |θ| passes ``fall_angle`` has hit the floor: it is flagged
``fallen`` and its state is frozen there. So is one whose state overflowed
(an unstable loop without limits), so one runaway never spoils the batch.

Stiffness: the wheel mode is fast (open loop about −36 1/s for
``mr_struggles_v1_1`` and −324 1/s for ``paper_a1``, whose 0.02 N·m·s/rad of
damping acts on a tiny wheel inertia). Because the torque is held over each
sample, the integrator only sees these open-loop poles, the lag's −1/T and the
back-EMF damping, never the −16000 1/s pole of the continuous LQR loop; RK4 at
1 ms has |λh| ≤ 0.33 ≪ 2.8 (its stability limit). See ``DEFAULT_PHYSICS_STEP``.
"""

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from balbot_model.actuator import applied_torque, capped_torque, lag_step
from balbot_model.dynamics import PHI_DOT, THETA, THETA_DOT, WheeledPendulum
from balbot_model.motor import GearedMotor

# 1 ms: RK4's error on paper_a1's −324 1/s mode is (λh)^5/120 ≈ 3e-5 per step
# of a decaying mode; recovery angles change by less than the bisection
# tolerance against 0.25 ms (tests/test_batch_sim.py checks convergence).
DEFAULT_PHYSICS_STEP = 1e-3
DEFAULT_FALL_ANGLE = math.pi / 2


def feedback_law(gains, count):
    """``law(states, fallen)`` → commands (count,) for a run of ``count`` robots.

    :param gains: K for u = −K x, shape (4,) or (count, 4); or a policy, an object with
        ``reset(count)`` (called here: a run begins) and ``__call__(states, fallen)``.
    """
    if callable(gains):
        gains.reset(count)
        return gains
    gains = np.broadcast_to(np.asarray(gains, dtype=float), (count, 4))
    return lambda states, fallen: -np.einsum('ij,ij->i', gains, states)


@dataclass(frozen=True)
class BatchResult:
    """Trajectories of one :meth:`BatchSimulator.run`, sampled at the control instants.

    :param times: t_k = k·T_c, shape (S+1,) [s].
    :param states: x(t_k), shape (S+1, N, 4), layout of :mod:`balbot_model.dynamics`.
    :param commanded: u_k = −K x(t_k), before delay, cap and lag, shape (S, N) [N·m].
    :param applied: τ0 the wheels get at t_k⁺ (after delay, cap, lag, clip), shape (S, N) [N·m].
    :param saturated: the cap or the motor clip was active at t_k⁺, shape (S, N).
    :param fallen: |θ| passed the fall angle at some time, shape (N,).
    """

    times: np.ndarray
    states: np.ndarray
    commanded: np.ndarray
    applied: np.ndarray
    saturated: np.ndarray
    fallen: np.ndarray

    @property
    def final_states(self):
        """x at the end of the run, shape (N, 4)."""
        return self.states[-1]

    @property
    def tilts(self):
        """θ(t_k), shape (S+1, N) [rad]."""
        return self.states[..., THETA]


class BatchSimulator:
    """Sampled-data closed loop of one robot model, run for many initial states.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param control_period: sample period T_c [s]; default
        ``robot.controller.control_period``.
    :param physics_step: largest RK4 step [s]; the step used is T_c divided by
        the smallest whole number of steps not larger than this.
    :param delay_samples: n, control samples between sampling x and applying
        the torque computed from it [-].
    :param motor_limits: apply the torque cap and the motor voltage clip.
    :param actuator_lag: apply the first-order lag ``drive.actuator_time_constant``.
    :param fall_angle: |θ| at which a robot counts as fallen [rad].
    """

    def __init__(
        self,
        robot,
        control_period=None,
        physics_step=DEFAULT_PHYSICS_STEP,
        delay_samples=0,
        motor_limits=True,
        actuator_lag=True,
        fall_angle=DEFAULT_FALL_ANGLE,
    ):
        control_period = robot.controller.control_period if control_period is None else float(control_period)
        if not (math.isfinite(control_period) and control_period > 0.0):
            raise ValueError(f'control_period must be > 0 s, got {control_period!r}')
        if not (math.isfinite(physics_step) and physics_step > 0.0):
            raise ValueError(f'physics_step must be > 0 s, got {physics_step!r}')
        if int(delay_samples) != delay_samples or delay_samples < 0:
            raise ValueError(f'delay_samples must be a whole number >= 0, got {delay_samples!r}')
        self.robot = robot
        self.dynamics = WheeledPendulum(robot.body)
        self.motor = GearedMotor(robot.motor)
        self.drive = robot.drive
        self.control_period = control_period
        self.substeps = max(1, math.ceil(control_period / physics_step - 1e-9))
        self.physics_step = control_period / self.substeps
        self.delay_samples = int(delay_samples)
        self.motor_limits = bool(motor_limits)
        self.lag_time_constant = robot.drive.actuator_time_constant if actuator_lag else 0.0
        self.fall_angle = float(fall_angle)

    def samples_for(self, duration):
        """Number of control samples that cover ``duration`` [s]."""
        return max(1, round(duration / self.control_period))

    def run(self, initial_states, gains, duration, battery_voltage=None):
        """Simulate every initial state for ``duration`` seconds.

        :param initial_states: x(0), shape (N, 4) [rad, rad, rad/s, rad/s].
        :param gains: K for u = −K x, shape (4,) for all or (N, 4) per robot; or a policy, any object
            with ``reset(count)`` (a run begins) and ``__call__(states, fallen)`` → commands (N,) [N·m]
            for the states (N, 4) at a control instant (the MPC's, :mod:`balbot_controller.mpc`).
        :param duration: simulated time, rounded to whole control samples [s].
        :param battery_voltage: supply [V], scalar or shape (N,); default the
            parameter set's ``drive.battery_voltage``.
        :returns: :class:`BatchResult`.
        """
        state = np.array(initial_states, dtype=float, ndmin=2)
        if state.shape[-1] != 4 or state.ndim != 2:
            raise ValueError(f'initial_states must have shape (N, 4), got {state.shape}')
        count = state.shape[0]
        law = feedback_law(gains, count)
        voltage = self.drive.battery_voltage if battery_voltage is None else np.asarray(battery_voltage, float)
        samples = self.samples_for(duration)

        states = np.empty((samples + 1, count, 4))
        commanded = np.empty((samples, count))
        applied = np.empty((samples, count))
        saturated = np.empty((samples, count), dtype=bool)
        states[0] = state
        fallen = self.detect_fall(state)
        lagged = np.zeros(count)
        pending = deque(np.zeros(count) for _ in range(self.delay_samples))
        for k in range(samples):
            command = law(state, fallen)
            commanded[k] = command
            pending.append(command)
            held = pending.popleft()
            capped = False
            if self.motor_limits:
                held, uncapped = capped_torque(held, self.drive), held
                capped = held != uncapped
            lagged = lag_step(lagged, held, 0.0, self.lag_time_constant)  # without a lag it jumps to the command
            applied[k] = self.wheel_torque(state, lagged, voltage)
            clipped = self.motor_limits & ~np.isclose(applied[k], lagged, rtol=1e-9, atol=1e-12)
            saturated[k] = capped | clipped
            with np.errstate(over='ignore', invalid='ignore'):  # a diverging loop ends non-finite: fallen
                for _ in range(self.substeps):
                    state, lagged = self.step(state, lagged, held, voltage)
            # Robots already down (or no longer finite) stay where they were.
            frozen = fallen | ~np.all(np.isfinite(state), axis=-1)
            state = np.where(frozen[:, None], states[k], state) if frozen.any() else state
            fallen = frozen | self.detect_fall(state)
            states[k + 1] = state
        times = np.arange(samples + 1) * self.control_period
        return BatchResult(times, states, commanded, applied, saturated, fallen)

    def detect_fall(self, state):
        """True where |θ| is past the fall angle or the state is not finite."""
        return ~np.all(np.isfinite(state), axis=-1) | (np.abs(state[..., THETA]) > self.fall_angle)

    def wheel_torque(self, state, lagged, voltage):
        """τ0 on the wheels for the lag output ``lagged`` at ``state`` [N·m]."""
        if not self.motor_limits:
            return lagged
        relative_speed = state[..., PHI_DOT] - state[..., THETA_DOT]
        return applied_torque(lagged, relative_speed, self.motor, self.drive, voltage)

    def derivative(self, state, lagged, voltage):
        """ẋ for the lag output ``lagged`` held at its current value."""
        return self.dynamics.derivative(state, self.wheel_torque(state, lagged, voltage))

    def step(self, state, lagged, held, voltage):
        """One RK4 physics step; the lag is evaluated exactly at each stage's time.

        :param held: the command held over this control sample [N·m].
        :returns: (state, lag output) after the step.
        """
        h = self.physics_step
        lag_half = lag_step(lagged, held, 0.5 * h, self.lag_time_constant)
        lag_end = lag_step(lagged, held, h, self.lag_time_constant)
        k1 = self.derivative(state, lagged, voltage)
        k2 = self.derivative(state + 0.5 * h * k1, lag_half, voltage)
        k3 = self.derivative(state + 0.5 * h * k2, lag_half, voltage)
        k4 = self.derivative(state + h * k3, lag_end, voltage)
        return state + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), lag_end


def solve_ivp_reference(simulator, initial_state, gain, duration, battery_voltage=None, rtol=1e-12, atol=1e-13):
    """The same sampled-data loop for one robot, integrated by scipy (the reference).

    Between two control instants the held command is constant and the lag is
    an ordinary state, so ``scipy.integrate.solve_ivp`` (DOP853, adaptive)
    integrates [x, lag output] sample by sample. No fall detection.

    :param simulator: :class:`BatchSimulator` whose settings to reproduce.
    :param initial_state: x(0), shape (4,).
    :param gain: K for u = −K x, shape (4,).
    :param duration: simulated time [s], rounded as in :meth:`BatchSimulator.run`.
    :param battery_voltage: supply [V]; default the parameter set's.
    :param rtol: relative tolerance of solve_ivp [-].
    :param atol: absolute tolerance of solve_ivp [state units].
    :returns: x(t_k) at the control instants, shape (S+1, 4).
    """
    from scipy.integrate import solve_ivp

    voltage = simulator.drive.battery_voltage if battery_voltage is None else float(battery_voltage)
    gain = np.asarray(gain, dtype=float)
    time_constant = simulator.lag_time_constant
    samples = simulator.samples_for(duration)
    states = np.empty((samples + 1, 4))
    states[0] = initial_state
    lagged = 0.0
    pending = deque([0.0] * simulator.delay_samples)
    for k in range(samples):
        pending.append(-float(gain @ states[k]))
        held = pending.popleft()
        if simulator.motor_limits:
            held = float(capped_torque(held, simulator.drive))

        def rhs(_t, y, held=held):
            lag_rate = (held - y[4]) / time_constant if time_constant > 0.0 else 0.0
            return np.append(simulator.derivative(y[:4], y[4], voltage), lag_rate)

        start = np.append(states[k], lagged if time_constant > 0.0 else held)
        solution = solve_ivp(rhs, (0.0, simulator.control_period), start, method='DOP853', rtol=rtol, atol=atol)
        if not solution.success:
            raise RuntimeError(f'solve_ivp failed at sample {k}: {solution.message}')
        states[k + 1] = solution.y[:4, -1]
        lagged = solution.y[4, -1]
    return states
