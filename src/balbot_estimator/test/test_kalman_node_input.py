"""kalman_node's inputs as CDR bytes: the outputs are the bytes rclpy messages would have given."""

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState

PERIOD = 0.005
START = 1_800_000_000.0


@pytest.fixture
def kalman_pair():
    """Two kalman_nodes on one fake clock, their ``state`` and ``imu/data`` captured as bytes."""
    import rclpy

    if not rclpy.ok():
        rclpy.init()
    from balbot_estimator.kalman_node import KalmanNode

    clock = [START]
    pair = []
    for _ in range(2):
        node, outputs = KalmanNode(), []
        node.now = lambda: clock[0]
        node.state_pub.publish = outputs.append  # the node publishes CDR bytes (balbot_node.cdr_output)
        node.imu_pub.get_subscription_count = lambda: 1
        node.imu_pub.publish = outputs.append
        pair.append((node, outputs))
    yield pair, clock
    for node, _ in pair:
        node.destroy_node()


def samples(count, rng):
    """Encoders and an IMU sample per period, still for the calibration, then swaying."""
    for k in range(count):
        stamp = START + k * PERIOD
        theta = 0.0 if k < 150 else 0.05 * math.sin(k * PERIOD * 6.0)
        wheels = JointState(name=['left_wheel_joint', 'right_wheel_joint'], position=[0.1 * k * PERIOD] * 2,
                            velocity=[0.1, 0.1])
        imu = Imu()
        for message in (wheels, imu):
            message.header.stamp.sec, message.header.stamp.nanosec = divmod(round(stamp * 1e9), 10**9)
        imu.header.frame_id = 'imu_link'
        imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (rng.normal(size=3) * 0.01).tolist()
        imu.linear_acceleration.x = 9.81 * math.sin(theta) + rng.normal() * 0.05
        imu.linear_acceleration.z = 9.81 * math.cos(theta) + rng.normal() * 0.05
        imu.angular_velocity_covariance = np.diag([1e-4, 2e-4, 3e-4]).ravel()
        imu.linear_acceleration_covariance = np.diag([4e-3, 5e-3, 6e-3]).ravel()
        yield stamp, wheels, imu


def test_cdr_inputs_give_the_outputs_of_the_rclpy_messages_bit_for_bit(kalman_pair):
    from balbot_node.cdr_input import decoder
    from balbot_node.cdr_output import wire_bytes

    (typed, typed_out), (raw, raw_out) = kalman_pair[0]
    clock = kalman_pair[1]
    decode, decode_wheels = decoder(Imu), decoder(JointState)
    for stamp, wheels, imu in samples(400, np.random.default_rng(11)):
        clock[0] = stamp + 0.0004
        typed.on_joints(wheels)
        raw.on_joints(decode_wheels(wire_bytes(wheels)))
        typed.on_imu(imu)
        raw.on_imu(decode(serialize_message(imu)))
    assert len(typed_out) > 400  # a state and an imu/data per sample after the calibration
    assert raw_out == typed_out
    state, filtered = deserialize_message(raw_out[-2], JointState), deserialize_message(raw_out[-1], Imu)
    for output in (state, filtered):  # both carry the stamp and frame of the IMU sample they came from
        assert (output.header.stamp.sec, output.header.stamp.nanosec, output.header.frame_id) == (
            imu.header.stamp.sec, imu.header.stamp.nanosec, 'imu_link')
    # imu/data (REP-145): the pitch as orientation with its variance, the bias variance on the pitch rate
    pitch, covariance = state.position[1], raw.estimator.kalman.covariance
    orientation = filtered.orientation
    assert (orientation.x, orientation.y, orientation.z, orientation.w) == (
        0.0, math.sin(pitch / 2.0), 0.0, math.cos(pitch / 2.0))
    assert list(filtered.orientation_covariance) == [math.pi**2, 0, 0, 0, covariance[0, 0], 0, 0, 0, math.pi**2]
    rate_covariance = list(imu.angular_velocity_covariance)
    rate_covariance[4] = covariance[1, 1]
    assert list(filtered.angular_velocity_covariance) == rate_covariance
    # and passes the accelerometer through, bit for bit
    assert [getattr(filtered.linear_acceleration, a) for a in 'xyz'] == [
        getattr(imu.linear_acceleration, a) for a in 'xyz']
    assert np.array_equal(filtered.linear_acceleration_covariance, imu.linear_acceleration_covariance)


def test_outputs_carry_the_frame_of_each_sample_when_it_changes(kalman_pair):
    (node, outputs), _ = kalman_pair[0]
    clock = kalman_pair[1]
    frames = []
    for index, (stamp, wheels, imu) in enumerate(samples(260, np.random.default_rng(12))):
        clock[0] = stamp + 0.0004
        imu.header.frame_id = 'imu_link' if index < 250 else f'imu_{index % 3}'
        frames.append(imu.header.frame_id)
        node.on_joints(wheels)
        node.on_imu(imu)
    decoded = [deserialize_message(data, JointState if k % 2 == 0 else Imu) for k, data in enumerate(outputs)]
    assert [message.header.frame_id for message in decoded[-20:]] == [frame for frame in frames[-10:] for _ in (0, 1)]
