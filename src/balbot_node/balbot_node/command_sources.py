"""The graph side of :class:`balbot_model.command_source.CommandSources`, for the wheel nodes.

sim_node and qik_node create one :class:`CommandSourceWatch`: it declares
``controller_node``, looks up the ``wheel_torque`` publishers every
``PERIOD``, endpoint by endpoint (:mod:`balbot_model.topic_writers`), logs
each new fault once (an intruder, or a second controller of the same name),
and holds the ERROR alarm ``command_source`` in the node's health while it
lasts. The node asks
:meth:`CommandSourceWatch.rejection` for each command it received.
"""

from balbot_model import interface
from balbot_model.command_source import CommandSources, qualified_name
from balbot_model.topic_writers import KEY_WRITERS, writers_text
from balbot_node.parameters import declare_parameter
from balbot_node.writer_watch import PERIOD, topic_writers

__all__ = ['CommandSourceWatch']

ALARM = 'command_source'


class CommandSourceWatch:
    """Who publishes ``wheel_torque``, checked against the ``controller_node`` parameter."""

    def __init__(self, node, health):
        self.node, self.health = node, health
        controller = declare_parameter(
            node, 'controller_node', 'lqr_node',
            'the only node allowed to publish wheel_torque; a relative name is in this node\'s namespace')
        if not controller.startswith('/'):
            controller = qualified_name(controller, node.get_namespace())
        self.sources = CommandSources(controller)
        self.topic = node.resolve_topic_name(interface.TOPIC_WHEEL_TORQUE)
        self.logged = None  # the fault last logged
        self.timer = node.create_timer(PERIOD, self.refresh)

    def refresh(self):
        publishers = topic_writers(self.node, self.topic)
        self.sources.update(publishers)
        fault = self.sources.fault()
        if fault is not None and fault != self.logged:
            self.node.get_logger().error(fault)
        self.logged = fault
        self.health.set_alarm(ALARM, fault)
        self.health.record('wheel_torque_intruders', ' '.join(self.sources.intruders) or 'none')
        self.health.record(f'{KEY_WRITERS}{self.topic}', writers_text(publishers))

    def rejection(self, answers_a_sample):
        """None if the command may be used, else the reason to count it under."""
        return self.sources.rejection(answers_a_sample)
