"""One writer per loop topic: who publishes each stream the loop runs on, and when that is a fault.

The loop runs on four streams, and each has one writer:

================  ==========================================
topic             its one writer
================  ==========================================
``imu/data_raw``  imu_node on the robot, sim_node offline
``joint_states``  encoder_node on the robot, sim_node offline
``state``         kalman_node
``wheel_torque``  the controller (``controller_node``: lqr_node)
================  ==========================================

A second writer is a fault even when every sample it sends is plausible,
and even when it is a second node *with the same name*, started by mistake
in another terminal: no check on the values can catch it, and the loop it
joins falls (a second sim_node made kalman_node count 855 wheel-angle jumps;
a second lqr_node, disarmed, answered every state with a zero torque and
halved the gain). The graph tells the writers apart endpoint by endpoint,
whatever their nodes call themselves: each publisher is one entry of
``get_publishers_info_by_topic`` (Fast DDS gives each its own GID).

- Each loop node watches its inputs and holds an ERROR naming the writers
  while one has more than one (:mod:`balbot_node.writer_watch`):
  kalman_node ``imu/data_raw`` and ``joint_states``, lqr_node ``state``
  and its own ``wheel_torque``, sim_node and qik_node ``wheel_torque``.
- lqr_node refuses to arm while any of the four has more than one writer,
  with that reason; :class:`~balbot_node.readiness.LoopReadiness` (and so
  ``op status``) says the loop is not ready.

Plain Python: the lookup itself is :func:`balbot_node.writer_watch.topic_writers`.
"""

from collections import Counter

from balbot_model import interface

__all__ = ['LOOP_TOPICS', 'KEY_WRITERS', 'writers_fault', 'writers_text', 'writers_from_text']

LOOP_TOPICS = (interface.TOPIC_IMU_RAW, interface.TOPIC_JOINT_STATES, interface.TOPIC_STATE,
               interface.TOPIC_WHEEL_TORQUE)
#: Diagnostics key prefix: ``writers<topic>`` lists the topic's writers, one name per endpoint.
KEY_WRITERS = 'writers'
NO_WRITER = 'none'


def writers_text(writers):
    """The writers as one diagnostics value: fully qualified names, one per endpoint, or ``'none'``."""
    return ' '.join(sorted(writers)) or NO_WRITER


def writers_from_text(text):
    """The list :func:`writers_text` wrote."""
    return [] if text == NO_WRITER else text.split()


def writers_fault(topic, writers):
    """None while ``topic`` has at most one writer, else the ERROR text that names them.

    Parameters
    ----------
    topic : str
        The resolved topic name, e.g. ``'/imu/data_raw'``.
    writers : sequence of str
        The fully qualified node name of each publishing endpoint: a name
        that appears twice is two writers.
    """
    if len(writers) <= 1:
        return None
    named = ', '.join(name if count == 1 else f'{name} x{count}' for name, count in sorted(Counter(writers).items()))
    return f'{topic} has {len(writers)} writers ({named}): the loop needs exactly one'
