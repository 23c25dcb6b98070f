"""``./balbot op``: the operator command, run as a user runs it (a separate process over DDS).

Every command is ``python -m balbot_node.operator ...`` in a subprocess with the test session's
environment (its ROS_DOMAIN_ID and localhost discovery, tests/conftest.py), so what is tested is the
real command line: one line on stdout and exit 0, or one ``op: <reason>`` line on stderr and exit 1.
"""

import os
import signal
import subprocess
import sys
import time

import pytest
from rcl_interfaces.msg import ParameterType

from balbot_model import interface
from balbot_node.operator import format_value, parse_value
from harness import wait_until

COMMAND_TIMEOUT = 60.0  # s: a hung command fails the test instead of hanging it
STARTUP_TIMEOUT = 60.0  # s for three nodes to start and report on this shared 2-core machine
LOOP_NODES = ('sim_node', 'kalman_node', 'lqr_node')


def op(*arguments, env=None):
    """Run the operator command; returns (exit status, stdout lines, stderr text, seconds taken).

    :param env: variables to set for this run, over the session's environment.
    """
    started = time.monotonic()
    result = subprocess.run([sys.executable, '-m', 'balbot_node.operator', *arguments],
                            env={**os.environ, **(env or {})}, capture_output=True, text=True, timeout=COMMAND_TIMEOUT)
    return result.returncode, result.stdout.splitlines(), result.stderr, time.monotonic() - started


def succeeds(*arguments):
    """The one line a successful command prints."""
    status, lines, stderr, _ = op(*arguments)
    assert status == 0, (arguments, lines, stderr)
    assert len(lines) == 1, (arguments, lines)
    assert 'Traceback' not in stderr, stderr
    return lines[0]


def fails(*arguments, env=None, status=1):
    """The one ``op: ...`` line a failing command prints on stderr.

    :param status: the exit status expected: 1, or 2 for a usage error.
    """
    exit_status, lines, stderr, seconds = op(*arguments, env=env)
    assert exit_status == status, (arguments, exit_status, lines, stderr)
    assert lines == [], lines
    assert 'Traceback' not in stderr, stderr
    reason = stderr.strip().splitlines()
    assert len(reason) == 1 and reason[0].startswith('op: '), stderr
    return reason[0], seconds


@pytest.mark.parametrize(('text', 'declared', 'value'), [
    ('0.5', ParameterType.PARAMETER_NOT_SET, 0.5),
    ('1', ParameterType.PARAMETER_INTEGER, 1),
    ('1', ParameterType.PARAMETER_DOUBLE, 1.0),  # ros2 param set would send an int and be refused
    ('1e-6', ParameterType.PARAMETER_DOUBLE, 1e-6),  # YAML 1.1 reads it as a string
    ('1e-6', ParameterType.PARAMETER_STRING, '1e-6'),
    ('true', ParameterType.PARAMETER_BOOL, True),
    ('[1, 2]', ParameterType.PARAMETER_INTEGER_ARRAY, [1, 2]),
    ('[1, 0.5]', ParameterType.PARAMETER_DOUBLE_ARRAY, [1.0, 0.5]),
    ('[1, 0.5]', ParameterType.PARAMETER_NOT_SET, '[1, 0.5]'),  # mixed: a string, as ros2 param set does
    ('+x', ParameterType.PARAMETER_STRING, '+x'),
    ('a: b: c', ParameterType.PARAMETER_STRING, 'a: b: c'),  # not YAML at all
])
def test_values_are_parsed_as_ros2_param_set_does_with_doubles_where_declared(text, declared, value):
    parsed = parse_value(text, declared)
    assert parsed == value and type(parsed) is type(value)


def test_values_print_as_they_would_be_typed():
    assert format_value(0.6) == '0.6'
    assert format_value(True) == 'true'
    assert format_value([1e-06, 0.001]) == '[1e-06, 0.001]'
    assert format_value(['+x', 'a b']) == '["+x", "a b"]'
    assert parse_value(format_value([0.25, 1.0]), ParameterType.PARAMETER_DOUBLE_ARRAY) == [0.25, 1.0]


def test_a_command_for_an_absent_node_fails_fast_naming_it(nodes):
    # Nothing is started: sim_node's sim/release cannot appear (this session has its own domain).
    reason, seconds = fails('release')
    assert 'sim_node' in reason and interface.SERVICE_SIM_RELEASE in reason, reason
    assert seconds < 10.0, f'took {seconds:.1f} s'


def test_an_invalid_node_name_is_a_usage_error_not_a_traceback():
    # Refused before any ROS node starts: no graph needed. It used to fail in rclpy's service-name check.
    reason, _ = fails('get', '../../x', 'fall_angle', status=2)
    assert reason.startswith("op: invalid node name '../../x': namespace must not contain characters"), reason


@pytest.mark.graph  # op starts a DDS participant (no node answers it)
@pytest.mark.parametrize('value', ['-inf', '-1e-3', '-1E+3'])  # argparse took -1 and -.5
def test_a_negative_value_is_sent_not_taken_for_an_option(value):
    # A usage error (exit 2) before; now it reaches the absent lqr_node, and fails as such.
    reason, _ = fails('set', 'lqr_node', 'fall_angle', value, '--timeout', '1')
    assert 'lqr_node/describe_parameters' in reason and 'is lqr_node running?' in reason, reason


def test_a_domain_id_fast_dds_cannot_map_is_one_line_and_stdout_stays_empty():
    # Fast DDS printed its error on stdout and exit()ed (status 1, no op line): now op refuses the domain first.
    reason, _ = fails('status', '--timeout', '1', env={'ROS_DOMAIN_ID': '233'})
    assert reason == "op: status: ROS_DOMAIN_ID must be a whole number from 0 to 232, got '233'", reason


def test_ctrl_c_is_one_line_not_a_traceback(probe):
    # rclpy's SIGINT handler shut the context down under the wait: RCLError ("context is invalid") or
    # ExternalShutdownException, and a traceback. The signal is sent once op's node is in the graph, and a
    # second on, so that it lands in the command's wait for sim/release: sent at once, it once reached the old
    # code where Python's own handler still answered, and the test passed on it (with the pause, 3 of 3 failed).
    process = subprocess.Popen([sys.executable, '-m', 'balbot_node.operator', 'release', '--timeout', '60'],
                               env=os.environ, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_until(lambda: f'op_{process.pid}' in probe.node.get_node_names() or process.poll() is not None,
                   STARTUP_TIMEOUT, f'op_{process.pid} in the graph')
        time.sleep(1.0)
        process.send_signal(signal.SIGINT)
        stdout, stderr = process.communicate(timeout=COMMAND_TIMEOUT)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert (process.returncode, stdout, stderr) == (1, '', 'op: release: interrupted\n')


def test_status_defuses_what_a_hostile_node_reports(probe):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from balbot_node.qos import DIAGNOSTICS

    escapes = '\x1b]0;title\x07\x1b[2J\x1b[31m'  # set the window title, clear the screen, red
    status = DiagnosticStatus(level=bytes([2]), name=escapes + 'n' * 100_000, message=escapes + 'one\r\ntwo',
                              hardware_id='hostile', values=[KeyValue(key='k\x1b', value='v\n' * 1000)])
    publisher = probe.node.create_publisher(DiagnosticArray, interface.TOPIC_DIAGNOSTICS, DIAGNOSTICS)
    probe.node.create_timer(0.2, lambda: publisher.publish(DiagnosticArray(status=[status])))

    status_code, lines, stderr, _ = op('status', '--timeout', '3')
    assert status_code == 0 and len(lines) == 1, (status_code, [line[:300] for line in lines], stderr[:300])
    line = lines[0]
    assert not any(character in line for character in '\x1b\x07\r'), line[:300]
    hostile = line.split(' | ')[0]  # "<name>: ERROR <message>", each cut to 200 characters
    name, message = hostile.split(': ERROR ')
    assert len(name) == 200 and name.endswith('\N{HORIZONTAL ELLIPSIS}'), name
    assert message == '\N{REPLACEMENT CHARACTER}]0;title\N{REPLACEMENT CHARACTER}\N{REPLACEMENT CHARACTER}[2J' \
                      '\N{REPLACEMENT CHARACTER}[31mone  two', message


def test_operator_drives_the_loop_nodes(nodes, probe):
    from diagnostic_msgs.msg import DiagnosticArray

    started = [nodes(f'balbot_{package}.{name}')
               for package, name in (('sim', 'sim_node'), ('estimator', 'kalman_node'), ('controller', 'lqr_node'))]
    probe.subscribe(interface.TOPIC_DIAGNOSTICS, DiagnosticArray, qos=10)

    def reported():
        return {status.hardware_id for _, message in probe.received(interface.TOPIC_DIAGNOSTICS)
                for status in message.status}

    hardware = {interface.HARDWARE_SIM, interface.HARDWARE_ESTIMATOR, interface.HARDWARE_CONTROLLER}
    wait_until(lambda: hardware <= reported() or not all(p.alive() for p in started), STARTUP_TIMEOUT,
               lambda: f'diagnostics from {sorted(reported())} of {sorted(hardware)}')
    assert all(p.alive() for p in started), [p.output() for p in started if not p.alive()]

    line = succeeds('status', '--timeout', '10')  # it ends once all are heard: the cap only matters under load
    for name in LOOP_NODES:
        assert f'{name}: ' in line, line
    assert '[held]' in line and 'loop: ' in line, line  # the twin starts held

    assert succeeds('enable') == 'lqr_node: armed'
    max_torque = succeeds('get', 'lqr_node', 'max_torque')
    assert max_torque.startswith('lqr_node max_torque = '), max_torque
    assert float(max_torque.split(' = ')[1]) > 0.0

    assert succeeds('set', 'lqr_node', 'fall_angle', '0.6') == 'lqr_node fall_angle = 0.6: set'
    assert succeeds('get', '/lqr_node', 'fall_angle') == 'lqr_node fall_angle = 0.6'
    assert succeeds('set', '/lqr_node', 'fall_angle', '1') == 'lqr_node fall_angle = 1.0: set'  # an int for a double

    reason, _ = fails('set', 'lqr_node', 'fall_angle', '3.0')
    assert 'lqr_node' in reason and 'range' in reason, reason
    reason, _ = fails('set', 'lqr_node', 'fall_angle', '-inf')  # a value (not an option), sent as a double
    assert 'lqr_node refused fall_angle = -inf' in reason and 'range' in reason, reason
    reason, _ = fails('set', 'kalman_node', 'resync_angle', '0.3')
    assert 'kalman_node' in reason and 'read-only' in reason, reason
    assert succeeds('get', 'lqr_node', 'fall_angle') == 'lqr_node fall_angle = 1.0'  # the refusal changed nothing

    assert succeeds('release') == 'sim_node: released'
