"""The offline workflow by hand, as docs/offline.md, "Offline, by hand", documents it, over DDS with separate processes.

Only the robot file: sim_node, kalman_node and lqr_node started in an unusual order (controller, twin,
estimator); ``enable``, ``sim/release``: it balances; a push that topples it: it falls and the
controller latches the fall; ``sim/reset``, ``enable``, ``sim/release``: it balances again.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from balbot_model import interface
from balbot_node.readiness import ReadinessMonitor
from harness import run_twin_for, stamp, wait_until

FALLEN = math.radians(80.0)


def newest_pitch(probe, topic):
    messages = probe.received(topic)
    return messages[-1][1].position[1] if messages else math.nan


def truth_since(probe, since):
    return [m.position[1] for _, m in probe.received('sim/state') if stamp(m) >= since]


def enable_and_release(probe, processes):
    assert probe.set_bool(interface.SERVICE_ENABLE, True).success
    monitor = ReadinessMonitor(probe)
    try:
        monitor.wait(60.0, processes)
    finally:
        monitor.close()
    assert probe.trigger(interface.SERVICE_SIM_RELEASE).success


def assert_balances(probe, seconds=4.0):
    since = run_twin_for(probe, seconds)
    pitch = truth_since(probe, since)
    assert len(pitch) > 100 * seconds, 'the twin stopped publishing'
    assert max(abs(p) for p in pitch) < math.radians(45.0), 'the twin fell'
    assert abs(pitch[-1]) < math.radians(1.5), f'ended at {math.degrees(pitch[-1]):.2f} deg'


def test_by_hand_balance_fall_reset_balance(nodes, probe):
    probe.subscribe('sim/state', JointState)
    probe.subscribe('state', JointState)
    probe.subscribe('diagnostics', DiagnosticArray, qos=50)
    started = [nodes('balbot_controller.lqr_node'), nodes('balbot_sim.sim_node'),
               nodes('balbot_estimator.kalman_node')]

    wait_until(lambda: len(probe.received('sim/state')) > 0, 60.0, 'sim/state from sim_node')
    held_at = newest_pitch(probe, 'sim/state')
    run_twin_for(probe, 1.0)
    assert newest_pitch(probe, 'sim/state') == held_at, 'the twin did not start held'

    enable_and_release(probe, started)
    assert_balances(probe)

    assert probe.set_parameters('sim_node', {'push_force': 3.0})[0][1]
    assert probe.trigger(interface.SERVICE_SIM_PUSH).success
    wait_until(lambda: abs(newest_pitch(probe, 'sim/state')) >= FALLEN, 20.0, 'the twin on the ground')

    assert probe.trigger(interface.SERVICE_SIM_RESET).success
    wait_until(lambda: abs(newest_pitch(probe, 'state') - held_at) < math.radians(2.0), 20.0,
               'kalman_node re-synced to the reset twin')
    enable_and_release(probe, started)
    assert_balances(probe)
    assert all(process.alive() for process in started)
    # lqr_node's latency figures restart at enable: fewer samples than the answers it gave since its start.
    controller = [{v.key: v.value for v in s.values} for _, array in probe.received('diagnostics')
                  for s in array.status if s.hardware_id == interface.HARDWARE_CONTROLLER]
    assert 0 < int(controller[-1]['latency_samples']) < int(controller[-1]['outputs'])
