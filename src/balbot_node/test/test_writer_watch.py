"""balbot_node.writer_watch on a fake node: writers counted per endpoint, unresolved ones left out, one alarm."""

from types import SimpleNamespace

from balbot_model.health import ERROR, Health
from balbot_node.writer_watch import UNRESOLVED_NAME, WriterWatch, loop_writer_faults, topic_writers


class FakeNode:
    def __init__(self, publishers):
        self.publishers = publishers  # topic -> [(name, namespace)]
        self.logged = []

    def get_publishers_info_by_topic(self, topic):
        return [SimpleNamespace(node_name=name, node_namespace=namespace)
                for name, namespace in self.publishers.get(topic, [])]

    def resolve_topic_name(self, topic):
        return '/' + topic

    def create_timer(self, period, callback):
        return None

    def get_logger(self):
        return SimpleNamespace(error=self.logged.append)


def test_an_endpoint_whose_node_is_not_resolved_yet_is_no_writer():
    node = FakeNode({'/wheel_torque': [('lqr_node', '/'), (UNRESOLVED_NAME, '_NODE_NAMESPACE_UNKNOWN_')]})
    assert topic_writers(node, '/wheel_torque') == ['/lqr_node']
    assert loop_writer_faults(node) == []


def test_a_second_writer_raises_one_alarm_logged_once_and_cleared_when_it_goes():
    node, health = FakeNode({'/state': [('kalman_node', '/'), ('kalman_node', '/')]}), Health()
    watch = WriterWatch(node, health, ['state'])
    watch.refresh()
    watch.refresh()
    assert node.logged == ['/state has 2 writers (/kalman_node x2): the loop needs exactly one']
    assert health.summary()[0] == ERROR and health.values['writers/state'] == '/kalman_node /kalman_node'
    node.publishers['/state'] = [('kalman_node', '/')]
    watch.refresh()
    assert health.summary()[0] == 0 and health.values['writers/state'] == '/kalman_node'
