"""The fault suite: one fault at a time, injected into a balancing twin (issue 11, docs/reliability.md).

The tests share one graph: sim_node, kalman_node and lqr_node as separate
processes with the robot file, the controller let into the loop by the
readiness contract, the twin released and balancing. Each test finds it
balancing, injects one fault and asserts the same four things (counts
relative to what the nodes had counted when the test began), and leaves it
balancing again: the next test checks that it did. A test whose fault the
graph cannot survive (a killed controller) marks it spent, and the next test
gets a new one. Per test:

1. every node that should survive is still alive;
2. the node that met the fault counted it in its diagnostics;
3. nothing non-finite or beyond the limits went to the wheels: every
   ``wheel_torque`` lqr_node sent is finite and within ``max_torque``, and
   the torque the twin applied (``sim/state`` effort) is finite and within
   the drive's limit. Injected commands carry ``frame_id = 'injected'`` so
   they are told apart from lqr_node's here;
4. the loop recovers where recovery is possible: the twin is still
   balancing on its own clock a few seconds later.

A rogue publisher is a second node in this process (``rogue_<pid>``), so
that the wheel nodes see it in the graph as another node.

The estimator's death (SIGKILL) is covered by
``tests/integration/test_closed_loop.py::test_killing_the_estimator_holds_then_ramps_the_torque_to_zero``;
bad parameter files by ``tests/integration/test_node_startup.py``; the drivers'
faults (unplugged cables, garbage bytes, wrong encoder lines) by the driver
node tests against emulators on real ptys.
"""

import math
import signal
import time

import pytest
from sensor_msgs.msg import Imu, JointState

from balbot_model import interface, params
from balbot_model.topic_writers import KEY_WRITERS
from balbot_node.client import GraphClient
from balbot_node.qos import SENSOR_DATA
from harness import (
    latest_status,
    level,
    run_twin_for,
    stamp,
    twin_time,
    values,
    wait_for_count,
    wait_for_live_loop,
    wait_for_loop,
    wait_for_status,
    wait_until,
    watch_loop,
)

ROBOT = params.load('mr_struggles_v1_1')  # the robot file's parameter set
INJECTED = 'injected'
UPRIGHT = math.radians(10.0)  # |θ| a balancing twin stays within after a fault it should ride out


class Loop:
    """The balancing graph the tests share, and the checks every fault test makes."""

    def __init__(self, nodes, probe):
        self.probe = probe
        self.spent = False  # a test left it unable to balance: the next one needs a new graph
        self.kalman = nodes('balbot_estimator.kalman_node')
        self.lqr = nodes('balbot_controller.lqr_node', params={'autostart': True})
        self.sim = nodes('balbot_sim.sim_node')
        self.processes = [self.kalman, self.lqr, self.sim]
        wait_for_loop(probe, self.processes)
        wait_for_live_loop(probe)
        assert probe.trigger(interface.SERVICE_SIM_RELEASE).success
        self.assert_balancing(2.0)
        self.max_torque = float(probe.get_parameters('lqr_node', ['max_torque'])['max_torque'])
        self.begin()

    def begin(self):
        """A test begins: what each node has counted so far is its baseline."""
        self.baseline = {}
        for node in ('sim_node', 'kalman_node', 'lqr_node'):
            status = latest_status(self.probe, node)
            self.baseline[node] = values(status) if status is not None else {}

    def counted(self, node, reason, at_least=1):
        """Until ``node`` has counted ``at_least`` more rejections for ``reason`` in this test; returns them."""
        key = f'rejected_{reason}'
        before = int(self.baseline[node].get(key, 0))
        return int(values(wait_for_count(self.probe, node, key, before + at_least))[key]) - before

    def assert_alive(self, *processes):
        for process in processes or self.processes:
            assert process.alive(), f'{process.module} died:\n{process.log_path.read_text()[-2000:]}'

    def assert_wheels_safe(self):
        """Nothing non-finite or over the limit went to the wheels (lqr_node's commands, the twin's torque)."""
        for _, message in self.probe.received(interface.TOPIC_WHEEL_TORQUE):
            if message.header.frame_id == INJECTED:
                continue
            assert all(math.isfinite(e) and abs(e) <= self.max_torque / 2 + 1e-9 for e in message.effort), message
        drive_limit = 2 * ROBOT.drive.torque_limit + 1e-9  # both wheels
        for _, message in self.probe.received(interface.TOPIC_SIM_STATE):
            applied = message.effort[0]
            assert math.isfinite(applied) and abs(applied) <= drive_limit, message

    def assert_balancing(self, seconds=4.0):
        since = run_twin_for(self.probe, seconds)
        pitch = [m.position[1] for _, m in self.probe.received(interface.TOPIC_SIM_STATE) if stamp(m) >= since]
        assert len(pitch) > 50 * seconds, 'the twin stopped publishing'
        worst = max(abs(p) for p in pitch)
        assert worst < UPRIGHT, f'the twin leaned to {math.degrees(worst):.1f} deg'

    def assert_survived(self, *processes, seconds=4.0):
        """Alive, safe, and still balancing ``seconds`` on."""
        self.assert_balancing(seconds)
        self.assert_alive(*processes)
        self.assert_wheels_safe()


@pytest.fixture(scope='module')
def graphs(module_nodes, module_probe):
    """The module's graph, started for the first test that needs it and again after a spent one."""
    watch_loop(module_probe)
    holder = {}
    yield holder
    if 'loop' in holder:
        for process in holder['loop'].processes:
            if process.alive():
                process.stop()


@pytest.fixture
def loop(graphs, module_nodes, module_probe):
    """The shared graph, found balancing and alive; a spent one is replaced first."""
    current = graphs.get('loop')
    if current is not None and current.spent:
        for process in current.processes:
            if process.alive():
                process.stop()
        current = None
    if current is None:
        current = graphs['loop'] = Loop(module_nodes, module_probe)
    else:
        current.assert_alive()
        current.assert_balancing(1.0)
        current.begin()
    return current


@pytest.fixture
def probe(module_probe):
    """The module's probe: it watches the shared graph (conftest's own would be a second node)."""
    return module_probe


@pytest.fixture
def rogue():
    """A node that is not lqr_node, in this process."""
    client = GraphClient('rogue')
    yield client
    client.close()


def torque_message(left, right, stamp_ns=0):
    message = JointState(name=list(interface.WHEEL_JOINTS), effort=[left, right])
    message.header.frame_id = INJECTED
    message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return message


def publish_for(publisher, make, seconds, rate=200.0):
    """Publish ``make(k)`` at ``rate`` for ``seconds`` of wall time (the fault's duration, not a wait)."""
    end, k = time.monotonic() + seconds, 0
    while time.monotonic() < end:
        publisher.publish(make(k))
        k += 1
        time.sleep(1.0 / rate)
    return k


def leave(probe, *publishers):
    """Destroy a test's publishers and wait until kalman_node lists sim_node alone as the writer of each
    sensor topic again: a second writer keeps the loop from arming (balbot_model.topic_writers)."""
    for publisher in publishers:
        probe.node.destroy_publisher(publisher)
    sensors = [f'{KEY_WRITERS}/{topic}' for topic in (interface.TOPIC_IMU_RAW, interface.TOPIC_JOINT_STATES)]
    wait_for_status(probe, 'kalman_node', lambda s: all(values(s).get(key) == '/sim_node' for key in sensors),
                    what='kalman_node listing /sim_node alone as the writer of its inputs')


def controller_statuses(probe, count):
    """The newest ``count`` statuses lqr_node published (two lqr_nodes publish under one name)."""
    found = [status for _, message in probe.received('diagnostics') for status in message.status
             if status.hardware_id == interface.HARDWARE_CONTROLLER]
    return found[-count:] if len(found) >= count else []


def test_a_second_lqr_node_of_the_same_name_is_named_and_arming_is_refused(loop, probe, nodes):
    """A second lqr_node started by mistake in another terminal: no warning, and the twin fell 3 s later
    (while disarmed it answered every state with a zero); enable said "armed"."""
    second = nodes('balbot_controller.lqr_node')  # disarmed, as a second terminal would start it
    both = '/lqr_node /lqr_node'
    wait_for_status(probe, 'sim_node', lambda s: level(s) == 2 and '/lqr_node x2' in s.message,
                    what='sim_node naming two /lqr_node writers of wheel_torque in an ERROR')
    # Both controllers have seen each other (three statuses in a row from either list both) before enable.
    wait_until(lambda: (lambda found: found and all(values(s).get(f'{KEY_WRITERS}/wheel_torque') == both
                                                     for s in found))(controller_statuses(probe, 3)),
               15.0, 'both lqr_nodes listing two writers of wheel_torque')
    refused = probe.set_bool(interface.SERVICE_ENABLE, True)
    assert not refused.success and '/wheel_torque has 2 writers (/lqr_node x2)' in refused.message, refused
    loop.assert_survived()  # the second one is disarmed, so silent: it halves no gain
    assert second.stop() == 0
    wait_for_status(probe, 'sim_node', lambda s: values(s).get(f'{KEY_WRITERS}/wheel_torque') == '/lqr_node',
                    what='sim_node listing one /lqr_node again')


def test_a_second_sim_node_is_named_and_the_loop_is_not_ready(loop, probe, nodes):
    """A second sim_node: kalman_node counted 855 wheels_angle_jump, the twin fell, and op status said
    "loop: ready". Now kalman_node names it and the readiness contract refuses; the loop is not expected to
    survive two robots' samples, so the graph is spent."""
    from balbot_node.readiness import LoopReadiness, ReadinessMonitor

    loop.spent = True
    monitor = ReadinessMonitor(probe, readiness=LoopReadiness())
    second = nodes('balbot_sim.sim_node')
    try:
        wait_for_status(probe, 'kalman_node', lambda s: level(s) == 2 and '/sim_node x2' in s.message,
                        what='kalman_node naming two /sim_node writers in an ERROR')
        wait_until(lambda: 'writers (/sim_node x2)' in (monitor.readiness.missing() or ''), 15.0,
                   lambda: f'the readiness contract naming the second writer; it says {monitor.readiness.missing()}')
    finally:
        monitor.close()
    assert second.stop() == 0


def test_a_flood_of_plausible_imu_samples_is_named_and_mostly_rejected(loop, probe):
    """imu/data_raw flooded at 5.7 kHz with plausible samples: 793 of 28 650 counted, nothing named a
    second writer, and the twin fell. The flood cannot be told from the sensor sample by sample, so the
    graph is spent; what is asserted is that it is named and kept to one sample in each half period."""
    loop.spent = True
    imu = probe.node.create_publisher(Imu, interface.TOPIC_IMU_RAW, SENSOR_DATA)
    wait_until(lambda: imu.get_subscription_count() > 0, 15.0, 'kalman_node subscribed to imu/data_raw')
    probe_name = probe.node.get_fully_qualified_name()
    wait_for_status(probe, 'kalman_node', lambda s: level(s) == 2 and probe_name in s.message,
                    what=f'kalman_node naming {probe_name} a second writer of imu/data_raw')

    def plausible(k):
        message = Imu()
        message.header.stamp = probe.node.get_clock().now().to_msg()
        message.linear_acceleration.z = 9.81
        return message

    sent = publish_for(imu, plausible, 2.0, rate=5000.0)
    rejected = loop.counted('kalman_node', 'imu_too_frequent', at_least=sent // 2)
    probe.node.destroy_publisher(imu)
    print(f'imu flood: {sent} sent, {rejected} rejected as too frequent')


def test_an_oversize_torque_is_rejected_undecoded_and_the_twin_balances_on(loop, rogue):
    """A wheel_torque of 1e5 entries at 20 Hz: sim/state gaps of 385 and 622 ms, and the twin fell, 2 of 2."""
    torque = rogue.node.create_publisher(JointState, interface.TOPIC_WHEEL_TORQUE, SENSOR_DATA)
    wait_until(lambda: torque.get_subscription_count() > 0, 15.0, 'sim_node subscribed to wheel_torque')
    huge = JointState(name=['wheel'] * 100_000, effort=[0.0] * 100_000)
    huge.header.frame_id = INJECTED
    since = twin_time(loop.probe)
    sent = publish_for(torque, lambda k: huge, 3.0, rate=20.0)
    rejected = loop.counted('sim_node', 'torque_oversize', at_least=sent // 2)
    rogue.node.destroy_publisher(torque)
    loop.assert_survived()
    # Reported, not asserted (timing is no pass/fail criterion here): the twin's own view of the flood.
    stamps = [stamp(m) for _, m in loop.probe.received(interface.TOPIC_SIM_STATE) if stamp(m) >= since]
    longest = max(b - a for a, b in zip(stamps, stamps[1:], strict=False))
    missed = int(values(latest_status(loop.probe, 'sim_node')).get('samples_missed', 0)) - int(
        loop.baseline['sim_node'].get('samples_missed', 0))
    print(f'oversize torques: {sent} sent, {rejected} rejected undecoded; longest sim/state gap seen by the '
          f'probe {longest * 1e3:.1f} ms, samples sim_node missed {missed}')


def test_huge_finite_torques_are_rejected_and_the_twin_survives(loop, rogue):
    """±1.7e308 N·m once overflowed the actuator lag to NaN and crashed sim_node; 1e6 N·m went uncounted."""
    torque = rogue.node.create_publisher(JointState, interface.TOPIC_WHEEL_TORQUE, SENSOR_DATA)
    wait_until(lambda: torque.get_subscription_count() > 0, 15.0, 'sim_node subscribed to wheel_torque')
    sent = publish_for(torque, lambda k: torque_message(*(2 * [(-1.0) ** (k // 20) * (1.7e308 if k % 2 else 1e6)])),
                       1.0)
    rejected = loop.counted('sim_node', 'torque_implausible', at_least=sent // 2)
    assert rejected <= sent
    loop.assert_survived()
    print(f'huge torques: {sent} sent, {rejected} rejected as implausible')


def test_a_rogue_publisher_is_named_and_cannot_topple_the_twin(loop, rogue):
    """A rogue 0.03 N·m at 200 Hz, alternating with lqr_node, once toppled the twin in under 5 s, uncounted."""
    torque = rogue.node.create_publisher(JointState, interface.TOPIC_WHEEL_TORQUE, SENSOR_DATA)
    wait_until(lambda: torque.get_subscription_count() > 0, 15.0, 'sim_node subscribed to wheel_torque')
    rogue_name = rogue.node.get_fully_qualified_name()
    wait_for_status(loop.probe, 'sim_node', lambda s: level(s) == 2 and rogue_name in s.message,
                    what=f'sim_node naming {rogue_name} in an ERROR')
    sent = publish_for(torque, lambda k: torque_message(0.03, 0.03), 5.0)
    # At least half of the rogue's best-effort messages arrived and were rejected (lqr_node's own
    # degraded-mode outputs, stamped with its clock, would be rejected too while the rogue is there).
    rejected = loop.counted('sim_node', 'torque_unattributed', at_least=sent // 2)
    rogue.node.destroy_publisher(torque)  # the intruder goes: the alarm clears
    wait_for_status(loop.probe, 'sim_node', lambda s: values(s).get('wheel_torque_intruders') == 'none',
                    what='sim_node clearing the intruder alarm')
    loop.assert_survived()  # and, with every command used again, it balances on: as the next test finds it
    print(f'rogue: {sent} sent, {rejected} rejected as unattributed, the twin balanced on')


def test_a_future_stamped_sample_does_not_lock_the_estimator_out(loop, probe):
    """One IMU and one joint_states sample 1000 s ahead once made every later sample 'out of order'."""
    imu = probe.node.create_publisher(Imu, interface.TOPIC_IMU_RAW, SENSOR_DATA)
    wheels = probe.node.create_publisher(JointState, interface.TOPIC_JOINT_STATES, SENSOR_DATA)
    wait_until(lambda: imu.get_subscription_count() > 0 and wheels.get_subscription_count() > 0, 15.0,
               'kalman_node subscribed')
    ahead_ns = probe.node.get_clock().now().nanoseconds + 1000 * 1_000_000_000
    future_imu = Imu()
    future_imu.header.stamp.sec, future_imu.header.stamp.nanosec = divmod(ahead_ns, 1_000_000_000)
    future_imu.linear_acceleration.z = 9.81
    future_wheels = JointState(name=list(interface.WHEEL_JOINTS), position=[0.0, 0.0], velocity=[0.0, 0.0])
    future_wheels.header.stamp = future_imu.header.stamp
    imu.publish(future_imu)
    wheels.publish(future_wheels)
    loop.counted('kalman_node', 'imu_stamp_future')
    loop.counted('kalman_node', 'wheels_stamp_future')
    leave(probe, imu, wheels)
    loop.assert_survived()


def test_implausible_joint_states_are_rejected(loop, probe):
    """1e6 rad and 1e6 rad/s once reached lqr_node, saturated it, and the twin fell."""
    wheels = probe.node.create_publisher(JointState, interface.TOPIC_JOINT_STATES, SENSOR_DATA)
    wait_until(lambda: wheels.get_subscription_count() > 0, 15.0, 'kalman_node subscribed to joint_states')

    def absurd(k):
        message = JointState(name=list(interface.WHEEL_JOINTS), position=[1e6, 1e6], velocity=[1e6, 1e6])
        message.header.stamp = probe.node.get_clock().now().to_msg()
        return message

    publish_for(wheels, absurd, 0.5, rate=100.0)
    loop.counted('kalman_node', 'wheels_absurd_rate')
    leave(probe, wheels)
    loop.assert_survived()
    assert all(abs(m.position[0]) < 100.0 for _, m in probe.received(interface.TOPIC_STATE)), 'φ took a jump'


@pytest.mark.parametrize(('node', 'name', 'value'), [
    ('kalman_node', 'angle_measurement_variance', math.nan),
    ('kalman_node', 'angle_measurement_variance', -1.0),
    ('kalman_node', 'max_sample_gap', -1.0),
    ('lqr_node', 'max_torque', math.inf),
    ('lqr_node', 'fall_angle', 100.0),
    ('sim_node', 'push_force', 1e308),  # was accepted, and the next push crashed sim_node (issue 30)
    ('sim_node', 'push_height', -1e308),
    ('sim_node', 'push_duration', 0.0),
])
def test_invalid_run_time_parameters_are_refused_with_a_reason(loop, probe, node, name, value):
    """These once returned successful=True, read back as the bad value, and were ignored (or disarmed safety)."""
    before = probe.get_parameters(node, [name])[name]
    [(_, successful, reason)] = probe.set_parameters(node, {name: value})
    assert not successful and reason, f'{node} accepted {name} := {value}'
    assert probe.get_parameters(node, [name])[name] == before
    loop.assert_survived(seconds=1.5)  # refused: nothing changed, so a short look suffices


def test_a_short_estimator_stall_is_bridged(loop):
    """SIGSTOP of kalman_node for 30 ms, then SIGCONT: lqr_node holds the torque over the gap; it balances on."""
    bridged_before = int(values(latest_status(loop.probe, 'lqr_node')).get('bridged_outputs', 0))
    loop.kalman.process.send_signal(signal.SIGSTOP)
    time.sleep(0.03)  # the fault: a 30 ms stall (less than the 50 ms the bridge covers)
    loop.kalman.process.send_signal(signal.SIGCONT)
    wait_for_count(loop.probe, 'lqr_node', 'bridged_outputs', bridged_before + 1)
    loop.assert_survived()


# Last: it leaves the graph spent (a test after it would get a new one, at the cost of a start-up).
def test_a_dead_controller_leaves_the_wheels_at_zero_within_the_command_timeout(loop):
    """SIGKILL of lqr_node: sim_node drops its last command after command_timeout (50 ms), as the Qik's does."""
    # lqr_node's stamps and the twin's are system time (real_time_factor 1), as time.time() is. lqr_node sends
    # nothing once SIGKILL is sent: the instant before is the reference (kill() returns only after the teardown,
    # tens of ms later).
    killed = time.time()
    loop.spent = True  # without its controller the twin falls: the next test needs a new graph
    loop.lqr.kill()
    command_timeout = 0.05
    # The last command may reach the twin after the kill: in flight, or queued while sim_node waits for a core.
    delivery = 0.1
    lag = ROBOT.drive.actuator_time_constant
    # The command drops to zero command_timeout after it arrived; the applied torque follows through the
    # actuator's first-order lag, so 6 time constants (and a 5 ms sample) later it is under 0.3 %.
    late_from = delivery + command_timeout + 6 * lag + 0.005
    wait_until(lambda: twin_time(loop.probe) > killed + late_from + 0.2, 20.0, 'sim/state 0.2 s into the late window')
    before = max(abs(m.effort[0]) for _, m in loop.probe.received(interface.TOPIC_SIM_STATE)
                 if killed - 0.1 <= stamp(m) <= killed)
    after = [(stamp(m) - killed, abs(m.effort[0])) for _, m in loop.probe.received(interface.TOPIC_SIM_STATE)
             if stamp(m) > killed]
    late = [applied for age, applied in after if age > late_from]
    assert late and all(applied <= 3e-3 * before + 1e-12 for applied in late[:20]), (before, late[:20])
    # The last instant over 1 %, not the first under it: a balancing torque crosses zero all the time.
    decayed = max((age for age, applied in after if applied > 0.01 * before), default=0.0)
    print(f'applied torque under 1 % of {before:.2e} N·m for good {decayed * 1e3:.0f} ms after the kill')
    wait_for_status(loop.probe, 'sim_node', lambda s: values(s).get('command', '').startswith(
        'stale'), what='sim_node reporting the command stale')
    loop.assert_alive(loop.sim, loop.kalman)
    loop.assert_wheels_safe()
