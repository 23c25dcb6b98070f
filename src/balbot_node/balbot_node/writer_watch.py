"""The graph side of :mod:`balbot_model.topic_writers`: a loop node watches the writers of its inputs.

kalman_node watches ``imu/data_raw`` and ``joint_states``, lqr_node
``state`` and its own ``wheel_torque``: a :class:`WriterWatch` looks up each topic's publishers every
``PERIOD``, records them in diagnostics (``writers<topic>``: one name per
endpoint), logs a second writer once, and holds the ERROR alarm ``writers``
in the node's health while one is there. (sim_node and qik_node watch
``wheel_torque`` the same way through
:class:`~balbot_node.command_sources.CommandSourceWatch`, which also names
intruders.) :func:`loop_writer_faults` is lqr_node's check before it arms.
"""

from balbot_model.command_source import qualified_name
from balbot_model.topic_writers import KEY_WRITERS, LOOP_TOPICS, writers_fault, writers_text

__all__ = ['PERIOD', 'WriterWatch', 'loop_writer_faults', 'topic_writers']

PERIOD = 0.2  # s between graph lookups: a second writer is seen within this, at ~20 µs a lookup
ALARM = 'writers'


# What the graph cache calls the node of an endpoint discovered before its participant's node list
# (rmw_dds_common): for a few hundred ms after a node appears, its publishers have no name yet.
UNRESOLVED_NAME = '_NODE_NAME_UNKNOWN_'


def topic_writers(node, topic):
    """The fully qualified node name of each endpoint publishing the resolved ``topic``, as ``node`` sees them.

    An endpoint whose node is not resolved yet is left out until it is: counted under that placeholder, the
    controller's own publisher was once reported as an intruder for the moment after it appeared.
    """
    return [qualified_name(info.node_name, info.node_namespace) for info in node.get_publishers_info_by_topic(topic)
            if info.node_name != UNRESOLVED_NAME]


def loop_writer_faults(node):
    """The :func:`~balbot_model.topic_writers.writers_fault` of each loop topic that has more than one writer."""
    faults = (writers_fault(topic, topic_writers(node, topic))
              for topic in (node.resolve_topic_name(name) for name in LOOP_TOPICS))
    return [fault for fault in faults if fault is not None]


class WriterWatch:
    """The writers of ``topics`` (relative names, resolved in ``node``'s namespace), in ``health``."""

    def __init__(self, node, health, topics):
        self.node, self.health = node, health
        self.topics = [node.resolve_topic_name(topic) for topic in topics]
        self.faults = {}  # topic -> the fault logged for it
        self.timer = node.create_timer(PERIOD, self.refresh)

    def refresh(self):
        faults = {}
        for topic in self.topics:
            writers = topic_writers(self.node, topic)
            self.health.record(f'{KEY_WRITERS}{topic}', writers_text(writers))
            fault = writers_fault(topic, writers)
            if fault is None:
                continue
            faults[topic] = fault
            if self.faults.get(topic) != fault:
                self.node.get_logger().error(fault)
        self.faults = faults
        self.health.set_alarm(ALARM, '; '.join(faults.values()) or None)
