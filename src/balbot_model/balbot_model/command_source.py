"""Who may command the wheels: the ``wheel_torque`` publishers seen in the graph.

These wheels have no DDS security (Fast DDS is built without its security
plugins, and sros2 is not packaged), so any process on the domain can
publish ``wheel_torque``. The wheel nodes (sim_node, qik_node) defend in
depth with :class:`CommandSources`:

- the node looks up, a few times a second, which nodes publish
  ``wheel_torque``, endpoint by endpoint. Any publisher other than the
  configured ``controller_node`` is an intruder, reported as an ERROR that
  names it; so is a second endpoint of the controller's name (a second
  lqr_node started by mistake: :mod:`balbot_model.topic_writers`);
- while no intruder is there, every command is used (after the nodes' own
  checks: names, finiteness, plausible magnitude);
- while one is, a message cannot be told apart by its sender: rclpy's
  message info carries no publisher id in these wheels, and the
  EventsExecutor the nodes spin does not deliver message info at all. So a
  command is used only if it *answers a sample*: its stamp is the stamp of
  a sensor sample of the live loop (the twin's own samples; on the robot,
  the ``state`` messages the estimator published), as lqr_node's torques
  are. Everything else is rejected and counted (``torque_unattributed``).
  lqr_node keeps balancing the robot; a rogue publisher that does not copy
  the loop's stamps commands nothing. lqr_node's degraded-mode outputs
  (stamped with its own clock, :mod:`balbot_controller.watchdog`) are
  rejected too while an intruder is present, so the wheel node's own
  command timeout takes over, as it would after a lost controller.

This is not authentication: a publisher that copies stamps from ``state``
gets through. The real defence is SROS2 (docs/reliability.md, "Security").
"""

from balbot_model.topic_writers import writers_fault

__all__ = ['CommandSources', 'UNATTRIBUTED', 'qualified_name']

UNATTRIBUTED = 'torque_unattributed'


def qualified_name(name, namespace):
    """``/namespace/name`` for a node name and namespace as the graph reports them."""
    return namespace.rstrip('/') + '/' + name


class CommandSources:
    """The publishers of ``wheel_torque`` and whether a command may be used.

    Parameters
    ----------
    controller : str
        The fully qualified name of the one node allowed to command the wheels,
        e.g. ``'/lqr_node'``.
    """

    def __init__(self, controller):
        self.controller = controller
        self.intruders = ()
        self.writers = ()

    def update(self, publishers):
        """Record the fully qualified names of the endpoints publishing ``wheel_torque`` now.

        A name twice is two writers: two nodes of that name, or one with two publishers.

        Returns
        -------
        tuple of str
            The intruders that were not there at the last update (to log once).
        """
        self.writers = tuple(sorted(publishers))
        intruders = tuple(sorted({name for name in publishers if name != self.controller}))
        new = tuple(name for name in intruders if name not in self.intruders)
        self.intruders = intruders
        return new

    def rejection(self, answers_a_sample):
        """None if a command may be used, else the reason to count it under."""
        if self.intruders and not answers_a_sample:
            return UNATTRIBUTED
        return None

    def fault(self):
        """The ERROR text while an intruder or a second controller publishes ``wheel_torque``, else None."""
        if self.intruders:
            return (f'wheel_torque also published by {", ".join(self.intruders)} (only {self.controller} may): '
                    f'commands not answering a sample are rejected')
        return writers_fault('wheel_torque', self.writers)
