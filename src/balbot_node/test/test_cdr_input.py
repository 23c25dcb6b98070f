"""balbot_node.cdr_input: CDR bytes decode to the values rclpy would have given; bad bytes never reach a callback."""

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, JointState

from balbot_node.cdr_input import create_cdr_subscription, decoder
from balbot_node.cdr_output import wire_bytes

COVARIANCES = ('orientation_covariance', 'angular_velocity_covariance', 'linear_acceleration_covariance')


def random_imu(rng):
    message = Imu()
    message.header.stamp.sec, message.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    message.header.frame_id = 'imu_link'
    for vector in (message.angular_velocity, message.linear_acceleration):
        vector.x, vector.y, vector.z = rng.normal(size=3).tolist()
    q = message.orientation
    q.x, q.y, q.z, q.w = rng.normal(size=4).tolist()
    for name in COVARIANCES:
        setattr(message, name, rng.normal(size=9))
    return message


def test_decoded_imu_has_every_value_rclpy_serialized():
    rng = np.random.default_rng(7)
    decode = decoder(Imu)
    for _ in range(50):
        sent = random_imu(rng)
        got = decode(serialize_message(sent))
        assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (
            sent.header.stamp.sec, sent.header.stamp.nanosec, sent.header.frame_id)
        for field in ('angular_velocity', 'linear_acceleration'):
            assert [getattr(getattr(got, field), a) for a in 'xyz'] == [getattr(getattr(sent, field), a) for a in 'xyz']
        assert [getattr(got.orientation, a) for a in 'xyzw'] == [getattr(sent.orientation, a) for a in 'xyzw']
        for name in COVARIANCES:
            assert np.array_equal(getattr(got, name), getattr(sent, name))  # bit for bit


@pytest.mark.parametrize('data', [b'', b'garbage!', b'\x00\x01\x00\x00' + b'\xff' * 8,
                                  b'\x00\x01\x00\x00' + b'\x00' * 12])
def test_bytes_that_are_no_imu_raise_a_value_error_naming_the_type(data):
    with pytest.raises(ValueError, match='sensor_msgs/msg/Imu'):
        decoder(Imu)(data)


def test_a_truncated_imu_raises():
    data = serialize_message(random_imu(np.random.default_rng(1)))
    with pytest.raises(ValueError):
        decoder(Imu)(data[: len(data) // 2])


class FakeNode:
    def create_subscription(self, msg_type, topic, callback, qos, raw=False):
        self.subscribed = (msg_type, topic, qos, raw)
        self.deliver = callback
        return 'subscription'


def test_the_subscription_is_raw_and_routes_good_and_bad_bytes_apart():
    node, received, undecodable = FakeNode(), [], []
    assert create_cdr_subscription(node, Imu, 'imu/data_raw', received.append, 5, undecodable.append) == 'subscription'
    assert node.subscribed == (Imu, 'imu/data_raw', 5, True)
    sent = random_imu(np.random.default_rng(3))
    node.deliver(serialize_message(sent))
    node.deliver(b'garbage!')
    assert [m.linear_acceleration.z for m in received] == [sent.linear_acceleration.z]
    assert undecodable == ['undecodable']


def test_a_message_longer_than_the_limit_is_refused_undecoded():
    node, received, rejected = FakeNode(), [], []
    create_cdr_subscription(node, JointState, 'wheel_torque', received.append, 5, rejected.append)
    flood = JointState(name=['w'] * 100_000, effort=[0.1] * 100_000)
    node.deliver(serialize_message(flood))
    assert received == [] and rejected == ['oversize']
    node.deliver(wire_bytes(JointState(name=['left_wheel', 'right_wheel'], effort=[0.1, 0.1])))
    assert len(received) == 1 and rejected == ['oversize']


def test_up_to_three_bytes_of_cdr_padding_after_the_message_decode():
    sent = random_imu(np.random.default_rng(9))
    data = serialize_message(sent)
    for padding in range(4):
        assert decoder(Imu)(data + b'\x00' * padding).linear_acceleration.x == sent.linear_acceleration.x
