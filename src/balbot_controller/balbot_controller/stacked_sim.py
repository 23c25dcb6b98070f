"""Many different robots in one closed-loop batch: BatchSimulator with a robot per row.

A speed-up behind one small interface, for :mod:`balbot_controller.robustness`:
:class:`balbot_model.batch_sim.BatchSimulator` integrates one robot model for
many initial states, and its cost is almost all per-step Python overhead (a
5 s run: 2.2-3 s here for 1 state or 256). :class:`StackedSimulator` is
BatchSimulator, ``run`` unchanged, with each row's parameters in arrays, so
one call integrates a whole chunk of drawn robots at every tilt (3.4 ms a
simulation at 1024 rows against ~600 ms one robot at a time); each row
computes exactly what ``BatchSimulator(drawn_robot).run`` computes (the
tests hold it to the bit). :func:`simulate_robots` is the one entry point.
"""

import math
from dataclasses import fields, replace

import numpy as np

from balbot_controller.recovery import tilt_starts
from balbot_model.batch_sim import DEFAULT_PHYSICS_STEP, BatchSimulator
from balbot_model.dynamics import WheeledPendulum
from balbot_model.motor import GearedMotor

__all__ = ['StackedSimulator', 'simulate_robots']


def _stack(instances):
    """One dataclass instance whose float fields are arrays over ``instances``; other fields must agree."""
    values = {}
    for item in fields(instances[0]):
        column = [getattr(instance, item.name) for instance in instances]
        if isinstance(column[0], float):
            values[item.name] = np.array(column, dtype=float)
        elif all(value == column[0] for value in column):
            values[item.name] = column[0]
        else:
            raise ValueError(f'{type(instances[0]).__name__}.{item.name} differs between the robots; '
                             'it cannot be stacked')
    return type(instances[0])(**values)


class StackedSimulator(BatchSimulator):
    """:class:`~balbot_model.batch_sim.BatchSimulator` over many robots, one per row.

    Row i of a :meth:`run` is robot ``robots[i]`` from ``initial_states[i]``:
    the body, motor and drive parameters become arrays over the rows (the
    dynamics and the motor model are elementwise, so they broadcast), and
    ``run`` is BatchSimulator's own. Two things are made per row by hand, so
    that a row computes the bits ``BatchSimulator(robots[i])`` computes:
    the model's constant terms come from each robot's own
    :class:`~balbot_model.dynamics.WheeledPendulum` and
    :class:`~balbot_model.motor.GearedMotor` (a float's ``**`` is C pow, an
    array's a product, which can differ in the last bit), and the lag's
    per-step decay exp(−h/T) of each row is ``math.exp`` of its own T
    (:meth:`step`).

    :param robots: one :class:`~balbot_model.params.RobotParameters` per row;
        the same control period and motor count throughout, and either all
        with an actuator lag > 0 or all without.
    :param physics_step, delay_samples, motor_limits, actuator_lag: as
        BatchSimulator's.
    """

    def __init__(self, robots, physics_step=DEFAULT_PHYSICS_STEP, delay_samples=0, motor_limits=True,
                 actuator_lag=True):
        robots = list(robots)
        if not robots:
            raise ValueError('need at least one robot')
        if any(r.controller.control_period != robots[0].controller.control_period for r in robots):
            raise ValueError('the robots of a stack must share one control period')
        stacked = replace(robots[0], body=_stack([r.body for r in robots]), motor=_stack([r.motor for r in robots]),
                          drive=_stack([r.drive for r in robots]))
        super().__init__(stacked, physics_step=physics_step, delay_samples=delay_samples, motor_limits=motor_limits,
                         actuator_lag=actuator_lag)
        self.robots = robots
        models = [WheeledPendulum(r.body) for r in robots]
        for name in ('wheel_term', 'coupling', 'body_term', 'gravity_term'):
            setattr(self.dynamics, name, np.array([getattr(model, name) for model in models]))
        motors = [GearedMotor(r.motor) for r in robots]
        for name in ('torque_per_volt_at_stall', 'back_emf_per_wheel_speed'):
            setattr(self.motor, name, np.array([getattr(motor, name) for motor in motors]))
        lags = np.broadcast_to(np.asarray(self.lag_time_constant, dtype=float), (len(robots),))
        self.lag_time_constants = lags
        if np.all(lags > 0.0):
            h = self.physics_step
            self.decay_half = np.array([math.exp(-(0.5 * h) / t) for t in lags])
            self.decay_full = np.array([math.exp(-h / t) for t in lags])
            # run() also calls lag_step once a sample with dt = 0, which leaves a positive lag's output as it
            # is whatever T; a scalar stand-in keeps that call scalar, the steps use each row's own decay.
            self.lag_time_constant = 1.0
        elif np.all(lags == 0.0):
            self.decay_half = self.decay_full = None
            self.lag_time_constant = 0.0
        else:
            raise ValueError('stack robots with an actuator lag and robots without one separately')

    def step(self, state, lagged, held, voltage):
        """BatchSimulator's RK4 step, with each row's own lag decay."""
        if self.decay_half is None:
            return super().step(state, lagged, held, voltage)
        h = self.physics_step
        # balbot_model.actuator.lag_step's exact solution, u + (y − u)·exp(−dt/T), one T per row
        lag_half = held + (lagged - held) * self.decay_half
        lag_end = held + (lagged - held) * self.decay_full
        k1 = self.derivative(state, lagged, voltage)
        k2 = self.derivative(state + 0.5 * h * k1, lag_half, voltage)
        k3 = self.derivative(state + 0.5 * h * k2, lag_half, voltage)
        k4 = self.derivative(state + h * k3, lag_end, voltage)
        return state + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), lag_end


def simulate_robots(robots, gain, tilts, criterion, physics_step=DEFAULT_PHYSICS_STEP, stacked=True):
    """Outcome codes (:data:`balbot_controller.recovery.OUTCOME_NAMES`) of each robot from each tilt at rest.

    Motor limits and the actuator lag on; each robot at its own battery voltage.

    :param robots: drawn :class:`~balbot_model.params.RobotParameters`, n of them.
    :param gain: K for u = −Kx, shape (4,), the same for every robot; or a policy of
        :meth:`BatchSimulator.run` (one row per robot and tilt: :class:`balbot_controller.mpc.MpcPolicy`).
    :param tilts: start tilts θ0 [rad], T of them.
    :param criterion: :class:`~balbot_controller.recovery.RecoveryCriterion`.
    :param physics_step: largest RK4 step [s].
    :param stacked: one :class:`StackedSimulator` batch over all robots and
        tilts; False runs ``BatchSimulator(robot).run`` once per robot (the
        reference, ~200× slower).
    :returns: int8 array, shape (n, T).
    """
    tilts = np.asarray(tilts, dtype=float)
    codes = np.empty((len(robots), tilts.size), dtype=np.int8)
    if not stacked:
        for i, robot in enumerate(robots):
            simulator = BatchSimulator(robot, physics_step=physics_step, motor_limits=True, actuator_lag=True)
            result = simulator.run(tilt_starts(tilts), gain, criterion.horizon, robot.drive.battery_voltage)
            codes[i] = criterion.judge(result)[0]
        return codes
    lagged = np.array([r.drive.actuator_time_constant > 0.0 for r in robots], dtype=bool)
    for group in (np.flatnonzero(lagged), np.flatnonzero(~lagged)):  # a stack needs one kind of lag
        if group.size == 0:
            continue
        rows = [robots[i] for i in group for _tilt in tilts]  # sample-major: row = sample * T + tilt
        simulator = StackedSimulator(rows, physics_step=physics_step, motor_limits=True, actuator_lag=True)
        starts = tilt_starts(np.tile(tilts, group.size))
        voltage = np.array([r.drive.battery_voltage for r in rows])
        result = simulator.run(starts, gain, criterion.horizon, voltage)
        codes[group] = criterion.judge(result)[0].reshape(group.size, tilts.size)
    return codes
