"""Issue 26 end to end: the emulated robot, excited while it balances, recorded, and identified from a wrong prior.

``./balbot twin --emulated-robot --excitation`` as a user runs it (the robot's own graph: drivers, estimator,
controller, recorder, each its own process), then ``identify`` on its bag with a prior 20-200 % off, the
mismatched set ``mr_struggles_v1_1_perturbed``. The fit must find the robot the emulator really is
(``mr_struggles_v1_1``), not the prior. The roles are those of the README's loop swapped: there the emulator is
the mismatched robot, which the shipped controller keeps up only just (a 272 ms stall of the host's in its 30 s
run made it fall, once in six), and a test must not hang on the host's stalls.
"""

import json
import shutil
import subprocess
import sys

import pytest

from balbot_model import params

pytestmark = pytest.mark.graph

TRUTH = params.load('mr_struggles_v1_1')  # the emulated robot, and what the nodes design for
PRIOR = 'mr_struggles_v1_1_perturbed'  # where the fit starts
EXCITATION = 30.0  # s, the README's run


def true_values(robot):
    motor = robot.motor
    torque_per_volt = motor.count * motor.gear_efficiency * motor.gear_ratio * motor.torque_constant \
        / motor.terminal_resistance
    return {
        'com_height': robot.body.com_height,
        'body_inertia': robot.body.body_inertia,
        'torque_per_volt': torque_per_volt,
        'relative_damping': torque_per_volt * motor.gear_ratio / motor.speed_constant + robot.body.bearing_damping,
        'rolling_damping': robot.body.rolling_damping,
        'actuator_time_constant': robot.drive.actuator_time_constant,
    }


# The accuracy asked of one run. On the emulated robot the intervals are the fit's precision, narrower than its
# error (docs/analysis.md, "Identify the robot": the emulator's timing the model lacks), so they are not asked to
# hold the truth here; the unit tests ask it of synthetic runs. The prior here is off by +20 % (L, I), -23 % (k_V),
# +200 % (beta_r), +60 % (T): a fit that did not move fails. Measured on this test's runs (2026-12-20), with the
# windows across a driver's stall and the outliers left out (identification's "Windows left out"): over four,
# L -6.1 to -1.1 %, I -0.1 to +5.3 %, k_V -0.6 to +5.4 %, c +0.9 to +5.7 %, beta_r -6.2 to +10.8 %, T -21 to -0.6 %.
# Before those rules one run in four fitted to L +43 %, I -59 %, k_V -48 % (a host stall silenced the encoders for
# 97 ms); that bag, fitted with them, came within 4.1 %.
BOUNDS = {'com_height': 0.10, 'body_inertia': 0.10, 'torque_per_volt': 0.10, 'relative_damping': 0.20,
          'rolling_damping': 0.30, 'actuator_time_constant': 0.35}


def excited_run(bag):
    return subprocess.run(
        [sys.executable, '-m', 'balbot_bringup.twin_demo', '--emulated-robot', '--excitation',
         '--excitation-duration', str(EXCITATION), '--output', str(bag)],
        capture_output=True, text=True, timeout=300)


def emulator_overruns(bag):
    """The emulated robot's own count of host stalls over 0.1 s in which it skipped physics (its last diagnostics)."""
    from balbot_analysis.bag_io import read_bag
    from balbot_model import interface

    topic = read_bag(bag, topics=[f'/{interface.TOPIC_DIAGNOSTICS}']).topic(interface.TOPIC_DIAGNOSTICS, '/')
    counts = [int(v.value) for m in (topic.messages if topic is not None else []) for status in m.status
              if status.name.startswith('emulator_node') for v in status.values if v.key == 'physics_overruns']
    return max(counts, default=0)


def test_the_emulated_robot_is_identified_from_one_excited_run_and_a_wrong_prior(tmp_path):
    bag = tmp_path / 'bag'
    run = excited_run(bag)
    # This test is about identification, not about balancing through the host's stalls. On this 2-core host
    # the emulator is stopped for over 0.1 s (its physics skipped) 1-4 times in most 40 s runs, and the robot
    # fell of it in 1 of 8 runs on 2026-12-20: a fall with such a stall is recorded once more, and said.
    # A fall without one, or two in a row, fails the test.
    if run.returncode != 0 and emulator_overruns(bag) > 0:
        print(f're-recording: the emulator skipped physics {emulator_overruns(bag)} time(s) in the first run')
        shutil.rmtree(bag, ignore_errors=True)
        run = excited_run(bag)
    assert run.returncode == 0, f'the excited run did not balance:\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}'
    fit = subprocess.run(
        [sys.executable, '-m', 'balbot_analysis.identify', str(bag), '--parameter-set', PRIOR,
         '--out', str(tmp_path / 'identified.yaml'), '--json'],
        capture_output=True, text=True, timeout=300)
    assert fit.returncode == 0, fit.stderr
    result = json.loads(fit.stdout)
    assert result['kind'] == 'voltage'
    assert len(result['outlier_windows']) + result['stalled_windows'] < result['windows'] / 2, result
    prior = true_values(params.load(PRIOR))
    lines, misses = [], 0
    for name, truth in true_values(TRUTH).items():
        value = result['parameters'][name]['value']
        error = value / truth - 1.0
        # within the bound, and nearer the truth than the prior was
        good = abs(error) <= BOUNDS[name] and (name == 'relative_damping'  # the prior's c is 8 % off only
                                                or abs(value - truth) < abs(prior[name] - truth))
        misses += not good
        lines.append(f"{name}: {value:.5g}, truth {truth:.5g} ({error:+.1%}, allowed {BOUNDS[name]:.0%}), "
                     f'prior {prior[name]:.5g}{"" if good else "  <- missed"}')
    print('\n'.join(lines))
    assert not misses, 'identified wrongly:\n' + '\n'.join(lines)
    identified = params.load(tmp_path / 'identified.yaml')  # the set it wrote is one the nodes can run
    assert identified.body.com_height == pytest.approx(result['parameters']['com_height']['value'], rel=1e-5)
