"""The SROS2 policy (config/sros2_policy.xml): well-formed, on the contract's names, one wheel_torque publisher.

What sros2 does with it cannot be checked here (docs/reliability.md, "Security": no security plugins in these wheels);
what can be checked is that the policy says what docs/reliability.md says it says.
"""

import xml.etree.ElementTree as ElementTree

from balbot_model import interface
from balbot_node.share import SOURCE_BRINGUP

POLICY = SOURCE_BRINGUP / 'config' / 'sros2_policy.xml'
CONTRACT_NAMES = {value for name, value in vars(interface).items() if name.startswith(('TOPIC_', 'SERVICE_'))}


def grants(kind, direction):
    """{node: {name, ...}} of what each profile is allowed to ``direction`` (publish, subscribe, reply)."""
    root = ElementTree.parse(POLICY).getroot()
    assert root.tag == 'policy' and root.get('version') == '0.2.0'
    allowed = {}
    for profile in root.iter('profile'):
        names = allowed.setdefault(profile.get('node'), set())
        for group in profile.findall(kind):
            if group.get(direction) == 'ALLOW':
                names |= {element.text for element in group}
    return allowed


def test_only_the_controller_may_publish_wheel_torque():
    publishers = {node for node, topics in grants('topics', 'publish').items()
                  if interface.TOPIC_WHEEL_TORQUE in topics}
    assert publishers == {'lqr_node', 'mpc_node'}  # one or the other runs (controller:=lqr|mpc)
    # mpc_node is a drop-in: it may do exactly what lqr_node may.
    for kind, direction in (('topics', 'publish'), ('topics', 'subscribe'), ('services', 'reply')):
        assert grants(kind, direction)['mpc_node'] == grants(kind, direction)['lqr_node'], (kind, direction)


def test_every_name_in_the_policy_is_in_the_contract():
    for kind, direction in (('topics', 'publish'), ('topics', 'subscribe'), ('services', 'reply'),
                            ('services', 'request')):
        for node, names in grants(kind, direction).items():
            assert names <= CONTRACT_NAMES, f'{node} {direction}: {sorted(names - CONTRACT_NAMES)}'


def test_the_loop_is_connected_under_the_policy():
    publish, subscribe = grants('topics', 'publish'), grants('topics', 'subscribe')
    for producer, topic, consumer in (('imu_node', interface.TOPIC_IMU_RAW, 'kalman_node'),
                                      ('encoder_node', interface.TOPIC_JOINT_STATES, 'kalman_node'),
                                      ('kalman_node', interface.TOPIC_STATE, 'lqr_node'),
                                      ('lqr_node', interface.TOPIC_WHEEL_TORQUE, 'qik_node'),
                                      ('kalman_node', interface.TOPIC_STATE, 'qik_node')):
        assert topic in publish[producer] and topic in subscribe[consumer], (producer, topic, consumer)
