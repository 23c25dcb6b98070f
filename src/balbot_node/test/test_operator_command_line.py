"""balbot_node.operator (``./balbot op``) without a graph: its command line and what it prints of other nodes.

The commands themselves, run as a user runs them, are tests/integration/test_operator.py.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from balbot_node.errors import OperatorError
from balbot_node.operator import (
    FIELD_LIMIT,
    MAX_DOMAIN_ID,
    _check_domain,
    format_value,
    is_negative_number,
    parse_arguments,
    printable,
)

ELLIPSIS = '\N{HORIZONTAL ELLIPSIS}'
REPLACEMENT = '\N{REPLACEMENT CHARACTER}'


# --- printable: another node's text on the operator's one line --------------------------------------


def test_a_terminal_escape_is_defused_and_line_breaks_become_spaces():
    assert printable('\x1b[2J\x1b[31mred\x1b[0m') == f'{REPLACEMENT}[2J{REPLACEMENT}[31mred{REPLACEMENT}[0m'
    assert printable('one\r\ntwo\tthree\u2028four') == 'one  two three four'


@pytest.mark.parametrize('character', ['\x00', '\x07', '\x7f', '\x9b', '\u202e', '\u200b', '\ud800'])
def test_every_control_or_format_character_is_replaced(character):
    # NUL, BEL, DEL, the C1 CSI (a one-byte ESC [), a right-to-left override, a zero-width space, a lone
    # surrogate (no encoding can print it).
    assert printable(f'a{character}b') == f'a{REPLACEMENT}b'


def test_ordinary_text_is_left_as_it_is():
    text = 'kalman_node: calibrating gyro, bias 0.012 rad/s (θ ≈ 0°)'
    assert printable(text) == text
    assert printable(3) == '3'


def test_a_long_field_is_cut_to_the_limit_with_an_ellipsis():
    cut = printable('x' * 100_000)
    assert len(cut) == FIELD_LIMIT == 200
    assert cut == 'x' * 199 + ELLIPSIS
    assert printable('x' * FIELD_LIMIT) == 'x' * FIELD_LIMIT  # at the limit: whole
    assert printable('\x1b' * 300, 10) == REPLACEMENT * 9 + ELLIPSIS
    assert printable('x' * 300, None) == 'x' * 300


def test_a_string_parameter_with_a_line_break_prints_quoted_on_one_line():
    assert format_value('two\nlines') == '"two\\nlines"'  # as YAML reads it back
    assert format_value('\x1b[31m') == '"\\u001b[31m"'
    assert format_value('plain text') == 'plain text'


# --- the command line -----------------------------------------------------------------------------


@pytest.mark.parametrize('token', ['-1', '-.5', '-0.5', '-1e-3', '-1E+3', '-inf', '-Infinity', '-nan', '-.inf',
                                   '-0x1f', '-1_000'])
def test_negative_numbers_are_recognised(token):
    assert is_negative_number(token)


@pytest.mark.parametrize('token', ['--timeout', '-h', '--help', '-x', '-', '--', '-inf-', '- 1', '1', 'inf',
                                   '-true', '-[1]'])
def test_options_and_words_are_not_negative_numbers(token):
    assert not is_negative_number(token)


@pytest.mark.parametrize('value', ['-inf', '-1e-3', '-.5', '-1', '-.inf', '-nan'])
def test_a_negative_value_is_a_value_not_an_option(value):
    arguments = parse_arguments(['set', 'lqr_node', 'fall_angle', value])
    assert (arguments.node, arguments.param, arguments.value) == ('lqr_node', 'fall_angle', value)
    arguments = parse_arguments(['set', 'lqr_node', 'fall_angle', value, '--timeout', '2'])  # options still follow
    assert (arguments.value, arguments.timeout) == (value, 2.0)


def test_a_negative_push_force_is_a_value():
    assert parse_arguments(['push', '-1e-3']).force == -1e-3
    assert parse_arguments(['push', '-inf']).force == float('-inf')
    assert parse_arguments(['--timeout', '3', 'push', '-2.5']).force == -2.5


def test_a_value_that_begins_with_a_dash_and_is_no_number_needs_a_double_dash(capsys):
    with pytest.raises(SystemExit) as exit_:
        parse_arguments(['set', 'lqr_node', 'frame', '-x'])
    assert exit_.value.code == 2
    assert parse_arguments(['set', 'lqr_node', 'frame', '--', '-x']).value == '-x'
    capsys.readouterr()


def test_a_negative_timeout_is_still_refused(capsys):
    with pytest.raises(SystemExit) as exit_:
        parse_arguments(['--timeout', '-inf', 'status'])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.startswith('op: --timeout must be > 0, got -inf')


@pytest.mark.parametrize(('name', 'reason'), [
    ('../../x', "namespace must not contain characters other than alphanumerics, '_', or '/'"),
    ('1node', 'node name must not start with a number'),
    ('/ns/1node', 'node name must not start with a number'),
    ('/a//b', "namespace must not contain repeated '/'"),
    ('x y', "node name must not contain characters other than alphanumerics or '_'"),
    ('', 'node name must not be empty'),
    ('/', 'node name must not be empty'),
])
def test_an_invalid_node_name_is_a_one_line_usage_error(capsys, name, reason):
    with pytest.raises(SystemExit) as exit_:
        parse_arguments(['get', name, 'fall_angle'])
    assert exit_.value.code == 2
    error = capsys.readouterr().err
    assert error == f'op: invalid node name {name!r}: {reason} (op --help for usage)\n', error


@pytest.mark.parametrize('name', ['lqr_node', '/lqr_node', 'ns/lqr_node', '/ns/sub/lqr_node', ' lqr_node '])
def test_valid_node_names_pass(name):
    assert parse_arguments(['describe', name]).node == name


# --- the environment and stdout -------------------------------------------------------------------


@pytest.mark.parametrize('domain', ['233', '300', '-1', 'abc', '1.5', '٣'])
def test_a_domain_id_the_middleware_would_take_badly_is_refused(monkeypatch, domain):
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    with pytest.raises(OperatorError, match=f'from 0 to {MAX_DOMAIN_ID}, got {domain!r}'):
        _check_domain()


@pytest.mark.parametrize('domain', ['', '0', '42', '232'])
def test_a_usable_domain_id_passes(monkeypatch, domain):
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    _check_domain()


def test_only_ops_own_line_reaches_stdout():
    # What a library writes on file descriptor 1 (Fast DDS logs on std::cout) or on sys.stdout goes to stderr.
    program = ('import os, sys\n'
               'from balbot_node.operator import _claim_stdout\n'
               'own = _claim_stdout()\n'
               'os.write(1, b"noise on fd 1\\n")\n'
               'print("noise on sys.stdout", flush=True)\n'
               'print("the line \N{HORIZONTAL ELLIPSIS}", file=own, flush=True)\n')
    result = subprocess.run([sys.executable, '-c', program], capture_output=True, timeout=60,
                            env=dict(os.environ, PYTHONIOENCODING='ascii'))  # a terminal without the ellipsis
    assert result.returncode == 0, result.stderr
    assert result.stdout == b'the line \\u2026\n'
    assert result.stderr.splitlines() == [b'noise on fd 1', b'noise on sys.stdout']


def test_op_observes_over_loopback_udp_unless_the_caller_chose_a_profile_or_a_range():
    """Over shared memory, each op status once stalled lqr_node's publish for 0.33 s (docs/reliability.md)."""
    from balbot_node.operator import observe_over_udp

    environment = {}
    observe_over_udp(environment)
    assert environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'  # what makes rmw_fastrtps apply the profile
    profile = Path(environment['FASTRTPS_DEFAULT_PROFILES_FILE'])
    assert profile.name == 'fastdds_observer.xml' and '<address>127.0.0.1</address>' in profile.read_text()
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in profile.read_text()
    for chosen in ({'FASTRTPS_DEFAULT_PROFILES_FILE': 'mine.xml'}, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}):
        environment = dict(chosen)
        observe_over_udp(environment)
        assert environment.items() >= chosen.items() and 'fastdds_observer' not in str(environment)
