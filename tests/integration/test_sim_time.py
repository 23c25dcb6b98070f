"""use_sim_time on the loop nodes: fixed at start-up, and a WARN when /clock never comes (balbot_node.sim_time)."""

import pytest

from balbot_node.client import wait_until

LOOP_NODES = [('balbot_estimator.kalman_node', 'kalman_node'), ('balbot_controller.lqr_node', 'lqr_node'),
              ('balbot_sim.sim_node', 'sim_node')]


def test_use_sim_time_is_refused_at_run_time_with_the_reason(nodes, probe):
    """Set at run time, it once silenced lqr_node's and kalman_node's diagnostics, and the twin fell."""
    for module, _ in LOOP_NODES:
        nodes(module)
    for _, name in LOOP_NODES:
        [(_, successful, reason)] = probe.set_parameters(name, {'use_sim_time': True}, timeout=30.0)
        assert not successful and 'fixed at start-up' in reason, (name, reason)
        assert probe.get_parameters(name, ['use_sim_time'])['use_sim_time'] is False


@pytest.mark.parametrize(('module', 'name'), LOOP_NODES[:2])
def test_started_on_sim_time_without_a_clock_a_node_says_so(nodes, module, name):
    """Started with use_sim_time:=true and no /clock, the nodes said nothing and op status blamed the domain."""
    node = nodes(module, params={'use_sim_time': True})
    wait_until(lambda: 'no /clock came within 2 s' in node.output() or not node.alive(), 20.0,
               lambda: f'{name} warning about the missing /clock; its log:\n{node.output()[-1500:]}')
    assert node.alive(), node.output()
    assert node.output().count('no /clock came') == 1
