"""Who may command the wheels (balbot_model.command_source) and the health alarms it raises."""

from balbot_model.command_source import UNATTRIBUTED, CommandSources, qualified_name
from balbot_model.health import ERROR, WARN, Health


def test_qualified_names_join_namespace_and_name():
    assert qualified_name('lqr_node', '/') == '/lqr_node'
    assert qualified_name('lqr_node', '/robot1') == '/robot1/lqr_node'


def test_without_intruders_every_command_is_used():
    sources = CommandSources('/lqr_node')
    assert sources.update(['/lqr_node']) == ()
    assert sources.rejection(answers_a_sample=False) is None
    assert sources.fault() is None


def test_an_intruder_is_named_and_only_answering_commands_pass():
    sources = CommandSources('/lqr_node')
    assert sources.update(['/lqr_node', '/rogue']) == ('/rogue',)
    assert sources.rejection(answers_a_sample=False) == UNATTRIBUTED
    assert sources.rejection(answers_a_sample=True) is None
    assert '/rogue' in sources.fault() and '/lqr_node' in sources.fault()
    # Reported once: the same intruder at the next lookup is not new.
    assert sources.update(['/rogue', '/lqr_node']) == ()
    # The controller in another namespace is an intruder too.
    assert sources.update(['/lqr_node', '/other/lqr_node']) == ('/other/lqr_node',)


def test_the_alarm_clears_when_the_intruder_leaves():
    sources = CommandSources('/lqr_node')
    sources.update(['/rogue'])
    sources.update(['/lqr_node'])
    assert sources.intruders == () and sources.fault() is None
    assert sources.rejection(answers_a_sample=False) is None


def test_an_alarm_stands_beside_the_fault_at_the_higher_level():
    health = Health()
    health.set_fault('held at the initial state', WARN)
    health.set_alarm('command_source', 'intruder /rogue', ERROR)
    level, message, _ = health.summary()
    assert level == ERROR and 'held' in message and '/rogue' in message
    health.clear_fault()  # the node's own fault logic does not clear the alarm
    assert health.summary()[:2] == (ERROR, 'intruder /rogue')
    health.set_alarm('command_source', None)
    assert health.summary()[:2] == (0, 'ok')


def test_a_second_controller_of_the_same_name_is_a_fault_naming_it_twice():
    """A second lqr_node started by mistake: its torques answer samples too, so only the alarm can tell."""
    sources = CommandSources('/lqr_node')
    sources.update(['/lqr_node', '/lqr_node'])
    assert sources.intruders == ()
    assert '2 writers' in sources.fault() and '/lqr_node x2' in sources.fault()
    sources.update(['/lqr_node'])
    assert sources.fault() is None
