"""``use_sim_time`` on a balbot node: fixed at start-up, and said when ``/clock`` never comes.

Every node of the loop stamps, times out and bridges gaps on its clock, and
compares stamps from other nodes with it (kalman_node's ``max_clock_offset``,
the wheel nodes' ``command_timeout``). Switching one node to ``/clock`` at
run time put it on another time base than its peers: lqr_node's and
kalman_node's diagnostics went silent (their timers ran on a clock that no
longer advanced) and the twin fell. So:

- a run-time change of ``use_sim_time`` is refused, with the reason
  (:func:`guard_sim_time`); start the node with ``-p use_sim_time:=true`` to
  run it on ``/clock`` (a replay);
- a node started with ``use_sim_time`` true that has no ``/clock`` message
  within ``CLOCK_WAIT`` logs one WARN naming the topic: its clock stands at
  zero, and every stamp it sees looks stale. (Before, the nodes said nothing,
  and ``op status`` blamed the domain id.)

The check runs on a steady-clock timer: a timer on the node's own clock
would wait on ``/clock`` too.
"""

from rcl_interfaces.msg import SetParametersResult

__all__ = ['CLOCK_WAIT', 'REFUSAL', 'guard_sim_time']

CLOCK_WAIT = 2.0  # s of steady time for a first /clock message after start-up
REFUSAL = ('use_sim_time is fixed at start-up: on another clock than its peers, the loop\'s stamps and '
           'timeouts no longer agree (start the node with -p use_sim_time:=true to run it on /clock)')


def guard_sim_time(node):
    """Refuse run-time changes of ``use_sim_time`` on ``node``; WARN if it is on ``/clock`` and none comes."""
    from rclpy.clock import Clock, ClockType

    def refuse_a_change(parameters):
        for parameter in parameters:
            if parameter.name == 'use_sim_time' and parameter.value != node.get_parameter('use_sim_time').value:
                return SetParametersResult(successful=False, reason=REFUSAL)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse_a_change)
    if not node.get_parameter('use_sim_time').value:
        return
    timer = None

    def check_clock():
        node.destroy_timer(timer)
        if node.get_clock().now().nanoseconds == 0:
            node.get_logger().warning(
                f'use_sim_time is true and no {node.resolve_topic_name("/clock")} came within {CLOCK_WAIT:g} s: '
                'this node\'s clock stands at 0, so every stamp it sees looks stale (is the clock source running?)')

    timer = node.create_timer(CLOCK_WAIT, check_clock, clock=Clock(clock_type=ClockType.STEADY_TIME))
