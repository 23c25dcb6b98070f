"""A loop node's request for real-time scheduling, declared and reported the same way in every node.

The OS side is :mod:`balbot_model.realtime`. Three read-only parameters:

- ``realtime_priority`` (int, 0-99; 0 = off): SCHED_FIFO priority for all the node's threads;
- ``lock_memory`` (bool): also ``mlockall`` the process (only when a priority is requested);
- ``max_wakeup_latency`` [s] (< 0, the default, = no limit): also hold the kernel's CPU wake-up
  latency limit (PM QoS) while the node runs (only when a priority is requested). Opt-in, where
  measured to help: on a VM whose idle vCPUs then spin, the host takes them away for 100 ms at a
  time (docs/robot.md, "Real-time scheduling").

What the node got goes into its diagnostics under ``realtime``; a refusal is
logged once as a warning and the node runs on at normal priority.
"""

from balbot_model.interface import KEY_REALTIME
from balbot_model.realtime import request_realtime
from balbot_node.parameters import declare_parameter

__all__ = ['declare_realtime']


def declare_realtime(node, health):
    """Declare the three parameters, request what they ask for, record the result in ``health``."""
    priority = declare_parameter(node, 'realtime_priority', 0,
                                 'SCHED_FIFO priority of all threads, 1-99; 0 keeps normal scheduling', low=0, high=99)
    lock_memory = declare_parameter(node, 'lock_memory', True,
                                    'mlockall the process when a realtime_priority is requested')
    wakeup = declare_parameter(node, 'max_wakeup_latency', -1.0,
                               'when a realtime_priority is requested: the longest an idle CPU may take to '
                               'wake while the node runs (PM QoS); 0 the shallowest idle only, < 0 no limit',
                               's', -1.0, 0.01)
    result = request_realtime(priority, lock_memory, wakeup)  # with priority 0 it asks for nothing at all
    health.record(KEY_REALTIME, result.describe())
    if priority > 0 and result.detail:
        node.get_logger().warning(f'real-time scheduling: {result.detail}; running on without it '
                                  '(docs/robot.md, "Real-time scheduling")')
    return result
