"""The physical recovery limit (issue 27): the model, both methods, their agreement, the bounds, the command."""

import json
import math

import numpy as np
import pytest

from balbot_controller import physical_limit as pl
from balbot_controller.lqr_design import shipped_gain
from balbot_controller.recovery import RECOVERED, RecoveryCriterion, tilt_starts
from balbot_model import params
from balbot_model.batch_sim import BatchSimulator
from balbot_model.dynamics import WheeledPendulum, rk4_step
from balbot_model.motor import GearedMotor

# 2 s is as long as the limit needs (it is the same to 1e-3 deg at 1.5-4 s) and keeps the
# problem's compilation and solves to a few seconds.
HORIZON = 2.0


@pytest.fixture(scope='module')
def robot():
    return params.load('mr_struggles_v1_1')


@pytest.fixture(scope='module')
def gain(robot):
    return shipped_gain(robot)[0]


@pytest.fixture(scope='module')
def problem(robot):
    return pl.RecoveryProblem(robot, horizon=HORIZON, jit_flags=('-O0',))  # compiles in 3 s instead of 7


@pytest.fixture(scope='module')
def best(problem):
    """θ0 maximised at 6 V."""
    solution = problem.solve(6.0)
    assert solution.feasible, solution.status
    return solution


def test_the_shipped_gain_is_the_robot_files(gain):
    weights = shipped_gain(params.load('mr_struggles_v1_1'))[1]
    assert (weights['state_weights'], weights['input_weight']) == ([1e-6, 1e-3, 1e-5, 1e-5], 1.0)
    assert gain.shape == (4,) and gain[1] < 0.0  # u = −Kx pushes toward the lean


def test_the_torque_lag_loop_is_batch_sim(robot, gain):
    """lag_on='torque' is batch_sim's chain (cap, lag, clip), so the LQR angles compare within one model."""
    starts = tilt_starts(np.radians([5.0, 15.0, 19.0, 25.0]))
    reference = BatchSimulator(robot).run(starts, gain, 1.0, 6.0)
    ours = pl.LoopSimulator(robot, 'torque').run(starts, gain, 1.0, 6.0)
    np.testing.assert_array_equal(ours.states, reference.states)
    np.testing.assert_array_equal(ours.saturated, reference.saturated)
    np.testing.assert_array_equal(ours.fallen, reference.fallen)


def test_the_plant_is_the_ode_that_rk4_step_converges_to(robot):
    """balbot_model.dynamics.rk4_step with the motor torque held over ever finer steps approaches Plant.interval."""
    dynamics, motor = WheeledPendulum(robot.body), GearedMotor(robot.motor)
    lag, count = robot.drive.actuator_time_constant, robot.motor.count
    volts = np.where(np.arange(40) < 20, 6.0, -3.0)  # 0.2 s: the full push, then a brake
    ours = pl.LoopSimulator(robot, 'voltage').run(tilt_starts([math.radians(10.0)]), np.zeros(4), 0.2, 6.0,
                                                  plan=volts[None, :]).final_states[0]

    def reference(dt):
        state, voltage = np.array([0.0, math.radians(10.0), 0.0, 0.0]), 0.0
        for command in volts:
            for _ in range(round(0.005 / dt)):
                middle = command + (voltage - command) * math.exp(-0.5 * dt / lag)
                state = rk4_step(dynamics, state, count * motor.wheel_torque(middle, state[2] - state[3]), dt)
                voltage = command + (voltage - command) * math.exp(-dt / lag)
        return state

    coarse, fine = np.abs(reference(1e-4) - ours), np.abs(reference(5e-5) - ours)
    assert np.all(fine < 1e-3)
    np.testing.assert_allclose(coarse / fine, 2.0, rtol=0.1)  # first order in the held torque: the gap halves


def test_an_optimal_input_replays_upright_in_numpy_and_the_lqr_then_holds(robot, problem, best, gain):
    """Below the limit: the solution's own voltages, replayed open loop, end in the box; the LQR then holds."""
    solution = problem.solve(6.0, best.theta0 - math.radians(1.0), warm=best)
    assert solution.feasible, solution.status
    assert np.all(np.abs(solution.commands) <= 6.0)
    simulator = pl.LoopSimulator(robot, 'voltage')
    replay = simulator.run(tilt_starts([solution.theta0]), np.zeros(4), HORIZON, 6.0,
                           plan=solution.commands[None, :])
    assert not replay.fallen[0]
    end = replay.final_states[0]
    certified = pl.TerminalBox().scaled(2.0)
    assert abs(end[1]) <= certified.tilt and abs(end[2]) <= certified.wheel_rate
    assert abs(end[3]) <= certified.tilt_rate
    # The same voltages, then the shipped LQR: recovered in the sense of balbot_controller.recovery.
    criterion = RecoveryCriterion(horizon=HORIZON + 2.0, dwell=1.0)
    held = simulator.run(tilt_starts([solution.theta0]), gain, criterion.horizon, 6.0,
                         plan=solution.commands[None, :])
    assert criterion.judge(held)[0][0] == RECOVERED


def test_clearly_above_the_limit_there_is_no_input(problem, best):
    assert not problem.solve(6.0, best.theta0 + math.radians(1.0), warm=best).feasible


def test_the_limit_grows_with_the_battery(problem, best):
    low = problem.solve(4.5, warm=best)
    high = problem.solve(9.0, warm=best)
    assert low.feasible and high.feasible
    assert low.theta0 < best.theta0 < high.theta0
    assert high.peak_torque < problem.plant.torque_limit  # the controller's cap never binds on the motors


def test_the_limit_is_not_below_the_lqrs_recovery_angle(robot, gain, best):
    """The shipped LQR is one admissible input: in the same model it fails just above the limit."""
    tilts = [best.theta0 - math.radians(0.5), best.theta0 + math.radians(0.05)]
    result = pl.LoopSimulator(robot, 'voltage').run(tilt_starts(tilts), gain, 5.0, 6.0)
    codes = RecoveryCriterion().judge(result)[0]
    assert codes[0] == RECOVERED  # and it comes close (docs/paper.md: the motors set the ceiling)
    assert codes[1] != RECOVERED


def test_batch_sims_lqr_is_within_its_own_chains_limit(robot, gain):
    """docs/paper.md's angle is on batch_sim, whose lag acts on the torque command: its own (higher) ceiling."""
    search = {'tolerance': math.radians(0.05), 'duration': 2.0, 'max_tilt': math.radians(30.0)}
    caught, failed = pl.separatrix_tilts(pl.LoopSimulator(robot, 'torque'), [6.0], **search)
    tilts = [caught[0] - math.radians(0.5), failed[0] + math.radians(0.01)]
    codes = RecoveryCriterion().judge(BatchSimulator(robot).run(tilt_starts(tilts), gain, 5.0, 6.0))[0]
    assert codes[0] == RECOVERED and codes[1] != RECOVERED
    voltage_lag, _ = pl.separatrix_tilts(pl.LoopSimulator(robot, 'voltage'), [6.0], **search)
    assert caught[0] > voltage_lag[0]  # the capped torque command reaches the clip faster than the motor


def test_the_static_bound_is_derived_from_the_equations_of_motion_and_bounds_the_limit(robot, best):
    dynamics = WheeledPendulum(robot.body)
    body = robot.body
    previous = 0.0
    for volts in (4.5, 6.0, 9.0):
        bound = pl.static_tilt_bound(robot, volts)
        stall = robot.motor.count * GearedMotor(robot.motor).stall_torque(volts)
        assert dynamics.accelerations(bound, 0.0, 0.0, stall)[1] == pytest.approx(0.0, abs=1e-8)
        a = dynamics.wheel_term
        b = body.mass * body.wheel_radius * body.com_height * math.cos(bound) - body.geared_rotor_inertia
        assert a * dynamics.gravity_term * math.sin(bound) / (a + b) == pytest.approx(stall, rel=1e-9)
        assert bound > previous
        previous = bound
    assert best.theta0 < pl.static_tilt_bound(robot, 6.0)


def test_the_limiting_trajectory_runs_into_the_full_voltage_saddle(robot, best):
    """At the limit the full push only just stops the fall: the body comes to rest at the saddle's lean."""
    tilt, wheel_rate = pl.full_voltage_equilibrium(robot, 6.0)
    distance = np.hypot((best.nodes[:, 0] - tilt) / math.radians(0.2), (best.nodes[:, 1] - wheel_rate) / 0.5)
    assert distance.min() < 1.0
    assert np.all(best.commands[: np.argmin(distance)] > 0.99 * 6.0)  # full battery all the way there


def test_the_two_methods_agree(robot, gain, best):
    found = pl.bang_bang_limit(robot, [6.0], gain, tolerance=math.radians(0.25), window=math.radians(0.3),
                               criterion=RecoveryCriterion(horizon=3.0, dwell=1.0), max_tilt=math.radians(30.0))
    assert found['separatrix'][0] == pytest.approx(best.theta0, abs=math.radians(0.05))
    assert found['limit'][0] == pytest.approx(best.theta0, abs=math.radians(0.5))
    assert found['limit'][0] <= found['separatrix_failure'][0]


def test_the_terminal_box_is_inside_the_region_where_the_lqr_holds(robot, gain):
    assert pl.certify_terminal_box(robot, [4.5, 13.5], gain).all()


def test_method_1_refuses_the_torque_lag(robot):
    with pytest.raises(ValueError, match='lag_on'):
        pl.RecoveryProblem(robot, lag_on='torque')


@pytest.mark.parametrize('argv', [
    ['--battery', '4.4'], ['--battery', '13.6'], ['--battery', 'nan'], ['--battery', 'inf'],
    ['--battery', '6', '-1'], ['--parameter-set', 'no_such_set'], ['--battery', 'six'], ['--horizon', '0'],
])
def test_refusals_are_one_line_and_exit_2(argv, capsys):
    try:
        code = pl.main(argv)
    except SystemExit as exit_:
        code = exit_.code
    assert code == 2
    error = capsys.readouterr().err
    assert error.count('\n') == 1 and error.startswith('physical_limit: ')


def test_the_command_prints_json_and_plots(robot, monkeypatch, capsys, tmp_path):
    """The command's output around physical_limits (computed elsewhere in this file), on two fake rows."""

    def fake(robot_, batteries, lag_on, horizon, tolerance, jit=None, log=None):
        rows = []
        for volts in batteries:
            row = {key: math.radians(volts) for key in pl.ANGLE_KEYS}
            row.update(battery_v=volts, ocp_solves=5, peak_torque_nm=0.05, handoff_s=0.0, saddle_wheel_rate=20.0,
                       terminal_box_certified=True)
            rows.append(row)
        return rows, {'gain': np.zeros(4), 'weights': ((1e-6, 1e-3, 1e-5, 1e-5), 1.0),
                      'seconds': {'method_1': 1.0, 'method_2': 1.0, 'lqr': 1.0}}

    monkeypatch.setattr(pl, 'physical_limits', fake)
    figure = tmp_path / 'limit.png'
    assert pl.main(['--battery', '6', '9', '--json', '--plot', str(figure)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [row['battery_v'] for row in report['limits']] == [6.0, 9.0]
    assert {'limit_deg', 'cross_check_deg', 'lqr_recovery_deg'} <= set(report['limits'][0])
    assert report['limits'][0]['limit_deg'] == pytest.approx(6.0)
    assert figure.stat().st_size > 10_000
    assert pl.main(['--battery', '6']) == 0
    assert '| 6.0 | 6.00 | 6.00 | 0.000 |' in capsys.readouterr().out
