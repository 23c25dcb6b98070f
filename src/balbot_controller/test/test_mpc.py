"""The MPC (issue 27): the LQR where no limit binds, never outside the battery, at the physical limit, its fallback."""

import math

import numpy as np
import pytest

from balbot_controller import mpc as mpc_module
from balbot_controller import physical_limit as pl
from balbot_controller.balance_controller import BalanceController
from balbot_controller.lqr_design import shipped_gain
from balbot_controller.mpc import V_LAG, MpcLaw, MpcPolicy, VoltageMpc
from balbot_controller.recovery import RECOVERED, RecoveryCriterion, recovery_angles, tilt_starts
from balbot_model import params
from balbot_model.motor import GearedMotor

TOLERANCE = math.radians(0.05)


@pytest.fixture(scope='module')
def robot():
    return params.load('mr_struggles_v1_1')


@pytest.fixture(scope='module')
def weights(robot):
    return shipped_gain(robot)[1]  # the robot file's: what mpc_node runs with


@pytest.fixture
def controller(robot, weights):
    return VoltageMpc(robot, state_weights=weights['state_weights'], input_weight=weights['input_weight'])


def test_where_no_limit_binds_the_plan_is_the_discrete_lqr(controller, monkeypatch):
    state = [0.01, math.radians(0.5), 0.0, 0.05]
    step = controller.solve(state)
    z = np.append(state, 0.0)
    assert not step.fallback and not step.saturated and step.iterations == 0  # no QP needed
    assert step.voltage == pytest.approx(-controller.gain @ z, rel=1e-6, abs=1e-9)
    assert abs(step.voltage) < 0.5 * controller.battery
    # DAQP, made to solve it, finds the same plan: the shortcut is the QP's own minimum.
    monkeypatch.setattr(controller.qp, 'unconstrained', np.full_like(controller.qp.unconstrained, 1e3))
    solved = controller.solve(state)
    assert solved.iterations >= 0 and solved.voltage == pytest.approx(step.voltage, rel=1e-6, abs=1e-9)


def test_the_torque_is_what_the_planned_voltage_drives_at_the_wheel_speed(robot, controller):
    state = [0.0, math.radians(10.0), 3.0, -1.0]
    step = controller.solve(state)
    motor = GearedMotor(robot.motor)
    expected = robot.motor.count * motor.wheel_torque(step.voltage, 3.0 - (-1.0))
    assert step.torque == pytest.approx(expected, rel=1e-12)


def test_no_command_is_ever_outside_the_battery(robot, weights):
    # From upright to past the limit (the robot falls from 25 and 30 deg), at 6 V and at a flat 4.5 V.
    for battery in (6.0, 4.5):
        planner = VoltageMpc(robot, battery=battery, state_weights=weights['state_weights'],
                             input_weight=weights['input_weight'])
        policy = MpcPolicy(planner)
        tilts = np.radians([1.0, 10.0, 17.0, 25.0, 30.0])
        pl.LoopSimulator(robot, 'voltage').run(tilt_starts(tilts), policy, 2.0, battery)
        voltages = np.array([s.voltage for s in policy.steps])
        assert len(voltages) > 500
        assert np.all(np.abs(voltages) <= battery)
        assert np.any(np.abs(voltages) == battery)  # the large tilts plan at the limit


def test_it_recovers_within_95_percent_of_the_physical_limit(robot, weights):
    # The voltage-lagged loop, the physical limit's model. Its upper bound (the full-voltage separatrix,
    # physical_limit's method 2) is 18.57 deg at 6 V; the shipped LQR reaches 18.56 deg there too.
    simulator = pl.LoopSimulator(robot, 'voltage')
    coarse = math.radians(0.2)
    bound, _ = pl.separatrix_tilts(simulator, [6.0], tolerance=coarse, duration=2.0, max_tilt=math.radians(22.0))
    policy = MpcPolicy(VoltageMpc(robot, state_weights=weights['state_weights'],
                                  input_weight=weights['input_weight']))
    angle = recovery_angles(simulator, policy, RecoveryCriterion(), tolerance=coarse,
                            max_tilt=math.radians(22.0)).angle[0]
    assert angle >= 0.95 * bound[0], (math.degrees(angle), math.degrees(bound[0]))
    assert angle <= bound[0] + coarse  # nothing recovers past the physical limit
    assert not any(s.fallback for s in policy.steps)


def test_a_late_solve_falls_back_to_the_clipped_lqr_and_is_counted(robot, controller):
    late = VoltageMpc(robot, time_limit=1e-9)
    state = [0.0, math.radians(20.0), 0.0, 0.0]
    step = late.solve(state)
    assert step.fallback and step.why == 'late' and late.fallbacks == 1
    assert step.voltage == pytest.approx(np.clip(-late.gain @ np.append(state, 0.0), -6.0, 6.0))
    assert step.voltage == 6.0  # the LQR asks for far more than the battery: clipped


def test_a_failed_solve_falls_back_and_is_counted(robot, controller, monkeypatch):
    law = MpcLaw(controller)
    monkeypatch.setattr(mpc_module.daqp, 'solve', lambda *a, **k: (np.full(80, np.nan), 0.0, -1, {}))
    torque = law.torque([0.0, math.radians(20.0), 0.0, 0.0], 0.0)  # far enough out that the QP is solved
    assert law.last_step.fallback and law.last_step.why == 'failed'
    assert law.fallbacks == {'failed': 1, 'late': 0} and law.solves == 1
    assert math.isfinite(torque) and abs(law.last_step.voltage) <= controller.battery


def test_the_lag_state_follows_the_applied_voltage_between_the_states_stamps(robot, controller):
    law = MpcLaw(controller)
    first = law.torque([0.0, math.radians(15.0), 0.0, 0.0], 10.0)
    applied = law.last_step.voltage
    assert controller.lag_voltage == 0.0 and first != 0.0
    law.torque([0.0, math.radians(15.0), 0.0, 0.0], 10.005)  # 5 ms later: the lag ran with V_0 held
    lag = robot.drive.actuator_time_constant
    assert controller.lag_voltage == pytest.approx(applied * (1.0 - math.exp(-0.005 / lag)), rel=1e-12)
    law.reset()  # arming again: motors from rest
    assert controller.lag_voltage == 0.0 and law.last_stamp is None


def test_the_balance_controller_saturates_and_latches_the_law_as_it_does_minus_kx(controller):
    law = MpcLaw(controller)
    balance = BalanceController(law.gain, 0.01, math.radians(45.0), law)
    assert balance.compute([0.0, 0.3, 0.0, 0.0], 0.0, 0.0).reason == 'disarmed'
    assert law.solves == 0  # disarmed: no plan
    balance.arm()
    output = balance.compute([0.0, 0.3, 0.0, 0.0], 0.0, 0.0)
    assert output.torque == 0.01 and output.saturated
    assert balance.compute([0.0, 1.0, 0.0, 0.0], 0.0, 0.005).reason == 'fallen'
    assert law.gain.shape == (V_LAG + 1,)


@pytest.mark.parametrize('arguments, phrase', [
    ({'horizon': 0.0}, 'horizon must be at least one control period'),
    ({'horizon': math.nan}, 'horizon must be at least one control period'),
    ({'battery': -1.0}, 'battery must be a positive voltage'),
    ({'state_weights': [1.0, math.nan, 1.0, 1.0]}, 'weights must be finite'),
    ({'input_weight': 0.0}, 'R > 0'),
])
def test_bad_settings_are_refused_with_the_reason(robot, arguments, phrase):
    with pytest.raises(ValueError, match=phrase):
        VoltageMpc(robot, **arguments)


def test_the_recovery_set_from_rest_is_the_lqrs(robot, weights):
    # The finding of issue 27 (docs/paper.md): the shipped LQR is at the physical limit already, so planning
    # within the voltage recovers from no tilt it does not. Both on the voltage-lagged loop, 0.05 deg apart.
    simulator = pl.LoopSimulator(robot, 'voltage')
    gain = shipped_gain(robot)[0]
    policy = MpcPolicy(VoltageMpc(robot, state_weights=weights['state_weights'],
                                  input_weight=weights['input_weight']))
    tilts = np.radians([18.45, 18.5, 18.6, 18.65])
    criterion = RecoveryCriterion()
    lqr = criterion.judge(simulator.run(tilt_starts(tilts), gain, criterion.horizon))[0]
    mpc = criterion.judge(simulator.run(tilt_starts(tilts), policy, criterion.horizon))[0]
    assert list(lqr == RECOVERED) == list(mpc == RECOVERED) == [True, True, False, False]
