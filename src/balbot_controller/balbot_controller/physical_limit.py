"""The physical recovery limit: the largest tilt that *any* admissible input recovers from (issue 27).

Run ``physical_limit`` (installed) or ``python -m balbot_controller.physical_limit``; ``--help``
lists the options. docs/paper.md finds that "the motors, not the gains, set the ceiling": 75 of 257
LQR gains reach the same 19.2-19.3° at 6 V. This module computes the ceiling itself, for no
controller in particular, and sets the shipped LQR's recovery angle against it.

The question. The robot starts at rest at a tilt θ0 (φ = φ̇ = θ̇ = 0, motors off). Is there an
input that brings it back upright and keeps it there? An input is *admissible* when the drive can
produce it:

* one terminal voltage for both motors, |V| ≤ battery, held over each control period (the set's
  ``controller.control_period``, 5 ms: the controller's zero-order hold);
* through the set's first-order lag ``drive.actuator_time_constant`` (see "Where the lag acts");
* giving the geared motors' torque at the wheel's speed relative to the body
  (:class:`~balbot_model.motor.GearedMotor`), τ0 = n·η·N·k_t/R_a·(V − (N/k_n)(φ̇ − θ̇));
* on the body of eq. 21 with the corrections of REFERENCE §1, its damping (eq. 22-24) and the
  geared rotor inertia (:class:`~balbot_model.dynamics.WheeledPendulum`).

The drive's ``torque_limit`` is the controller's cap, not physics, and is left out of the input:
the motors never reach it (stall torque 0.134 N·m at 13.5 V < 0.2 N·m; each solution's
:attr:`OcpSolution.peak_torque` shows it). The shipped LQR keeps it, as lqr_node does.

*Back upright and held.* :mod:`balbot_controller.recovery` asks that a loop stay within 1° and
unsaturated over the last second of five. An optimal control problem needs a set to reach
instead: the :class:`TerminalBox` around upright at rest (|θ|, |θ̇|, |φ̇| and the lag's state
small, φ free) at the horizon. From every corner of twice that box the shipped LQR, run as the
robot runs it, meets the recovery criterion (:func:`certify_terminal_box`), and near upright its
loop is linear, so it does so from the whole box: an input that reaches the box, followed by that
LQR, recovers in the criterion's sense, with margin for the drift of an open-loop replay.

Method 1 (:class:`RecoveryProblem`, :func:`optimal_control_limit`): direct multiple shooting with
casadi and ipopt. One voltage per control period, RK4 inside it at the physics step (1 ms, as
:mod:`balbot_model.batch_sim`), the lag exact at each RK4 stage, the fall (|θ| > 90°) as a bound on
every node. The problem with θ0 free and maximised gives θ*; a bisection on θ0 to ``tolerance``
(0.05°), each step a feasibility problem (minimum effort, terminal box as a hard constraint)
warm-started from the last feasible solution, then brackets the limit. The horizon does not
matter beyond the catch: 1.5, 2, 3 and 4 s give the same limit to 2e-4°.

Method 2 (:func:`bang_bang_limit`) shares the model, not the optimiser. Method 1's solutions push
with the full battery from the first sample until the body is caught; at the limit they run into
the saddle of :func:`full_voltage_equilibrium`, driving at constant speed with the lean that the
full-voltage torque just holds. So the catch is decided by the full-voltage flow alone: its
*separatrix* (:func:`separatrix_tilts`), the θ0 below which constant full voltage brings the body
back through upright and above which it falls forwards anyway, by bisection in numpy, bounds the
limit from above if no input catches better than the full battery. Below it the recovery must
still be finished: full voltage for n1 control samples, then the shipped LQR (wheel position
reference taken at the hand-over: φ is free); the cross-check is the largest θ0 for which some n1
meets the recovery criterion, by bisection (a lower bound: each of these is an admissible input).

Where the lag acts. The emulated robot (:class:`balbot_sim.twin.MotorDrivenTwin`) lags the
*voltage*: the physical reading of the paper's Simulink lag (§6.3), whatever lies between the
command and the motor; with the voltage as the decision variable it is the natural model, and it
is the default here (``lag_on='voltage'``). :mod:`balbot_model.batch_sim` (on which docs/paper.md's
19.24° is computed) and the torque twin lag the *torque command* and clip afterwards: the command
is capped at ``drive.torque_limit`` (0.2 N·m, 3.4 times the stall torque at 6 V), lagged, then
clipped to what the battery drives at that speed. A saturated command then reaches the clip in
T·ln(cap/(cap − stall)) ≈ 1.8 ms rather than with the lag's 5 ms time constant: that chain's
actuator is faster than the motor, the more so the larger the cap, and it catches about 0.7° more
at 6 V. ``lag_on='torque'`` is that chain (:class:`LoopSimulator` reproduces batch_sim to the bit;
method 2 only: after a torque lag the clip makes the torque flat in the command wherever the lag's
output is past it, and ipopt does not converge). :func:`lqr_recovery_angles` gives the shipped
LQR's recovery angle both on batch_sim (docs/paper.md's numbers) and in the model of the limit,
so that "any controller is an admissible input" is compared within one model.

Conditioning: the open loop (at zero voltage, back-EMF included) has poles at about −45, −7.5 and
+9.9 1/s, so RK4 at 1 ms has |λh| ≤ 0.05. The +9.9 1/s pole amplifies an open-loop replay's
defects by up to e^(9.9·T), 5·10^8 over 2 s; ipopt's are ≤ 1e-11 and the box's margin absorbs the
rest (the tests replay solutions in numpy).
"""

import argparse
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from balbot_controller.lqr_design import shipped_gain
from balbot_controller.recovery import RECOVERED, RecoveryCriterion, recovery_angles, tilt_starts
from balbot_model import params
from balbot_model.batch_sim import DEFAULT_FALL_ANGLE, BatchResult, BatchSimulator, feedback_law
from balbot_model.dynamics import PHI, PHI_DOT, THETA, THETA_DOT, WheeledPendulum
from balbot_model.motor import GearedMotor

__all__ = [
    'ANGLE_KEYS',
    'BATTERY_RANGE',
    'DEFAULT_BATTERIES',
    'DEFAULT_HORIZON',
    'LAG_PLACES',
    'LimitResult',
    'LoopSimulator',
    'OcpSolution',
    'Plant',
    'RecoveryProblem',
    'TerminalBox',
    'bang_bang_limit',
    'certify_terminal_box',
    'full_voltage_equilibrium',
    'lqr_recovery_angles',
    'main',
    'optimal_control_limit',
    'parse_args',
    'physical_limits',
    'plot',
    'separatrix_tilts',
    'static_tilt_bound',
    'table',
]

#: The Qik 2s9v1 motor controller's supply range [V].
BATTERY_RANGE = (4.5, 13.5)
DEFAULT_BATTERIES = (4.5, 6.0, 7.5, 9.0, 10.5, 12.0, 13.5)
#: Optimal-control horizon [s]: the limit is the same at 1.5, 2, 3 and 4 s (it is decided by the
#: catch; stopping the wheel afterwards only gets easier with time).
DEFAULT_HORIZON = 3.0
DEFAULT_TOLERANCE = math.radians(0.05)
# Method 1's first bracket around the maximum, method 2's window below the separatrix [rad].
OCP_BRACKET = math.radians(0.1)
FINISH_WINDOW = math.radians(0.5)
LAG_PLACES = ('voltage', 'torque')
# ipopt statuses that leave a solution to check; anything else (Infeasible_Problem_Detected,
# Restoration_Failed, Maximum_Iterations_Exceeded, ...) counts as "no input found".
_CONVERGED = ('Solve_Succeeded', 'Solved_To_Acceptable_Level')
# A replayed interval may differ from ipopt's node by rounding and by ipopt's constraint tolerance,
# no more [scaled state units].
_DEFECT_TOLERANCE = 1e-7


def _np_clip(value, low, high):
    return np.minimum(np.maximum(value, low), high)


# ----------------------------------------------------------------------------------------------------
# The model, one code path for numpy and casadi


class Plant:
    """The robot between two control instants: eq. 21-24, the motors, the lag, RK4.

    Every method is plain arithmetic on its arguments, so the same code runs on floats, numpy
    arrays (the simulators) and casadi symbols (the optimal control problem): the optimiser's
    model is the simulator's by construction. The torque lag's clip takes the backend's min/max as
    ``clip`` (numpy's by default; method 1 uses the voltage lag, which needs none).

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param lag_on: ``'voltage'`` (the lag acts on the terminal voltage, as
        :class:`balbot_sim.twin.MotorDrivenTwin`) or ``'torque'`` (on the torque command, capped
        before and clipped after, as :mod:`balbot_model.batch_sim`).
    :param physics_step: largest RK4 step [s]; the control period is split into whole steps.
    :param control_period: hold period of the input [s]; default the set's.
    """

    def __init__(self, robot, lag_on='voltage', physics_step=1e-3, control_period=None):
        if lag_on not in LAG_PLACES:
            raise ValueError(f'lag_on must be one of {LAG_PLACES}, got {lag_on!r}')
        period = robot.controller.control_period if control_period is None else float(control_period)
        if not (math.isfinite(period) and period > 0.0 and math.isfinite(physics_step) and physics_step > 0.0):
            raise ValueError(f'need control_period > 0 and physics_step > 0, got {period!r}, {physics_step!r}')
        self.robot = robot
        self.lag_on = lag_on
        self.dynamics = WheeledPendulum(robot.body)
        self.motor = GearedMotor(robot.motor)
        self.count = robot.motor.count
        self.lag_time_constant = robot.drive.actuator_time_constant
        self.torque_limit = robot.drive.torque_limit
        self.control_period = period
        self.substeps = max(1, math.ceil(period / physics_step - 1e-9))
        self.physics_step = period / self.substeps

    def command_limit(self, battery):
        """Largest |command|: the battery [V] for a voltage lag, the drive's cap [N·m] for a torque lag."""
        return battery if self.lag_on == 'voltage' else self.torque_limit

    def stall_torque(self, battery):
        """Total stall torque of the motors on ``battery`` [N·m]."""
        return self.count * self.motor.stall_torque(battery)

    def wheel_torque(self, lag_output, relative_speed, battery, clip=_np_clip):
        """τ0 on the wheels for the lag's output at φ̇ − θ̇ [N·m].

        :param lag_output: terminal voltage [V] (``lag_on='voltage'``) or total torque command [N·m].
        :param relative_speed: φ̇ − θ̇ [rad/s].
        :param battery: supply [V] (the torque lag's clip).
        :param clip: elementwise clip(x, low, high) of the backend.
        """
        if self.lag_on == 'voltage':
            # |V| ≤ battery already: the command is bounded and the lag is a convex average of it.
            return self.count * self.motor.wheel_torque(lag_output, relative_speed)
        low, high = self.motor.torque_limits(battery, relative_speed)
        return self.count * clip(lag_output / self.count, low, high)

    def lag(self, start, command, dt):
        """Exact first-order lag ẏ = (u − y)/T with u held for ``dt`` [s]."""
        if self.lag_time_constant <= 0.0:
            return command + 0.0 * start
        return command + (start - command) * math.exp(-dt / self.lag_time_constant)

    def rates(self, theta, phi_dot, theta_dot, lag_output, battery, clip=_np_clip):
        """(φ̈, θ̈) of eq. 21 under the motors' torque [rad/s²]."""
        torque = self.wheel_torque(lag_output, phi_dot - theta_dot, battery, clip)
        return self.dynamics.accelerations(theta, phi_dot, theta_dot, torque)

    def interval(self, state, lag_output, command, battery, clip=_np_clip):
        """One control period with ``command`` held: RK4 substeps, the lag exact at each stage's time.

        The scheme of :meth:`balbot_model.batch_sim.BatchSimulator.step`.

        :param state: (φ, θ, φ̇, θ̇) as components (floats, arrays or casadi symbols).
        :param lag_output: the lag's state at the start [V or N·m].
        :param command: the held command [V or N·m].
        :returns: ((φ, θ, φ̇, θ̇), lag output) at the end of the period.
        """
        phi, theta, phi_dot, theta_dot = state
        h = self.physics_step
        half, sixth = 0.5 * h, h / 6.0
        for _ in range(self.substeps):
            lag_half = self.lag(lag_output, command, half)
            lag_end = self.lag(lag_output, command, h)
            phi_ddot1, theta_ddot1 = self.rates(theta, phi_dot, theta_dot, lag_output, battery, clip)
            phi_dot2, theta_dot2 = phi_dot + half * phi_ddot1, theta_dot + half * theta_ddot1
            phi_ddot2, theta_ddot2 = self.rates(theta + half * theta_dot, phi_dot2, theta_dot2, lag_half, battery,
                                                clip)
            phi_dot3, theta_dot3 = phi_dot + half * phi_ddot2, theta_dot + half * theta_ddot2
            phi_ddot3, theta_ddot3 = self.rates(theta + half * theta_dot2, phi_dot3, theta_dot3, lag_half, battery,
                                                clip)
            phi_dot4, theta_dot4 = phi_dot + h * phi_ddot3, theta_dot + h * theta_ddot3
            phi_ddot4, theta_ddot4 = self.rates(theta + h * theta_dot3, phi_dot4, theta_dot4, lag_end, battery, clip)
            phi = phi + sixth * (phi_dot + 2.0 * phi_dot2 + 2.0 * phi_dot3 + phi_dot4)
            theta = theta + sixth * (theta_dot + 2.0 * theta_dot2 + 2.0 * theta_dot3 + theta_dot4)
            phi_dot = phi_dot + sixth * (phi_ddot1 + 2.0 * phi_ddot2 + 2.0 * phi_ddot3 + phi_ddot4)
            theta_dot = theta_dot + sixth * (theta_ddot1 + 2.0 * theta_ddot2 + 2.0 * theta_ddot3 + theta_ddot4)
            lag_output = lag_end
        return (phi, theta, phi_dot, theta_dot), lag_output


# ----------------------------------------------------------------------------------------------------
# The closed loop in numpy, with an optional open-loop start


class LoopSimulator:
    """u = −Kx sampled and held, through the actuator of a :class:`Plant`, for many robots at once.

    The controller as the robot runs it: lqr_node's torque, capped at ``drive.torque_limit``; with
    ``lag_on='voltage'`` the drive turns it into a terminal voltage with the back-EMF fed forward
    (:meth:`GearedMotor.voltage_for_torque`, as :mod:`balbot_driver.wheel_drive` does) and clips it
    to the battery; with ``lag_on='torque'`` the capped torque goes through the lag and the motor
    clip, which is :class:`~balbot_model.batch_sim.BatchSimulator` exactly (same scheme, same
    numbers). Its :meth:`run` has ``BatchSimulator.run``'s signature and result, so
    :func:`balbot_controller.recovery.recovery_angles` and :class:`RecoveryCriterion` work on it.

    A ``plan`` replaces the controller for the first samples (method 2's full-battery push). φ is
    free in this problem, so when the controller takes over it regulates the wheel to where it is
    then, not to where it started.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param lag_on: see :class:`Plant`.
    :param physics_step: largest RK4 step [s].
    :param control_period: default the set's.
    :param fall_angle: |θ| at which a robot counts as fallen [rad]; its state is then frozen.
    """

    def __init__(self, robot, lag_on='voltage', physics_step=1e-3, control_period=None, fall_angle=DEFAULT_FALL_ANGLE):
        self.plant = Plant(robot, lag_on, physics_step, control_period)
        self.robot = robot
        self.control_period = self.plant.control_period
        self.physics_step = self.plant.physics_step
        self.fall_angle = float(fall_angle)

    def samples_for(self, duration):
        """Number of control samples that cover ``duration`` [s]."""
        return max(1, round(duration / self.control_period))

    def command(self, state, torque, battery):
        """(held command, saturated) for the controller's torque ``torque`` at the sample [V or N·m]."""
        plant = self.plant
        capped = np.clip(torque, -plant.torque_limit, plant.torque_limit)
        if plant.lag_on == 'torque':
            return capped, capped != torque
        relative_speed = state[:, PHI_DOT] - state[:, THETA_DOT]
        volts = plant.motor.voltage_for_torque(capped / plant.count, relative_speed)
        held = np.clip(volts, -battery, battery)
        return held, (capped != torque) | (held != volts)

    def run(self, initial_states, gains, duration, battery_voltage=None, plan=None, initial_lag=None, until=None):
        """Simulate every initial state for ``duration`` seconds.

        :param initial_states: x(0), shape (N, 4) [rad, rad, rad/s, rad/s].
        :param gains: K for u = −Kx, shape (4,) or (N, 4); or a policy (``BatchSimulator.run``'s), whose
            torque goes the same way as −Kx (no ``plan`` with it).
        :param duration: simulated time, rounded to whole control samples [s].
        :param battery_voltage: supply [V], scalar or shape (N,); default the set's.
        :param plan: open-loop commands [V or N·m] for the first samples, shape (N, P); NaN hands
            the sample to the controller.
        :param initial_lag: the lag's state at t = 0 [V or N·m], scalar or (N,); default 0 (motors off).
        :param until: optional test of the state, (N, 4) → bool (N,): the run ends early, at the first
            control instant where it holds for every robot.
        :returns: :class:`~balbot_model.batch_sim.BatchResult`; ``applied`` is τ0 at t_k⁺.
        """
        plant = self.plant
        state = np.array(initial_states, dtype=float, ndmin=2)
        if state.ndim != 2 or state.shape[-1] != 4:
            raise ValueError(f'initial_states must have shape (N, 4), got {state.shape}')
        count = state.shape[0]
        law = feedback_law(gains, count)
        battery = self.robot.drive.battery_voltage if battery_voltage is None else battery_voltage
        battery = np.broadcast_to(np.asarray(battery, dtype=float), (count,))
        lag = np.zeros(count) if initial_lag is None else np.array(np.broadcast_to(initial_lag, (count,)), dtype=float)
        plan = np.full((count, 0), np.nan) if plan is None else np.asarray(plan, dtype=float).reshape(count, -1)
        samples = self.samples_for(duration)

        states = np.empty((samples + 1, count, 4))
        commanded = np.empty((samples, count))
        applied = np.empty((samples, count))
        saturated = np.empty((samples, count), dtype=bool)
        states[0] = state
        fallen = self._detect_fall(state)
        reference = np.zeros(count)
        planned_before = np.zeros(count, dtype=bool)
        for k in range(samples):
            planned = np.isfinite(plan[:, k]) if k < plan.shape[1] else np.zeros(count, dtype=bool)
            reference = np.where(planned | planned_before, state[:, PHI], reference)
            error = state.copy()
            error[:, PHI] -= reference  # 0 unless a plan handed over (no plan with a policy)
            held, limited = self.command(state, law(error, fallen), battery)
            if planned.any():
                held = np.where(planned, plan[:, k] if k < plan.shape[1] else 0.0, held)
            commanded[k] = held
            lag = plant.lag(lag, held, 0.0)  # without a lag it jumps to the command (batch_sim does the same)
            relative_speed = state[:, PHI_DOT] - state[:, THETA_DOT]
            applied[k] = plant.wheel_torque(lag, relative_speed, battery)
            clipped = plant.lag_on == 'torque' and ~np.isclose(applied[k], lag, rtol=1e-9, atol=1e-12)
            saturated[k] = planned | limited | clipped
            with np.errstate(over='ignore', invalid='ignore'):  # a diverging run ends non-finite: fallen
                components, lag = plant.interval(tuple(state.T), lag, held, battery)
            state = np.stack(components, axis=-1)
            frozen = fallen | ~np.all(np.isfinite(state), axis=-1)
            state = np.where(frozen[:, None], states[k], state) if frozen.any() else state
            fallen = frozen | self._detect_fall(state)
            states[k + 1] = state
            planned_before = planned
            if until is not None and np.all(until(state)):
                samples = k + 1
                break
        times = np.arange(samples + 1) * self.control_period
        return BatchResult(times, states[: samples + 1], commanded[:samples], applied[:samples], saturated[:samples],
                           fallen)

    def _detect_fall(self, state):
        return ~np.all(np.isfinite(state), axis=-1) | (np.abs(state[..., THETA]) > self.fall_angle)


# ----------------------------------------------------------------------------------------------------
# Method 1: direct multiple shooting (casadi + ipopt)


@dataclass(frozen=True)
class TerminalBox:
    """Half-widths of the box around upright at rest that an input must reach at the horizon (φ free).

    :param tilt: |θ| [rad].
    :param tilt_rate: |θ̇| [rad/s].
    :param wheel_rate: |φ̇| [rad/s].
    :param drive_voltage: |lag state| as a terminal voltage [V]; with ``lag_on='torque'`` the lag
        holds a torque command, bounded by the torque this voltage gives at stall.
    """

    tilt: float = math.radians(0.25)
    tilt_rate: float = math.radians(2.5)
    wheel_rate: float = 1.0
    drive_voltage: float = 0.25

    def scaled(self, factor):
        """The box ``factor`` times as wide."""
        return TerminalBox(self.tilt * factor, self.tilt_rate * factor, self.wheel_rate * factor,
                           self.drive_voltage * factor)

    def lag_bound(self, plant):
        """|lag state| bound in the plant's command unit [V or N·m]."""
        return self.drive_voltage if plant.lag_on == 'voltage' else plant.stall_torque(self.drive_voltage)

    def half_widths(self, plant):
        """In the problem's state order (θ, φ̇, θ̇, lag)."""
        return np.array([self.tilt, self.wheel_rate, self.tilt_rate, self.lag_bound(plant)])

    def corners(self, plant):
        """The 16 corners as (initial states (16, 4), initial lag (16,))."""
        signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * 4, indexing='ij')).reshape(4, -1).T
        corner = signs * self.half_widths(plant)
        states = np.zeros((corner.shape[0], 4))
        states[:, THETA], states[:, PHI_DOT], states[:, THETA_DOT] = corner[:, 0], corner[:, 1], corner[:, 2]
        return states, corner[:, 3]


@dataclass(frozen=True)
class OcpSolution:
    """One solve of :class:`RecoveryProblem`.

    :param theta0: start tilt [rad].
    :param battery: supply [V].
    :param feasible: ipopt converged, every interval replays in numpy to within the defect
        tolerance, and the last node is in the box.
    :param status: ipopt's return status.
    :param commands: held command per control period, shape (N,) [V, or N·m for a torque lag].
    :param nodes: (θ, φ̇, θ̇, lag state) at the control instants, shape (N+1, 4).
    :param defect: largest replay mismatch of one interval [scaled units].
    :param peak_torque: largest |τ0| at the nodes [N·m] (compare ``drive.torque_limit``).
    :param iterations: ipopt iterations.
    :param seconds: wall time of the solve [s].
    :param vector: the decision vector, to warm-start another solve.
    """

    theta0: float
    battery: float
    feasible: bool
    status: str
    commands: np.ndarray
    nodes: np.ndarray
    defect: float
    peak_torque: float
    iterations: int
    seconds: float
    vector: np.ndarray = field(repr=False)


def _can_compile():
    """A C compiler on the PATH, and a writable current directory: casadi's shell compiler works there.

    (Its ``directory`` option is no way out: casadi 3.7.2 still writes the generated source to the
    current directory, then looks for it in the other one to delete it, and leaves 2 MB behind.)
    """
    return (shutil.which('gcc') is not None or shutil.which('cc') is not None) and os.access(os.getcwd(), os.W_OK)


class RecoveryProblem:
    """The recovery as a nonlinear program, built once, solved for many θ0 and batteries.

    Decision variables: the state (θ, φ̇, θ̇, lagged voltage) at every control instant, scaled to
    order one; the voltage per control period as a fraction w ∈ [−1, 1] of the battery; θ0.
    Constraints: the first node at rest at θ0 (lag 0: motors off); every interval's RK4 map of
    eq. 21-24 under the motors (:meth:`Plant.interval`, the very code the simulators run: multiple
    shooting); |θ| ≤ ``fall_angle`` at every node; the last node in ``box``. The objective −a·θ0 + b·mean(w²)
    with a, b parameters serves both uses: a = 1, b = 1e-4 maximises θ0 (the effort term only
    regularises the stretch where the solution waits near the saddle), a = 0, b = 1 with θ0 fixed
    is the feasibility problem at minimum effort.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param horizon: T [s], rounded to whole control periods.
    :param lag_on: ``'voltage'`` only (see :class:`Plant` and the module docstring).
    :param physics_step: RK4 step [s].
    :param box: :class:`TerminalBox`; default its defaults.
    :param fall_angle: [rad].
    :param jit: compile the derivatives with the C compiler (solves 5-10 times faster, for 3 s
        (``-O0``) to 7 s (``-O1``) of compilation); default when gcc or cc is on the PATH and the
        current directory is writable (casadi compiles there).
    :param jit_flags: the compiler's flags.
    :param max_iterations: ipopt's limit per solve.
    """

    def __init__(self, robot, horizon=DEFAULT_HORIZON, lag_on='voltage', physics_step=1e-3, box=None,
                 fall_angle=DEFAULT_FALL_ANGLE, jit=None, jit_flags=('-O1',), max_iterations=1500):
        if lag_on != 'voltage':
            # After a torque lag the motor clip makes the torque flat in the command wherever the
            # lag's output is past the clip, and ipopt stalls there (tried: exact and softened clip,
            # 1500 iterations without convergence). Method 2 handles that chain.
            raise ValueError("method 1 needs lag_on='voltage'; for the torque lag use bang_bang_limit")
        import casadi as ca  # here: only method 1 needs it, and it takes a second to import

        self.plant = plant = Plant(robot, lag_on, physics_step)
        self.box = TerminalBox() if box is None else box
        self.horizon = horizon
        self.fall_angle = float(fall_angle)
        self.intervals = n = max(1, round(horizon / plant.control_period))
        # Scales bring each state to order one for ipopt: radians, wheel speeds of tens of rad/s,
        # tilt rates of a few rad/s, the lag in volts.
        self.scale = np.array([1.0, 50.0, 5.0, 6.0])

        z, w, battery = ca.SX.sym('z', 4), ca.SX.sym('w'), ca.SX.sym('battery')
        real = z * ca.DM(self.scale)
        (_phi, theta, phi_dot, theta_dot), lag = plant.interval(
            (0.0, real[0], real[1], real[2]), real[3], battery * w, battery)
        after_interval = ca.vertcat(theta, phi_dot, theta_dot, lag) / ca.DM(self.scale)
        step = ca.Function('interval', [z, w, battery], [after_interval])

        nodes = ca.MX.sym('nodes', 4, n + 1)
        controls = ca.MX.sym('controls', 1, n)
        theta0 = ca.MX.sym('theta0')
        parameters = ca.MX.sym('p', 3)  # battery [V], weight of θ0, weight of effort
        after = step.map(n)(nodes[:, :n], controls, ca.repmat(parameters[0], 1, n))
        start = nodes[:, 0] * ca.DM(self.scale) - ca.vertcat(theta0, 0.0, 0.0, 0.0)
        end = nodes[:, n] * ca.DM(self.scale / self.box.half_widths(plant))
        constraints = ca.vertcat(start, ca.reshape(after - nodes[:, 1:], -1, 1), end)
        objective = -parameters[1] * theta0 + parameters[2] * ca.sumsqr(controls) / n
        variables = ca.vertcat(ca.reshape(nodes, -1, 1), controls.T, theta0)
        options = {'print_time': False, 'ipopt.print_level': 0, 'ipopt.sb': 'yes', 'ipopt.tol': 1e-9,
                   'ipopt.constr_viol_tol': 1e-11, 'ipopt.max_iter': int(max_iterations)}
        if _can_compile() if jit is None else jit:
            options.update({'jit': True, 'compiler': 'shell',
                            'jit_options': {'flags': list(jit_flags), 'verbose': False}})
        self.solver = ca.nlpsol('recovery', 'ipopt', {'x': variables, 'p': parameters, 'f': objective,
                                                       'g': constraints}, options)
        self.step = step
        node_count = 4 * (n + 1)
        self.lbg = np.r_[np.zeros(4 + 4 * n), -np.ones(4)]
        self.ubg = np.r_[np.zeros(4 + 4 * n), np.ones(4)]
        tilt_bound = np.tile([self.fall_angle, np.inf, np.inf, np.inf] / self.scale, n + 1)
        self.lbx = np.r_[-tilt_bound, -np.ones(n), 0.0]
        self.ubx = np.r_[tilt_bound, np.ones(n), self.fall_angle]
        self._slices = (slice(0, node_count), slice(node_count, node_count + n), node_count + n)

    def solve(self, battery, theta0=None, warm=None):
        """Maximise θ0 (``theta0=None``) or find an input from a fixed θ0.

        :param battery: supply [V].
        :param theta0: start tilt [rad], or None to maximise it.
        :param warm: an :class:`OcpSolution` whose decision vector starts ipopt; default rest.
        :returns: :class:`OcpSolution`.
        """
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        if theta0 is None:
            weights = (1.0, 1e-4)
        else:
            lbx[-1] = ubx[-1] = float(theta0)
            weights = (0.0, 1.0)
        guess = np.zeros(lbx.size) if warm is None else warm.vector.copy()
        if theta0 is not None:
            guess[-1] = float(theta0)
        started = time.perf_counter()
        result = self.solver(x0=guess, p=[float(battery), *weights], lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        stats = self.solver.stats()
        vector = np.asarray(result['x'], dtype=float).ravel()
        return self._solution(vector, float(battery), stats['return_status'], int(stats['iter_count']),
                              time.perf_counter() - started)

    def _solution(self, vector, battery, status, iterations, seconds):
        node_slice, control_slice, theta_index = self._slices
        scaled = vector[node_slice].reshape(self.intervals + 1, 4)  # casadi stores columns: one node each
        # ipopt may leave a bound violated by its relaxation (~1e-11): the input is the admissible one.
        fractions = np.clip(vector[control_slice], -1.0, 1.0)
        nodes = scaled * self.scale
        plant = self.plant
        commands = fractions * plant.command_limit(battery)
        # The replay in numpy: the same interval map, evaluated by numpy from each node.
        (_phi, theta, phi_dot, theta_dot), lag = plant.interval(
            (0.0, nodes[:-1, 0], nodes[:-1, 1], nodes[:-1, 2]), nodes[:-1, 3], commands, battery)
        replayed = np.stack([theta, phi_dot, theta_dot, lag], axis=-1) / self.scale
        defect = float(np.max(np.abs(replayed - scaled[1:])))
        in_box = bool(np.all(np.abs(nodes[-1]) <= self.box.half_widths(plant) * (1.0 + 1e-6)))
        torque = plant.wheel_torque(nodes[:, 3], nodes[:, 1] - nodes[:, 2], battery)
        feasible = status in _CONVERGED and defect <= _DEFECT_TOLERANCE and in_box
        return OcpSolution(float(vector[theta_index]), battery, feasible, status, commands, nodes, defect,
                           float(np.max(np.abs(torque))), iterations, seconds, vector)


@dataclass(frozen=True)
class LimitResult:
    """Method 1 at one battery voltage.

    :param battery: supply [V].
    :param limit: largest θ0 found feasible by the bisection [rad].
    :param first_infeasible: the tested θ0 just above it that was not [rad] (``limit`` + at most
        the tolerance); NaN if the bracket reached the fall angle.
    :param optimum: θ0 of the direct maximisation [rad].
    :param solution: the :class:`OcpSolution` at ``limit``.
    :param solves: ipopt solves used.
    :param seconds: wall time [s].
    """

    battery: float
    limit: float
    first_infeasible: float
    optimum: float
    solution: OcpSolution
    solves: int
    seconds: float


def optimal_control_limit(problem, battery, tolerance=DEFAULT_TOLERANCE, bracket=OCP_BRACKET, warm=None):
    """Method 1: the largest θ0 from which :class:`RecoveryProblem` finds an input, by bisection.

    First the direct maximisation of θ0 (warm-started from ``warm``, e.g. the neighbouring
    battery's). Its θ* is only a local optimum, so the answer is the bisection's: the bracket
    [θ* − ``bracket``, θ* + ``bracket``] is checked at both ends and widened (doubling) until its low
    end is feasible and its high end is not, then halved to ``tolerance``. Each feasibility solve
    starts from the last feasible solution.

    :param problem: :class:`RecoveryProblem`.
    :param battery: supply [V].
    :param tolerance: bracket width at which to stop [rad].
    :param bracket: half-width of the first bracket around θ* [rad].
    :param warm: :class:`OcpSolution` to start the maximisation from.
    :returns: :class:`LimitResult`.
    """
    started = time.perf_counter()
    solves = 1
    best = problem.solve(battery, warm=warm)
    optimum = best.theta0 if best.feasible else 0.0
    # θ0 = 0 is feasible with no input at all (it starts in the box): the bracket's floor.
    feasible = best if best.feasible else None
    low, high = max(optimum - bracket, 0.0), min(optimum + bracket, problem.fall_angle)
    width = bracket
    while low > 0.0:
        trial = problem.solve(battery, low, warm=feasible or best)
        solves += 1
        if trial.feasible:
            feasible = trial
            break
        high, width = low, 2.0 * width
        low = max(low - width, 0.0)
    if low == 0.0 and (feasible is None or feasible.theta0 != 0.0):
        feasible = problem.solve(battery, 0.0)
        solves += 1
    width = bracket
    while high < problem.fall_angle:
        trial = problem.solve(battery, high, warm=feasible)
        solves += 1
        if not trial.feasible:
            break
        feasible, low = trial, high
        width *= 2.0
        high = min(high + width, problem.fall_angle)
    first_infeasible = high if high < problem.fall_angle else math.nan
    while math.isfinite(first_infeasible) and first_infeasible - low > tolerance:
        middle = 0.5 * (low + first_infeasible)
        trial = problem.solve(battery, middle, warm=feasible)
        solves += 1
        if trial.feasible:
            feasible, low = trial, middle
        else:
            first_infeasible = middle
    return LimitResult(float(battery), low, first_infeasible, optimum, feasible, solves, time.perf_counter() - started)


# ----------------------------------------------------------------------------------------------------
# Method 2: the full-battery push, its separatrix, and finishing with the LQR


def _multisection(test, low, high, tolerance, points):
    """Vectorised bracketing: ``test(tilts (B, P)) -> bool (B, P)``, True where the tilt passes.

    ``low`` passes (or is 0), ``high`` is the largest tilt considered. Returns (largest passing
    tested tilt, smallest failing tested tilt above it or NaN), shape (B,).
    """
    low, high = np.array(low, dtype=float), np.array(high, dtype=float)
    failed_tested = np.zeros(low.shape, dtype=bool)
    fractions = np.arange(1, points + 1) / points
    while True:
        tilts = low[:, None] + (high - low)[:, None] * fractions[None, :]
        passed = np.asarray(test(tilts), dtype=bool)
        failed = ~passed
        any_failed = failed.any(axis=1)
        first = np.where(any_failed, failed.argmax(axis=1), points)
        rows = np.arange(low.size)
        low = np.concatenate([low[:, None], tilts], axis=1)[rows, first]
        high = np.where(any_failed, tilts[rows, np.minimum(first, points - 1)], high)
        failed_tested |= any_failed
        if np.all(high - low <= tolerance):
            return low, np.where(failed_tested, high, np.nan)
        fractions = np.arange(1, points + 1) / (points + 1)


def separatrix_tilts(simulator, batteries, tolerance=DEFAULT_TOLERANCE / 10.0, duration=3.0, max_tilt=None, points=8):
    """Largest θ0 from which constant full command brings the body back through upright, per battery.

    From rest at θ0 > 0 the command is the full battery (or, for a torque lag, the full cap) toward
    the fall from the first sample on. Below the separatrix θ passes through 0 before |θ| reaches
    the fall angle (the body is caught, and would fall backwards if the push went on); above it the
    body falls forwards although the motors push their hardest. Exactly on it the flow runs into the
    saddle of :func:`full_voltage_equilibrium`.

    :param simulator: :class:`LoopSimulator`.
    :param batteries: supplies [V], shape (B,).
    :param tolerance: bracket width [rad].
    :param duration: simulated time per trial [s]; a trial still undecided then counts as not caught.
    :param max_tilt: largest θ0 tried [rad]; default just below the fall angle.
    :param points: trials per battery per round.
    :returns: (largest caught θ0, smallest not caught θ0 or NaN), each shape (B,) [rad].
    """
    batteries = np.atleast_1d(np.asarray(batteries, dtype=float))
    max_tilt = simulator.fall_angle * (1.0 - 1e-6) if max_tilt is None else max_tilt
    samples = simulator.samples_for(duration)

    def decided(state):
        # Caught (it then falls backwards under the push, so θ stays ≤ 0) or down.
        return (state[:, THETA] <= 0.0) | (np.abs(state[:, THETA]) > simulator.fall_angle)

    def caught(tilts):
        shape = tilts.shape
        volts = np.repeat(batteries, shape[1])
        full = volts if simulator.plant.lag_on == 'voltage' else np.full(volts.size, simulator.plant.torque_limit)
        result = simulator.run(tilt_starts(tilts.ravel()), np.zeros(4), duration, volts,
                               plan=np.repeat(full[:, None], samples, axis=1), until=decided)
        tilt = result.tilts
        never = tilt.shape[0]
        back, down = tilt <= 0.0, np.abs(tilt) > simulator.fall_angle
        first_back = np.where(back.any(axis=0), back.argmax(axis=0), never)
        first_down = np.where(down.any(axis=0), down.argmax(axis=0), never)
        return ((first_back < first_down) & (first_back < never)).reshape(shape)

    return _multisection(caught, np.zeros(batteries.size), np.full(batteries.size, max_tilt), tolerance, points)


def bang_bang_limit(robot, batteries, gain, lag_on='voltage', tolerance=DEFAULT_TOLERANCE, criterion=None,
                    window=FINISH_WINDOW, handoff_step=0.1, handoff_fine_step=0.01, handoff_max=2.0,
                    physics_step=1e-3, max_tilt=None):
    """Method 2: the separatrix of the full push, and the largest θ0 below it that a push-then-LQR finishes.

    The member with hand-over sample n1 commands the full battery (full cap for a torque lag) for
    the first n1 control samples, then hands over to the LQR ``gain`` run as the robot runs it
    (:class:`LoopSimulator`, wheel position reference taken at the hand-over). n1 = 0 is the LQR
    alone. A θ0 is *finished* when some n1 on a grid of ``handoff_step`` seconds up to
    ``handoff_max`` (then, for a θ0 below the separatrix none of them finishes, of
    ``handoff_fine_step``) meets
    ``criterion``. The cross-check is the largest finished θ0 below the separatrix's failing end,
    by multisection from [separatrix − ``window``, separatrix] (the window is lowered while its
    floor is not finished).

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param batteries: supplies [V], shape (B,).
    :param gain: K of the hand-over LQR (u = −Kx), shape (4,).
    :param lag_on: see :class:`Plant`.
    :param tolerance: bracket width [rad].
    :param criterion: :class:`RecoveryCriterion`; default the module's (1°, last 1 s of 5 s).
    :param max_tilt: largest θ0 tried for the separatrix [rad]; default just below the fall angle.
    :returns: dict of arrays, shape (B,) [rad, s]: ``separatrix`` (largest caught θ0),
        ``separatrix_failure``, ``limit`` (largest finished θ0), ``first_failure`` (NaN if none
        tested) and ``handoff`` (the first n1 that finishes at ``limit``, as a time).
    """
    criterion = RecoveryCriterion() if criterion is None else criterion
    batteries = np.atleast_1d(np.asarray(batteries, dtype=float))
    simulator = LoopSimulator(robot, lag_on, physics_step)
    period = simulator.control_period
    # The separatrix ten times finer than the rest: it is the window's ceiling.
    caught, not_caught = separatrix_tilts(simulator, batteries, tolerance=tolerance / 10.0, max_tilt=max_tilt)
    coarse = np.arange(0, round(handoff_max / period), max(1, round(handoff_step / period)))
    fine = np.arange(0, round(handoff_max / period), max(1, round(handoff_fine_step / period)))

    def first_finishing(tilts, volts, handoffs):
        """Index into ``handoffs`` of the first member that finishes each tilt, or −1."""
        plan_length = int(handoffs.max()) + 1
        members = handoffs.size
        full = np.repeat(volts, members) if lag_on == 'voltage' else np.full(volts.size * members,
                                                                            robot.drive.torque_limit)
        plan = np.where(np.arange(plan_length)[None, :] < np.tile(handoffs, volts.size)[:, None], full[:, None], np.nan)
        result = simulator.run(tilt_starts(np.repeat(tilts, members)), gain, criterion.horizon,
                               np.repeat(volts, members), plan=plan)
        finished = (criterion.judge(result)[0] == RECOVERED).reshape(volts.size, members)
        return np.where(finished.any(axis=1), finished.argmax(axis=1), -1)

    def finishing_handoff(tilts, volts, ceilings):
        """Hand-over time that finishes each tilt [s], NaN where none does (coarse grid, then fine).

        The fine grid only below the separatrix: above it no push catches the body, so ten times
        more members would only fail ten times more.
        """
        found = np.full(tilts.size, np.nan)
        index = first_finishing(tilts, volts, coarse)
        found[index >= 0] = coarse[index[index >= 0]] * period
        rest = np.flatnonzero((index < 0) & (tilts <= ceilings))
        if rest.size:
            index = first_finishing(tilts[rest], volts[rest], fine)
            found[rest[index >= 0]] = fine[index[index >= 0]] * period
        return found

    def finished(tilts):
        repeat = tilts.shape[1]
        found = finishing_handoff(tilts.ravel(), np.repeat(batteries, repeat), np.repeat(caught, repeat))
        return np.isfinite(found).reshape(tilts.shape)

    ceiling = np.where(np.isfinite(not_caught), not_caught, caught)
    floor = np.maximum(caught - window, 0.0)
    while True:  # lower the window's floor until it is finished (θ0 = 0 always is: it starts upright)
        unfinished = (floor > 0.0) & ~finished(floor[:, None])[:, 0]
        if not unfinished.any():
            break
        ceiling = np.where(unfinished, floor, ceiling)
        floor = np.where(unfinished, np.maximum(floor - 2.0 * window, 0.0), floor)
    limit, first_failure = _multisection(finished, floor, ceiling, tolerance, 3)
    handoff = finishing_handoff(limit, batteries, caught)
    return {'separatrix': caught, 'separatrix_failure': not_caught, 'limit': limit, 'first_failure': first_failure,
            'handoff': handoff}


# ----------------------------------------------------------------------------------------------------
# Bounds and comparisons


def full_voltage_equilibrium(robot, battery):
    """The saddle the limiting trajectory runs into: driving at constant speed under the full battery.

    With θ̇ = φ̈ = θ̈ = 0 eq. 21-24 leave τ0 = (β_m + β_r)·φ̇ (φ-row) and m·g·L·sin θ = τ0 − β_m·φ̇
    = β_r·φ̇ (θ-row): the rolling damping's drag is what the forward lean balances, and the motors'
    full-voltage torque n·k·(V − k_e·φ̇) is all used against the damping. So
    φ̇_e = n·k·V / (β_m + β_r + n·k·k_e) and sin θ_e = β_r·φ̇_e / (m·g·L); 4.26° at 23.7 rad/s for
    mr_struggles_v1_1 at 6 V.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param battery: supply [V].
    :returns: (θ_e [rad], φ̇_e [rad/s]); θ_e is NaN where no such lean exists.
    """
    body, motor, count = robot.body, GearedMotor(robot.motor), robot.motor.count
    gain = count * motor.torque_per_volt_at_stall
    wheel_rate = gain * battery / (body.bearing_damping + body.rolling_damping + gain * motor.back_emf_per_wheel_speed)
    sine = body.rolling_damping * wheel_rate / WheeledPendulum(body).gravity_term
    return (math.asin(sine) if abs(sine) <= 1.0 else math.nan), wheel_rate


def static_tilt_bound(robot, battery):
    """The tilt above which the stall torque cannot even stop the body's fall from accelerating, at rest [rad].

    At rest (φ̇ = θ̇ = 0) the Coriolis and damping terms of eq. 21-24 vanish, the relative speed is
    zero and the most the motors give is their stall torque τ_s = n·η·N·k_t·V/R_a. Eliminating φ̈
    from the two rows, (a·d − b²)·θ̈ = a·m·g·L·sin θ − (a + b)·τ0 with a = I_w + (m_w + m)R² + J_r,
    b = m·R·L·cos θ − J_r, d = I + m·L² + J_r: θ̈ ≤ 0 needs τ0 ≥ a·m·g·L·sin θ/(a + b), which grows
    with θ. Above the tilt where it equals τ_s no admissible torque holds the body even for an
    instant, so the recovery limit lies below it. Found as the root of θ̈(θ, τ_s) = 0 of
    :meth:`WheeledPendulum.accelerations` itself.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param battery: supply [V].
    :returns: the tilt [rad]; π/2 if the stall torque holds the body at every tilt.
    """
    from scipy.optimize import brentq

    dynamics = WheeledPendulum(robot.body)
    stall = robot.motor.count * GearedMotor(robot.motor).stall_torque(battery)

    def tilt_acceleration(theta):
        return dynamics.accelerations(float(theta), 0.0, 0.0, stall)[1]

    upper = math.pi / 2
    if tilt_acceleration(upper) <= 0.0:
        return upper
    return brentq(tilt_acceleration, 0.0, upper, xtol=1e-12)


def lqr_recovery_angles(robot, batteries, gain, lag_on='voltage', criterion=None, tolerance=DEFAULT_TOLERANCE):
    """The LQR's recovery angle per battery, on batch_sim and in the limit's own actuator model [rad].

    ``batch_sim``: :func:`~balbot_controller.recovery.recovery_angles` on
    :class:`~balbot_model.batch_sim.BatchSimulator` at its defaults (the set's 200 Hz, 1 ms RK4,
    torque command capped, lagged and clipped), the criterion and search of region_of_attraction:
    docs/paper.md's numbers. ``model``: the same search on :class:`LoopSimulator` with ``lag_on``,
    the model in which the limit is computed (equal to ``batch_sim`` for a torque lag).

    :returns: dict of arrays, shape (B,): ``batch_sim``, ``model``.
    """
    criterion = RecoveryCriterion() if criterion is None else criterion
    volts = np.atleast_1d(np.asarray(batteries, dtype=float))
    gains = np.tile(np.asarray(gain, dtype=float), (volts.size, 1))
    on_batch = recovery_angles(BatchSimulator(robot), gains, criterion, volts, tolerance=tolerance).angle
    if lag_on == 'torque':
        return {'batch_sim': on_batch, 'model': on_batch.copy()}
    same = recovery_angles(LoopSimulator(robot, lag_on), gains, criterion, volts, tolerance=tolerance).angle
    return {'batch_sim': on_batch, 'model': same}


def certify_terminal_box(robot, batteries, gain, box=None, lag_on='voltage', criterion=None):
    """Does the LQR, run as the robot runs it, recover from every corner of ``box``? One bool per battery.

    Near upright the loop is linear (it does not saturate from the box; the criterion checks
    that), so a trajectory from inside the box is a convex combination of those from its 16
    corners in (θ, φ̇, θ̇, lag): recovering from the corners covers the box. The default is twice
    :class:`RecoveryProblem`'s target box.

    :returns: bool array, shape (B,).
    """
    criterion = RecoveryCriterion() if criterion is None else criterion
    box = TerminalBox().scaled(2.0) if box is None else box
    simulator = LoopSimulator(robot, lag_on)
    volts = np.atleast_1d(np.asarray(batteries, dtype=float))
    states, lags = box.corners(simulator.plant)
    corners = states.shape[0]
    result = simulator.run(np.tile(states, (volts.size, 1)), gain, criterion.horizon, np.repeat(volts, corners),
                           initial_lag=np.tile(lags, volts.size))
    codes = criterion.judge(result)[0].reshape(volts.size, corners)
    return np.all(codes == RECOVERED, axis=1)


# ----------------------------------------------------------------------------------------------------
# Everything per battery, and the command


def physical_limits(robot, batteries=DEFAULT_BATTERIES, lag_on='voltage', horizon=DEFAULT_HORIZON,
                    tolerance=DEFAULT_TOLERANCE, jit=None, log=None):
    """Both methods, the LQR's recovery angles and the bounds, one row per battery.

    :param robot: :class:`~balbot_model.params.RobotParameters`.
    :param batteries: supplies [V].
    :param lag_on: see :class:`Plant`; method 1 only for ``'voltage'`` (its fields are None otherwise).
    :param horizon: method 1's horizon [s].
    :param tolerance: both methods' and the LQR search's resolution [rad].
    :param jit: see :class:`RecoveryProblem`.
    :param log: callable for progress lines, or None.
    :returns: (rows: list of dicts in SI [rad, V, s, N·m], summary dict).
    """
    log = log or (lambda _text: None)
    volts = np.asarray(batteries, dtype=float)
    gain, weights = shipped_gain(robot)
    seconds = {}

    started = time.perf_counter()
    method1 = [None] * volts.size
    if lag_on == 'voltage':
        problem = RecoveryProblem(robot, horizon, lag_on, jit=jit)
        warm = None
        for i in np.argsort(volts):  # neighbouring batteries warm-start each other
            method1[i] = optimal_control_limit(problem, volts[i], tolerance, warm=warm)
            warm = method1[i].solution
            log(f'  method 1, {volts[i]:.1f} V: {math.degrees(method1[i].limit):.3f} deg '
                f'({method1[i].solves} solves, {method1[i].seconds:.1f} s)')
    seconds['method_1'] = time.perf_counter() - started

    started = time.perf_counter()
    method2 = bang_bang_limit(robot, volts, gain, lag_on, tolerance)
    # The ceiling of batch_sim's own chain, against which its LQR angles (docs/paper.md) compare.
    chain = method2['separatrix'] if lag_on == 'torque' else separatrix_tilts(
        LoopSimulator(robot, 'torque'), volts, tolerance=tolerance / 10.0)[0]
    seconds['method_2'] = time.perf_counter() - started
    log(f'  method 2: {seconds["method_2"]:.1f} s')

    started = time.perf_counter()
    lqr = lqr_recovery_angles(robot, volts, gain, lag_on, tolerance=tolerance)
    certified = certify_terminal_box(robot, volts, gain, lag_on=lag_on) if lag_on == 'voltage' else None
    seconds['lqr'] = time.perf_counter() - started
    log(f'  LQR recovery angles and box certificate: {seconds["lqr"]:.1f} s')

    rows = []
    for i, volt in enumerate(volts):
        saddle_tilt, saddle_rate = full_voltage_equilibrium(robot, volt)
        first = method1[i]
        rows.append({
            'battery_v': float(volt),
            'limit': None if first is None else first.limit,
            'first_infeasible': None if first is None else first.first_infeasible,
            'optimum': None if first is None else first.optimum,
            'ocp_solves': None if first is None else first.solves,
            'peak_torque_nm': None if first is None else first.solution.peak_torque,
            'cross_check': float(method2['limit'][i]),
            'cross_check_failure': float(method2['first_failure'][i]),
            'separatrix': float(method2['separatrix'][i]),
            'batch_sim_separatrix': float(chain[i]),
            'handoff_s': float(method2['handoff'][i]),
            'lqr_recovery': float(lqr['batch_sim'][i]),
            'lqr_recovery_same_model': float(lqr['model'][i]),
            'static_bound': static_tilt_bound(robot, volt),
            'saddle_tilt': saddle_tilt,
            'saddle_wheel_rate': saddle_rate,
            'terminal_box_certified': None if certified is None else bool(certified[i]),
        })
    summary = {'gain': gain, 'weights': weights, 'seconds': seconds}
    return rows, summary


ANGLE_KEYS = ('limit', 'first_infeasible', 'optimum', 'cross_check', 'cross_check_failure', 'separatrix',
              'batch_sim_separatrix', 'lqr_recovery', 'lqr_recovery_same_model', 'static_bound', 'saddle_tilt')


def _degrees(value):
    return None if value is None or not math.isfinite(value) else math.degrees(value)


def _json_row(row):
    out = {'battery_v': row['battery_v'], 'limit_deg': _degrees(row['limit']),
           'cross_check_deg': _degrees(row['cross_check']), 'lqr_recovery_deg': _degrees(row['lqr_recovery'])}
    for key in ANGLE_KEYS:
        out.setdefault(f'{key}_deg', _degrees(row[key]))
    for key in ('ocp_solves', 'peak_torque_nm', 'handoff_s', 'saddle_wheel_rate', 'terminal_box_certified'):
        value = row[key]
        if isinstance(value, float) and not math.isfinite(value):
            value = None  # JSON has no NaN
        out[key if key != 'saddle_wheel_rate' else 'saddle_wheel_rate_rad_s'] = value
    return out


def _cell(value, digits=2):
    return '—' if value is None or not math.isfinite(value) else f'{math.degrees(value):.{digits}f}'


def table(rows):
    """The per-battery table (Markdown) [deg]."""
    header = ('| battery [V] | limit, optimal control [deg] | cross-check, full push + LQR [deg] | difference [deg] '
              '| separatrix [deg] | shipped LQR, same model [deg] | shipped LQR, batch_sim [deg] '
              "| batch_sim chain's separatrix [deg] | static bound [deg] |")
    lines = [header, '|' + ' --- |' * (header.count(' | ') + 1)]
    for row in rows:
        difference = None if row['limit'] is None else row['limit'] - row['cross_check']
        lines.append(f"| {row['battery_v']:.1f} | {_cell(row['limit'])} | {_cell(row['cross_check'])} | "
                     f"{_cell(difference, 3)} | {_cell(row['separatrix'])} | {_cell(row['lqr_recovery_same_model'])} | "
                     f"{_cell(row['lqr_recovery'])} | {_cell(row['batch_sim_separatrix'])} | "
                     f"{_cell(row['static_bound'], 1)} |")
    return '\n'.join(lines)


def plot(rows, path, lag_on, tolerance=None):
    """The shipped LQR's recovery angle against the limit over battery voltage, as a PNG.

    Top: the angles. Bottom: what the LQR leaves to the limit in the same model, and how much more
    batch_sim's chain (lag on the torque command) lets it recover.

    :param rows: :func:`physical_limits` rows.
    :param path: PNG to write.
    :param lag_on: the rows' lag model.
    :param tolerance: the searches' resolution [rad], shaded; None for none.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    volts = [row['battery_v'] for row in rows]

    def series(key):
        return np.array([np.nan if row[key] is None else math.degrees(row[key]) for row in rows])

    figure, (angles, gaps) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True, height_ratios=(3, 2),
                                          constrained_layout=True)
    ceiling = series('limit') if lag_on == 'voltage' else series('separatrix')
    if lag_on == 'voltage':
        angles.plot(volts, ceiling, 'o-', color='tab:red', label='physical limit (optimal control)')
    angles.plot(volts, series('cross_check'), 'x--', color='tab:orange', label='cross-check (full push + LQR)')
    angles.plot(volts, series('lqr_recovery_same_model'), 's:', color='tab:blue', mfc='none',
                label=f'shipped LQR, lag on the {lag_on}')
    angles.plot(volts, series('lqr_recovery'), 'd-', color='tab:green', mfc='none',
                label='shipped LQR on batch_sim (docs/paper.md)')
    angles.plot(volts, series('batch_sim_separatrix'), '--', color='tab:green', alpha=0.6,
                label="ceiling of batch_sim's chain (torque lag)")
    angles.set_ylabel('largest recovered start tilt [deg]')
    angles.set_title('Recovery: the shipped LQR against the physical limit')
    angles.grid(alpha=0.3)
    angles.legend(fontsize='small')
    gaps.axhline(0.0, color='k', lw=0.8)
    if tolerance is not None:
        gaps.axhspan(-math.degrees(tolerance), math.degrees(tolerance), color='0.85', label='search resolution')
    gaps.plot(volts, ceiling - series('lqr_recovery_same_model'), 's:', color='tab:blue', mfc='none',
              label=f'limit − shipped LQR (lag on the {lag_on})')
    gaps.plot(volts, series('lqr_recovery') - ceiling, 'd-', color='tab:green', mfc='none',
              label='shipped LQR on batch_sim − limit: where the lag acts')
    gaps.set_xlabel('battery voltage [V]')
    gaps.set_ylabel('difference [deg]')
    gaps.grid(alpha=0.3)
    gaps.legend(fontsize='small')
    figure.savefig(path, dpi=120)
    plt.close(figure)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        # One line and exit 2, as the other refusals.
        self.exit(2, f'{self.prog}: {message}\n')


def _refuse(message):
    print(f'physical_limit: {message}', file=sys.stderr)
    return 2


def parse_args(argv):
    parser = _Parser(prog='physical_limit', description=__doc__.splitlines()[0])
    parser.add_argument('--parameter-set', default='mr_struggles_v1_1', help='shipped set or YAML path')
    parser.add_argument('--battery', type=float, nargs='+', default=list(DEFAULT_BATTERIES), metavar='V',
                        help='battery voltages [V], within the Qik 2s9v1\'s 4.5-13.5 V (default 4.5 to 13.5 by 1.5)')
    parser.add_argument('--lag-on', choices=LAG_PLACES, default='voltage',
                        help="where the actuator lag acts (default voltage; 'torque' is batch_sim's chain, "
                             'method 2 only)')
    parser.add_argument('--horizon', type=float, default=DEFAULT_HORIZON,
                        help='optimal-control horizon [s] (default 3)')
    parser.add_argument('--tolerance', type=float, default=0.05, help='bisection resolution [deg] (default 0.05)')
    parser.add_argument('--no-jit', action='store_true', help='do not compile the derivatives with the C compiler')
    parser.add_argument('--json', action='store_true', help='print JSON instead of the table')
    parser.add_argument('--plot', metavar='FILE.png', help='write the LQR recovery angle against the limit')
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    low, high = BATTERY_RANGE
    for volt in args.battery:
        if not (math.isfinite(volt) and low <= volt <= high):
            return _refuse(f'battery {volt} V is outside the Qik 2s9v1\'s supply range {low}-{high} V')
    if not (math.isfinite(args.horizon) and args.horizon > 0.0):
        return _refuse(f'--horizon must be a finite number > 0 s, got {args.horizon}')
    if not (math.isfinite(args.tolerance) and args.tolerance > 0.0):
        return _refuse(f'--tolerance must be a finite number > 0 deg, got {args.tolerance}')
    try:
        robot = params.load(args.parameter_set)
    except params.ParameterError as error:
        return _refuse(str(error).splitlines()[0])

    started = time.perf_counter()
    log = (lambda text: print(text, file=sys.stderr)) if args.json else print
    log(f'{robot.name}: lag on the {args.lag_on}, {1.0 / robot.controller.control_period:.0f} Hz hold, '
        f'horizon {args.horizon:g} s, tolerance {args.tolerance:g} deg')
    rows, summary = physical_limits(robot, args.battery, args.lag_on, args.horizon, math.radians(args.tolerance),
                                    jit=False if args.no_jit else None, log=log)
    elapsed = time.perf_counter() - started
    if args.plot:
        plot(rows, args.plot, args.lag_on, math.radians(args.tolerance))
    if args.json:
        box = TerminalBox()
        print(json.dumps({
            'parameter_set': robot.name, 'lag_on': args.lag_on, 'horizon_s': args.horizon,
            'tolerance_deg': args.tolerance, 'shipped_gain': summary['gain'].tolist(),
            'shipped_weights': summary['weights'],
            'terminal_box': {'tilt_deg': math.degrees(box.tilt), 'tilt_rate_deg_s': math.degrees(box.tilt_rate),
                             'wheel_rate_rad_s': box.wheel_rate, 'drive_voltage_v': box.drive_voltage},
            'limits': [_json_row(row) for row in rows],
            'seconds': elapsed, 'seconds_by_part': summary['seconds'],
        }, indent=1))
        return 0
    print(table(rows))
    if args.lag_on == 'voltage':
        box = TerminalBox()
        failed = [row['battery_v'] for row in rows if not row['terminal_box_certified']]
        print(f'Terminal box |theta| <= {math.degrees(box.tilt):g} deg, |theta_dot| <= '
              f'{math.degrees(box.tilt_rate):g} deg/s, |phi_dot| <= {box.wheel_rate:g} rad/s, '
              f'|V_lag| <= {box.drive_voltage:g} V; the shipped LQR recovers from every corner of twice '
              f'that box: {"yes" if not failed else f"NO at {failed} V"}.')
    print(f'Shipped LQR K = [{", ".join(f"{k:.4g}" for k in summary["gain"])}]; computed in {elapsed:.0f} s '
          f'(method 1 {summary["seconds"]["method_1"]:.0f} s, method 2 {summary["seconds"]["method_2"]:.0f} s, '
          f'LQR {summary["seconds"]["lqr"]:.0f} s).')
    return 0


if __name__ == '__main__':
    sys.exit(main())
