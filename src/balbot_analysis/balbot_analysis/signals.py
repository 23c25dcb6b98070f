"""Numeric arrays from the balbot topics of a bag (docs/interfaces.md).

Each series keeps two clocks: ``stamp_ns``, the header stamp (when the
sensor sample was taken; carried through ``state`` and ``wheel_torque``),
and ``log_ns``, when the recorder received the message.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from balbot_analysis.bag_io import BagError

JOINT_STATE = 'sensor_msgs/msg/JointState'
IMU = 'sensor_msgs/msg/Imu'


@dataclass
class JointSeries:
    """A JointState topic as arrays of shape (samples, joints); NaN where a sample lacks a joint.

    :param names: joint names, in the order of the first message.
    :param position: [rad]. :param velocity: [rad/s]. :param effort: [N·m].
    """

    topic: str
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    names: tuple
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def column(self, field, joint):
        if joint not in self.names:
            raise BagError(f'{self.topic}: no joint {joint!r} (joints: {", ".join(self.names)})')
        return getattr(self, field)[:, self.names.index(joint)]


@dataclass
class ImuSeries:
    """An Imu topic as arrays.

    :param gyro: angular velocity (x, y, z) [rad/s].
    :param accel: linear acceleration (x, y, z) with gravity [m/s²].
    :param orientation_pitch: pitch of the orientation quaternion [rad]
        (NaN where ``orientation_covariance[0] = -1``: no orientation).
    :param pitch_variance: ``orientation_covariance[4]`` [rad²].
    :param rate_variance: ``angular_velocity_covariance[4]`` [(rad/s)²].
    """

    topic: str
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    orientation_pitch: np.ndarray
    pitch_variance: np.ndarray
    rate_variance: np.ndarray

    @property
    def accel_pitch(self):
        """The raw accelerometer tilt θ_acc = atan2(−a_x, a_z) [rad] (REP-103)."""
        return accel_pitch(self.accel)


def accel_pitch(accel):
    """Tilt from gravity: θ_acc = atan2(−a_x, a_z) [rad]; x forward, z up, +θ leans forward."""
    accel = np.asarray(accel, dtype=float)
    return np.arctan2(-accel[..., 0], accel[..., 2])


def header_stamps_ns(messages):
    return np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for m in messages], dtype=np.int64)


def joint_series(topic):
    """:class:`JointSeries` of a :class:`~balbot_analysis.bag_io.TopicData`."""
    _expect_type(topic, JOINT_STATE)
    names = tuple(topic.messages[0].name)
    index = {name: i for i, name in enumerate(names)}
    count = len(topic.messages)
    fields = {f: np.full((count, len(names)), np.nan) for f in ('position', 'velocity', 'effort')}
    for row, message in enumerate(topic.messages):
        for field, values in fields.items():
            for name, value in zip(message.name, getattr(message, field), strict=False):
                if name in index:
                    values[row, index[name]] = value
    return JointSeries(
        topic=topic.name, stamp_ns=header_stamps_ns(topic.messages), log_ns=topic.log_times, names=names, **fields
    )


def imu_series(topic):
    """:class:`ImuSeries` of a :class:`~balbot_analysis.bag_io.TopicData`."""
    _expect_type(topic, IMU)
    messages = topic.messages
    gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in messages])
    accel = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in messages])
    quaternions = np.array([[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w] for m in messages])
    has_orientation = np.array([m.orientation_covariance[0] != -1.0 for m in messages])
    pitch = np.full(len(messages), np.nan)
    valid = has_orientation & (np.linalg.norm(quaternions, axis=1) > 0.0)
    if valid.any():
        pitch[valid] = Rotation.from_quat(quaternions[valid]).as_euler('ZYX')[:, 1]
    return ImuSeries(
        topic=topic.name,
        stamp_ns=header_stamps_ns(messages),
        log_ns=topic.log_times,
        gyro=gyro,
        accel=accel,
        orientation_pitch=pitch,
        pitch_variance=np.array([m.orientation_covariance[4] for m in messages]),
        rate_variance=np.array([m.angular_velocity_covariance[4] for m in messages]),
    )


def _expect_type(topic, msgtype):
    if topic.msgtype != msgtype:
        raise BagError(f'{topic.name}: has type {topic.msgtype}, expected {msgtype}')
    if not topic.messages:
        raise BagError(f'{topic.name}: no messages')
