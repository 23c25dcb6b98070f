"""Subscriptions that take a message's CDR bytes and decode them with rosbags.

rclpy turns every received message into its Python class field by field.
For ``sensor_msgs/Imu``, with its three covariance arrays, that is about
120 µs of CPU per message on the project's two-core machine, almost half
the delivery; rosbags' generated CDR reader takes about 60 µs
(``bench/bench_delivery.py``: 260 against 204 µs per delivery). For a
two-wheel ``sensor_msgs/JointState`` it is 22 against 39 µs (decoding alone,
2026-12-17). Every input of the loop takes this path, once per sample each:
kalman_node's ``imu/data_raw`` and ``joint_states``, lqr_node's ``state``
and sim_node's ``wheel_torque``; so do qik_node's three inputs, for the
count of what does not decode. (rosbags reads a JointState as it comes
over the wire; it refuses what rclpy's ``serialize_message`` gives, 4-8
bytes longer: see :func:`balbot_node.cdr_output.wire_bytes`.)

The decoded object has the message's field names (``header.stamp.sec``,
``angular_velocity.y``, ...), arrays as numpy arrays, so a callback reads it
as it would read the rclpy message. Outgoing messages take its values
(:mod:`balbot_node.cdr_output`), never the decoded objects.

A raw subscription receives whatever a publisher sends, a serialized
publisher's arbitrary bytes too: what does not decode goes to
``on_rejected('undecodable')`` (the node counts it), never into the
callback. So does, as ``'oversize'``, a message longer than
``MAX_MESSAGE_BYTES``, before any decoding: the loop's messages are 100-400
bytes, and a ``wheel_torque`` of 10⁵ entries at 20 Hz once stalled sim_node
for 385-622 ms at a time while rosbags decoded its names, and the twin
fell. Its length is all such a message costs now.
"""

from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

__all__ = ['MAX_MESSAGE_BYTES', 'TYPESTORE', 'create_cdr_subscription', 'decoder', 'typename']

#: The longest message a loop input decodes [bytes]: ten times a JointState or an Imu with names and a
#: frame_id of 64 characters each, and far below the arrays of a flood.
MAX_MESSAGE_BYTES = 4096

#: rosbags' message types of ROS 2 Jazzy
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def typename(msg_type):
    """rosbags' name of the rclpy message class ``msg_type``: ``sensor_msgs/msg/Imu``."""
    package = msg_type.__module__.split('.')[0]  # sensor_msgs.msg._imu -> sensor_msgs
    return f'{package}/msg/{msg_type.__name__}'


def decoder(msg_type):
    """``bytes -> decoded message`` for the rclpy message class ``msg_type``; raises ValueError on bad bytes."""
    name = typename(msg_type)
    TYPESTORE.get_msgdef(name)  # an unknown type fails here, at start-up

    def decode(data):
        try:
            return TYPESTORE.deserialize_cdr(data, name)
        except SerdeError as error:
            raise ValueError(f'{len(data)} bytes are no {name}: {error}') from None

    return decode


def create_cdr_subscription(node, msg_type, topic, callback, qos, on_rejected, max_bytes=MAX_MESSAGE_BYTES):
    """Subscribe ``callback(decoded)`` to ``topic``; what is refused calls ``on_rejected(reason)``.

    ``reason`` is ``'oversize'`` for more than ``max_bytes`` bytes (not decoded at all), ``'undecodable'``
    for bytes that are no ``msg_type``.
    """
    decode = decoder(msg_type)

    def on_bytes(data):
        if len(data) > max_bytes:
            on_rejected('oversize')
            return
        try:
            message = decode(data)
        except ValueError:
            on_rejected('undecodable')
            return
        callback(message)

    return node.create_subscription(msg_type, topic, on_bytes, qos, raw=True)
