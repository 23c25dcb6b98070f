"""balbot_node.readiness: the loop is ready only when every link holds, the recorder's among them."""

from balbot_model import interface
from balbot_node.readiness import LoopReadiness

RECORDED = ('/state', '/wheel_torque')


def closed_loop(readiness, answers=3):
    """Feed ``readiness`` a calibrated estimator, an armed controller answering, a twin applying."""
    readiness.on_status(interface.HARDWARE_ESTIMATOR, 'kalman_node: estimator', [(interface.KEY_CALIBRATING, 'False')])
    readiness.on_status(interface.HARDWARE_CONTROLLER, 'lqr_node: controller',
                        [(interface.KEY_ARMED, 'True'), (interface.KEY_FALLEN, 'False')])
    readiness.on_status(interface.HARDWARE_SIM, 'sim_node: twin', [(interface.KEY_ANSWERED_COMMANDS, str(answers))])
    for stamp in range(answers):
        readiness.on_state(stamp)
        readiness.on_torque(stamp)
    return readiness


def recorder_status(readiness, topics):
    readiness.on_status(interface.HARDWARE_RECORDER, 'recorder: recorder',
                        [(f'{interface.KEY_RECORDED_MESSAGES}{topic}', '0') for topic in topics])


def test_a_closed_loop_without_a_recorder_requirement_is_ready():
    assert closed_loop(LoopReadiness(answers=3)).missing() is None


def test_a_torque_that_answers_no_state_does_not_count():
    readiness = closed_loop(LoopReadiness(answers=3), answers=2)
    readiness.on_torque(99)  # degraded mode: the controller's own stamp
    assert 'answered 2 of 2 states' in readiness.missing()


def test_the_loop_waits_for_the_recorder_to_report():
    readiness = closed_loop(LoopReadiness(answers=3, recorded=RECORDED))
    assert 'no diagnostics from the recorder' in readiness.missing()


def test_the_loop_names_the_topics_the_recorder_does_not_record_yet():
    readiness = closed_loop(LoopReadiness(answers=3, recorded=RECORDED))
    recorder_status(readiness, ['/state', '/diagnostics'])
    missing = readiness.missing()
    assert missing == 'recorder does not record /wheel_torque yet'


def test_the_loop_is_ready_once_the_recorder_records_every_topic():
    readiness = closed_loop(LoopReadiness(answers=3, recorded=RECORDED))
    recorder_status(readiness, RECORDED)
    assert readiness.missing() is None


def test_the_recorder_counts_only_after_the_loop_itself_is_closed():
    readiness = LoopReadiness(answers=3, recorded=RECORDED)
    recorder_status(readiness, RECORDED)
    assert 'no diagnostics from kalman_node' in readiness.missing()


def disarmed(readiness):
    readiness.on_status(interface.HARDWARE_CONTROLLER, 'lqr_node: controller',
                        [(interface.KEY_ARMED, 'False'), (interface.KEY_FALLEN, 'False')])
    return readiness


def test_a_disarmed_controller_is_missing_unless_the_caller_arms_it_last():
    assert disarmed(closed_loop(LoopReadiness(answers=3))).missing() == 'lqr_node is disarmed: call enable'
    assert disarmed(closed_loop(LoopReadiness(answers=3, armed=False))).missing() is None


def test_on_the_robots_graph_the_wheels_link_is_qik_nodes_count():
    readiness = closed_loop(LoopReadiness(answers=3, wheels=interface.HARDWARE_DRIVE))
    assert readiness.missing() == ('qik_node applied 0 commands answering the loop\'s samples (needs 3): '
                                   'wheel_torque from lqr_node is not reaching it')
    readiness.on_status(interface.HARDWARE_DRIVE, 'qik_node: Qik 2s9v1', [(interface.KEY_ANSWERED_COMMANDS, '3')])
    assert readiness.missing() is None
    assert closed_loop(LoopReadiness(answers=3, wheels=None), answers=3).missing() is None


def test_a_disarmed_controller_answers_nothing_and_the_caller_who_arms_it_last_gets_ready():
    """Disarmed, lqr_node is silent: no answers to count, so they are proved only after enable."""
    readiness = disarmed(LoopReadiness(answers=3, armed=False))
    readiness.on_status(interface.HARDWARE_ESTIMATOR, 'kalman_node: estimator', [(interface.KEY_CALIBRATING, 'False')])
    readiness.on_state(1)
    assert readiness.missing() is None
    readiness.armed = True  # armed now: the answers must come
    assert 'answered 0 of 1 states' in readiness.missing()


def test_a_second_writer_of_a_loop_topic_keeps_the_loop_from_ready_naming_the_reporter():
    readiness = closed_loop(LoopReadiness(answers=3))
    readiness.on_status(interface.HARDWARE_ESTIMATOR, 'kalman_node: estimator',
                        [(interface.KEY_CALIBRATING, 'False'), ('writers/imu/data_raw', '/sim_node /sim_node'),
                         ('writers/joint_states', '/sim_node')])
    assert readiness.missing() == ('/imu/data_raw has 2 writers (/sim_node x2): the loop needs exactly one '
                                   '(reported by kalman_node)')
    readiness.on_status(interface.HARDWARE_ESTIMATOR, 'kalman_node: estimator',
                        [(interface.KEY_CALIBRATING, 'False'), ('writers/imu/data_raw', '/sim_node')])
    assert readiness.missing() is None
