"""The closed loop over DDS: sim_node, kalman_node and lqr_node as separate processes."""

import math
import signal
import statistics
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray

from balbot_model import interface
from harness import (
    assert_balanced,
    latest_status,
    release_push_and_wait,
    run_twin_for,
    stamp,
    truth_after,
    twin_time,
    values,
    wait_for_count,
    wait_for_loop,
    wait_until,
    watch_loop,
)

PERIOD = 0.005  # control period of mr_struggles_v1_1 [s]
START_TILT = math.radians(5.0)


def twin_params(**extra):
    """The twin starts held (sim_node's default) at 5 deg, with the A.2 push ready."""
    return {'initial_state': [0.0, START_TILT, 0.0, 0.0], 'push_force': 0.15, 'push_duration': 0.1,
            'push_height': 0.1, **extra}


def rmsd_against_truth(samples, truth):
    times, values = np.array([s[0] for s in samples]), np.array([s[1] for s in samples])
    inside = (times >= truth[0, 0]) & (times <= truth[-1, 0])
    reference = np.interp(times[inside], truth[:, 0], truth[:, 1])
    return float(np.sqrt(np.mean((values[inside] - reference) ** 2)))


# lqr_node, and mpc_node in its place (issue 27): the same contract, so the same tests.
CONTROLLERS = ('lqr_node', 'mpc_node')


def controller(nodes, name, **options):
    """The controller ``name``, armed at start, and sim_node taking its commands only (controller_node)."""
    return nodes(f'balbot_controller.{name}', params={'autostart': True}, **options)


@pytest.mark.parametrize('name', CONTROLLERS)
def test_twin_balances_from_5_degrees_and_a_push(nodes, probe, name):
    watch_loop(probe)
    started = [nodes('balbot_estimator.kalman_node'), controller(nodes, name),
               nodes('balbot_sim.sim_node', params=twin_params(controller_node=name))]
    wait_for_loop(probe, started)
    released = release_push_and_wait(probe)
    truth = truth_after(probe, released)
    assert_balanced(truth, 7.0, probe)
    if name == 'mpc_node':  # every answer a plan: none fell back
        status = values(wait_for_count(probe, name, 'mpc_solves', 400))
        assert int(status['mpc_fallbacks_failed']) == 0 and int(status['mpc_fallbacks_late']) == 0, status
        assert float(status['mpc_solve_p99']) < PERIOD, status

    estimate = [(stamp(m), m.position[1]) for _, m in probe.received('state') if stamp(m) >= released]
    raw = [(stamp(m), math.atan2(-m.linear_acceleration.x, m.linear_acceleration.z))
           for _, m in probe.received('imu/data_raw') if stamp(m) >= released]
    assert rmsd_against_truth(estimate, truth) < rmsd_against_truth(raw, truth)


def test_controller_balances_on_ground_truth(nodes, probe):
    watch_loop(probe)
    started = [nodes('balbot_controller.lqr_node', params={'autostart': True}, remaps={'state': 'sim/state'}),
               nodes('balbot_sim.sim_node', params=twin_params())]
    wait_for_loop(probe, started, state_topic='sim/state')
    released = release_push_and_wait(probe, state_topic='sim/state')
    assert_balanced(truth_after(probe, released), 7.0, probe)


def publish_stalls(probe, name='lqr_node'):
    """The controller's own count of torque publishes the middleware held longer than a period, for a failure."""
    status = latest_status(probe, name)
    reported = values(status) if status is not None else {}
    return {key: reported.get(key) for key in (interface.KEY_PUBLISH_STALLS, interface.KEY_LONGEST_PUBLISH)}


@pytest.mark.parametrize('name', CONTROLLERS)
def test_killing_the_estimator_holds_then_ramps_the_torque_to_zero(nodes, probe, name):
    """The degraded mode (balbot_controller.watchdog): hold the last torque, ramp it, then zero for good.

    The probe does not read ``state`` (watch_loop's ``estimate``): a SIGKILL inside kalman_node's write to
    it stalls the probe, or lqr_node's next write to it, for Fast DDS's 1 s lock timeout, and the ramp
    goes unseen ("no ramp" twice before). Killing a flooding ``state`` publisher beside lqr_node
    (bench/bench_dead_writer.py and scratch runs): a gap of 0.6-1 s after 3 of 251 kills with the probe
    reading ``state``, after none of 220 without it.
    """
    watch_loop(probe, estimate=False)
    estimator = nodes('balbot_estimator.kalman_node')
    started = [estimator, controller(nodes, name),
               nodes('balbot_sim.sim_node', params=twin_params(controller_node=name))]
    wait_for_loop(probe, started)
    assert probe.trigger('sim/release').success
    run_twin_for(probe, 1.0)
    estimator.kill()
    killed = twin_time(probe)
    wait_until(lambda: any(stamp(m) > killed + 0.2 for _, m in probe.received('wheel_torque')), 20.0,
               'torques 0.2 s after the estimator died')

    # The last state lqr_node answered, found by its answer: a torque stamped with a sample's stamp (a
    # bridged one carries lqr_node's clock). Not the probe's newest `state`: the SIGKILL can land inside
    # kalman_node's publish, between lqr_node's copy and the probe's.
    torques = [m for _, m in probe.received('wheel_torque')]  # in lqr_node's publishing order
    numbers = probe.publication_numbers('wheel_torque')
    falls = [index for index in range(1, len(numbers)) if numbers[index] <= numbers[index - 1]]
    assert not falls, f'a second writer: sequence numbers {numbers[max(falls[0] - 3, 0):falls[0] + 3]}'
    sample_stamps = {stamp(m) for _, m in probe.received('imu/data_raw')}
    answered = [index for index, m in enumerate(torques) if stamp(m) in sample_stamps]
    assert answered, 'no answer to any state was received'
    answer = torques[answered[-1]]
    last_state = stamp(answer)
    held = answer.effort[0] + answer.effort[1]
    # What lqr_node sent after that answer. (By stamp it could also take in a bridged torque sent
    # before it, when a stalled estimator's last state came later than its stamp.)
    after = [(stamp(m) - last_state, m.effort[0] + m.effort[1]) for m in torques[answered[-1] + 1:]]
    assert after, 'no torque command after the estimator died'
    # lqr_node's defaults: hold 20 ms, zero at 50 ms, counted from when it received the last state, which
    # is this stamp plus the loop's latency: allow that much on the far edges.
    hold, zero_at, latency_margin = 4 * PERIOD, 10 * PERIOD, 2 * PERIOD
    around = [(stamp(m), m.effort[0] + m.effort[1]) for m in torques[max(answered[-1] - 3, 0):][:8]]
    assert held != 0.0, f'answered with zero torque; (stamp, torque) around it: {around}'
    assert all(torque == held for age, torque in after if age <= hold), 'not held for the first 20 ms'
    assert all(torque == 0.0 for age, torque in after if age >= zero_at + latency_margin), 'not zero after 50 ms'
    magnitudes = [torque / held for _, torque in after]
    assert all(0.0 <= m <= 1.0 for m in magnitudes), 'the bridge changed sign or grew'
    assert all(a >= b for a, b in zip(magnitudes, magnitudes[1:], strict=False)), 'the bridge is not monotonic'
    # Contiguous numbers after the answer: lqr_node published nothing else; a jump: the probe missed some.
    assert any(0.0 < m < 1.0 for m in magnitudes), (
        f'no ramp: the torque was cut, not ramped: {after[:14]}; sequence numbers from the answer on: '
        f'{numbers[answered[-1]:answered[-1] + 15]}; {name}: {publish_stalls(probe, name)}')
    assert max(age for age, _ in after) > 0.2, 'the bridge stopped sending'
    spacing = statistics.median(b - a for (a, _), (b, _) in zip(after, after[1:], strict=False))
    assert spacing == pytest.approx(PERIOD, rel=0.2), f'the bridge re-sent every {spacing * 1e3:.1f} ms'


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM])
def test_nodes_stop_cleanly_on_a_signal(nodes, probe, stop_signal):
    probe.subscribe('diagnostics', DiagnosticArray, qos=50)
    modules = ['balbot_sim.sim_node', 'balbot_estimator.kalman_node', 'balbot_controller.lqr_node']
    started = {module.rsplit('.', 1)[-1] + '_stop': nodes(module, name=module.rsplit('.', 1)[-1] + '_stop')
               for module in modules}

    def reporting():  # a node publishes diagnostics from its timer: it is past start-up and spinning
        return {status.name.split(':')[0] for _, array in probe.received('diagnostics') for status in array.status}

    wait_until(lambda: set(started) <= reporting(), 60.0, lambda: f'diagnostics from {set(started) - reporting()}')
    for name, process in started.items():
        assert process.alive(), name
        begun = time.monotonic()
        assert process.stop(stop_signal) == 0, process.output()
        assert time.monotonic() - begun < 2.0, f'{name} took {time.monotonic() - begun:.1f} s to stop'
        output = process.output()
        # FATAL is how EventsExecutor logs an exception escaping a callback: a signal must end the spin
        # between callbacks, not raise inside one.
        assert 'Traceback' not in output and 'FATAL' not in output and 'Exception in' not in output, output
