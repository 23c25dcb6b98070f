"""The Monte-Carlo robustness study: draws, the stacked simulation, determinism, refusals and the statistics."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from balbot_controller import robustness as rb
from balbot_controller import stacked_sim
from balbot_controller.lqr_design import shipped_gain
from balbot_controller.recovery import RecoveryCriterion, recovery_angles, tilt_starts
from balbot_controller.tolerances import (
    DRAW_BLOCK,
    Tolerance,
    load_tolerances,
    parse_tolerances,
    shipped_tolerances_path,
    uniform_draws,
)
from balbot_model import params
from balbot_model.batch_sim import BatchSimulator

# A short run and a coarse RK4 step keep each study here to a fraction of a second; every comparison is
# of the study with recovery's own search or with itself at the same settings, so neither changes a verdict.
QUICK = RecoveryCriterion(horizon=2.0, dwell=0.7)
COARSE_STEP = 2.5e-3
QUICK_ARGS = ['--horizon', '2', '--dwell', '0.7', '--physics-step', '2.5e-3']
NOMINAL = 'mr_struggles_v1_1'


@pytest.fixture(scope='module')
def nominal_document():
    return params.load_document(NOMINAL)[1]


@pytest.fixture(scope='module')
def nominal():
    return params.load(NOMINAL)


@pytest.fixture(scope='module')
def gain(nominal):
    return shipped_gain(nominal)[0]


@pytest.fixture(scope='module')
def nominal_angles(nominal, gain):
    """(recovery angle, first failing tilt) [rad] of the nominal robot, recovery's definition, same settings."""
    found = recovery_angles(BatchSimulator(nominal, physics_step=COARSE_STEP), gain, QUICK)
    return float(found.angle[0]), float(found.first_failure[0])


def pinned(document, names, **varied):
    """Tolerances that pin ``names`` to their nominal entries (zero width) and vary ``varied`` as given."""
    entries = {}
    for name in names:
        section, field = name.split('.')
        entry = document[section][field]
        entries[name] = {'kind': 'uniform', 'low': dict(entry), 'high': dict(entry)}
    entries.update(varied)
    return parse_tolerances({'parameter_set': NOMINAL, 'parameters': entries}, source='<test>')


def uniform(low, high, unit):
    return {'kind': 'uniform', 'low': {'value': low, 'unit': unit}, 'high': {'value': high, 'unit': unit}}


def quick_spec(tolerances, samples, tilts_deg=(5.0, 10.0, 15.0, 20.0), seed=0):
    return rb.build_spec(NOMINAL, tolerances, samples, tilts_deg, seed, QUICK, COARSE_STEP)


def test_shipped_tolerances_are_installed_are_no_parameter_set_and_state_the_brief():
    from ament_index_python.packages import get_package_share_directory

    path = shipped_tolerances_path()
    assert path.is_file()
    installed = Path(get_package_share_directory('balbot_model')) / 'parameter_sets' / 'tolerances' / path.name
    assert installed.is_file()
    assert not any('tolerances' in name for name in params.available_sets())
    spec = rb.build_spec(samples=3)  # binds them to the nominal set: every support inside its field's range
    found = {entry.parameter: entry for entry in spec.tolerances.entries}
    assert set(found) == {'body.com_height', 'body.mass', 'body.wheel_mass', 'body.body_inertia',
                          'motor.terminal_resistance', 'motor.torque_constant', 'drive.battery_voltage',
                          'body.rolling_damping', 'body.bearing_damping', 'drive.actuator_time_constant'}
    assert (found['body.com_height'].low, found['body.com_height'].high) == (58.6, 68.6)
    assert (found['drive.battery_voltage'].low, found['drive.battery_voltage'].high) == (5.4, 6.6)
    assert found['body.rolling_damping'].kind == found['body.bearing_damping'].kind == 'log_uniform'
    assert (found['drive.actuator_time_constant'].low, found['drive.actuator_time_constant'].high) == (3.0, 8.0)
    for name, relative in (('body.mass', 0.05), ('body.wheel_mass', 0.05), ('body.body_inertia', 0.10),
                           ('motor.terminal_resistance', 0.10), ('motor.torque_constant', 0.05)):
        section, field = name.split('.')
        centre = spec.nominal_document[section][field]['value']
        assert found[name].low == pytest.approx(centre * (1 - relative))
        assert found[name].high == pytest.approx(centre * (1 + relative))


def test_draws_belong_to_samples_not_to_the_ranges_asked_for():
    whole = uniform_draws(7, 0, 3 * DRAW_BLOCK, 4)
    np.testing.assert_array_equal(uniform_draws(7, 50, 130, 4), whole[50:130])
    np.testing.assert_array_equal(np.concatenate([uniform_draws(7, 0, 10, 4), uniform_draws(7, 10, 200, 4)]),
                                  uniform_draws(7, 0, 200, 4))
    assert not np.array_equal(uniform_draws(8, 0, 100, 4), whole[:100])
    assert whole.min() >= 0.0 and whole.max() < 1.0


def test_inverse_cdfs():
    u = np.linspace(0.0, 0.999, 1000)
    flat = Tolerance('body.mass', 'uniform', 'g', 500.0, 520.0)
    assert flat.quantile(0.25) == 505.0
    log = Tolerance('body.rolling_damping', 'log_uniform', 'N*m*s/rad', 0.0005, 0.002)
    assert log.quantile(0.5) == pytest.approx(0.001)  # the geometric centre of x[0.5, 2]
    assert log.quantile(u).min() >= 0.0005 and log.quantile(u).max() <= 0.002
    normal = Tolerance('body.com_height', 'normal', 'mm', 55.0, 75.0, mean=63.6, std=2.0)
    assert normal.quantile(ndtr_of(63.6, 63.6, 2.0, 55.0, 75.0)) == pytest.approx(63.6)
    assert normal.quantile(u).min() >= 55.0 and normal.quantile(u).max() <= 75.0
    pinned_entry = Tolerance('body.mass', 'uniform', 'g', 513.0, 513.0)
    assert np.all(pinned_entry.quantile(u) == 513.0)


def ndtr_of(x, mean, std, low, high):
    """The truncated normal's CDF at x, for the quantile check."""
    from scipy.special import ndtr

    a, b = ndtr((low - mean) / std), ndtr((high - mean) / std)
    return (ndtr((x - mean) / std) - a) / (b - a)


def test_stacked_rows_compute_what_batch_simulator_computes_per_robot(gain):
    spec = quick_spec(None, 4)
    robots = [spec.tolerances.robot(spec.nominal_document, row) for row in spec.tolerances.draw(spec.seed, 0, 4)]
    tilts = np.radians([5.0, 12.0, 19.0])
    per_robot = [BatchSimulator(robot, physics_step=COARSE_STEP).run(
        tilt_starts(tilts), gain, QUICK.horizon, robot.drive.battery_voltage) for robot in robots]
    reference = np.stack([result.states for result in per_robot], axis=1)
    rows = [robot for robot in robots for _ in tilts]
    stacked = stacked_sim.StackedSimulator(rows, physics_step=COARSE_STEP).run(
        tilt_starts(np.tile(tilts, len(robots))), gain, QUICK.horizon, [r.drive.battery_voltage for r in rows])
    np.testing.assert_array_equal(stacked.states.reshape(reference.shape), reference)  # to the bit
    codes = np.array([QUICK.judge(result)[0] for result in per_robot])
    assert len(np.unique(codes)) > 1  # the draws span recovering and falling, so the comparison means something
    np.testing.assert_array_equal(stacked_sim.simulate_robots(robots, gain, tilts, QUICK, COARSE_STEP), codes)


def test_serial_and_a_local_cluster_of_two_print_the_same_json(capsys, tmp_path):
    common = ['--samples', '40', '--seed', '3', '--json', *QUICK_ARGS]
    assert rb.main([*common, '--scheduler', 'none', '--plot', str(tmp_path / 'study.png')]) == 0
    serial = capsys.readouterr().out
    assert rb.main([*common, '--scheduler', 'local', '--workers', '2']) == 0
    captured = capsys.readouterr()
    assert captured.out == serial
    assert '2 tasks' in captured.err  # 40 samples over 2 workers: both got work
    report = json.loads(serial)
    assert report['samples'] == 40 and report['seed'] == 3
    assert set(report['recovery_probability']) == {'5.0', '10.0', '15.0', '20.0'}
    assert 'seconds' not in serial and 'workers' not in serial
    assert (tmp_path / 'study.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_chunk_sizes_do_not_change_the_result():
    spec = quick_spec(None, 30, seed=11)
    whole = rb.run_study(spec, 'none', chunk_samples=30, log=None)
    pieces = rb.run_study(spec, 'none', chunk_samples=11, log=None)
    assert pieces.chunks == 3
    np.testing.assert_array_equal(pieces.values, whole.values)
    np.testing.assert_array_equal(pieces.outcomes, whole.outcomes)
    assert json.dumps(rb.summarize(spec, pieces)) == json.dumps(rb.summarize(spec, whole))
    # and the first 30 robots of a longer study are these 30
    longer = [spec.tolerances.si_values(spec.tolerances.robot(spec.nominal_document, row))
              for row in spec.tolerances.draw(spec.seed, 0, 100)]
    np.testing.assert_array_equal(np.array(longer)[:30], whole.values)


@pytest.mark.parametrize(('entry', 'expected'), [
    ({'body.mass': uniform(-10.0, 500.0, 'g')}, 'body.mass: must be > 0'),
    ({'body.com_height': uniform(0.0, 70.0, 'mm')}, 'body.com_height: must be > 0'),
    ({'body.colour': uniform(1.0, 2.0, 'g')}, "unknown parameter 'body.colour'"),
    ({'body.mass': {**uniform(500.0, 520.0, 'g'), 'kind': 'gaussian'}}, "unknown distribution kind 'gaussian'"),
    ({'drive.actuator_time_constant': {'kind': 'normal', 'mean': {'value': 5, 'unit': 'ms'},
                                       'std': {'value': 2, 'unit': 'ms'}, 'low': {'value': -1, 'unit': 'ms'},
                                       'high': {'value': 9, 'unit': 'ms'}}},
     'drive.actuator_time_constant: must be >= 0'),
    ({'body.mass': uniform(500.0, 520.0, 'mm')}, "unit 'mm' is a length"),
    ({'body.rolling_damping': {**uniform(0.0, 0.002, 'N*m*s/rad'), 'kind': 'log_uniform'}}, 'needs low > 0'),
])
def test_bad_tolerances_are_refused_in_one_line(entry, expected, tmp_path, capsys):
    path = tmp_path / 'tolerances.yaml'
    path.write_text(yaml.safe_dump({'parameters': entry}))
    assert rb.main(['--tolerances', str(path), '--samples', '3', '--scheduler', 'none']) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    assert captured.err.count('\n') == 1 and captured.err.startswith('robustness: error: ')
    assert expected in captured.err


def test_the_mpc_study_is_each_robots_own_run_and_does_not_depend_on_the_chunks():
    # Four drawn robots at 15 and 20 deg: stacked, the MPC's rows give what each robot's BatchSimulator run
    # with a fresh mpc_node plan gives, in one chunk or in two.
    spec = rb.build_spec(NOMINAL, None, 4, (15.0, 20.0), 3, QUICK, COARSE_STEP, controller='mpc')
    whole = rb.run_chunk(spec, 0, 4)
    halves = [rb.run_chunk(spec, 0, 2), rb.run_chunk(spec, 2, 4)]
    assert np.array_equal(whole.outcomes, np.concatenate([h.outcomes for h in halves]))
    robots = [spec.tolerances.robot(spec.nominal_document, row) for row in spec.tolerances.draw(3, 0, 4)]
    alone = stacked_sim.simulate_robots(robots, rb.controller_law(spec), spec.tilts, QUICK, COARSE_STEP,
                                        stacked=False)
    assert np.array_equal(whole.outcomes, alone)
    lqr = rb.run_chunk(replace(spec, controller='lqr'), 0, 4)
    assert whole.outcomes.shape == lqr.outcomes.shape == (4, 2)


def test_the_mpc_needs_weights_and_an_unknown_controller_is_refused():
    with pytest.raises(ValueError, match="controller must be 'lqr' or 'mpc'"):
        rb.build_spec(NOMINAL, None, 2, controller='pid')
    spec = rb.build_spec(NOMINAL, None, 2, gain=[0.0, -1.0, 0.0, -0.1], controller='mpc')
    with pytest.raises(ValueError, match='needs weights, not a given gain'):
        rb.controller_law(spec)


def test_zero_width_tolerances_recover_exactly_up_to_the_nominal_recovery_angle(nominal_document, nominal,
                                                                                nominal_angles):
    angle, first_failure = nominal_angles
    assert math.radians(5.0) < angle < first_failure < math.radians(45.0)
    tolerances = pinned(nominal_document, load_tolerances(shipped_tolerances_path()).names)
    spec = replace(quick_spec(tolerances, 5), tilts=(angle, first_failure))
    robots = [tolerances.robot(nominal_document, row) for row in tolerances.draw(0, 0, 5)]
    assert all(robot == nominal for robot in robots)  # every draw is the nominal robot, to the bit
    summary = rb.summarize(spec, rb.run_study(spec, 'none', log=None))
    at_angle, at_failure = rb.tilt_label(angle), rb.tilt_label(first_failure)
    assert summary['recovery_probability'] == {at_angle: 1.0, at_failure: 0.0}
    assert summary['confidence'][at_failure][0] == 0.0 and summary['confidence'][at_angle][1] == 1.0
    assert all(value is None for value in summary['sensitivity'].values())  # nothing varies


def test_sensitivity_picks_the_parameter_that_matters(nominal_document, nominal_angles):
    angle = math.degrees(nominal_angles[0])
    # the battery sets the recovery angle (docs/paper.md: 14.6 deg at 4.5 V, 23.4 at 7.4 V); the wheels' mass
    # barely moves it. At the nominal angle the bottom third of voltages falls short and the top third recovers.
    tolerances = pinned(nominal_document, ['body.com_height'],
                        **{'drive.battery_voltage': uniform(4.5, 7.5, 'V'),
                           'body.wheel_mass': uniform(6.84, 7.56, 'g')})
    summary = rb.summarize(*study(quick_spec(tolerances, 60, (5.0, angle, 40.0))))
    assert summary['sensitivity_tilt_deg'] == float(rb.tilt_label(math.radians(angle)))
    assert summary['recovery_probability']['5.0'] == 1.0 and summary['recovery_probability']['40.0'] == 0.0
    battery, wheels = summary['sensitivity']['drive.battery_voltage'], summary['sensitivity']['body.wheel_mass']
    assert battery >= 0.8 and abs(wheels) <= battery - 0.5
    assert summary['sensitivity']['body.com_height'] is None  # pinned
    # a higher centre of mass needs more torque against gravity: the sign turns
    tolerances = pinned(nominal_document, [], **{'body.com_height': uniform(50.0, 80.0, 'mm')})
    summary = rb.summarize(*study(quick_spec(tolerances, 60, (angle,))))
    assert summary['sensitivity']['body.com_height'] <= -0.8


def study(spec):
    return spec, rb.run_study(spec, 'none', log=None)


def test_tercile_sensitivity_on_known_draws():
    values = np.array([3.0, 0.0, 8.0, 1.0, 6.0, 2.0, 7.0, 4.0, 5.0])
    assert rb.tercile_sensitivity(values, values >= 6.0) == (1.0, 0.0)
    assert rb.tercile_sensitivity(values, values < 3.0)[0] == -1.0
    assert rb.tercile_sensitivity(values, values >= 4.0)[0] == 1.0  # the middle third does not count
    assert rb.tercile_sensitivity(np.full(9, 2.0), values > 4.0) == (None, None)
    difference, error = rb.tercile_sensitivity(values, np.isin(values, [0.0, 6.0, 7.0]))
    assert difference == pytest.approx(1 / 3) and error == pytest.approx(math.sqrt(2 / 9 / 3 + 2 / 9 / 3))


@pytest.mark.parametrize(('successes', 'trials', 'low', 'high'), [
    (0, 40, 0.0, 0.08762), (40, 40, 0.91238, 1.0), (17, 40, 0.28509, 0.57805), (1, 3, 0.06149, 0.79234),
    (999, 1000, 0.99436, 0.99982),
])
def test_the_interval_is_wilsons_score_interval(successes, trials, low, high):
    # (p + z²/2n ± z·√(p(1−p)/n + z²/4n²)) / (1 + z²/n), z = 1.95996, by hand: not p ± z·√(p(1−p)/n)
    assert rb.wilson_interval(successes, trials) == pytest.approx((low, high), abs=1e-5)
