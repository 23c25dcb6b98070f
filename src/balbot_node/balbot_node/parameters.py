"""Parameters declared with a descriptor: description, unit, range, read-only.

rclpy enforces a descriptor's range at declaration (a bad value in the robot
file ends the node with one line, through :mod:`balbot_node.runtime`) and on
every run-time change (refused with rclpy's reason), and a read-only
parameter refuses run-time changes with "read-only": the honest answer for
what a node reads at start-up only. ``ros2 param describe`` (or
``./balbot op describe``) shows all of it.
"""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

__all__ = ['declare_parameter']


def declare_parameter(node, name, default, description, unit='', low=None, high=None, read_only=True):
    """Declare ``name`` on ``node`` and return its value.

    :param unit: SI unit, appended to the description as ``[unit]``.
    :param low, high: inclusive range of a number; both or neither.
    :param read_only: refuse run-time changes (the node reads it at start-up only).
    """
    descriptor = ParameterDescriptor(description=f'{description} [{unit}]' if unit else description,
                                     read_only=read_only)
    if low is not None:
        if isinstance(default, bool) or not isinstance(default, int | float):
            raise TypeError(f'{name}: a range needs a number default, got {default!r}')
        if isinstance(default, int):
            descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        else:
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high),
                                                                  step=0.0)]
    return node.declare_parameter(name, default, descriptor).value
