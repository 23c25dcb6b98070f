"""A CdrTemplate's bytes are the bytes a typed rclpy publish puts on the wire (balbot_node.cdr_output).

The loop's nodes publish templates; whatever reads their topics (the other nodes, the recorder and the
bag tools, ros2 topic echo) must get what a typed publish would have sent. Over DDS, in the probe's process.
"""

import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate
from harness import wait_until

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def wire(probe, topic, message_type, messages):
    """What a raw subscription receives for each typed publish of ``messages``."""
    received = []
    probe.node.create_subscription(message_type, topic, received.append, RELIABLE, raw=True)
    publisher = probe.node.create_publisher(message_type, topic, RELIABLE)
    wait_until(lambda: publisher.get_subscription_count() > 0, 20.0, f'the raw subscription on {topic}')
    for message in messages:
        publisher.publish(message)
    wait_until(lambda: len(received) == len(messages), 20.0,
               lambda: f'{len(received)}/{len(messages)} messages on {topic}')
    return received


def test_joint_state_templates_send_what_a_typed_publish_sends(probe):
    rng = np.random.default_rng(4)
    layouts = [  # lqr_node's torque; kalman_node's state; sim_node's ground truth
        (JointState(name=['left_wheel_joint', 'right_wheel_joint'], effort=[0.0, 0.0]), ['effort']),
        (JointState(name=['wheel', 'pitch'], position=[0.0, 0.0], velocity=[0.0, 0.0]), ['position', 'velocity']),
        (JointState(name=['wheel', 'pitch'], position=[0.0] * 2, velocity=[0.0] * 2, effort=[0.0] * 2),
         ['position', 'velocity', 'effort']),
    ]
    for index, (message, arrays) in enumerate(layouts):
        message.header.frame_id = 'imu_link' if index == 1 else ''
        template = CdrTemplate(message, [*STAMP_FIELDS, *arrays])
        sent, packed = [], []
        for _ in range(20):
            stamp = (int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9)))
            values = [rng.normal(size=2).tolist() for _ in arrays]
            typed = JointState(name=list(message.name), **dict(zip(arrays, values, strict=True)))
            typed.header.frame_id = message.header.frame_id
            typed.header.stamp.sec, typed.header.stamp.nanosec = stamp
            sent.append(typed)
            packed.append(template.pack(*stamp, *values))
        assert wire(probe, f'cdr_wire/joints_{index}', JointState, sent) == packed


def test_imu_templates_send_what_a_typed_publish_sends(probe):
    rng = np.random.default_rng(5)
    fields = [*STAMP_FIELDS, 'orientation.y', 'orientation.w', 'orientation_covariance', 'angular_velocity.x',
              'angular_velocity.y', 'angular_velocity.z', 'angular_velocity_covariance', 'linear_acceleration.x',
              'linear_acceleration.y', 'linear_acceleration.z', 'linear_acceleration_covariance']
    base = Imu()
    base.header.frame_id = 'imu_link'
    template = CdrTemplate(base, fields)
    sent, packed = [], []
    for _ in range(20):
        stamp = (int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9)))
        y, w = rng.normal(size=2).tolist()
        rates, accelerations = rng.normal(size=3).tolist(), rng.normal(size=3).tolist()
        covariances = [rng.normal(size=9) for _ in range(3)]
        typed = Imu()
        typed.header.frame_id = 'imu_link'
        typed.header.stamp.sec, typed.header.stamp.nanosec = stamp
        typed.orientation.y, typed.orientation.w = y, w
        typed.angular_velocity.x, typed.angular_velocity.y, typed.angular_velocity.z = rates
        typed.linear_acceleration.x, typed.linear_acceleration.y, typed.linear_acceleration.z = accelerations
        typed.orientation_covariance, typed.angular_velocity_covariance, typed.linear_acceleration_covariance = (
            covariances)
        sent.append(typed)
        packed.append(template.pack(*stamp, y, w, covariances[0], *rates, covariances[1], *accelerations,
                                    covariances[2]))
    assert wire(probe, 'cdr_wire/imu', Imu, sent) == packed
