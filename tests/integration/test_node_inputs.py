"""Bad input to the running nodes: rejected, counted in diagnostics, survived."""

import math
import threading
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from balbot_node.client import wait_until
from harness import imu_message, wheels_message

TORQUE_REJECTIONS = ('names', 'not_finite', 'implausible', 'undecodable')


def latest_values(probe, hardware_id, timeout=15.0):
    """Key-values of the newest DiagnosticStatus from ``hardware_id``."""

    def newest():
        for _, array in reversed(probe.received('diagnostics')):
            for status in array.status:
                if status.hardware_id == hardware_id:
                    return {v.key: v.value for v in status.values}
        return None

    return wait_until(newest, timeout, f'diagnostics from {hardware_id}')


def test_kalman_node_rejects_and_counts_bad_imu_samples(nodes, probe):
    nodes('balbot_estimator.kalman_node', params={'calibration_samples': 0})
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)
    probe.subscribe('state', JointState)
    imu = probe.node.create_publisher(Imu, 'imu/data_raw', qos_profile_sensor_data)
    wheels = probe.node.create_publisher(JointState, 'joint_states', qos_profile_sensor_data)
    wait_until(lambda: imu.get_subscription_count() > 0 and wheels.get_subscription_count() > 0, 15.0,
               'kalman_node subscribed to imu/data_raw and joint_states')
    start = probe.node.get_clock().now().nanoseconds * 1e-9  # stamps on the node's clock, as a driver's are
    for k in range(200):  # 1 s of good data, then the bad samples, then good again
        wheels.publish(wheels_message(start + k * 0.005))
        imu.publish(imu_message(start + k * 0.005))
        time.sleep(0.004)
    last = start + 199 * 0.005
    last_stamp = imu_message(last).header.stamp
    # The duplicate below is one only if kalman_node took this last good sample: wait for its state.
    wait_until(lambda: any(m.header.stamp == last_stamp for _, m in probe.received('state')), 15.0,
               "kalman_node's state for the last good sample")
    bad = [
        imu_message(last + 0.005, rate_y=math.nan),
        imu_message(last),  # duplicate stamp
        imu_message(last - 0.1),  # out of order
        imu_message(last + 0.006, accel=(0.0, 0.0, 0.0)),  # no gravity: absurd
        imu_message(last + 1000.0),  # far in the future: it once locked every later sample out
        b'\x00\x01\x00\x00 not an Imu',  # a serialized publish can send any bytes
    ]
    for message in bad:  # at a sensor's pace: six at once can overflow the subscription's depth of 5
        imu.publish(message)
        time.sleep(0.004)
    wheels.publish(b'\x00\x01\x00\x00 not a JointState')
    for k in range(2, 100):
        wheels.publish(wheels_message(last + k * 0.005))
        imu.publish(imu_message(last + k * 0.005))
        time.sleep(0.004)

    reasons = ('imu_not_finite', 'imu_duplicate_stamp', 'imu_out_of_order', 'imu_absurd_accel', 'imu_stamp_future',
               'imu_undecodable', 'wheels_undecodable')

    def uncounted():  # diagnostics come at 1 Hz: one may be out before the last bad sample was taken
        values = latest_values(probe, 'balbot_estimator')
        return [reason for reason in reasons if f'rejected_{reason}' not in values]

    wait_until(lambda: not uncounted(), 15.0, lambda: f'kalman_node counting {uncounted()}')
    values = latest_values(probe, 'balbot_estimator')
    for reason in reasons:
        assert values[f'rejected_{reason}'] == '1', values
    states = probe.received('state')
    assert all(math.isfinite(m.position[1]) for _, m in states)
    assert max(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, m in states) > last + 0.1  # still running
    assert abs(states[-1][1].position[0] - 0.2) < 0.01  # φ = ψ + θ with θ ≈ 0


def set_parameter(probe, node, name, value):
    request = SetParameters.Request()
    kind = ParameterType.PARAMETER_DOUBLE_ARRAY if isinstance(value, list) else ParameterType.PARAMETER_DOUBLE
    parameter_value = ParameterValue(type=kind)
    if isinstance(value, list):
        parameter_value.double_array_value = value
    else:
        parameter_value.double_value = value
    request.parameters = [Parameter(name=name, value=parameter_value)]
    return probe.call(SetParameters, f'{node}/set_parameters', request).results[0]


def test_lqr_node_redesigns_k_at_run_time_and_refuses_bad_weights(nodes, probe):
    nodes('balbot_controller.lqr_node')
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)
    before = latest_values(probe, 'balbot_controller')['gain']

    refused = set_parameter(probe, 'lqr_node', 'state_weights', [1.0, -1.0, 1.0, 1.0])
    assert not refused.successful and '>= 0' in refused.reason
    refused = set_parameter(probe, 'lqr_node', 'input_weight', 0.0)  # outside its declared range
    assert not refused.successful and 'out of range' in refused.reason
    refused = set_parameter(probe, 'lqr_node', 'max_torque', math.inf)  # beyond the drive's stall torque
    assert not refused.successful and 'out of range' in refused.reason
    refused = set_parameter(probe, 'lqr_node', 'fall_angle', 100.0)  # beyond 90 deg: no fall latch at all
    assert not refused.successful and 'out of range' in refused.reason

    accepted = set_parameter(probe, 'lqr_node', 'state_weights', [1.0, 1.0, 1.0, 1.0])
    assert accepted.successful
    probe.clear('diagnostics')
    after = latest_values(probe, 'balbot_controller')['gain']
    assert after != before
    assert after.startswith('[-1.0, -104.43')  # Q = I4, R = 1 on mr_struggles_v1_1


def test_sim_node_rejects_bad_torque_commands(nodes, probe):
    sim = nodes('balbot_sim.sim_node')
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)
    torque = probe.node.create_publisher(JointState, 'wheel_torque', qos_profile_sensor_data)
    wait_until(lambda: torque.get_subscription_count() > 0, 15.0, 'sim_node subscribed to wheel_torque')
    bad = JointState(name=['left_wheel_joint', 'right_wheel_joint'], effort=[math.inf, 0.0])
    unnamed = JointState(name=['wheel'], effort=[0.01])
    # Finite but absurd: ±1.7e308 N·m once overflowed the actuator lag to NaN and crashed the node.
    huge = [JointState(name=['left_wheel_joint', 'right_wheel_joint'], effort=[sign * 1.7e308, sign * 1e6])
            for sign in (1.0, -1.0)]
    sent = 0

    def rejected_all():
        nonlocal sent
        torque.publish(bad)  # best effort: keep sending until the node has heard some
        torque.publish(unnamed)
        torque.publish(huge[sent % 2])
        torque.publish(b'\x00\x01\x00\x00\xff\xff\xff\x7f no JointState')  # a serialized publish: any bytes
        sent += 1
        values = latest_values(probe, 'balbot_sim')
        counts = [int(values.get(f'rejected_torque_{reason}', 0)) for reason in TORQUE_REJECTIONS]
        return min(counts) >= 3

    wait_until(rejected_all, 20.0, 'sim_node counting every kind of bad torque')
    values = latest_values(probe, 'balbot_sim')
    assert all(int(values[f'rejected_torque_{reason}']) <= sent for reason in TORQUE_REJECTIONS)
    assert values['applied_torque'] == '0'
    assert sim.alive()


def test_lqr_node_counts_undecodable_states_and_answers_the_next_good_one(nodes, probe):
    controller = nodes('balbot_controller.lqr_node', params={'autostart': True})
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)
    probe.subscribe('wheel_torque', JointState)
    state = probe.node.create_publisher(JointState, 'state', qos_profile_sensor_data)
    wait_until(lambda: state.get_subscription_count() > 0, 30.0, 'lqr_node subscribed to state')
    tilted = JointState(name=['wheel', 'pitch'], position=[0.0, math.radians(2.0)], velocity=[0.0, 0.0])

    sent, seen = set(), {}

    def answered_after_garbage():  # best effort: repeat until a garbage one was counted and a good one answered
        state.publish(b'\x00\x01\x00\x00\x05\x00\x00\x00 no JointState')
        tilted.header.stamp = probe.node.get_clock().now().to_msg()
        sent.add((tilted.header.stamp.sec, tilted.header.stamp.nanosec))
        state.publish(tilted)
        seen['counted'] = int(latest_values(probe, 'balbot_controller').get('rejected_state_undecodable', 0))
        seen['answers'] = sum((m.header.stamp.sec, m.header.stamp.nanosec) in sent and m.effort[0] != 0.0
                              for _, m in probe.received('wheel_torque'))
        return seen['counted'] >= 1 and seen['answers'] >= 1

    wait_until(answered_after_garbage, 20.0,
               lambda: f'lqr_node counting an undecodable state and answering a good one (seen: {seen})')
    assert controller.alive()


def test_lqr_node_sends_zero_torque_when_it_shuts_down(nodes, probe):
    controller = nodes('balbot_controller.lqr_node', params={'autostart': True})
    probe.subscribe('wheel_torque', JointState)
    state = probe.node.create_publisher(JointState, 'state', qos_profile_sensor_data)
    wait_until(lambda: state.get_subscription_count() > 0, 30.0, 'lqr_node subscribed to state')
    tilted = JointState(name=['wheel', 'pitch'], position=[0.0, math.radians(2.0)], velocity=[0.0, 0.0])
    publishing = threading.Event()
    publishing.set()

    def keep_publishing():  # so the stale-state watchdog never fires: only shutdown can zero the torque
        while publishing.is_set():
            tilted.header.stamp = probe.node.get_clock().now().to_msg()
            state.publish(tilted)
            time.sleep(0.005)

    publisher = threading.Thread(target=keep_publishing)
    publisher.start()
    try:
        wait_until(lambda: any(m.effort[0] != 0.0 for _, m in probe.received('wheel_torque')), 15.0,
                   'a non-zero torque')
        assert controller.stop() == 0  # the process has exited: nothing can follow its shutdown zero
    finally:
        publishing.clear()
        publisher.join()

    def torques():
        return [list(m.effort) for _, m in probe.received('wheel_torque')]

    # A condition, not a fixed wait: after a 0.3 s sleep this failed once (2026-12-17), as it does whenever
    # the VM pauses the probe that long before it hands the zero over (harness.Probe.subscribe).
    wait_until(lambda: torques()[-1] == [0.0, 0.0], 10.0,
               lambda: f'a zero torque as the last after the stop; the last was {torques()[-1]}')
    assert torques()[-2] != [0.0, 0.0]  # the zero came from shutdown, not from a stale state


@pytest.mark.parametrize('name', ['lqr_node', 'mpc_node'])  # mpc_node: lqr_node's contract, its own law
def test_the_controller_disarmed_is_silent_and_arms_only_when_safe(nodes, probe, name):
    """Disarmed, a second lqr_node once answered every state with a zero and halved the armed one's gain;
    enable once armed a fallen robot and a loop with two writers."""
    from balbot_model import interface
    from balbot_node.client import GraphClient

    controller = nodes(f'balbot_controller.{name}')  # disarmed: no autostart
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)
    probe.subscribe('wheel_torque', JointState)
    state = probe.node.create_publisher(JointState, 'state', qos_profile_sensor_data)
    wait_until(lambda: state.get_subscription_count() > 0, 30.0, 'lqr_node subscribed to state')
    pitch = [math.radians(2.0)]
    publishing = threading.Event()
    publishing.set()

    def keep_publishing():
        message = JointState(name=['wheel', 'pitch'], position=[0.0, 0.0], velocity=[0.0, 0.0])
        while publishing.is_set():
            message.position[1] = pitch[0]
            message.header.stamp = probe.node.get_clock().now().to_msg()
            state.publish(message)
            time.sleep(0.005)

    def states_seen():
        return int(latest_values(probe, 'balbot_controller').get('states', 0))

    def until_more_states(count=50):
        target = states_seen() + count
        wait_until(lambda: states_seen() >= target, 20.0, f'lqr_node reporting {target} states received')

    def torques():
        return [list(m.effort) for _, m in probe.received('wheel_torque')]

    publisher = threading.Thread(target=keep_publishing)
    publisher.start()
    rogue = None
    try:
        until_more_states()
        assert torques() == [], 'a disarmed lqr_node published torques'

        pitch[0] = 1.0  # lying on the ground, beyond the 45 deg fall angle
        until_more_states()
        refused = probe.set_bool(interface.SERVICE_ENABLE, True)
        assert not refused.success and refused.message.startswith('fallen: |theta| = 1.000 rad > fall_angle')
        assert 'hold it upright first' in refused.message

        pitch[0] = math.radians(2.0)  # held upright again
        until_more_states()
        assert probe.set_bool(interface.SERVICE_ENABLE, True).success
        wait_until(lambda: any(t[0] != 0.0 for t in torques()), 15.0, 'torques once armed')

        rogue = GraphClient('rogue')
        rogue.node.create_publisher(JointState, 'state', qos_profile_sensor_data)
        wait_until(lambda: '/rogue' in latest_values(probe, 'balbot_controller').get('writers/state', ''), 15.0,
                   'lqr_node listing /rogue among the writers of state')
        assert probe.set_bool(interface.SERVICE_ENABLE, False).success
        refused = probe.set_bool(interface.SERVICE_ENABLE, True)
        assert not refused.success and '/state has 2 writers' in refused.message and '/rogue' in refused.message
        until_more_states()
        received = torques()
        last_armed = max(k for k, torque in enumerate(received) if torque[0] != 0.0)  # 2 deg: never a zero
        assert received[last_armed + 1:] == [[0.0, 0.0]], 'not exactly one zero after disarming'
    finally:
        publishing.clear()
        publisher.join()
        if rogue is not None:
            rogue.close()
    assert controller.alive()


def test_kalman_node_names_an_input_that_stops(nodes, probe):
    """imu/data_raw stops while joint_states go on: before, only lqr_node's "no state" said anything."""
    estimator = nodes('balbot_estimator.kalman_node', params={'calibration_samples': 0})
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)
    imu = probe.node.create_publisher(Imu, 'imu/data_raw', qos_profile_sensor_data)
    wheels = probe.node.create_publisher(JointState, 'joint_states', qos_profile_sensor_data)
    wait_until(lambda: imu.get_subscription_count() > 0 and wheels.get_subscription_count() > 0, 15.0,
               'kalman_node subscribed to imu/data_raw and joint_states')

    def estimator_message():
        for _, array in reversed(probe.received('diagnostics')):
            for status in array.status:
                if status.hardware_id == 'balbot_estimator':
                    return status.message
        return ''

    start = probe.node.get_clock().now().nanoseconds * 1e-9
    for k in range(100):  # 0.5 s of both
        wheels.publish(wheels_message(start + k * 0.005))
        imu.publish(imu_message(start + k * 0.005))
        time.sleep(0.004)
    stopped = time.monotonic()
    for k in range(100, 400):  # the IMU has stopped; the encoders go on
        wheels.publish(wheels_message(start + k * 0.005))
        time.sleep(0.004)
        if 'no imu/data_raw for' in estimator_message():
            break
    wait_until(lambda: 'no imu/data_raw for' in estimator_message(), 15.0,
               lambda: f'kalman_node naming the silent imu/data_raw; it says {estimator_message()!r}')
    print(f'named {time.monotonic() - stopped:.2f} s after the IMU stopped (max_sample_gap 0.25 s)')
    assert 'joint_states' not in estimator_message()
    assert estimator.output().count('no imu/data_raw for') == 1, estimator.output()
