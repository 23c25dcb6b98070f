"""Every node's start: a bad --params-file or a bad parameter ends it with one line naming the problem, exit 1.

Separate processes as a user starts them (``python -m <pkg>.<module> --ros-args ...``); marked graph because
they start node processes, though a bad params file stops them before any DDS traffic.
"""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph

NODES = ['balbot_sim.sim_node', 'balbot_estimator.kalman_node', 'balbot_controller.lqr_node',
         'balbot_driver.qik_node', 'balbot_driver.imu_node', 'balbot_driver.encoder_node',
         'balbot_analysis.recorder_node']


def start(module, *ros_args):
    return subprocess.run([sys.executable, '-m', module, '--ros-args', *ros_args], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize('module', NODES)
def test_a_missing_or_malformed_params_file_is_one_line_and_exit_1(module, tmp_path):
    malformed = tmp_path / 'robot.yaml'
    malformed.write_text('/**:\n  ros__parameters:\n    parameter_set: [unclosed\n')
    for path in (tmp_path / 'absent.yaml', malformed):
        result = start(module, '--params-file', str(path))
        assert result.returncode == 1, result.stderr
        assert 'Traceback' not in result.stderr + result.stdout
        ours = [line for line in result.stderr.splitlines() if not line.startswith('[ERROR] [')]  # rcl logs its own
        assert len(ours) == 1 and str(path) in ours[0], result.stderr


@pytest.mark.parametrize(('module', 'parameter', 'problem'), [
    ('balbot_estimator.kalman_node', 'angle_measurement_variance:=nan', 'angle_measurement_variance'),
    ('balbot_estimator.kalman_node', 'imu_up_axis:=banana', 'banana'),
    ('balbot_controller.lqr_node', 'fall_angle:=100.0', 'fall_angle'),
    ('balbot_controller.lqr_node', 'max_torque:=inf', 'max_torque'),
    ('balbot_sim.sim_node', 'rate:=-1.0', 'rate'),
    ('balbot_sim.sim_node', 'real_time_factor:=1e308', 'real_time_factor'),  # once looped for ever (issue 30)
    ('balbot_sim.sim_node', 'push_force:=1e308', 'push_force'),
])
def test_a_bad_parameter_is_one_line_and_exit_1(module, parameter, problem):
    result = start(module, '-p', parameter)
    assert result.returncode == 1, result.stderr
    assert 'Traceback' not in result.stderr + result.stdout
    lines = [line for line in result.stderr.splitlines() if 'bad parameter' in line]
    assert len(lines) == 1 and problem in lines[0], result.stderr
