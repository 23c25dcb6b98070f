"""The robot's own graph on an emulated robot: ``robot.launch.yaml emulate:=true``, every node its own process.

imu_node, encoder_node and qik_node open the emulator's I2C socket and ptys as they open the robot's
devices; kalman_node and lqr_node are the robot's. The emulated robot is driven by voltage through the
Qik, so a robot file that describes the robot wrongly (a sign, the motors' outputs) makes it fall: the
tests tell a robot that works from one that does not.
"""

import math

import numpy as np
import pytest
import yaml

from balbot_bringup import launch_file
from balbot_bringup.launch_runner import Launch
from balbot_model import interface
from harness import (
    ROBOT_PARAMS,
    assert_balanced,
    release_push_and_wait,
    stamp,
    truth_after,
    twin_time,
    wait_for_live_loop,
    wait_for_loop,
    wait_until,
    watch_loop,
)

STARTUP = 60.0  # s: seven processes on two cores, the encoder board's 2 s start-up delay, gyro calibration
# The emulated robot with its right motor and encoder mounted the other way round, as two motors facing out
# are: positive speeds and counts turn its right wheel backwards.
MIRRORED_ROBOT = {'emulator_node': {'motor_signs': [1, -1], 'encoder_signs': [1, -1]}}
MIRRORED_FILE = {**MIRRORED_ROBOT, 'qik_node': {'right_sign': -1}, 'encoder_node': {'right_sign': -1}}


def robot_file(tmp_path, sections):
    """The shipped robot file with ``{node: {parameter: value}}`` set in its ``/**/<node>`` sections."""
    document = yaml.safe_load(ROBOT_PARAMS.read_text())
    for node, values in sections.items():
        document.setdefault(f'/**/{node}', {'ros__parameters': {}})['ros__parameters'].update(values)
    path = tmp_path / 'robot.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.fixture
def robot_graph(tmp_path, probe):
    """``start(sections=None)``: the robot's graph on an emulated robot, armed and in the loop (readiness)."""
    launches = []

    def start(sections=None):
        arguments = {'emulate': 'true', 'emulator_dir': str(tmp_path / 'devices')}
        if sections:
            arguments['params_file'] = str(robot_file(tmp_path, sections))
        launch = Launch(launch_file.load(launch_file.locate('robot.launch.yaml'), arguments))
        launches.append(launch)
        processes = launch.start()
        assert probe.set_bool(interface.SERVICE_ENABLE, True, timeout=STARTUP).success  # starts disarmed
        wait_for_loop(probe, processes, timeout=STARTUP, wheels=interface.HARDWARE_DRIVE)
        return processes

    yield start
    for launch in launches:
        launch.stop()


@pytest.mark.parametrize('sections', [None, MIRRORED_FILE], ids=['shipped_robot_file', 'mirrored_motors'])
def test_the_robots_graph_balances_the_emulated_robot_from_5_degrees_and_a_push(robot_graph, probe, sections):
    watch_loop(probe)
    robot_graph(sections)
    released = release_push_and_wait(probe, balance_time=6.0, push_after=2.5)
    assert_balanced(truth_after(probe, released), 6.0, probe)
    estimate = np.array([(stamp(m), m.position[1]) for _, m in probe.received('state') if stamp(m) >= released])
    truth = truth_after(probe, released)
    error = estimate[:, 1] - np.interp(estimate[:, 0], truth[:, 0], truth[:, 1])
    assert np.sqrt(np.mean(error**2)) < math.radians(1.0), 'the estimate does not follow the emulated robot'


@pytest.mark.parametrize(('sections', 'what'), [
    ({'qik_node': {'left_sign': -1}}, 'the left motor driven backwards: the wheels cancel'),
    ({**MIRRORED_FILE, 'qik_node': {'left_motor': 'M1', 'right_sign': -1}}, 'the motors swapped: both backwards'),
], ids=['flipped_left_sign', 'swapped_motors'])
def test_a_robot_file_that_miswires_the_robot_makes_it_fall(robot_graph, probe, sections, what):
    watch_loop(probe)
    robot_graph(sections)  # the loop closes: the drivers, estimator and controller all run
    wait_for_live_loop(probe)
    assert probe.trigger(interface.SERVICE_SIM_RELEASE).success
    released = twin_time(probe)

    def fallen():
        return any(abs(m.position[1]) >= math.radians(45.0) for _, m in probe.received('sim/state')
                   if stamp(m) >= released)

    wait_until(fallen, 20.0, f'a fall with {what}')
