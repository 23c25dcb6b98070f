"""Region of attraction under motor limits: the criterion, the search and the command."""

import json
import math

import control
import numpy as np
import pytest

from balbot_controller import region_of_attraction as roa
from balbot_controller.lqr_design import design_lqr
from balbot_controller.recovery import (
    FELL,
    RECOVERED,
    UNSETTLED,
    RecoveryCriterion,
    recovers,
    recovery_angles,
    tilt_starts,
)
from balbot_controller.roa_sweeps import DEFAULT_VOLTAGES
from balbot_controller.sampled_loop import sampled_loop_radius
from balbot_controller.weight_search import TABLE3_FIRST_ROW_GAIN
from balbot_model import params
from balbot_model.batch_sim import BatchResult, BatchSimulator
from balbot_model.dynamics import WheeledPendulum
from balbot_model.linearization import linearize

# Weights whose LQR settles within the motor limits at 200 Hz (a weight-search result).
SETTLING_WEIGHTS = ((2e-5, 1.5e-3, 3.7e-5, 1.76e-2), 1.0)
QUICK = RecoveryCriterion(horizon=2.0, dwell=0.7)  # short enough for the unit subset, long enough to settle
# RK4 steps of 2.5 ms (half a control period, half the actuator lag) where a test compares the search with
# itself: 2.5 times fewer steps than the 1 ms default, for the unit subset's minute.
COARSE_STEP = 2.5e-3


@pytest.fixture(scope='module')
def robot():
    return params.load('mr_struggles_v1_1')


@pytest.fixture(scope='module')
def model(robot):
    return linearize(WheeledPendulum(robot.body))


@pytest.fixture(scope='module')
def settling_gain(model):
    return design_lqr(model, *SETTLING_WEIGHTS).gain


def synthetic_result(tilts, saturated, fallen):
    """A BatchResult with the given θ(t_k) (S+1, N) and saturation (S, N)."""
    tilts = np.asarray(tilts, dtype=float)
    states = np.zeros(tilts.shape + (4,))
    states[..., 1] = tilts
    steps = tilts.shape[0] - 1
    zeros = np.zeros((steps, tilts.shape[1]))
    return BatchResult(np.arange(steps + 1) * 0.5, states, zeros, zeros, np.asarray(saturated), np.asarray(fallen))


def test_criterion_needs_upright_and_unsaturated_over_the_dwell():
    criterion = RecoveryCriterion(band=math.radians(1.0), horizon=2.0, dwell=1.0)
    degree = math.radians(1.0)
    # t = 0, 0.5, 1.0, 1.5, 2.0; the dwell is t >= 1.0.
    tilts = np.array([
        [0.3, 0.3, 0.3, 0.3, 0.3],            # settled
        [0.3, 2.0, 0.9, 0.9, 0.9],            # out of band before the dwell only: settled
        [0.3, 0.3, 0.3, 1.2, 0.3],            # leaves the band inside the dwell
        [0.3, 0.3, 0.3, 0.3, 0.3],            # in band, but the torque is pinned at the limit
        [0.3, 0.3, 0.3, 0.3, 0.3],            # fallen at some point
    ]).T * degree
    saturated = np.zeros((4, 5), dtype=bool)
    saturated[0, 1] = True                  # before the dwell: allowed
    saturated[3, 3] = True
    fallen = np.array([False, False, False, False, True])
    codes, amplitude = criterion.judge(synthetic_result(tilts, saturated, fallen))
    assert codes.tolist() == [RECOVERED, RECOVERED, UNSETTLED, UNSETTLED, FELL]
    np.testing.assert_allclose(np.degrees(amplitude), [0.3, 0.9, 1.2, 0.3, 0.3])


def test_criterion_rejects_nonsense():
    with pytest.raises(ValueError, match='dwell'):
        RecoveryCriterion(horizon=1.0, dwell=2.0)
    with pytest.raises(ValueError, match='band'):
        RecoveryCriterion(band=0.0)


def test_bisection_agrees_with_direct_check_inside_and_outside(robot, settling_gain):
    simulator = BatchSimulator(robot, physics_step=COARSE_STEP)
    tolerance = math.radians(0.05)
    found = recovery_angles(simulator, settling_gain, QUICK, tolerance=tolerance)
    angle, failure = found.angle[0], found.first_failure[0]
    assert 0.0 < angle < failure <= angle + tolerance
    fresh = BatchSimulator(robot, physics_step=COARSE_STEP)
    inside = recovers(fresh, settling_gain, [angle - tolerance, angle], QUICK)
    outside = recovers(fresh, settling_gain, [failure, failure + tolerance], QUICK)
    assert inside.tolist() == [RECOVERED] * 2
    assert RECOVERED not in outside.tolist()
    # Plain bisection (one point per round) finds the same boundary.
    bisected = recovery_angles(simulator, settling_gain, QUICK, tolerance=tolerance, points_per_round=1)
    assert bisected.angle[0] == pytest.approx(angle, abs=tolerance)


def test_search_over_several_controllers_equals_one_at_a_time(robot, model, settling_gain):
    simulator = BatchSimulator(robot, physics_step=COARSE_STEP)
    gains = np.array([settling_gain, design_lqr(model).gain, 0.5 * settling_gain])
    together = recovery_angles(simulator, gains, QUICK, tolerance=math.radians(0.2))
    for i, gain in enumerate(gains):
        alone = recovery_angles(simulator, gain, QUICK, tolerance=math.radians(0.2))
        assert alone.angle[0] == together.angle[i]


def test_sampled_loop_radius_matches_python_control(model, settling_gain):
    for gain in (settling_gain, design_lqr(model).gain):
        discrete = control.c2d(control.ss(model.A, model.B, np.eye(4), np.zeros((4, 1))), 0.005, method='zoh')
        expected = np.max(np.abs(np.linalg.eigvals(discrete.A - discrete.B @ gain[None, :])))
        assert sampled_loop_radius(model, gain, 0.005) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize(('lag', 'delay'), [(True, 1), (False, 2), (True, 0)])
def test_sampled_loop_radius_predicts_small_signal_growth(robot, model, lag, delay):
    gain = design_lqr(model, (1e-3, 1e-2, 1e-4, 1e-4), 1.0).gain
    simulator = BatchSimulator(robot, delay_samples=delay, motor_limits=False, actuator_lag=lag)
    radius = sampled_loop_radius(model, gain, 0.005, simulator.lag_time_constant, delay)
    result = simulator.run(tilt_starts([1e-6]), gain, 2.0)
    growth = np.abs(result.tilts[-50:, 0]).max() / 1e-6
    assert (growth < 1e-2) if radius < 0.99 else (growth > 1e2 or result.fallen[0])


def test_motor_limits_take_away_the_papers_10_degrees(robot, model):
    paper_design = design_lqr(model).gain  # eq. 35-36 on the robot as built
    criterion = RecoveryCriterion(horizon=1.5, dwell=0.5)
    ten_degrees = [math.radians(10.0)]
    # The paper's setting: (nearly) continuous control, no motor limits, no lag (Fig. 12).
    ideal = BatchSimulator(robot, control_period=1e-4, physics_step=1e-4, motor_limits=False, actuator_lag=False)
    assert recovers(ideal, paper_design, ten_degrees, criterion)[0] == RECOVERED
    # The robot: 200 Hz, two A-Max 16 at 6 V. It does not fall but never settles.
    limited = BatchSimulator(robot)
    assert recovers(limited, paper_design, ten_degrees, criterion)[0] == UNSETTLED
    # Table 3's printed K was designed for paper_a1; on the robot as built it falls from 1 degree (in about 3.5 s).
    table3 = np.array(TABLE3_FIRST_ROW_GAIN)
    assert recovers(limited, table3, [math.radians(1.0)], RecoveryCriterion())[0] == FELL


def test_more_battery_voltage_recovers_from_more_tilt(robot, settling_gain):
    simulator = BatchSimulator(robot)
    found = recovery_angles(simulator, np.tile(settling_gain, (3, 1)), QUICK, battery_voltage=[4.5, 6.0, 9.0],
                                tolerance=math.radians(0.2))
    assert found.angle[0] + math.radians(1.0) < found.angle[1] < found.angle[2] - math.radians(1.0)


def test_command_writes_tables_and_plots(tmp_path, capsys):
    out = tmp_path / 'roa'
    roa.main(['--out', str(out), '--search-candidates', '4', '--sweeps', 'voltage', '--map-size', '4', '3',
              '--horizon', '2', '--dwell', '0.5', '--tolerance', '0.5', '--physics-step', str(COARSE_STEP)])
    summary = json.loads((out / 'summary.json').read_text())
    rows = {row['controller']: row for row in summary['side_by_side']}
    paper = rows['paper design (eq. 35-36 on this model)']
    best = rows['best K (weight search)']
    assert paper['recovery_deg'] == 0.0 and paper['sampled_loop_radius'] > 1.0
    assert best['recovery_deg'] > 5.0 and best['sampled_loop_radius'] < 1.0
    assert len(summary['voltage_sweep']) == 2 * len(DEFAULT_VOLTAGES)
    for name in ('summary.md', 'side_by_side.csv', 'voltage_sweep.csv', 'weight_search.csv'):
        assert (out / name).stat().st_size > 0
    for name in ('map.png', 'sweeps.png'):
        assert (out / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert 'best K (weight search)' in capsys.readouterr().out


def test_command_rejects_bad_options():
    with pytest.raises(SystemExit):
        roa.main(['--horizon', '-1'])
    with pytest.raises(SystemExit):
        roa.main(['--sweeps', 'com,bogus'])


def test_the_robots_controller_alone_prints_its_angles_as_json(capsys):
    # Coarse (1 deg) for speed: test_mpc checks the MPC against the physical limit (18.57 deg at 6 V) finely.
    angles = roa.main(['--controller', 'mpc', '--lag-on', 'voltage', '--json', '--tolerance', '1.0',
                       '--max-tilt', '21'])
    printed = json.loads(capsys.readouterr().out)
    assert printed == angles and printed['battery_voltage_v'] == 6.0 and printed['controller'] == 'mpc'
    assert 18.57 - 1.0 <= printed['recovery_deg'] <= 18.57, printed
    assert printed['recovery_deg'] <= printed['does_not_fall_deg'] <= printed['recovery_deg'] + 1.0


def test_json_and_lag_on_need_the_controller(capsys):
    with pytest.raises(SystemExit):
        roa.main(['--json'])
    assert '--json and --lag-on go with --controller' in capsys.readouterr().err
