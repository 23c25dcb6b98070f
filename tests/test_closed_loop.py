"""The closed loop over DDS: sim_node, kalman_node and lqr_node as separate processes."""

import math
import signal
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

PERIOD = 0.005  # control period of mr_struggles_v1_1 [s]
START_TILT = math.radians(5.0)


def stamp(message):
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def twin_params(**extra):
    return {'hold_time': -1.0, 'initial_state': [0.0, START_TILT, 0.0, 0.0], 'push_force': 0.15,
            'push_duration': 0.1, 'push_height': 0.1, **extra}


def watch(probe):
    for topic, kind in (('sim/state', JointState), ('state', JointState), ('imu/data_raw', Imu),
                        ('wheel_torque', JointState)):
        probe.subscribe(topic, kind)
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)


def twin_is_commanded(probe):
    for _, array in probe.received('diagnostics'):
        for status in array.status:
            if status.hardware_id == 'balbot_sim' and any(v.key == 'command' and v.value == 'fresh'
                                                          for v in status.values):
                return True
    return False


def wait_for_chain(probe, state_topic='state', timeout=40.0):
    """Until the estimate (or truth) flows, the controller answers and the twin hears it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if len(probe.received(state_topic)) > 50 and len(probe.received('wheel_torque')) > 50 \
                and twin_is_commanded(probe):
            return
        time.sleep(0.1)
    raise TimeoutError('the chain did not connect')


def release_push_and_wait(probe, balance_time=10.0, push_after=3.0):
    """Release the held twin, push it once, let it balance; returns the release stamp."""
    assert probe.call(Trigger, 'sim/release', Trigger.Request()).success
    released = stamp(probe.received('sim/state')[-1][1])
    time.sleep(push_after)
    assert probe.call(Trigger, 'sim/push', Trigger.Request()).success
    time.sleep(balance_time - push_after)
    return released


def truth_after(probe, since):
    rows = [(stamp(m), m.position[1]) for _, m in probe.received('sim/state') if stamp(m) >= since]
    return np.array(rows)


def rmsd_against_truth(samples, truth):
    times, values = np.array([s[0] for s in samples]), np.array([s[1] for s in samples])
    inside = (times >= truth[0, 0]) & (times <= truth[-1, 0])
    reference = np.interp(times[inside], truth[:, 0], truth[:, 1])
    return float(np.sqrt(np.mean((values[inside] - reference) ** 2)))


def assert_balanced(truth, balance_time):
    assert truth[-1, 0] - truth[0, 0] > balance_time - 1.0, 'the twin stopped publishing'
    assert np.abs(truth[:, 1]).max() < math.radians(45.0), 'the twin fell'
    assert abs(truth[-1, 1]) < math.radians(1.0), f'ended at {math.degrees(truth[-1, 1]):.2f} deg'


def test_twin_balances_from_5_degrees_and_a_push(nodes, probe):
    watch(probe)
    nodes('balbot_estimator.kalman_node')
    nodes('balbot_controller.lqr_node', params={'autostart': True})
    nodes('balbot_sim.sim_node', params=twin_params())
    wait_for_chain(probe)
    released = release_push_and_wait(probe)
    truth = truth_after(probe, released)
    assert_balanced(truth, 10.0)

    estimate = [(stamp(m), m.position[1]) for _, m in probe.received('state') if stamp(m) >= released]
    raw = [(stamp(m), math.atan2(-m.linear_acceleration.x, m.linear_acceleration.z))
           for _, m in probe.received('imu/data_raw') if stamp(m) >= released]
    assert rmsd_against_truth(estimate, truth) < rmsd_against_truth(raw, truth)


def test_controller_balances_on_ground_truth(nodes, probe):
    watch(probe)
    nodes('balbot_controller.lqr_node', params={'autostart': True}, remaps={'state': 'sim/state'})
    nodes('balbot_sim.sim_node', params=twin_params())
    wait_for_chain(probe, state_topic='sim/state')
    released = release_push_and_wait(probe)
    assert_balanced(truth_after(probe, released), 10.0)


def test_killing_the_estimator_zeroes_the_torque_within_three_periods(nodes, probe):
    watch(probe)
    estimator = nodes('balbot_estimator.kalman_node')
    nodes('balbot_controller.lqr_node', params={'autostart': True})
    nodes('balbot_sim.sim_node', params=twin_params())
    wait_for_chain(probe)
    assert probe.call(Trigger, 'sim/release', Trigger.Request()).success
    time.sleep(1.0)
    estimator.kill()
    time.sleep(1.0)

    last_state = max(stamp(m) for _, m in probe.received('state'))
    after = [(stamp(m), m.effort[0] + m.effort[1]) for _, m in probe.received('wheel_torque')
             if stamp(m) > last_state]
    assert after, 'no torque command after the estimator died'
    first_zero = next(t for t, torque in after if torque == 0.0)
    assert first_zero - last_state <= 3 * PERIOD
    assert all(torque == 0.0 for t, torque in after if t >= first_zero)


@pytest.mark.parametrize('stop_signal', [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize('module', ['balbot_sim.sim_node', 'balbot_estimator.kalman_node',
                                    'balbot_controller.lqr_node'])
def test_nodes_stop_cleanly_on_a_signal(nodes, probe, module, stop_signal):
    name = module.rsplit('.', 1)[-1] + '_stop'
    process = nodes(module, name=name)
    deadline = time.monotonic() + 30.0
    while name not in probe.node.get_node_names() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(0.5)  # past start-up, spinning
    assert process.alive()
    started = time.monotonic()
    assert process.stop(stop_signal) == 0
    assert time.monotonic() - started < 2.0
    output = process.output()
    # FATAL is how EventsExecutor logs an exception escaping a callback: a signal must end the spin
    # between callbacks, not raise inside one.
    assert 'Traceback' not in output and 'FATAL' not in output and 'Exception in' not in output
