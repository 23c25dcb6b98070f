"""Every node's start: a bad --params-file or a bad parameter ends it with one line naming the problem, exit 1.

A file named by a parameter or by --params-file that is over 1 MiB or not a regular file counts as bad (issue
30); what the params file says that the node does not take is one WARN each on its log, and the node runs on.

Separate processes as a user starts them (``python -m <pkg>.<module> --ros-args ...``); marked graph because
they start node processes, though a bad params file stops them before any DDS traffic.
"""

import resource
import subprocess
import sys
import time

import pytest

from balbot_node.client import wait_until
from balbot_node.share import robot_file

pytestmark = pytest.mark.graph

NODES = ['balbot_sim.sim_node', 'balbot_estimator.kalman_node', 'balbot_controller.lqr_node',
         'balbot_driver.qik_node', 'balbot_driver.imu_node', 'balbot_driver.encoder_node',
         'balbot_analysis.recorder_node']


def start(module, *ros_args, timeout=60, **options):
    return subprocess.run([sys.executable, '-m', module, '--ros-args', *ros_args], capture_output=True, text=True,
                          timeout=timeout, **options)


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


def limit_memory():
    """A child's address space capped at 3 GiB (a node's start takes under 1 GiB): unbounded reading fails fast."""
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


@pytest.mark.parametrize('module', [module for module in NODES if module != 'balbot_analysis.recorder_node'])
def test_parameter_set_dev_zero_is_one_line_and_exit_1(module):
    # It once read /dev/zero until a MemoryError traceback (issue 30); the cap keeps that from taking the machine.
    result = start(module, '-p', 'parameter_set:=/dev/zero', preexec_fn=limit_memory)
    assert result.returncode == 1, result.stderr
    assert 'Traceback' not in result.stderr + result.stdout
    lines = [line for line in result.stderr.splitlines() if 'bad parameter' in line]
    assert len(lines) == 1 and '/dev/zero' in lines[0] and '1 MiB' in lines[0], result.stderr


@pytest.mark.parametrize('module', NODES)
def test_a_params_file_over_1_mib_is_one_line_and_exit_1_before_rcl_parses_it(module, tmp_path):
    # 2 MB of parameters: rcl's parser takes 26 s of CPU on it (its time grows with the square of the count),
    # deaf to SIGINT; a node must refuse it before that, in the time a start takes.
    big = tmp_path / 'big.yaml'
    big.write_text('/**:\n  ros__parameters:\n' + ''.join(f'    p{i}: {i}\n' for i in range(120_000)))
    size = big.stat().st_size
    assert size > 2_000_000
    started = time.monotonic()
    try:
        result = start(module, '--params-file', str(big), timeout=20)
    except subprocess.TimeoutExpired:
        pytest.fail(f'{module} still ran 20 s after its start: rcl got to parse the {size}-byte file')
    assert time.monotonic() - started < 20
    assert result.returncode == 1, result.stderr
    assert 'Traceback' not in result.stderr + result.stdout
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].endswith(f': cannot start: params file {big} is {size} bytes, over the 1 MiB limit'), lines[0]


def test_a_params_file_s_unknown_section_and_parameter_and_a_shadowed_override_are_one_warn_each(nodes, tmp_path):
    robot = tmp_path / 'robot.yaml'
    robot.write_text(robot_file().read_text()
                     + '/**/sim_nod:\n  ros__parameters:\n    rate: 100.0\n'     # a misspelt node
                     + '/sim_node:\n  ros__parameters:\n    rat: 100.0\n')      # a misspelt parameter
    # The robot file's /**/sim_node section sets realtime_priority: 50, and wins over this -p (in /**).
    sim = nodes('balbot_sim.sim_node', params={'realtime_priority': 0}, params_file=robot)
    expected = [
        f"{robot}: section '/**/sim_nod' names no balbot node",
        f"{robot}: section '/sim_node': /sim_node has no parameter 'rat'",
        f"-p realtime_priority:=0 is overridden by {robot}, section '/**/sim_node' (realtime_priority: 50)",
    ]

    def warnings():
        return [line for line in sim.output().splitlines() if line.startswith('[WARN]') and '[sim_node]' in line]

    wait_until(lambda: all(any(text in line for line in warnings()) for text in expected), 30,
               lambda: f'the three warnings; the node said:\n{sim.output()}')
    assert sim.alive(), sim.output()  # a warning, not a refusal
    for text in expected:
        assert len([line for line in warnings() if text in line]) == 1, sim.output()
