"""balbot_node.cdr_output: a template's bytes are the serialization of the same message, bit for bit.

That those are the bytes a typed publish sends is tests/integration/test_cdr_wire.py.
"""

import math
import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState

from balbot_node.cdr_input import decoder
from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate, wire_bytes

IMU_FIELDS = [*STAMP_FIELDS, 'orientation.y', 'orientation.w', 'orientation_covariance', 'angular_velocity.x',
              'angular_velocity.y', 'angular_velocity.z', 'angular_velocity_covariance', 'linear_acceleration.x',
              'linear_acceleration.y', 'linear_acceleration.z', 'linear_acceleration_covariance']


def random_stamp(rng):
    return int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 2**32))


def test_joint_state_bytes_are_its_serialization_for_random_values():
    rng = np.random.default_rng(1)
    message = JointState(name=['wheel', 'pitch'], position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
    message.header.frame_id = 'imu_link'
    template = CdrTemplate(message, [*STAMP_FIELDS, 'position', 'velocity', 'effort'])
    for _ in range(200):
        sec, nanosec = random_stamp(rng)
        position, velocity, effort = (rng.normal(size=2) * 10.0 ** rng.integers(-300, 300, size=2) for _ in range(3))
        message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
        message.position, message.velocity, message.effort = position.tolist(), velocity.tolist(), effort.tolist()
        assert template.pack(sec, nanosec, position, velocity, effort) == wire_bytes(message)


def test_imu_bytes_are_its_serialization_and_read_back_as_the_values():
    rng = np.random.default_rng(2)
    message = Imu()
    message.header.frame_id = 'imu_link'
    template = CdrTemplate(message, IMU_FIELDS)
    for _ in range(200):
        sec, nanosec = random_stamp(rng)
        y, w = rng.normal(size=2).tolist()
        rates, accelerations = rng.normal(size=3).tolist(), rng.normal(size=3).tolist()
        covariances = [rng.normal(size=9) for _ in range(3)]
        data = template.pack(sec, nanosec, y, w, covariances[0], *rates, covariances[1], *accelerations,
                             covariances[2])
        message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
        message.orientation.y, message.orientation.w = y, w
        message.angular_velocity.x, message.angular_velocity.y, message.angular_velocity.z = rates
        message.linear_acceleration.x, message.linear_acceleration.y, message.linear_acceleration.z = accelerations
        message.orientation_covariance, message.angular_velocity_covariance, message.linear_acceleration_covariance = (
            covariances)
        assert data == wire_bytes(message)
    received = deserialize_message(data, Imu)
    assert received.header.frame_id == 'imu_link' and received.orientation.x == 0.0
    assert (received.header.stamp.sec, received.header.stamp.nanosec) == (sec, nanosec)
    assert [received.linear_acceleration.x, received.linear_acceleration.y, received.linear_acceleration.z] == (
        accelerations)
    assert np.array_equal(received.angular_velocity_covariance, covariances[1])


def test_what_stays_stays_and_special_values_go_through():
    message = JointState(name=['left_wheel_joint', 'right_wheel_joint'], effort=[1.0, 2.0])
    template = CdrTemplate(message, [*STAMP_FIELDS, 'effort'])
    received = deserialize_message(template.pack(7, 8, (math.nan, -math.inf)), JointState)
    assert received.name == ['left_wheel_joint', 'right_wheel_joint']
    assert list(received.position) == [] and list(received.velocity) == []
    assert math.isnan(received.effort[0]) and received.effort[1] == -math.inf
    assert list(message.effort) == [1.0, 2.0]  # building the template left the message as it was


def test_fields_it_cannot_write_are_refused_when_built():
    with pytest.raises(ValueError, match='frame_id: string is not a number'):
        CdrTemplate(Imu(), ['header.frame_id'])
    with pytest.raises(ValueError, match='name: sequence<string> is not a number'):
        CdrTemplate(JointState(name=['a']), ['name'])
    template = CdrTemplate(JointState(position=[0.0]), [*STAMP_FIELDS, 'position'])
    with pytest.raises(ValueError):
        template.pack(1, 2)  # a value for every field
    with pytest.raises(struct.error):  # the sequence's length is fixed
        template.pack(1, 2, (0.0, 1.0))


def test_the_bytes_have_the_exact_length_and_zeroed_padding_that_rosbags_reads():
    """rclpy's serialize_message gives a 2-name JointState 4 bytes more, with stale bytes in the padding."""
    message = JointState(name=['wheel', 'pitch'], position=[1.0, 2.0], velocity=[3.0, 4.0])
    data = CdrTemplate(message, [*STAMP_FIELDS, 'position']).pack(1, 2, (5.0, 6.0))
    assert len(data) == 96
    assert data[34:36] == b'\x00\x00'  # the padding after 'wheel\0' up to the next length
    assert list(decoder(JointState)(data).position) == [5.0, 6.0]
