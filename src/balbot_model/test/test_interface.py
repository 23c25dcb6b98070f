"""joint_values: JointState entries matched by name, whatever their order; stamp_ns: a header's stamp."""

import numpy as np

from balbot_model.interface import WHEEL_JOINTS, joint_values, stamp_ns


class Message:  # the fields the helper reads, as rosbags decodes them (numpy arrays)
    def __init__(self, name, **fields):
        self.name = name
        for field, values in fields.items():
            setattr(self, field, np.array(values, dtype=float))


def test_values_come_in_the_asked_order_whatever_the_message_order():
    message = Message(['right_wheel_joint', 'left_wheel_joint'], position=[2.0, 1.0], velocity=[20.0, 10.0])
    assert joint_values(message, WHEEL_JOINTS, 'position', 'velocity') == [[1.0, 2.0], [10.0, 20.0]]
    assert all(type(value) is float for value in joint_values(message, WHEEL_JOINTS, 'position')[0])


def test_a_missing_joint_or_a_short_field_gives_none():
    assert joint_values(Message(['left_wheel_joint'], effort=[1.0]), WHEEL_JOINTS, 'effort') is None
    short = Message(list(WHEEL_JOINTS), position=[1.0, 2.0], velocity=[10.0])
    assert joint_values(short, WHEEL_JOINTS, 'position') == [[1.0, 2.0]]
    assert joint_values(short, WHEEL_JOINTS, 'position', 'velocity') is None


def test_a_stamp_is_exact_integer_nanoseconds():
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    header = Header(stamp=Time(sec=1_797_000_000, nanosec=999_999_999))
    assert stamp_ns(header) == 1_797_000_000_999_999_999  # a float of seconds would round this
