"""The push of ``sim/push``, as sim_node and emulator_node both declare and read it.

Three writable parameters, each within a physical range: rclpy refuses a
value outside it at start-up and on ``ros2 param set`` (a push of 1e308 N once
overflowed the twin's sensors to NaN and crashed sim_node). For a 0.5 kg
robot, 10 N is a shove that throws it over many times; the A.2 disturbance
is 0.15 N.
"""

from balbot_node.parameters import declare_parameter
from balbot_sim.twin import Push

__all__ = ['PUSH_PARAMETERS', 'configured_push', 'declare_push_parameters']

#: name -> (default, description, unit, low, high)
PUSH_PARAMETERS = {
    'push_force': (0.0, 'horizontal force of a push (sim/push), + forward', 'N', -10.0, 10.0),
    'push_duration': (0.1, 'how long a push lasts', 's', 0.001, 5.0),
    'push_height': (0.1, 'where a push acts, above the axle along the body', 'm', -0.5, 0.5),
}


def declare_push_parameters(node):
    """Declare the three push parameters on ``node``, writable (a push reads them when it starts)."""
    for name, (default, description, unit, low, high) in PUSH_PARAMETERS.items():
        declare_parameter(node, name, default, description, unit, low, high, read_only=False)


def configured_push(node):
    """The :class:`~balbot_sim.twin.Push` the parameters describe now."""
    force, duration, height = (node.get_parameter(name).value for name in PUSH_PARAMETERS)
    return Push(force=force, duration=duration, height=height)
