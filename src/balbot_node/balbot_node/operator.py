"""op: the operator's handle on a running balbot graph (``./balbot op ...``).

ros2cli is not installable on the pip path, so this command does the few
things an operator needs of ``ros2 service call``, ``ros2 param`` and
``ros2 topic echo diagnostics``, by name rather than by service type:

    op release | reset            sim/release, sim/reset (sim_node's, or the emulated robot's)
    op push [FORCE_N]             set its push_force (if given), then sim/push
    op enable | disable           lqr_node's enable (std_srvs/SetBool true / false)
    op excite                     lqr_node's excite: an identification experiment (armed only)
    op estimator-reset            kalman_node's reset
    op status                     one line: every node's diagnostics and whether the loop is ready
    op get NODE PARAM             NODE PARAM = VALUE
    op set NODE PARAM VALUE       VALUE is YAML, as for ``ros2 param set``
    op describe NODE [PARAM ...]  one line per parameter: type, range, read-only, description

Every command prints one line on stdout and exits 0, or one line
``op: <reason>`` on stderr and exits 1 (a usage error exits 2). A service
that does not appear within ``--timeout`` seconds (default 5) is reported
with the node expected to provide it. Node names may be given with or
without the leading '/'; one that ROS would refuse (``../../x``, ``1node``)
is a usage error, found before any ROS node starts. A VALUE or FORCE_N that
is a negative number (``-1``, ``-.5``, ``-1e-3``, ``-inf``) is a value, not an
option; any other value that begins with '-' needs ``--`` before it. Ctrl-C
is ``op: <command>: interrupted``, exit 1.

The command is a node like any other: it honours ROS_DOMAIN_ID (0 to 232:
above that the RTPS ports pass 65535, and Fast DDS would print to stdout and
exit), and discovery stays on this machine
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless the environment says
otherwise. Its data come over loopback UDP, never shared memory
(:func:`observe_over_udp`): a loop writer that opens a new reader's
shared-memory port waits, inside its publish, for that reader's listener,
and lqr_node's torque once stopped for 0.33 s at an ``op status``
(docs/reliability.md, "Observers beside the loop").

stdout carries op's line and nothing else: the middleware's own
output (Fast DDS logs on stdout) is sent to stderr, so ``op get ... 2>/dev/null``
in a script reads just the line.

What other nodes say (diagnostics names and messages, service answers,
refusals, parameter descriptions) is printed through :func:`printable`:
control characters (terminal escapes, line breaks) are replaced, and a
diagnostics field or service message is cut at 200 characters, so a node
cannot break the one line or drive the operator's terminal.

``status`` listens to ``diagnostics`` for 1.5 s, and on, up to
``--timeout``, until every node seen has reported: nodes report once a
second, and a fresh participant can take 2-3 s to discover the loop's
nodes, so once one loop node has reported it also waits for a node at each
end of the loop's streams (the twin or the drivers, the estimator, the
controller). The loop's readiness is :class:`~balbot_node.readiness.LoopReadiness`
fed over the same window.

``set`` parses VALUE as ``ros2 param set`` does (``0.5``, ``[1, 2]``,
``true``; what is not a number, a bool or a list of one kind is a string),
except that a number for a parameter declared double (or double array) is
sent as a double: ``set lqr_node fall_angle 1`` and ``input_weight 1e-6``
(a string to YAML 1.1) just work.
"""

import argparse
import json
import os
import sys
import threading
import time
import unicodedata

import yaml
from rcl_interfaces.msg import ParameterType

from balbot_model import interface
from balbot_model.health import ERROR, OK, STALE, WARN
from balbot_node.errors import GraphError, OperatorError

__all__ = ['main', 'observe_over_udp', 'parse_arguments', 'parse_value', 'format_value', 'printable',
           'is_negative_number']

DEFAULT_TIMEOUT = 5.0  # s for a service to appear, and again for its answer
# RTPS maps domain d to UDP ports from 7400 + 250 d: above 232 they pass 65535, and Fast DDS then prints to
# stdout and exit()s the process from C++, before op can say why.
MAX_DOMAIN_ID = 232
# Characters of another node's text shown per field (a diagnostics name or message, a service's answer): the
# operator's one line is not a node's to fill (a 100 kB name once was).
FIELD_LIMIT = 200
# status listens at least LISTEN (nodes report once a second), then on, up to --timeout, until every
# node seen has reported and none has turned up for DISCOVERY_QUIET. Seen: a discovered publisher of
# diagnostics and, once a loop node has reported, a node at each end of the loop's streams
# (LOOP_ENDPOINTS). Discovery is what takes the time: a fresh participant on a shared 2-core machine
# was measured to find the balbot nodes one after the other, often a second apart, the last after 2-3 s.
LISTEN = 1.5  # s
DISCOVERY_QUIET = 1.0  # s
LOOP_ENDPOINTS = (  # (publisher?, topic): the loop is closed only with a node at each of these
    (True, interface.TOPIC_IMU_RAW),  # sim_node, or imu_node
    (True, interface.TOPIC_JOINT_STATES),  # sim_node, or encoder_node
    (True, interface.TOPIC_STATE),  # kalman_node
    (True, interface.TOPIC_WHEEL_TORQUE),  # lqr_node
    (False, interface.TOPIC_WHEEL_TORQUE),  # sim_node, or qik_node
)

LEVELS = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}
LOOP_ORDER = (interface.HARDWARE_SIM, interface.HARDWARE_ESTIMATOR, interface.HARDWARE_CONTROLLER,
              interface.HARDWARE_DRIVE)
TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: 'not set',
    ParameterType.PARAMETER_BOOL: 'bool',
    ParameterType.PARAMETER_INTEGER: 'integer',
    ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_BYTE_ARRAY: 'byte array',
    ParameterType.PARAMETER_BOOL_ARRAY: 'bool array',
    ParameterType.PARAMETER_INTEGER_ARRAY: 'integer array',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double array',
    ParameterType.PARAMETER_STRING_ARRAY: 'string array',
}

# The nodes that provide the services (their default names; the commands assume the root namespace).
SIM_NODE, ESTIMATOR_NODE, CONTROLLER_NODE = 'sim_node', 'kalman_node', 'lqr_node'


# --- values ---------------------------------------------------------------------------------------


def parse_value(text, declared=ParameterType.PARAMETER_NOT_SET):
    """The Python value ``ros2 param set`` would send for ``text``, numbers made doubles where declared so.

    :param declared: the parameter's declared ParameterType (NOT_SET: no conversion).
    """
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if declared == ParameterType.PARAMETER_DOUBLE:
        number = _as_float(loaded)
        if number is not None:
            return number
    elif declared == ParameterType.PARAMETER_DOUBLE_ARRAY and isinstance(loaded, list) and loaded:
        numbers = [_as_float(v) for v in loaded]
        if None not in numbers:
            return numbers
    if isinstance(loaded, bool | int | float):
        return loaded
    if isinstance(loaded, list) and loaded:
        for kind in (bool, int, float, str):
            if all(type(v) is kind for v in loaded):
                return loaded
    return text  # like ros2 param set: anything else is the string as typed


def _as_float(value):
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        return float(value)
    if isinstance(value, str):
        try:
            return float(value)  # YAML 1.1 reads 1e-6 (no dot) as a string
        except ValueError:
            return None
    return None


def format_value(value):
    """A parameter value as it would be typed to ``set``.

    A string with a control character (a line break, a terminal escape) is shown quoted and escaped, as
    YAML reads it back: printed raw it would break the one line or reach the terminal.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple):
        return '[' + ', '.join(json.dumps(v) if isinstance(v, str) else format_value(v) for v in value) + ']'
    if isinstance(value, str):
        if printable(value, None) != value:
            return json.dumps(value)
        return value if value else "''"
    return str(value)


def _number(value):
    return format_value(float(value)) if isinstance(value, float) else str(value)


# --- text from the command line and from other nodes ----------------------------------------------


def is_negative_number(token):
    """Whether a command-line token is a negative number, so a value and never an option.

    argparse takes only ``-1`` and ``-.5`` for numbers; ``-1e-3`` and ``-inf`` it reads as unknown
    options. A number here is what ``float`` reads (``-1e-3``, ``-inf``, ``-nan``) or YAML does
    (``-.inf``, ``-0x1f``), as ``set`` parses VALUE with both.

    :param token: one word of the command line.
    """
    if not token.startswith('-'):
        return False
    try:
        float(token)
        return True
    except ValueError:
        pass
    try:
        value = yaml.safe_load(token)
    except yaml.YAMLError:
        return False
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_unprintable(character):
    # Cc: C0/C1 controls (ESC, NUL, DEL, ...); Cf: format characters (bidi overrides, zero-width); Cs: a lone
    # surrogate, which no encoding can print.
    return unicodedata.category(character) in ('Cc', 'Cf', 'Cs')


def printable(text, limit=FIELD_LIMIT):
    r"""``text`` from another node, made safe for the operator's one line on a terminal.

    Whitespace that is not a space (``\n``, ``\r``, ``\t``, U+2028) becomes a space, so the line stays one
    line; any other control or format character (ESC, which starts a terminal escape sequence; a bidi
    override) becomes U+FFFD, so it shows that something was there but does nothing. Text longer than
    ``limit`` is cut to ``limit`` characters, the last an ellipsis.

    :param text: the text (anything else is made a ``str`` first).
    :param limit: the most characters returned; None: no cut.
    """
    cleaned = ''.join(' ' if character.isspace() else '\ufffd' if _is_unprintable(character) else character
                      for character in str(text))
    if limit is not None and len(cleaned) > limit:
        return cleaned[:limit - 1] + '\N{HORIZONTAL ELLIPSIS}'
    return cleaned


# --- the graph ------------------------------------------------------------------------------------


def _node(name):
    """(path for the service names, name to print) of a node given with or without its leading '/'.

    :raises OperatorError: a name ROS would refuse, with rcl's reason: the service names made of it
        would otherwise fail deep in rclpy (``../../x`` once gave a traceback).
    """
    from rclpy.exceptions import NameValidationException
    from rclpy.validate_namespace import validate_namespace
    from rclpy.validate_node_name import validate_node_name

    bare = name.strip().lstrip('/')
    try:
        validate_node_name(bare.rpartition('/')[2])  # its own rules first: the reason most often wanted
        validate_namespace('/' + bare)  # the whole path: a namespace's rules are the node name's, per token
    except NameValidationException as error:
        # Its message is three lines ("Invalid node name: <reason>:", the name, a caret under the fault).
        reason = str(error).splitlines()[0].rstrip(':').partition(': ')[2] or str(error).splitlines()[0]
        raise OperatorError(f'invalid node name {name!r}: {reason}') from None
    return '/' + bare, bare


def _domain():
    return os.environ.get('ROS_DOMAIN_ID') or '0'


def _check_domain():
    """Refuse a ROS_DOMAIN_ID that the middleware would take badly.

    Above MAX_DOMAIN_ID Fast DDS prints its error on stdout and exit()s; ``-1`` rcl takes for its default,
    domain 0, silently. Unset or empty is domain 0, as for rcl.

    :raises OperatorError: not a whole number from 0 to MAX_DOMAIN_ID.
    """
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if text and not (text.isascii() and text.isdigit() and int(text) <= MAX_DOMAIN_ID):
        raise OperatorError(f'ROS_DOMAIN_ID must be a whole number from 0 to {MAX_DOMAIN_ID}, got '
                            f'{printable(os.environ["ROS_DOMAIN_ID"])!r}')


def _reach(node, action, timeout):
    """Run ``action()``; a GraphError becomes one line naming ``node``."""
    try:
        return action()
    except GraphError as error:
        reason = str(error).replace(' (is its node running?)', '')
        raise OperatorError(f'{reason}: is {node} running? (waited {timeout:g} s, ROS_DOMAIN_ID {_domain()})') \
            from None


def _trigger(client, node, service, timeout):
    """Call a Trigger service of ``node``; with ``node`` None, of the twin: the answer then names the node that
    served it, sim_node or emulator_node (the emulated robot), found once the call has discovered it."""
    response = _reach(node or SIM_NODE, lambda: client.trigger(service, timeout), timeout)
    node = node or client.service_provider(service, timeout) or SIM_NODE
    if not response.success:
        raise OperatorError(f'{node} refused {service}: {printable(response.message)}')
    return f'{node}: {printable(response.message)}'


def _set_bool(client, node, service, value, timeout):
    response = _reach(node, lambda: client.set_bool(service, value, timeout), timeout)
    if not response.success:
        raise OperatorError(f'{node} refused {service} {format_value(value)}: {printable(response.message)}')
    return f'{node}: {printable(response.message)}'


def _describe(client, path, name, parameters, timeout):
    """Descriptors of ``parameters`` on the node; one that is not declared is an error naming it."""
    descriptors = _reach(name, lambda: client.describe_parameters(path, parameters, timeout), timeout)
    if len(descriptors) == len(parameters):
        return descriptors
    # rclpy answers nothing at all when one name is undeclared: find which.
    for parameter in parameters:
        if not _reach(name, lambda p=parameter: client.describe_parameters(path, [p], timeout), timeout):
            raise OperatorError(f'{name} has no parameter {parameter!r}')
    raise OperatorError(f'{name} described {len(descriptors)} of {len(parameters)} parameters')


def _set(client, node_name, parameter, text, timeout):
    """Set ``parameter`` from ``text`` (YAML); returns the value sent."""
    path, name = _node(node_name)
    (descriptor,) = _describe(client, path, name, [parameter], timeout)
    value = parse_value(text, descriptor.type) if isinstance(text, str) else text
    try:
        ((_, successful, reason),) = _reach(name, lambda: client.set_parameters(path, {parameter: value}, timeout),
                                           timeout)
    except TypeError as error:  # rclpy cannot make a parameter of it
        raise OperatorError(f'{name} {parameter}: cannot send {text!r}: {error}') from None
    if not successful:
        raise OperatorError(f'{name} refused {parameter} = {format_value(value)}: {printable(reason)}')
    return value


# --- the commands ---------------------------------------------------------------------------------


def cmd_release(client, arguments):
    return _trigger(client, None, interface.SERVICE_SIM_RELEASE, arguments.timeout)


def cmd_reset(client, arguments):
    return _trigger(client, None, interface.SERVICE_SIM_RESET, arguments.timeout)


def cmd_push(client, arguments):
    if arguments.force is not None:  # on the node that serves sim/push, found first
        node = client.service_provider(interface.SERVICE_SIM_PUSH, arguments.timeout)
        if node is None:
            raise OperatorError(f'no node serves {client.resolve(interface.SERVICE_SIM_PUSH)}: is {SIM_NODE} (or '
                                f'emulator_node) running? (waited {arguments.timeout:g} s, ROS_DOMAIN_ID {_domain()})')
        _set(client, node, 'push_force', float(arguments.force), arguments.timeout)
    return _trigger(client, None, interface.SERVICE_SIM_PUSH, arguments.timeout)


def cmd_enable(client, arguments):
    return _set_bool(client, CONTROLLER_NODE, interface.SERVICE_ENABLE, True, arguments.timeout)


def cmd_disable(client, arguments):
    return _set_bool(client, CONTROLLER_NODE, interface.SERVICE_ENABLE, False, arguments.timeout)


def cmd_excite(client, arguments):
    return _trigger(client, CONTROLLER_NODE, interface.SERVICE_EXCITE, arguments.timeout)


def cmd_estimator_reset(client, arguments):
    return _trigger(client, ESTIMATOR_NODE, interface.SERVICE_ESTIMATOR_RESET, arguments.timeout)


def cmd_get(client, arguments):
    path, name = _node(arguments.node)
    _describe(client, path, name, [arguments.param], arguments.timeout)
    values = _reach(name, lambda: client.get_parameters(path, [arguments.param], arguments.timeout),
                    arguments.timeout)
    return f'{name} {arguments.param} = {format_value(values[arguments.param])}'


def cmd_set(client, arguments):
    value = _set(client, arguments.node, arguments.param, arguments.value, arguments.timeout)
    return f'{_node(arguments.node)[1]} {arguments.param} = {format_value(value)}: set'


def cmd_describe(client, arguments):
    path, name = _node(arguments.node)
    parameters = list(arguments.params)
    if not parameters:
        parameters = sorted(_reach(name, lambda: client.list_parameters(path, arguments.timeout), arguments.timeout))
        if not parameters:
            return f'{name}: no parameters'
    descriptors = _describe(client, path, name, parameters, arguments.timeout)
    return '\n'.join(_description(name, parameter, d) for parameter, d in zip(parameters, descriptors, strict=True))


def _description(node, parameter, descriptor):
    parts = [TYPE_NAMES.get(descriptor.type, f'type {descriptor.type}')]
    for bounds in list(descriptor.floating_point_range) + list(descriptor.integer_range):
        step = f' step {_number(bounds.step)}' if bounds.step else ''
        parts.append(f'range [{_number(bounds.from_value)}, {_number(bounds.to_value)}]{step}')
    parts.append('read-only' if descriptor.read_only else 'read-write')
    if descriptor.additional_constraints:
        parts.append(printable(descriptor.additional_constraints, None))
    text = ', '.join(parts)
    # The node's own documentation: shown whole (some run past FIELD_LIMIT), but without control characters.
    description = f': {printable(descriptor.description, None)}' if descriptor.description else ''
    return f'{node} {printable(parameter)}: {text}{description}'


def cmd_status(client, arguments):
    from diagnostic_msgs.msg import DiagnosticArray

    from balbot_node.client import wait_until
    from balbot_node.readiness import ReadinessMonitor

    reports = {}  # node name -> (level, message, hardware id, {key: value})
    lock = threading.Lock()

    def on_diagnostics(message):
        with lock:
            for status in message.status:
                level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
                reports[status.name.split(':')[0].strip()] = (
                    level, status.message, status.hardware_id, {v.key: v.value for v in status.values})

    client.node.create_subscription(DiagnosticArray, interface.TOPIC_DIAGNOSTICS, on_diagnostics, 50)
    monitor = ReadinessMonitor(client)
    graph, own_name = client.node, client.node.get_name()

    def nodes_at(publisher, topic):
        info = (graph.get_publishers_info_by_topic if publisher else graph.get_subscriptions_info_by_topic)(
            client.resolve(topic))
        return {endpoint.node_name for endpoint in info} - {own_name}

    def survey():
        """(reported, seen but silent, loop ends not discovered) as they stand now."""
        with lock:
            reported = set(reports)
            loop_reported = any(hardware_id in LOOP_ORDER for _, _, hardware_id, _ in reports.values())
        seen = nodes_at(True, interface.TOPIC_DIAGNOSTICS)
        gaps = []
        if loop_reported:
            for publisher, topic in LOOP_ENDPOINTS:
                ends = nodes_at(publisher, topic)
                seen |= ends
                if not ends:
                    gaps.append(f'{"publisher" if publisher else "subscriber"} of {client.resolve(topic)}')
        return reported, sorted(seen - reported), gaps

    started = time.monotonic()
    known, last_new = set(), [started]  # every node seen so far; when the last one turned up

    def complete():
        now = time.monotonic()
        reported, silent, gaps = survey()
        if not reported | set(silent) <= known:
            known.update(reported, silent)
            last_new[0] = now
        return (now - started >= LISTEN and now - last_new[0] >= DISCOVERY_QUIET and bool(reported)
                and not silent and not gaps)

    window = max(arguments.timeout, LISTEN)
    try:
        wait_until(complete, window, 'diagnostics')
    except TimeoutError:
        pass  # what is still missing is reported below
    reported, silent, gaps = survey()
    monitor.close()
    with lock:
        seen = dict(reports)
    if not seen:
        also = f' (silent: {", ".join(silent)})' if silent else ''
        raise OperatorError(f'no node reported on {client.resolve(interface.TOPIC_DIAGNOSTICS)} within '
                            f'{window:g} s{also}: is the graph running on ROS_DOMAIN_ID {_domain()}?')

    def order(item):
        name, (_, _, hardware_id, _) = item
        return (LOOP_ORDER.index(hardware_id) if hardware_id in LOOP_ORDER else len(LOOP_ORDER), name)

    parts = []  # what the nodes sent goes through printable(): a node does not get to write on this terminal
    for name, (level, message, hardware_id, values) in sorted(seen.items(), key=order):
        facts = _facts(hardware_id, values)
        parts.append(f'{printable(name)}: {LEVELS.get(level, printable(level))} {printable(message)}'
                     + (f' [{", ".join(facts)}]' if facts else ''))
    parts += [f'{printable(name)}: STALE no diagnostics within {window:g} s' for name in silent]
    readiness = monitor.readiness
    readiness.wheels = _wheels_node({hardware_id for _, _, hardware_id, _ in seen.values()})
    missing = readiness.missing()
    loop = 'loop: ready' if missing is None else f'loop: not ready: {missing}'
    parts.append(loop + (f' (not discovered: {", ".join(gaps)})' if gaps else ''))
    return ' | '.join(parts)


def _wheels_node(hardware_ids):
    """The hardware id whose node applies the torques among those reporting: qik_node on the robot's graph
    (the emulated robot's emulator_node reports as the twin too), else sim_node, else None."""
    for hardware_id in (interface.HARDWARE_DRIVE, interface.HARDWARE_SIM):
        if hardware_id in hardware_ids:
            return hardware_id
    return None


def _facts(hardware_id, values):
    def flag(key, true, false=None):
        if key not in values:
            return []
        text = true if values[key] == 'True' else false
        return [text] if text else []

    if hardware_id == interface.HARDWARE_SIM:
        return flag(interface.KEY_HELD, 'held', 'released') + flag(interface.KEY_FALLEN, 'fallen')
    if hardware_id == interface.HARDWARE_ESTIMATOR:
        return flag(interface.KEY_CALIBRATING, 'calibrating', 'calibrated')
    if hardware_id == interface.HARDWARE_CONTROLLER:
        return flag(interface.KEY_ARMED, 'armed', 'disarmed') + flag(interface.KEY_FALLEN, 'fallen')
    return []


COMMANDS = {
    'release': (cmd_release, f"let go of the held twin ({SIM_NODE}'s {interface.SERVICE_SIM_RELEASE})"),
    'reset': (cmd_reset, f"put the twin back at its initial state, held ({interface.SERVICE_SIM_RESET})"),
    'push': (cmd_push, f'push the twin ({interface.SERVICE_SIM_PUSH}), with FORCE_N as push_force if given'),
    'enable': (cmd_enable, f"arm {CONTROLLER_NODE} (and clear a fall latch)"),
    'disable': (cmd_disable, f'disarm {CONTROLLER_NODE}: zero torque'),
    'excite': (cmd_excite, f"start {CONTROLLER_NODE}'s identification experiment (armed only; excitation_*)"),
    'estimator-reset': (cmd_estimator_reset, f"restart {ESTIMATOR_NODE}'s filter (and its gyro calibration)"),
    'status': (cmd_status, 'one line: every node on diagnostics, and whether the loop is ready'),
    'get': (cmd_get, 'print NODE PARAM = VALUE'),
    'set': (cmd_set, 'set a parameter; VALUE is YAML as for ros2 param set'),
    'describe': (cmd_describe, "a node's parameters: type, range, read-only, description"),
}


# --- the command line -----------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """argparse with op's one-line usage errors, and every negative number a value."""

    def error(self, message):
        self.exit(2, f'op: {message} (op --help for usage)\n')

    def _parse_optional(self, arg_string):
        # argparse's own test for a negative number (its _negative_number_matcher) takes -1 and -.5 but not
        # -1e-3 or -inf, which it reads as unknown options ("set lqr_node fall_angle -inf" was a usage
        # error). None is argparse's own answer for "-1": a positional (the unit tests hold it to that).
        if is_negative_number(arg_string):
            return None
        return super()._parse_optional(arg_string)


def parse_arguments(argv):
    parser = _Parser(prog='op', description="the operator's handle on a running balbot graph",
                     epilog='Each command prints one line; failures print "op: <reason>" on stderr and exit 1 '
                            '(usage errors, such as a node name ROS would refuse, exit 2).')
    timeout = {'type': float, 'metavar': 'S', 'help': 'wait this long for a service to appear (default 5)'}
    parser.add_argument('--timeout', default=DEFAULT_TIMEOUT, **timeout)
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND', parser_class=_Parser)
    sub = {}
    for command, (_, help_text) in COMMANDS.items():
        sub[command] = commands.add_parser(command, help=help_text, description=help_text)
        sub[command].add_argument('--timeout', default=argparse.SUPPRESS, **timeout)  # also after the command
    sub['push'].add_argument('force', nargs='?', type=float, metavar='FORCE_N', help='push_force to set first [N]')
    for command in ('get', 'set', 'describe'):
        sub[command].add_argument('node', metavar='NODE', help='node name, with or without the leading /')
    sub['get'].add_argument('param', metavar='PARAM')
    sub['set'].add_argument('param', metavar='PARAM')
    sub['set'].add_argument('value', metavar='VALUE', help='YAML: 0.5, [1, 2], true, a string')
    sub['describe'].add_argument('params', nargs='*', metavar='PARAM', help='default: every parameter')
    arguments = parser.parse_args(argv)
    if not arguments.timeout > 0.0:
        parser.error(f'--timeout must be > 0, got {arguments.timeout:g}')
    if getattr(arguments, 'node', None) is not None:
        try:  # here, so that a name ROS would refuse is a usage error before any ROS node starts
            _node(arguments.node)
        except OperatorError as error:
            parser.error(str(error))
    return arguments


def _claim_stdout():
    """A stream on the process's stdout for op's own line; file descriptor 1 then goes to stderr.

    Fast DDS logs on std::cout (from a thread of its own, and at exit), and so would any other library
    that prints: only a line written to the returned stream reaches stdout, so a script that reads
    ``op get ... 2>/dev/null`` gets the line and nothing else, and the noise stays visible on stderr.
    This lasts for the rest of the process: main() is a program's entry point, not a library call.
    """
    sys.stdout.flush()
    try:
        own_line = os.dup(1)
    except OSError:  # no stdout at all: nothing to keep clean
        return sys.stdout
    try:
        os.dup2(2, 1)
    except OSError:  # no stderr to send the noise to: leave stdout as it was
        os.close(own_line)
        return sys.stdout
    # backslashreplace: a character the terminal's encoding lacks must not turn the line into a traceback.
    return open(own_line, 'w', encoding=sys.stdout.encoding or 'utf-8', errors='backslashreplace')


def observe_over_udp(environment):
    """Set ``environment`` up for an observer of the loop: discovery on this machine, data over loopback UDP.

    Discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set). Under
    LOCALHOST, and without a Fast DDS profile of the caller's, op takes balbot_bringup's
    ``config/fastdds_observer.xml`` (UDP on 127.0.0.1 alone) with the range SUBNET that makes rmw_fastrtps
    apply a profile's transports: the whitelist keeps the traffic on the machine. A caller's own profile or
    range is left alone.
    """
    from balbot_node.share import bringup_file

    environment.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    local = environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    if local and 'FASTRTPS_DEFAULT_PROFILES_FILE' not in environment:
        environment['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(bringup_file('config', 'fastdds_observer.xml'))
        environment['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'


def main(argv=None):
    """Run one operator command; returns the exit status (0, or 1 after printing the reason).

    A usage error exits 2 from within (argparse). From then on file descriptor 1 is stderr (see
    :func:`_claim_stdout`) for the rest of the process.
    """
    arguments = parse_arguments(sys.argv[1:] if argv is None else argv)
    observe_over_udp(os.environ)
    command, _ = COMMANDS[arguments.command]
    stdout = _claim_stdout()
    client = None
    try:
        _check_domain()
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from balbot_node.client import GraphClient

        try:
            # Without rclpy's signal handlers Ctrl-C is a KeyboardInterrupt, answered below; with them it shut
            # the context down under a wait, which then raised RCLError ("context is invalid"): a traceback.
            # SIGTERM keeps its default, and ends the process.
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
            client = GraphClient('op')
        except Exception as error:  # rclpy's C layer raises RCLError (e.g. a bad ROS_DOMAIN_ID)
            raise OperatorError(f'cannot start a ROS node: {" ".join(str(error).split())}') from None
        line = command(client, arguments)
    except OperatorError as error:
        print(f'op: {arguments.command}: {error}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'op: {arguments.command}: interrupted', file=sys.stderr)
        return 1
    finally:
        if client is not None:
            client.close()
        if 'rclpy' in sys.modules:  # imported by GraphClient, possibly initialised
            sys.modules['rclpy'].try_shutdown()
    print(line, file=stdout, flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
