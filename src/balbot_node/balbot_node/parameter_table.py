"""The parameter tables of docs/parameters.md, generated from what the running nodes describe.

Each node is started as a user starts it (``python -m <pkg>.<module>
--ros-args --params-file <robot file>``, :class:`~balbot_node.processes.NodeProcess`)
and asked over its parameter services for the names (``list_parameters``),
the descriptors (``describe_parameters``) and the values (``get_parameters``):
the tables show what ``ros2 param describe`` shows, with the robot file's
values as defaults, so they cannot drift from the code unnoticed. rclpy's
own parameters (``use_sim_time``, ``start_type_description_service``,
``qos_overrides.*``) are the same on every node and left out.

Usage::

    python -m balbot_node.parameter_table            # print the tables
    python -m balbot_node.parameter_table --write docs/parameters.md
    python -m balbot_node.parameter_table --check docs/parameters.md   # exit 1 and a diff if they differ

``--write`` replaces the text between ``<!-- parameter-tables:begin -->`` and
``<!-- parameter-tables:end -->``. The nodes run under a namespace of their
own (the robot file's ``/**/<node>`` sections reach any namespace), so a
graph running on the same ROS domain is neither asked nor disturbed. The
drivers try their configured devices; the tool refuses to run where one of
them exists (on the robot), since a second imu_node or qik_node would reset
or command the hardware under the running one.
"""

import argparse
import contextlib
import difflib
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import yaml

from balbot_node.parameters import INT64_MAX
from balbot_node.share import robot_file

__all__ = [
    'BEGIN_MARKER',
    'END_MARKER',
    'NODES',
    'NodeParameters',
    'Parameter',
    'check',
    'collect',
    'main',
    'missing_descriptions',
    'missing_ranges',
    'present_devices',
    'render',
    'replace_tables',
]

BEGIN_MARKER = '<!-- parameter-tables:begin -->'
END_MARKER = '<!-- parameter-tables:end -->'

#: (module, node name) in the order docs/parameters.md lists them: the twin, the loop, the recorder, the drivers.
NODES = (
    ('balbot_sim.sim_node', 'sim_node'),
    ('balbot_sim.emulator_node', 'emulator_node'),
    ('balbot_estimator.kalman_node', 'kalman_node'),
    ('balbot_controller.lqr_node', 'lqr_node'),
    ('balbot_controller.mpc_node', 'mpc_node'),
    ('balbot_analysis.recorder_node', 'recorder'),
    ('balbot_driver.imu_node', 'imu_node'),
    ('balbot_driver.encoder_node', 'encoder_node'),
    ('balbot_driver.qik_node', 'qik_node'),
    ('balbot_analysis.viz_node', 'viz_node'),
)

#: Declared by rclpy itself on every node, not by balbot.
RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
RCLPY_PREFIXES = ('qos_overrides.',)

#: Where each driver finds its device, and the path it opens: (node, parameter, default, path format).
DEVICE_PARAMETERS = (
    ('imu_node', 'bus', 1, '/dev/i2c-{}'),
    ('encoder_node', 'port', '/dev/ttyACM0', '{}'),
    ('qik_node', 'port', '/dev/serial0', '{}'),
)

#: rcl_interfaces/ParameterType values → the names ``ros2 param describe`` prints.
TYPE_NAMES = {1: 'bool', 2: 'integer', 3: 'double', 4: 'string', 5: 'byte_array', 6: 'bool_array',
              7: 'integer_array', 8: 'double_array', 9: 'string_array'}
NUMERIC_TYPES = ('integer', 'double')


@dataclass(frozen=True)
class Parameter:
    """One parameter as its node describes it.

    Parameters
    ----------
    name : str
        Parameter name.
    type : str
        rclpy's type name (``'double'``, ``'string_array'``, ...).
    value : object
        Value with the robot file (Python types).
    description : str
        The descriptor's description, unit included (``'... [s]'``).
    low, high : float or int or None
        Inclusive range from the descriptor's ``FloatingPointRange`` or
        ``IntegerRange``; None without one.
    read_only : bool
        The node refuses run-time changes.
    """

    name: str
    type: str
    value: object
    description: str
    low: object
    high: object
    read_only: bool


@dataclass(frozen=True)
class NodeParameters:
    """The parameters of one node, sorted by name.

    Parameters
    ----------
    module : str
        Python module the node runs from.
    node : str
        Node name.
    parameters : tuple of Parameter
    """

    module: str
    node: str
    parameters: tuple


def collect(params_file=None, timeout=60.0):
    """Start every node of :data:`NODES` with the robot file and ask each for its parameters.

    Parameters
    ----------
    params_file : path-like, optional
        Parameter file to start the nodes with; default the robot file
        (:func:`balbot_node.share.robot_file`).
    timeout : float
        Longest wait for a node's parameter services [s].

    Returns
    -------
    list of NodeParameters
        In the order of :data:`NODES`.

    Raises
    ------
    balbot_node.errors.GraphError
        A node did not answer within ``timeout`` (its log is named).
    """
    from balbot_node.client import GraphClient
    from balbot_node.errors import GraphError
    from balbot_node.processes import NodeProcess

    params_file = Path(params_file).resolve() if params_file is not None else robot_file()
    namespace = f'/parameter_table_{os.getpid()}'
    client = GraphClient('parameter_table')
    scratch = tempfile.TemporaryDirectory(prefix='parameter_table_')
    # In a scratch directory: the recorder starts a bag in its working directory (its output
    # default '' is a dated path there), and the table must show that default, not a path of ours.
    # All at once: on two cores each rclpy start-up takes seconds, and they overlap.
    with contextlib.chdir(scratch.name):
        processes = [(module, node, NodeProcess(module, params_file=params_file, remaps={'__ns': namespace}))
                     for module, node in NODES]
    try:
        tables = []
        for module, node, process in processes:
            try:
                tables.append(NodeParameters(module, node, _ask(client, f'{namespace}/{node}', timeout)))
            except GraphError as error:
                said = process.output().strip().splitlines()[-1:]  # a bad start is one line (runtime.run_node)
                raise GraphError(f'{node}: {error}' + (f'; it said: {said[0]}' if said else '')
                                 + f'; its log: {process.log_path}') from error
        return tables
    finally:
        for _, _, process in processes:
            process.stop()
        client.close()
        scratch.cleanup()


def _ask(client, node, timeout):
    from rclpy.parameter import parameter_value_to_python

    names = sorted(name for name in client.list_parameters(node, timeout) if not _is_rclpy_own(name))
    descriptors = client.describe_parameters(node, names, timeout)
    # The type from the value, as ``ros2 param get`` shows it: a descriptor's type is whatever rclpy
    # last wrote into that object (one descriptor shared by several declarations gets the last type).
    values = client.parameter_values(node, names, timeout)
    return tuple(_parameter(name, descriptor, value.type, parameter_value_to_python(value))
                 for name, descriptor, value in zip(names, descriptors, values, strict=True))


def _is_rclpy_own(name):
    return name in RCLPY_PARAMETERS or name.startswith(RCLPY_PREFIXES)


def _parameter(name, descriptor, type_id, value):
    low = high = None
    if descriptor.floating_point_range:
        low, high = descriptor.floating_point_range[0].from_value, descriptor.floating_point_range[0].to_value
    elif descriptor.integer_range:
        low, high = descriptor.integer_range[0].from_value, descriptor.integer_range[0].to_value
    return Parameter(name, TYPE_NAMES.get(type_id, str(type_id)), value, descriptor.description, low, high,
                     descriptor.read_only)


def missing_descriptions(table):
    """Names of the parameters of ``table`` (a :class:`NodeParameters`) with an empty description."""
    return [p.name for p in table.parameters if not p.description.strip()]


def missing_ranges(table):
    """Names of the integer and double parameters of ``table`` without a range."""
    return [p.name for p in table.parameters if p.type in NUMERIC_TYPES and p.low is None]


def render(tables, params_file=None):
    """The Markdown between the markers: an intro line, then one table per node.

    Parameters
    ----------
    tables : list of NodeParameters
    params_file : path-like, optional
        Named in the intro; default the robot file.

    Returns
    -------
    str
        Ends with a newline.
    """
    source = _display_path(Path(params_file) if params_file is not None else robot_file())
    lines = [
        f'Generated from the running nodes by `python -m balbot_node.parameter_table --write docs/parameters.md` '
        f'(a test checks it): what `describe_parameters` and `get_parameters` answer, each node started with the robot '
        f'file (`{source}`), so *default* is the value the node runs with. rclpy\'s own parameters '
        f'(`use_sim_time`, `start_type_description_service`, `qos_overrides.*`) are left out. Ranges are '
        f'inclusive and enforced by rclpy, at start-up and on `ros2 param set`; a *read-only* parameter is read '
        f'at start-up only, so a run-time change is refused.',
    ]
    for table in tables:
        lines += ['', f'### {table.node} (`{table.module}`)', '',
                  '| parameter | type | default | description [unit] | range | read-only |',
                  '| --- | --- | --- | --- | --- | --- |']
        for p in table.parameters:
            cells = [f'`{p.name}`', p.type, f'`{_value_text(p.value)}`', p.description, _range_text(p),
                     'yes' if p.read_only else 'no']
            lines.append('| ' + ' | '.join(_cell(cell) for cell in cells) + ' |')
    return '\n'.join(lines) + '\n'


def _display_path(path):
    """The robot file by its place in the source tree (the same text wherever it is installed)."""
    if path.resolve() == robot_file().resolve():
        return 'src/balbot_bringup/config/balbot.yaml'
    return str(path)


def _number(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return format(value, '.6g')
    if value == INT64_MAX:
        return '2^63-1'  # an integer range's "no upper bound"
    return str(value)


def _value_text(value):
    if isinstance(value, str):
        return repr(value) if value == '' or value.strip() != value else value
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_value_text(item) for item in value) + ']'
    if isinstance(value, (bytes, bytearray)):
        return value.hex()
    return _number(value)


def _range_text(parameter):
    if parameter.low is None:
        return ''
    return f'[{_number(parameter.low)}, {_number(parameter.high)}]'


def _cell(text):
    """A Markdown table cell: no line breaks, and a literal ``|`` escaped (``|stamp - clock|``)."""
    return ' '.join(str(text).split()).replace('|', '\\|')


def replace_tables(text, generated):
    """``text`` with everything between the two markers replaced by ``generated``.

    Raises
    ------
    ValueError
        If the markers are missing, repeated or out of order.
    """
    if text.count(BEGIN_MARKER) != 1 or text.count(END_MARKER) != 1:
        raise ValueError(f'need exactly one {BEGIN_MARKER} and one {END_MARKER}')
    head, rest = text.split(BEGIN_MARKER)
    if END_MARKER not in rest:
        raise ValueError(f'{END_MARKER} comes before {BEGIN_MARKER}')
    tail = rest.split(END_MARKER)[1]
    # Blank lines around the tables: the end marker must not read as a row of the last table.
    return f'{head}{BEGIN_MARKER}\n\n{generated}\n{END_MARKER}{tail}'


def check(text, generated, name='docs/parameters.md'):
    """The unified diff from ``text`` to ``text`` with ``generated`` tables; '' when they agree."""
    expected = replace_tables(text, generated)
    return ''.join(difflib.unified_diff(text.splitlines(keepends=True), expected.splitlines(keepends=True),
                                        f'{name} (now)', f'{name} (from the nodes)'))


def present_devices(params_file):
    """The driver devices named by ``params_file`` (or the drivers' defaults) that exist on this machine.

    Parameters
    ----------
    params_file : path-like
        ROS 2 parameter file; ``/**`` and ``/**/<node>`` sections are read.

    Returns
    -------
    list of str
        Paths, e.g. ``['/dev/i2c-1']``; empty off the robot.
    """
    document = yaml.safe_load(Path(params_file).read_text()) or {}
    found = []
    for node, name, default, path_format in DEVICE_PARAMETERS:
        value = default
        for key in ('/**', f'/**/{node}', node, f'/{node}'):
            section = (document.get(key) or {}).get('ros__parameters') or {}
            value = section.get(name, value)
        path = path_format.format(value)
        if os.path.exists(path):
            found.append(path)
    return found


def main(argv=None):
    """Command line; see the module docstring. Returns the exit status."""
    parser = argparse.ArgumentParser(prog='python -m balbot_node.parameter_table', description=__doc__.split('\n')[0])
    action = parser.add_mutually_exclusive_group()
    action.add_argument('--write', metavar='FILE', help='replace the tables between the markers in FILE')
    action.add_argument('--check', metavar='FILE', help='exit 1 with a diff if the tables in FILE differ')
    parser.add_argument('--params-file', help='start the nodes with this file instead of the robot file')
    parser.add_argument('--timeout', type=float, default=60.0, help='wait for each node this long [s] (60)')
    arguments = parser.parse_args(argv)
    params_file = Path(arguments.params_file) if arguments.params_file else robot_file()
    target = Path(arguments.write or arguments.check) if (arguments.write or arguments.check) else None
    if target is not None and not target.is_file():
        print(f'parameter_table: no file {target}', file=sys.stderr)
        return 2
    # As ./balbot op does: the nodes started here stay off the network unless the environment says so.
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    try:
        devices = present_devices(params_file)
    except (OSError, yaml.YAMLError, AttributeError) as error:  # AttributeError: YAML that is no mapping
        print(f'parameter_table: cannot read {params_file}: {error}', file=sys.stderr)
        return 2
    if devices:
        print(f'parameter_table: {", ".join(devices)} exist: run it off the robot (the drivers would open them '
              'under the running ones)', file=sys.stderr)
        return 2

    import rclpy

    from balbot_node.errors import GraphError

    try:
        generated = render(collect(params_file, arguments.timeout), params_file)
    except GraphError as error:
        print(f'parameter_table: {error}', file=sys.stderr)
        return 1
    finally:
        rclpy.try_shutdown()
    if target is None:
        sys.stdout.write(generated)
        return 0
    text = target.read_text()
    try:
        diff = check(text, generated, str(target))
    except ValueError as error:
        print(f'parameter_table: {target}: {error}', file=sys.stderr)
        return 2
    if arguments.check:
        if diff:
            sys.stdout.write(diff)
            print(f'parameter_table: {target} differs from what the nodes describe; '
                  f'python -m balbot_node.parameter_table --write {target}', file=sys.stderr)
            return 1
        return 0
    if diff:
        target.write_text(replace_tables(text, generated))
    return 0


if __name__ == '__main__':
    sys.exit(main())
