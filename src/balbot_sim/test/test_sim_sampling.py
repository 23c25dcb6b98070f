"""sim_node senses each instant k/rate once, whatever the phase of its timer against the physics steps.

Runs SimNode in this process on a fake clock, calling its sensor tick directly,
so the tick times are exact: no timing goes into the verdict.
"""

import pytest
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from sensor_msgs.msg import Imu, JointState

MS = 1_000_000  # ns
START = 1_700_000_000 * 1_000_000_000  # ns


class FakeClock:
    def __init__(self):
        self.ns = START

    def now(self):
        return Time(nanoseconds=self.ns)


@pytest.fixture
def sim():
    """sim_node at rate = physics_rate = 1 kHz, held, on a fake clock; returns (node, clock, stamps)."""
    import rclpy

    if not rclpy.ok():
        rclpy.init()
    from balbot_sim.sim_node import SimNode

    node, clock, stamps = SimNode(), FakeClock(), []
    node.get_clock = lambda: clock
    node.rate = 1000.0  # the physics rate's default: a step per sample
    node.start_run()
    node.imu_pub.publish = lambda data: stamps.append(stamp_ns(data, Imu))  # sim_node publishes CDR bytes
    yield node, clock, stamps
    node.destroy_node()


def stamp_ns(data, message_type):
    header = deserialize_message(data, message_type).header
    return header.stamp.sec * 10**9 + header.stamp.nanosec


def tick_at(node, clock, ns):
    clock.ns = START + ns
    node.on_sensor_tick()


def test_ticks_jittering_around_the_physics_steps_give_each_sample_once(sim):
    node, clock, stamps = sim
    for k in range(1, 401):  # the timer's phase on the step grid, ±20 µs of jitter
        tick_at(node, clock, k * MS + (20_000 if k % 2 else -20_000))
    assert len(stamps) == 400
    assert [stamp - START for stamp in stamps] == [k * MS for k in range(1, 401)]
    assert node.samples_missed == 0


def test_an_early_tick_publishes_nothing_and_a_late_one_counts_the_missed_sample(sim):
    node, clock, stamps = sim
    tick_at(node, clock, 1 * MS + 100_000)
    tick_at(node, clock, 1 * MS + 400_000)  # early: this instant again
    tick_at(node, clock, 3 * MS + 200_000)  # late by 1.1 periods: the instant at 2.1 ms is gone
    assert [stamp - START for stamp in stamps] == [1 * MS, 3 * MS]  # the physics steps before the instants
    assert node.samples_missed == 1


def test_the_twin_never_runs_ahead_of_the_tick(sim):
    node, clock, stamps = sim
    for k in range(1, 200):
        tick_at(node, clock, k * MS + 900_000)  # the timer late in every step
        assert node.twin.time <= node.simulated_target(node.now_ns())
    assert len(stamps) == 199 and node.samples_missed == 0


def test_after_a_physics_overrun_samples_stay_unique(sim):
    node, clock, stamps = sim
    for k in range(1, 51):  # ticks right on the physics steps, where float rounding decides
        tick_at(node, clock, k * MS)
    for k in range(400, 1400):  # 350 ms without a tick: the twin skips ahead, then catches up
        tick_at(node, clock, k * MS)
    assert node.health.rejected['physics_overrun'] == 1
    assert len(set(stamps)) == len(stamps) == 1050
    assert stamps == sorted(stamps)


def test_a_torque_command_before_a_late_tick_does_not_make_it_repeat_a_sample(sim):
    from sensor_msgs.msg import JointState

    node, clock, stamps = sim
    tick_at(node, clock, 1 * MS + 900_000)  # the timer's phase: 0.9 ms into each step
    clock.ns = START + 3 * MS + 100_000  # a late command integrates the twin to 3 ms ...
    node.on_wheel_torque(JointState(name=['left_wheel_joint', 'right_wheel_joint'], effort=[0.0, 0.0]))
    tick_at(node, clock, 3 * MS + 200_000)  # ... before the tick due at 2.9 ms runs: it senses the 3 ms state
    tick_at(node, clock, 3 * MS + 900_000)  # the 3.9 ms instant finds no newer state
    tick_at(node, clock, 4 * MS + 900_000)
    assert [stamp - START for stamp in stamps] == [1 * MS, 3 * MS, 4 * MS]
    assert node.samples_missed == 1


def test_each_instant_publishes_its_encoders_before_its_imu_sample_with_the_same_stamp(sim):
    """The IMU sample makes kalman_node publish a state: the wheel data of that instant must be there already.

    Otherwise the estimator pairs each IMU sample with the previous instant's wheels, and after a stall
    of the twin longer than its wheel_timeout it finds them stale and drops the sample.
    """
    node, clock, _ = sim
    published = []

    def record(kind, message_type):
        return lambda data: published.append((kind, stamp_ns(data, message_type)))

    node.imu_pub.publish, node.joint_pub.publish = record('imu', Imu), record('joints', JointState)
    for k in (1, 2, 3, 200):  # the last after a 197 ms stall
        tick_at(node, clock, k * MS)
    assert [kind for kind, _ in published] == ['joints', 'imu'] * 4
    assert all(published[i][1] == published[i + 1][1] for i in range(0, 8, 2))  # one instant each
    assert len({stamp for _, stamp in published}) == 4


def test_a_late_first_tick_does_not_put_later_samples_ahead_of_the_clock(sim):
    """The first tick 1.5 ms late at 200 Hz: the on-time ticks after it would sense 1.5 ms into the future."""
    node, clock, stamps = sim
    node.rate = 200.0
    tick_at(node, clock, 6_500_000)
    ticks = [k * 5 * MS for k in range(2, 100)]
    published = []
    for ns in ticks:
        tick_at(node, clock, ns)
        published.append((ns, stamps[-1] - START))
    assert all(stamp <= ns for ns, stamp in published), 'a sample stamped ahead of the clock'
    assert [stamp for _, stamp in published] == ticks
    assert node.samples_missed == 0
