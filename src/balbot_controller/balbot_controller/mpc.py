"""A model-predictive balance controller that plans within the battery's voltage (issue 27).

Plain Python; :mod:`balbot_controller.mpc_node` is its ROS adapter. lqr_node's law is −Kx clipped at the
stall torque: linear feedback that the motors' limit cuts off. This one plans the motor voltage over a
horizon with that limit in the plan, and applies the first sample (receding horizon).

The model (what the QP predicts with), per control period h (``controller.control_period``, 5 ms):

* the linearized body of eq. 30-31 (:func:`balbot_model.linearization.linearize`: x = [φ, θ, φ̇, θ̇],
  τ0 the total wheel torque), its damping included;
* the motors, quasi-static (:class:`~balbot_model.motor.GearedMotor`, L_a/R_a = 37 µs):
  τ0 = k_V·(V_lag − k_e·(φ̇ − θ̇)), k_V = count·η·N·k_t/R_a, k_e = N/k_n, one voltage for both;
* the drive's first-order lag ``drive.actuator_time_constant`` T on the voltage, V̇_lag = (V − V_lag)/T,
  as the emulated robot has it (:class:`balbot_sim.twin.MotorDrivenTwin`; physical_limit's default);
* V held over each period (zero-order hold): the augmented state z = [x, V_lag] (index 4: V_lag [V]) is
  discretized exactly (``scipy.signal.cont2discrete``, ZOH).

With the voltage as the input the limit |V| ≤ battery is a box on the decision variables, nothing more:
the back-EMF is in the dynamics, so the torque the plan gets at each wheel speed is what the battery
can drive there. The QP, condensed over the horizon's N voltages U (state eliminated)::

    minimize   Σ_{k<N} (z_kᵀ Q z_k + r·V_k²) + z_Nᵀ P z_N     subject to  −battery ≤ V_k ≤ battery

Q is the robot file's LQR state weights (nothing on V_lag); r = R·k_V², the LQR's torque weight in volts;
P is the discrete algebraic Riccati solution of the same weights (``scipy.linalg.solve_discrete_are``).
With that terminal cost the plan is the discrete LQR's wherever the limit is not active: the MPC differs
from LQR only where the voltage saturates, which is where it should. It is solved by DAQP (a dense
active-set QP solver for small problems, ``daqp``), with the box as simple bounds.

Why not qpmpc (upkie's): its costs are scalar weights on ‖x‖² and ‖u‖², and this problem needs the LQR's
diagonal Q and the full Riccati P as the terminal cost; building the condensed QP is the few lines of
:class:`CondensedQp`. Where the unconstrained minimum −H⁻¹F z₀ is inside the box it is the QP's solution,
and DAQP is not called: near upright, most samples.

V_lag is not measured: the controller propagates it from the voltages it applied, over the time between
the states it answered (:meth:`VoltageMpc.advance`). The output is the torque the planned voltage gives
at the state's wheel speed, τ0 = k_V·(V_0 − k_e·(φ̇ − θ̇)), which the drive turns back into V_0 (qik_node's
:meth:`GearedMotor.voltage_for_torque` at its wheel speed; the twin applies it through its own lag).

The fallback: a solve that fails (DAQP's exit flag < 0) or that would pass ``time_limit`` (DAQP stops
itself there) gives the discrete LQR's −K_d z on the same augmented state, clipped to ±battery, and is
counted (:attr:`VoltageMpc.fallbacks`). The unconstrained plan is that LQR, so the fallback is what the
MPC would do where no limit binds, and the clip is the limit it would have respected.
"""

import copy
import math
import time
from dataclasses import dataclass

import daqp
import numpy as np
import scipy.linalg
from scipy.signal import cont2discrete

from balbot_model.dynamics import PHI_DOT, THETA_DOT, WheeledPendulum
from balbot_model.latency import LatencyHistogram
from balbot_model.linearization import linearize
from balbot_model.motor import GearedMotor

__all__ = ['DEFAULT_HORIZON', 'V_LAG', 'CondensedQp', 'MpcLaw', 'MpcPolicy', 'MpcStep', 'VoltageMpc',
           'voltage_model']

DEFAULT_HORIZON = 0.4  # s the plan looks ahead (80 periods of 5 ms)
V_LAG = 4  # index of the lag's voltage in the augmented state z [V]
_DAQP_OPTIMAL = (1, 2)  # DAQP exit flags of a solution (2: optimal, soft constraints active)
_DAQP_TIME_LIMIT = -7  # DAQP's exit flag when it stopped at time_limit


def voltage_model(robot, period):
    """(Ad (5, 5), Bd (5, 1), k_V [N·m/V], k_e [V·s/rad]) of the augmented state z = [φ, θ, φ̇, θ̇, V_lag]."""
    motor = GearedMotor(robot.motor)
    torque_per_volt = robot.motor.count * motor.torque_per_volt_at_stall
    back_emf = motor.back_emf_per_wheel_speed
    model = linearize(WheeledPendulum(robot.body))
    relative_speed = np.zeros((1, 4))
    relative_speed[0, PHI_DOT], relative_speed[0, THETA_DOT] = 1.0, -1.0
    lag = robot.drive.actuator_time_constant
    A = np.zeros((5, 5))
    A[:4, :4] = model.A - torque_per_volt * back_emf * model.B @ relative_speed
    A[:4, V_LAG] = torque_per_volt * model.B[:, 0]
    B = np.zeros((5, 1))
    if lag > 0.0:
        A[V_LAG, V_LAG] = -1.0 / lag
        B[V_LAG, 0] = 1.0 / lag
        Ad, Bd, *_ = cont2discrete((A, B, np.eye(5), np.zeros((5, 1))), period, method='zoh')
    else:  # no lag: the voltage acts at once; V_lag is the held input itself
        Ad4, Bd4, *_ = cont2discrete((A[:4, :4], A[:4, V_LAG:], np.eye(4), np.zeros((4, 1))), period, method='zoh')
        Ad, Bd = np.zeros((5, 5)), np.zeros((5, 1))
        Ad[:4, :4], Bd[:4], Bd[V_LAG, 0] = Ad4, Bd4, 1.0
    return Ad, Bd, torque_per_volt, back_emf


class CondensedQp:
    """The horizon's QP in the voltages alone: ½UᵀHU + (F z₀)ᵀU, from z_{k+1} = Ad z_k + Bd V_k.

    :param Ad: :param Bd: the discrete model. :param Q: (5, 5) stage weight. :param r: input weight.
    :param P: (5, 5) terminal weight. :param steps: N.
    """

    def __init__(self, Ad, Bd, Q, r, P, steps):
        n = Ad.shape[0]
        powers = [np.eye(n)]
        for _ in range(steps):
            powers.append(Ad @ powers[-1])
        Phi = np.vstack(powers[1:])  # (N·n, n): z_1..z_N from z_0
        Gamma = np.zeros((steps * n, steps))
        for row in range(steps):
            for col in range(row + 1):
                Gamma[row * n:(row + 1) * n, col] = (powers[row - col] @ Bd)[:, 0]
        weights = scipy.linalg.block_diag(*([Q] * (steps - 1) + [P]))
        # z_0's own stage cost does not depend on U.
        self.H = 2.0 * (Gamma.T @ weights @ Gamma + r * np.eye(steps))
        self.H = 0.5 * (self.H + self.H.T)
        self.F = 2.0 * Gamma.T @ weights @ Phi
        self.unconstrained = -np.linalg.solve(self.H, self.F)  # U = this @ z₀ where no bound is active
        self.steps = steps


@dataclass(frozen=True)
class MpcStep:
    """One answer: :param voltage: V_0 planned [V]. :param torque: τ0 it gives at the state's wheel speed [N·m].
    :param fallback: the LQR fallback was used (:param why: 'failed' or 'late', else '').
    :param iterations: DAQP's. :param solve_time: of the QP [s]. :param saturated: |V_0| at the battery."""

    voltage: float
    torque: float
    fallback: bool
    why: str
    iterations: int
    solve_time: float
    saturated: bool


class VoltageMpc:
    """Receding-horizon voltage planning within ±battery (module docstring).

    :param robot: :class:`~balbot_model.params.RobotParameters` (the model, the LQR weights).
    :param horizon: look-ahead [s], rounded to whole control periods.
    :param battery: supply [V] (default the set's ``drive.battery_voltage``).
    :param state_weights: :param input_weight: the LQR's Q diagonal and R (default the set's).
    :param time_limit: longest solve before the fallback [s] (0: none).
    """

    def __init__(self, robot, horizon=DEFAULT_HORIZON, battery=None, state_weights=None, input_weight=None,
                 time_limit=0.0, period=None):
        self.period = robot.controller.control_period if period is None else float(period)
        steps = int(round(horizon / self.period)) if math.isfinite(horizon) else 0
        if steps < 1:
            raise ValueError(f'horizon must be at least one control period ({self.period} s), got {horizon!r}')
        self.battery = robot.drive.battery_voltage if battery is None else float(battery)
        if not (math.isfinite(self.battery) and self.battery > 0.0):
            raise ValueError(f'battery must be a positive voltage, got {battery!r}')
        weights = robot.controller.state_weights if state_weights is None else state_weights
        weights = np.asarray(weights, dtype=float).reshape(4)
        rate = robot.controller.input_weight if input_weight is None else float(input_weight)
        if not (np.all(np.isfinite(weights)) and np.all(weights >= 0.0) and math.isfinite(rate) and rate > 0.0):
            raise ValueError(f'weights must be finite, Q >= 0 and R > 0; got Q {weights.tolist()}, R {rate!r}')
        self.time_limit = float(time_limit)
        self.lag_constant = robot.drive.actuator_time_constant
        self.Ad, self.Bd, self.torque_per_volt, self.back_emf = voltage_model(robot, self.period)
        Q = np.diag(np.append(weights, 0.0))
        r = rate * self.torque_per_volt**2  # the LQR's R on τ0, per volt²
        P = scipy.linalg.solve_discrete_are(self.Ad, self.Bd, Q, np.array([[r]]))
        self.gain = np.linalg.solve(r + self.Bd.T @ P @ self.Bd, self.Bd.T @ P @ self.Ad)[0]  # V = −K_d z
        self.qp = CondensedQp(self.Ad, self.Bd, Q, r, P, steps)
        self.bounds = np.full(steps, self.battery)
        self._no_rows = np.zeros((0, steps))
        self.lag_voltage = 0.0  # V_lag: the lag's state, propagated from what was applied [V]
        self.applied = 0.0  # V_0 of the last answer, held until the next [V]
        self.fallbacks = 0

    @property
    def horizon_steps(self):
        return self.qp.steps

    def reset(self):
        """Motors off: the lag empty, nothing held."""
        self.lag_voltage = self.applied = 0.0

    def advance(self, elapsed):
        """Run the lag over ``elapsed`` s (the time since the last answer, at most 1 s) with the held voltage."""
        elapsed = min(max(float(elapsed), 0.0), 1.0)
        decay = math.exp(-elapsed / self.lag_constant) if self.lag_constant > 0.0 else 0.0
        self.lag_voltage = self.applied + (self.lag_voltage - self.applied) * decay

    def solve(self, state):
        """:class:`MpcStep` for state x = [φ, θ, φ̇, θ̇] at the current lag state; holds its V_0."""
        z = np.append(np.asarray(state, dtype=float), self.lag_voltage)
        started = time.perf_counter()
        plan = self.qp.unconstrained @ z
        if np.all(np.abs(plan) <= self.bounds):  # the unconstrained minimum is inside the box: it is the QP's
            flag, info = _DAQP_OPTIMAL[0], {'iterations': 0}
        else:
            plan, _, flag, info = daqp.solve(self.qp.H, self.qp.F @ z, self._no_rows, self.bounds, -self.bounds,
                                             time_limit=self.time_limit)
        spent = time.perf_counter() - started
        if flag in _DAQP_OPTIMAL and np.isfinite(plan[0]):
            voltage, why = float(plan[0]), ''
        else:
            voltage = float(np.clip(-self.gain @ z, -self.battery, self.battery))
            why = 'late' if flag == _DAQP_TIME_LIMIT else 'failed'
            self.fallbacks += 1
        voltage = min(max(voltage, -self.battery), self.battery)
        self.applied = voltage
        relative_speed = state[PHI_DOT] - state[THETA_DOT]
        torque = self.torque_per_volt * (voltage - self.back_emf * relative_speed)
        return MpcStep(voltage, float(torque), bool(why), why, int(info.get('iterations', 0)), spent,
                       abs(voltage) >= self.battery * (1.0 - 1e-9))


class MpcPolicy:
    """:class:`VoltageMpc` as a policy of :meth:`balbot_model.batch_sim.BatchSimulator.run`: one controller per
    simulated robot, each with its own lag state, answering every control instant with its torque.

    A robot already down gets no solve (zero torque). :attr:`steps` collects every :class:`MpcStep`.
    """

    def __init__(self, controller):
        self.template = controller
        self.rows = []
        self.steps = []
        self.first = True  # the next call is a run's first instant: no lag to advance yet

    def reset(self, count):
        self.template.reset()
        self.rows = [copy.copy(self.template) for _ in range(count)]
        self.first = True

    def __call__(self, states, fallen):
        commands = np.zeros(len(self.rows))
        for i, controller in enumerate(self.rows):
            if fallen[i]:
                continue
            if not self.first:
                controller.advance(controller.period)
            step = controller.solve(states[i])
            self.steps.append(step)
            commands[i] = step.torque
        self.first = False
        return commands


class MpcLaw:
    """:class:`VoltageMpc` as :class:`~balbot_controller.balance_controller.BalanceController`'s law.

    Between two answers the lag runs with the voltage held for the time between their states' stamps.
    It counts the solves, the fallbacks by why, and the solve times (p50/p99/max).

    What the drive got may differ from the plan's V_0: an excitation added to the torque, lqr_node's
    ``max_torque`` clip, a gap bridged by the held torque. The lag state then drifts from the drive's by
    that difference over T, and each new state corrects the plan; it is not fed back.
    """

    def __init__(self, controller):
        self.controller = controller
        self.last_stamp = None
        self.last_step = None
        self.solves = 0
        self.fallbacks = {'failed': 0, 'late': 0}
        self.saturated = 0
        self.solve_times = LatencyHistogram()

    @property
    def gain(self):
        """The fallback's K_d (V = −K_d z, z = [φ, θ, φ̇, θ̇, V_lag])."""
        return self.controller.gain

    def reset(self):
        self.controller.reset()
        self.last_stamp = None

    def torque(self, state, stamp):
        if self.last_stamp is not None and stamp is not None:
            self.controller.advance(stamp - self.last_stamp)
        self.last_stamp = stamp
        step = self.controller.solve(state)
        self.last_step = step
        self.solves += 1
        self.saturated += step.saturated
        if step.fallback:
            self.fallbacks[step.why] += 1
        self.solve_times.add(step.solve_time)
        return step.torque
