"""balbot's launch files as ros2 launch reads them, and the pip path's reader of them (no process started).

The documented format the files are checked against is written out below (:data:`DOCUMENTED`), from:

- "ROS 2 Launch XML Format v0.1.0", design.ros2.org/articles/roslaunch_xml.html (its schema,
  ``articles/specs/launch.0.1.1.xsd`` in ros2/design): the tags, their attributes, which are required,
  ``param``'s name-or-from rule, ``output``'s values. launch_yaml's README names this article as the
  reference for its tags and substitutions;
- the YAML spelling: launch_yaml's README ("YAML front-end mapping rules": a tag is a one-key mapping,
  attributes are its keys, children such as ``param`` and ``remap`` are lists of mappings) and the Jazzy
  how-to "Using XML, YAML, and Python for ROS 2 Launch Files" (docs.ros.org/en/jazzy/How-To-Guides/
  Launch-file-different-formats.html), whose YAML example uses ``pkg``, ``exec``, ``namespace``,
  ``param``/``name``/``value``, ``remap``/``from``/``to``, ``$(var)`` and ``$(find-pkg-share)``.

Where the 0.1.0 schema and Jazzy differ, Jazzy's spelling is taken, as Jazzy's parsers read it (launch_ros
``Node.parse``: ``pkg``, ``exec``, ``namespace``; launch ``SetLaunchConfiguration.parse``: ``let`` has
``name``, where the schema says ``package``, ``executable``, ``ns`` and ``var``).
"""

import math
import os
from pathlib import Path

import pytest
import yaml

from balbot_bringup import launch_file
from balbot_bringup.launch_file import LaunchFileError, load, parse_cli_arguments
from balbot_bringup.launch_runner import Launch, executable

SOURCE = Path(__file__).resolve().parents[1]
TWIN = SOURCE / 'launch' / 'twin.launch.yaml'
ROBOT = SOURCE / 'launch' / 'robot.launch.yaml'
SHARE = '/opt/share'  # what the fake $(find-pkg-share) gives: /opt/share/<package>

# --- the documented format (see the module docstring) ------------------------------------------------
CONDITIONS = {'if', 'unless'}
DOCUMENTED = {  # tag -> (required attributes, optional attributes)
    'arg': ({'name'}, {'value', 'default', 'description'}),
    'let': ({'name', 'value'}, set()),
    'include': ({'file'}, {'arg'} | CONDITIONS),
    'group': (set(), {'scoped'} | CONDITIONS),
    'set_env': ({'name', 'value'}, CONDITIONS),
    'unset_env': ({'name'}, CONDITIONS),
    'executable': ({'cmd'}, {'cwd', 'name', 'args', 'shell', 'launch-prefix', 'output', 'env'} | CONDITIONS),
    'node': ({'pkg', 'exec'}, {'name', 'args', 'namespace', 'launch-prefix', 'output', 'env', 'param', 'remap'}
             | CONDITIONS),
}
DOCUMENTED_CHILDREN = {  # a node's list-valued attributes -> (required keys, optional keys)
    'param': (set(), {'name', 'value', 'sep', 'from', 'param'}),
    'remap': ({'from', 'to'}, set()),
    'env': ({'name', 'value'}, set()),
}
DOCUMENTED_OUTPUT = {'log', 'screen'}
# The design article's built-in substitutions with ROS 2's names ($(arg) became $(var)), and launch_ros's
# $(find-pkg-share)/$(find-pkg-prefix), which the Jazzy how-to uses.
DOCUMENTED_SUBSTITUTIONS = {'var', 'env', 'find-exec', 'find-pkg-share', 'find-pkg-prefix', 'dirname', 'anon'}


def documented_problems(tree):
    """Every way ``tree`` (a parsed .launch.yaml) departs from the documented format; [] when it follows it."""
    problems = []

    def keys(where, mapping, required, optional):
        problems.extend(f'{where}: undocumented {k}' for k in sorted(set(mapping) - required - optional))
        problems.extend(f'{where}: missing {k}' for k in sorted(required - set(mapping)))

    def substitutions(where, value):
        if isinstance(value, str):
            for kind in (part.split(')')[0].split()[:1] for part in value.split('$(')[1:]):
                if kind and kind[0] not in DOCUMENTED_SUBSTITUTIONS:
                    problems.append(f'{where}: undocumented substitution {kind[0]}')

    if not isinstance(tree, dict) or list(tree) != ['launch'] or not isinstance(tree['launch'], list):
        return ['the root is not one launch list']
    for index, entity in enumerate(tree['launch'], start=1):
        if not isinstance(entity, dict) or len(entity) != 1:
            problems.append(f'entity {index}: not a one-key mapping')
            continue
        (tag, attributes), = entity.items()
        if tag not in DOCUMENTED:
            problems.append(f'entity {index}: undocumented tag {tag}')
            continue
        keys(f'{tag} {index}', attributes, *DOCUMENTED[tag])
        if CONDITIONS <= set(attributes):
            problems.append(f'{tag} {index}: if and unless together')
        if attributes.get('output', 'log') not in DOCUMENTED_OUTPUT:
            problems.append(f'{tag} {index}: output {attributes["output"]!r}')
        for key, value in attributes.items():
            if key in DOCUMENTED_CHILDREN:
                for number, child in enumerate(value if isinstance(value, list) else [value], start=1):
                    where = f'{tag} {index}: {key} {number}'
                    if not isinstance(child, dict):
                        problems.append(f'{where}: not a mapping')
                        continue
                    keys(where, child, *DOCUMENTED_CHILDREN[key])
                    if key == 'param' and ('name' in child) == ('from' in child):
                        problems.append(f'{where}: needs name or from, not both or neither')
                    for child_value in child.values():
                        substitutions(where, child_value)
            else:
                substitutions(f'{tag} {index}: {key}', value)
    return problems


def fake_share(package):
    return f'{SHARE}/{package}'


def write(tmp_path, text, name='test.launch.yaml'):
    path = tmp_path / name
    path.write_text(text)
    return path


def by_label(description):
    return {node.label: node for node in description.nodes}


def params(node):
    return dict(node.parameters)


# --- the files against the documented format -------------------------------------------------------------

@pytest.mark.parametrize('path', [TWIN, ROBOT], ids=lambda p: p.name)
def test_each_file_follows_the_documented_launch_yaml_format(path):
    assert documented_problems(yaml.safe_load(path.read_text())) == []


@pytest.mark.parametrize(('change', 'problem'), [
    (lambda e: e['node'].update(package=e['node'].pop('pkg')), 'undocumented package'),
    (lambda e: e['node'].update(ns='x'), 'undocumented ns'),
    (lambda e: e['node']['param'].append({'name': 'a', 'from': 'f.yaml'}), 'needs name or from'),
    (lambda e: e['node'].update(remap=[{'from': 'a'}]), 'missing to'),
    (lambda e: e['node'].update(output='terminal'), "output 'terminal'"),
    (lambda e: e['node'].update(namespace='$(ns x)'), 'undocumented substitution ns'),
])
def test_the_format_check_catches_what_ros2_launch_would_not_read(change, problem):
    tree = yaml.safe_load(TWIN.read_text())
    change(next(e for e in tree['launch'] if 'node' in e))
    assert any(problem in p for p in documented_problems(tree)), documented_problems(tree)


def test_the_runner_takes_nothing_the_format_does_not_document():
    for tag, (required, optional) in launch_file.TAGS.items():
        documented_required, documented_optional = DOCUMENTED[tag]
        assert required | optional <= documented_required | documented_optional, tag
        assert documented_required <= required, tag  # it also insists on what the format requires
    assert set(launch_file.SUBSTITUTIONS) <= DOCUMENTED_SUBSTITUTIONS
    assert launch_file.REMAP_KEYS == DOCUMENTED_CHILDREN['remap'][0]


# --- substitution, arguments and conditions -----------------------------------------------------------

def test_the_twin_file_by_default_starts_estimator_controller_and_twin_with_the_robot_file():
    description = load(TWIN, share=fake_share)
    assert [n.label for n in description.nodes] == ['kalman_node', 'lqr_node', 'sim_node']
    assert [(n.package, n.executable) for n in description.nodes] == [
        ('balbot_estimator', 'kalman_node'), ('balbot_controller', 'lqr_node'), ('balbot_sim', 'sim_node')]
    for node in description.nodes:
        assert node.parameter_files == (f'{SHARE}/balbot_bringup/config/balbot.yaml',)
        assert node.namespace == '/'  # '' made absolute, as launch_ros does
        assert node.remaps == ()
    nodes = by_label(description)
    assert params(nodes['kalman_node']) == {}
    assert params(nodes['lqr_node']) == {'autostart': True}
    twin = params(nodes['sim_node'])
    assert twin == {'initial_state': [0.0, math.radians(5.0), 0.0, 0.0], 'push_force': 0.15, 'push_duration': 0.1,
                    'controller_node': 'lqr_node'}
    assert all(type(v) is float for v in twin['initial_state'])  # a YAML list of floats, not strings


@pytest.mark.parametrize('file, wheels', [(TWIN, 'sim_node'), (ROBOT, 'qik_node')])
def test_controller_mpc_starts_mpc_node_and_the_wheel_node_takes_its_commands_only(file, wheels):
    description = load(file, {'controller': 'mpc'}, share=fake_share)
    nodes = by_label(description)
    assert 'lqr_node' not in nodes
    assert (nodes['mpc_node'].package, nodes['mpc_node'].executable) == ('balbot_controller', 'mpc_node')
    assert params(nodes[wheels])['controller_node'] == 'mpc_node'  # the single-writer guard follows the choice


def test_arguments_reach_every_node_they_name():
    description = load(TWIN, {'record': 'true', 'output': 'out/run1', 'viz': 'True', 'namespace': 'robot1',
                              'params_file': '/tmp/mine.yaml', 'initial_tilt': '0.1', 'viz_port': '9000',
                              'push_force': '3'}, share=fake_share)
    assert [n.label for n in description.nodes] == ['recorder', 'kalman_node', 'lqr_node', 'sim_node', 'viz_node']
    for node in description.nodes:
        assert node.namespace == '/robot1'
        assert node.parameter_files == ('/tmp/mine.yaml',)
    nodes = by_label(description)
    assert (nodes['recorder'].package, nodes['recorder'].executable) == ('balbot_analysis', 'recorder_node')
    assert params(nodes['recorder']) == {'output': 'out/run1'}
    assert params(nodes['viz_node']) == {'port': 9000, 'host': '127.0.0.1'}
    assert params(nodes['sim_node'])['initial_state'] == [0.0, 0.1, 0.0, 0.0]
    assert params(nodes['sim_node'])['push_force'] == 3 and type(params(nodes['sim_node'])['push_force']) is int
    assert description.configurations['record'] == 'true'


def test_the_default_output_is_the_empty_string_the_recorder_names_itself():
    recorder = load(TWIN, {'record': 'true'}, share=fake_share).nodes[0]
    assert recorder.label == 'recorder' and params(recorder) == {'output': ''}


def test_the_robot_file_starts_drivers_estimator_controller_and_robot_state_publisher():
    description = load(ROBOT, share=fake_share)
    assert [(n.package, n.executable, n.label) for n in description.nodes] == [
        ('balbot_driver', 'imu_node', 'imu_node'), ('balbot_driver', 'encoder_node', 'encoder_node'),
        ('balbot_driver', 'qik_node', 'qik_node'), ('balbot_estimator', 'kalman_node', 'kalman_node'),
        ('balbot_controller', 'lqr_node', 'lqr_node'),
        ('joint_state_publisher', 'joint_state_publisher', 'joint_state_publisher'),
        ('robot_state_publisher', 'robot_state_publisher', 'robot_state_publisher')]
    nodes = by_label(description)
    for label in ('imu_node', 'encoder_node', 'qik_node', 'kalman_node', 'lqr_node'):
        assert nodes[label].parameter_files == (f'{SHARE}/balbot_bringup/config/balbot.yaml',)
        # On the robot lqr_node starts disarmed: no autostart. qik_node takes its commands only.
        assert params(nodes[label]) == ({'controller_node': 'lqr_node'} if label == 'qik_node' else {})
    assert nodes['robot_state_publisher'].parameter_files == (
        f'{SHARE}/balbot_bringup/config/robot_description.yaml',)
    # The pitch joint's angle is in state, the wheels' in joint_states: merged for the TF, never fed back.
    assert params(nodes['joint_state_publisher']) == {'source_list': ['wheel_joint_states', 'state']}
    assert dict(nodes['joint_state_publisher'].remaps) == {'wheel_joint_states': 'joint_states',
                                                           'joint_states': 'robot_joint_states'}
    assert dict(nodes['robot_state_publisher'].remaps) == {'joint_states': 'robot_joint_states'}
    optional = load(ROBOT, {'record': '1', 'viz': '1'}, share=fake_share)
    assert [n.label for n in optional.nodes][0] == 'recorder' and optional.nodes[-1].label == 'viz_node'
    assert params(optional.nodes[-1]) == {'port': 8765, 'host': '0.0.0.0'}


def test_the_default_params_file_is_the_installed_robot_file():
    from balbot_node.share import robot_file

    for path in (TWIN, ROBOT):
        assert {n.parameter_files[0] for n in load(path).nodes if not n.package.endswith('state_publisher')} == {
            str(robot_file())}


@pytest.mark.parametrize(('value', 'started'), [
    ('true', True), ('1', True), (' TRUE ', True), ('false', False), ('0', False), ('False', False)])
def test_if_and_unless_take_what_launch_takes(tmp_path, value, started):
    path = write(tmp_path, f"""launch:
- arg: {{name: x, default: '{value}'}}
- node: {{pkg: p, exec: yes_node, if: $(var x)}}
- node: {{pkg: p, exec: no_node, unless: $(var x)}}
""")
    assert [n.label for n in load(path, share=fake_share).nodes] == (['yes_node'] if started else ['no_node'])


def test_command_line_values_come_first_and_let_sets_a_configuration(tmp_path):
    path = write(tmp_path, """launch:
- arg: {name: given}
- arg: {name: kept, default: from_file}
- let: {name: joined, value: '$(var given)-$(var kept)-$(find-pkg-share q)'}
- node:
    pkg: p
    exec: e
    name: $(var kept)
    param: [{name: label, value: $(var joined)}]
""")
    description = load(path, {'given': 'cli'}, share=fake_share)
    assert description.configurations == {'given': 'cli', 'kept': 'from_file', 'joined': f'cli-from_file-{SHARE}/q'}
    assert description.nodes[0].name == 'from_file'
    assert params(description.nodes[0]) == {'label': f'cli-from_file-{SHARE}/q'}
    assert load(path, {'given': 'a', 'kept': 'b'}, share=fake_share).nodes[0].name == 'b'


def test_a_node_whose_condition_is_false_is_not_substituted(tmp_path):
    path = write(tmp_path, """launch:
- node: {pkg: p, exec: e, if: 'false', name: $(var nowhere)}
- node: {pkg: p, exec: f}
""")
    assert [n.label for n in load(path, share=fake_share).nodes] == ['f']


def test_parameter_values_are_evaluated_as_launch_ros_does(tmp_path):
    path = write(tmp_path, """launch:
- node:
    pkg: p
    exec: e
    param:
    - {name: yaml_int, value: 5}
    - {name: text_float, value: '0.5'}
    - {name: text_bool, value: 'true'}
    - {name: quoted, value: "'true'"}
    - {name: widened, value: [1, 2.5]}
    - {name: ints, value: [1, 2]}
    - {name: words, value: [a, b]}
    - {name: from_text, value: '[1.0, 2.0]'}
""")
    values = params(load(path, share=fake_share).nodes[0])
    assert values == {'yaml_int': 5, 'text_float': 0.5, 'text_bool': True, 'quoted': 'true', 'widened': [1.0, 2.5],
                      'ints': [1, 2], 'words': ['a', 'b'], 'from_text': [1.0, 2.0]}
    assert type(values['quoted']) is str and type(values['widened'][0]) is float


def test_cli_arguments_are_name_colon_equals_value():
    assert parse_cli_arguments(['record:=true', 'output:=a:=b', 'namespace:=']) == {
        'record': 'true', 'output': 'a:=b', 'namespace': ''}
    for bad in ('record=true', ':=x', 'record'):
        with pytest.raises(LaunchFileError, match=f"argument '{bad}' is not name:=value"):
            parse_cli_arguments([bad])


def test_an_argument_the_file_does_not_declare_is_refused():
    with pytest.raises(LaunchFileError) as error:
        load(TWIN, {'recrod': 'true'}, share=fake_share)
    assert 'twin.launch.yaml: no argument recrod' in str(error.value) and 'record' in str(error.value)


# --- refusals: one line naming the file and the thing ----------------------------------------------------

NODE = "- node: {pkg: p, exec: e, %s}\n"


@pytest.mark.parametrize(('body', 'arguments', 'expected'), [
    ('- group: []\n', {}, 'group 1: unsupported tag group'),
    ('- include: {file: other.launch.yaml}\n', {}, 'unsupported tag include'),
    (NODE % 'output: screen', {}, 'node 1: unsupported attribute of node output'),
    (NODE % "respawn: 'true'", {}, 'unsupported attribute of node respawn'),
    ('- node: {pkg: p}\n', {}, 'node 1: missing attribute of node exec'),
    ('- arg: {name: x, value: y}\n', {}, 'unsupported attribute of arg value'),
    (NODE % 'namespace: $(env HOME)', {}, 'namespace: unsupported substitution $(env HOME)'),
    (NODE % 'name: $(find-pkg-prefix p)', {}, 'unsupported substitution $(find-pkg-prefix p)'),
    (NODE % 'name: $(anon e)', {}, 'unsupported substitution $(anon e)'),
    (NODE % "name: '$(var $(var a))'", {}, 'nested substitutions are not supported'),
    (NODE % "name: '$(var a'", {}, 'unterminated substitution'),
    (NODE % "name: '$(var)'", {}, '$(var) takes exactly one argument'),
    (NODE % 'name: $(var nowhere)', {}, 'node 1: name: $(var nowhere): no argument or let nowhere'),
    ("- arg: {name: x, default: 'on'}\n" + NODE % 'if: $(var x)', {}, "if: '$(var x)' is 'on', expected true"),
    (NODE % "if: 'true', unless: 'false'", {}, 'if and unless together'),
    (NODE % 'param: [{name: a, from: f.yaml}]', {}, 'param 1: name and from together'),
    (NODE % 'param: [{name: g, param: [{name: a, value: 1}]}]', {}, 'nested param is not supported'),
    (NODE % 'param: [{name: a, value: 1, sep: ","}]', {}, 'unsupported key of param sep'),
    (NODE % "param: [{name: a, value: [0.0, '$(var x)']}]", {}, 'a substitution inside a list is not substituted'),
    ("- arg: {name: x, default: ''}\n" + NODE % 'param: [{name: a, value: $(var x)}]', {},
     "param 1 (a): '' gives NoneType"),
    (NODE % "param: [{name: a, value: '[1, 2.0]'}]", {}, 'is not a non-empty list of one type'),
    (NODE % 'param: [{name: a, value: {b: 1}}]', {}, 'value must be a scalar or a list'),
    (NODE % 'remap: [{from: a}]', {}, 'remap 1: missing key of remap to'),
    (NODE % 'name: 1st', {}, "invalid node name '1st'"),
    (NODE % "namespace: 'a//b'", {}, "invalid namespace '/a//b'"),
    ('- arg: {name: x, default: 5}\n', {}, 'default must be a string (quote it), got 5'),
    ('- arg: {name: x}\n', {}, 'required argument x not given (x:=VALUE)'),
    ('- let: {name: $(var x), value: y}\n', {}, 'name must be a plain name'),
    ('- node\n', {}, 'entity 1 must be a mapping with one key'),
])
def test_a_refusal_is_one_line_naming_the_file_and_the_thing(tmp_path, body, arguments, expected):
    path = write(tmp_path, 'launch:\n' + body, 'refused.launch.yaml')
    with pytest.raises(LaunchFileError) as error:
        load(path, arguments, share=fake_share)
    message = str(error.value)
    assert '\n' not in message
    assert message.startswith('refused.launch.yaml: '), message
    assert expected in message, message


@pytest.mark.parametrize(('text', 'expected'), [
    ('nodes: []\n', 'the root must be the one key launch'),
    ('launch: {node: {}}\n', 'launch must be a list of entities'),
    ('launch: [\n', 'not YAML'),
])
def test_a_file_that_is_not_a_launch_list_is_refused(tmp_path, text, expected):
    with pytest.raises(LaunchFileError, match=expected):
        load(write(tmp_path, text), share=fake_share)


def test_a_missing_package_names_it(tmp_path):
    path = write(tmp_path, 'launch:\n' + NODE % 'name: $(find-pkg-share no_such_package)', 'refused.launch.yaml')
    expected = r'^refused.launch.yaml: node 1: name: package no_such_package is not in the ament index'
    with pytest.raises(LaunchFileError, match=expected):
        load(path)


# --- command lines ------------------------------------------------------------------------------------

@pytest.fixture
def prefix(tmp_path):
    """A fake install: every executable a launch file could name exists under <tmp>/<package>/lib/<package>."""
    def find(package):
        folder = tmp_path / package / 'lib' / package
        folder.mkdir(parents=True, exist_ok=True)
        for name in ('recorder_node', 'kalman_node', 'lqr_node', 'sim_node', 'viz_node', 'imu_node', 'encoder_node',
                     'qik_node', 'e'):
            script = folder / name
            script.write_text('#!/bin/sh\n')
            script.chmod(0o755)
        return str(tmp_path / package)
    return find


def inline_document(argv):
    """The launch_ros-style parameter file a command line passes last, read back."""
    return yaml.safe_load(Path(argv[argv.index('--params-file', argv.index('--params-file') + 1) + 1]).read_text())


def test_each_command_line_carries_the_files_params_file_name_namespace_and_its_inline_parameters(prefix, tmp_path):
    description = load(TWIN, {'record': 'true', 'output': 'out/run1', 'viz': 'true', 'namespace': 'robot1',
                              'params_file': '/tmp/mine.yaml', 'initial_tilt': '0.1'}, share=fake_share)
    launch = Launch(description, log_dir=tmp_path / 'logs', prefix=prefix)
    lines = {node.label: argv for node, argv in zip(launch.description.nodes, launch.commands, strict=True)}

    def expected(package, executable_name, name, inline):
        argv = lines[name]
        head = [f'{tmp_path}/{package}/lib/{package}/{executable_name}', '--ros-args', '-r', f'__node:={name}',
                '-r', '__ns:=/robot1', '--params-file', '/tmp/mine.yaml']
        assert argv[:len(head)] == head
        if inline is None:
            assert argv == head
            return
        # launch_ros's file of the inline parameters, keyed by the node's full name, last of the files
        assert argv[len(head):len(head) + 1] == ['--params-file'] and len(argv) == len(head) + 2
        assert inline_document(argv) == {f'/robot1/{name}': {'ros__parameters': inline}}

    assert set(lines) == {'recorder', 'kalman_node', 'lqr_node', 'sim_node', 'viz_node'}
    expected('balbot_analysis', 'recorder_node', 'recorder', {'output': 'out/run1'})
    expected('balbot_estimator', 'kalman_node', 'kalman_node', None)
    expected('balbot_controller', 'lqr_node', 'lqr_node', {'autostart': True})
    expected('balbot_sim', 'sim_node', 'sim_node', {'initial_state': [0.0, 0.1, 0.0, 0.0], 'push_force': 0.15,
                                                      'push_duration': 0.1, 'controller_node': 'lqr_node'})
    expected('balbot_analysis', 'viz_node', 'viz_node', {'port': 8765, 'host': '127.0.0.1'})


def test_inline_parameters_follow_every_params_file_and_remaps_come_last(prefix, tmp_path):
    path = write(tmp_path, """launch:
- node:
    pkg: p
    exec: e
    param:
    - {name: word, value: "'5'"}
    - from: first.yaml
    - {name: rate, value: 1e-06}
    - from: second.yaml
    remap:
    - {from: state, to: estimate}
    - {from: imu/data, to: /imu/filtered}
""")
    launch = Launch(load(path, share=fake_share), log_dir=tmp_path / 'logs', prefix=prefix)
    argv = launch.commands[0]
    assert argv[1:6] == ['--ros-args', '--params-file', 'first.yaml', '--params-file', 'second.yaml']
    assert argv[6] == '--params-file' and argv[8:] == ['-r', 'state:=estimate', '-r', 'imu/data:=/imu/filtered']
    # No name and namespace given: launch_ros keys them by the wildcard. PyYAML reads 1e-06 (no dot) as a
    # string, as ros2 launch's YAML loader does: it stays one.
    assert yaml.safe_load(Path(argv[7]).read_text()) == {'/**': {'ros__parameters': {'word': '5', 'rate': '1e-06'}}}


@pytest.mark.parametrize('value', [True, False, 0, -3, 0.1, 1e-6, 2.0, math.inf, 'out/run1', 'true', '5', '',
                                   'with "quotes" and spaces', [0.0, 0.0872], [1, 2], [True], ['a', 'true']])
def test_an_inline_value_reads_back_as_yaml_with_its_type(value, tmp_path):
    node = launch_file.LaunchNode('p', 'e', 'n', '/', (), (('x', value),), ())
    written = launch_file.write_inline_parameters(node, tmp_path / 'inline.yaml')
    read_back = yaml.safe_load(written.read_text())['/n']['ros__parameters']['x']
    assert read_back == value
    assert type(read_back) is type(value)


def test_inline_parameters_override_the_robot_files_section_for_that_node_in_rcl(tmp_path):
    """What rcl makes of it (in this process, no graph): the robot file's /**/<node> section loses to them,
    as under ros2 launch, where a ``-p`` would lose to that section."""
    import rclpy

    robot_file = tmp_path / 'robot.yaml'
    robot_file.write_text('/**/qik_node:\n  ros__parameters:\n    port: /dev/serial0\n    baud: 38400\n')
    node = launch_file.LaunchNode('p', 'e', 'qik_node', '/', (str(robot_file),), (('port', '/tmp/emulated/qik'),), ())
    arguments = node.ros_arguments(launch_file.write_inline_parameters(node, tmp_path / 'inline.yaml'))
    context = rclpy.Context()
    rclpy.init(args=['e', *arguments], context=context)
    try:
        probe = rclpy.create_node('qik_node', context=context)
        values = {name: probe.declare_parameter(name, default).value
                  for name, default in (('port', ''), ('baud', 0))}
        probe.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert values == {'port': '/tmp/emulated/qik', 'baud': 38400}


def test_the_executable_is_found_as_ros2_run_finds_it():
    from ament_index_python.packages import get_package_prefix

    found = executable('balbot_sim', 'sim_node')
    assert found == Path(get_package_prefix('balbot_sim')) / 'lib' / 'balbot_sim' / 'sim_node'
    assert os.access(found, os.X_OK)
    listed = r'package balbot_sim has no executable simnode in .*\(it has: .*sim_node'
    with pytest.raises(LaunchFileError, match=listed):
        executable('balbot_sim', 'simnode')
    with pytest.raises(LaunchFileError, match='package robot_state_publisher_x is not in the ament index'):
        executable('robot_state_publisher_x', 'robot_state_publisher')


def test_a_launch_leaves_out_only_the_packages_the_pip_path_cannot_install(prefix, tmp_path):
    description = load(ROBOT, share=fake_share)  # joint/robot_state_publisher are not in the fake install either

    def without(*missing):
        def partial(package):
            if package in missing:
                raise LaunchFileError(f'package {package} is not in the ament index')
            return prefix(package)
        return partial

    launch = Launch(description, log_dir=tmp_path, prefix=without('joint_state_publisher', 'robot_state_publisher'))
    assert launch.left_out == ['joint_state_publisher', 'robot_state_publisher']
    assert [node.label for node in launch.description.nodes] == ['imu_node', 'encoder_node', 'qik_node',
                                                                 'kalman_node', 'lqr_node']
    # Launch resolves every command when it is made, before start() can run a first node.
    with pytest.raises(LaunchFileError, match='^robot.launch.yaml: node imu_node: package '
                                              'balbot_driver is not in the ament index$'):
        Launch(description, prefix=without('balbot_driver', 'robot_state_publisher'))


def test_the_robot_file_with_emulate_starts_the_emulator_and_points_the_drivers_at_it(prefix, tmp_path):
    description = load(ROBOT, {'emulate': 'true', 'emulator_dir': '/tmp/em'}, share=fake_share)
    nodes = {node.label: node for node in description.nodes}
    # The emulator last of the loop: the runner stops it first, so the robot is caught before the controller goes.
    assert list(nodes) == ['imu_node', 'encoder_node', 'qik_node', 'kalman_node', 'lqr_node', 'emulator_node',
                           'joint_state_publisher', 'robot_state_publisher']
    emulator = dict(nodes['emulator_node'].parameters)
    assert {key: emulator[key] for key in ('qik_port', 'encoder_port', 'i2c_socket')} == {
        'qik_port': '/tmp/em/qik', 'encoder_port': '/tmp/em/encoders', 'i2c_socket': '/tmp/em/i2c.sock'}
    assert emulator['emulated_parameter_set'] == ''  # the robot file's parameter_set
    assert dict(nodes['imu_node'].parameters) == {'bus_socket': '/tmp/em/i2c.sock'}
    assert dict(nodes['encoder_node'].parameters) == {'port': '/tmp/em/encoders'}
    assert dict(nodes['qik_node'].parameters) == {'port': '/tmp/em/qik', 'controller_node': 'lqr_node'}
    robot = {node.label: node for node in load(ROBOT, share=fake_share).nodes}
    assert 'emulator_node' not in robot
    assert all(not robot[name].parameters for name in ('imu_node', 'encoder_node'))


def test_a_bare_name_is_found_in_the_installed_share():
    from ament_index_python.packages import get_package_share_directory

    assert launch_file.locate('twin.launch.yaml') == (
        Path(get_package_share_directory('balbot_bringup')) / 'launch' / 'twin.launch.yaml')
    assert launch_file.locate(str(TWIN)) == TWIN
    with pytest.raises(LaunchFileError, match='nowhere.launch.yaml: no such file here or in '):
        launch_file.locate('nowhere.launch.yaml')
