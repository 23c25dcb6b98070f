"""lqr_node's identification experiment over DDS: started armed only, recorded, ended by time and by disarm."""

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from balbot_model import interface
from balbot_node.client import wait_until
from harness import values, wait_for_status

AMPLITUDE = 0.01  # N·m


def test_lqr_node_adds_its_excitation_publishes_it_and_ends_it(nodes, probe):
    controller = nodes('balbot_controller.lqr_node',
                       params={'excitation_amplitude': AMPLITUDE, 'excitation_duration': 1.5})
    probe.subscribe('diagnostics', DiagnosticArray, qos=10)
    probe.subscribe('wheel_torque', JointState)
    probe.subscribe('excitation', JointState)
    state = probe.node.create_publisher(JointState, 'state', qos_profile_sensor_data)
    wait_until(lambda: state.get_subscription_count() > 0, 30.0, 'lqr_node subscribed to state')
    stamps = []
    publishing = threading.Event()
    publishing.set()

    def keep_publishing():  # upright and still: −Kx = 0, so every torque is the excitation alone
        message = JointState(name=['wheel', 'pitch'], position=[0.0, 0.0], velocity=[0.0, 0.0])
        while publishing.is_set():
            message.header.stamp = probe.node.get_clock().now().to_msg()
            stamps.append(interface.stamp_ns(message.header))
            state.publish(message)
            time.sleep(0.005)

    def excitations():
        return [(interface.stamp_ns(m.header), list(m.effort)) for _, m in probe.received('excitation')]

    def answers():
        return {interface.stamp_ns(m.header): list(m.effort) for _, m in probe.received('wheel_torque')}

    publisher = threading.Thread(target=keep_publishing)
    publisher.start()
    try:
        refused = probe.trigger(interface.SERVICE_EXCITE)
        assert not refused.success and refused.message.startswith('not armed')
        assert probe.set_bool(interface.SERVICE_ENABLE, True).success
        started = probe.trigger(interface.SERVICE_EXCITE)
        assert started.success, started.message
        assert 'for 1.5 s' in started.message
        assert not probe.trigger(interface.SERVICE_EXCITE).success  # one at a time

        wait_for_status(probe, 'lqr_node', lambda status: values(status).get('excitation_runs') == '1'
                        and values(status).get('excitation') == 'False', 20.0, 'the excitation ended by itself')
        received = excitations()
        count = len(received)
        assert {round(e, 9) for _, effort in received for e in effort} == {-AMPLITUDE / 2, AMPLITUDE / 2}
        assert all(stamp in stamps for stamp, _ in received), 'an excitation not stamped with a state'
        torque = answers()
        assert all(torque[stamp] == effort for stamp, effort in received if stamp in torque), \
            'a torque that is not the excitation alone at a still, upright state'
        span = (received[-1][0] - received[0][0]) * 1e-9
        assert 1.3 < span < 1.5, f'the excitation ran {span:.2f} s, not its 1.5 s'

        assert probe.trigger(interface.SERVICE_EXCITE).success  # again, and ended by a disarm this time
        wait_until(lambda: len(excitations()) > count + 20, 10.0, 'the second excitation')
        assert probe.set_bool(interface.SERVICE_ENABLE, False).success
        ended = len(excitations())
        armed_states = len(stamps)
        wait_until(lambda: len(stamps) > armed_states + 100, 10.0, '100 more states')
        assert len(excitations()) <= ended + 1, 'excitation published after the disarm'
        status = wait_for_status(probe, 'lqr_node', lambda status: values(status).get('excitation_runs') == '2',
                                 10.0, 'the second run counted')
        assert values(status)['excitation'] == 'False'
    finally:
        publishing.clear()
        publisher.join()
    assert controller.alive()
