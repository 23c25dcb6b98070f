"""balbot_node.params_files: the parameter arguments' checks, as plain functions (no rclpy, no node)."""

import pytest

from balbot_model import interface
from balbot_model.file_limits import FileRefusedError
from balbot_node import parameter_table
from balbot_node.params_files import (
    Rule,
    check_params_files,
    file_rules,
    matches,
    override_rule,
    parameter_arguments,
    parameter_warnings,
    params_file_paths,
    read_params_file,
    winning_rules,
)

ROBOT = '''/**:
  ros__parameters:
    parameter_set: mr_struggles_v1_1
/**/demo_node:
  ros__parameters:
    x: 2
'''


def declared(*names):
    return lambda name: name in names


def test_the_node_names_are_the_nodes_the_parameter_tables_start():
    assert set(interface.NODE_NAMES) == {name for _, name in parameter_table.NODES}


def test_only_arguments_inside_ros_args_count_and_each_value_is_consumed():
    argv = ['prog', '--params-file', 'user.yaml',  # a user argument, not rcl's
            '--ros-args', '-r', '--params-file', '-p', 'x:=1', '--param', 'y:=2', '--params-file', 'a.yaml', '--',
            'more', '--params-file', 'not.yaml',
            '--ros-args', '--log-level', 'warn', '--params-file', 'b.yaml']
    assert parameter_arguments(argv) == [('-p', 'x:=1'), ('-p', 'y:=2'), ('--params-file', 'a.yaml'),
                                         ('--params-file', 'b.yaml')]
    assert params_file_paths(argv) == ['a.yaml', 'b.yaml']
    assert params_file_paths(['--ros-args', '--params-file']) == []  # rcl refuses the dangling flag


def test_a_params_file_over_the_limit_is_refused_before_rcl_with_its_size(tmp_path):
    small, big = tmp_path / 'small.yaml', tmp_path / 'big.yaml'
    small.write_text(ROBOT)
    big.write_bytes(b'#' * 2_000_000)
    check_params_files(['--ros-args', '--params-file', str(small)])
    with pytest.raises(FileRefusedError) as refused:
        check_params_files(['--ros-args', '--params-file', str(small), '--params-file', str(big)])
    assert str(refused.value) == f'params file {big} is 2000000 bytes, over the 1 MiB limit'


def test_a_params_file_that_is_not_regular_is_refused_and_a_missing_one_left_to_rcl(tmp_path):
    with pytest.raises(FileRefusedError, match='params file /dev/zero is a character device'):
        check_params_files(['--ros-args', '--params-file', '/dev/zero'])
    check_params_files(['--ros-args', '--params-file', str(tmp_path / 'absent.yaml')])


def test_override_rules_go_to_the_wildcard_or_the_named_node():
    assert override_rule('x:=1') == Rule('/**', 'x', '1', '-p')
    assert override_rule('demo_node:x:=[1, 2]') == Rule('/demo_node', 'x', '[1, 2]', '-p')
    assert override_rule('x=1') is None


def test_file_rules_join_nested_sections_and_parameter_names():
    document = {'ns': {'demo_node': {'ros__parameters': {'push': {'force': 1.0}, 'y': [1, 2]}}},
                '/**': {'ros__parameters': {'z': 'a'}}}
    assert file_rules('f.yaml', document) == [Rule('/ns/demo_node', 'push.force', 1.0, 'f.yaml'),
                                              Rule('/ns/demo_node', 'y', [1, 2], 'f.yaml'),
                                              Rule('/**', 'z', 'a', 'f.yaml')]


@pytest.mark.parametrize(('section', 'root', 'in_ns'), [
    # What rclpy applied to /demo_node and to /ns/demo_node, tried here on rclpy Jazzy.
    ('/**', True, True), ('/*', True, False), ('*', True, False), ('demo_node', True, False),
    ('/ns/demo_node', False, True), ('/**/*', True, True), ('/*/demo_node', False, True),
    ('ns/demo_node', False, True), ('/ns/*', False, True), ('/**/ns/demo_node', False, True),
    ('/**/**/demo_node', True, True), ('/ns/**', False, True), ('/**/other_node', False, False),
])
def test_sections_match_as_in_rcl(section, root, in_ns):
    assert (matches(section, '/demo_node'), matches(section, '/ns/demo_node')) == (root, in_ns)


def winner(arguments, files):
    """The value x gets, by winning_rules, for a command line of ('-p', rule) and ('file', document) items."""
    rules = []
    for kind, item in arguments:
        rules.extend([override_rule(item)] if kind == '-p' else file_rules(kind, files[item]))
    return {name: rule.value for name, rule in winning_rules(rules, '/demo_node').items()}


@pytest.mark.parametrize(('arguments', 'expected'), [
    # Each found with rclpy Jazzy here: p is /** {y: 3} then /**/demo_node {x: 2}; q is demo_node {x: 2}
    # then /** {x: 5}.
    ([('f', 'p'), ('-p', 'x:=1'), ('-p', 'y:=4')], {'x': 2, 'y': '4'}),
    ([('-p', 'x:=1'), ('f', 'p')], {'x': 2, 'y': 3}),
    ([('f', 'q')], {'x': 5}),
    ([('f', 'q'), ('-p', 'x:=1')], {'x': '1'}),
    ([('f', 'p'), ('-p', 'demo_node:x:=1')], {'x': '1', 'y': 3}),
])
def test_the_winner_is_the_section_placed_last_by_first_appearance(arguments, expected):
    files = {'p': {'/**': {'ros__parameters': {'y': 3}}, '/**/demo_node': {'ros__parameters': {'x': 2}}},
             'q': {'demo_node': {'ros__parameters': {'x': 2}}, '/**': {'ros__parameters': {'x': 5}}}}
    assert winner(arguments, files) == expected


def test_an_unknown_section_and_an_unknown_parameter_are_one_warning_each(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_text(ROBOT + '/**/demo_nod:\n  ros__parameters:\n    x: 3\n    y: 3\n'
                    '/**/kalman_node:\n  ros__parameters:\n    typo: 1\n'
                    '/*:\n  ros__parameters:\n    anything: 1\n')
    warnings = parameter_warnings(['--ros-args', '--params-file', str(path)], '/demo_node', declared('x'),
                                  node_names=('demo_node', 'kalman_node'))
    assert warnings == [
        f"{path}: section '/**/demo_nod' names no balbot node (demo_node, kalman_node) and not this one "
        '(/demo_node): its parameters reach none of them; misspelt?',
    ]
    path.write_text(ROBOT.replace('    x: 2\n', '    x: 2\n    wrong: 1\n    nested:\n      deeper: 1\n'))
    warnings = parameter_warnings(['--ros-args', '--params-file', str(path), '--params-file', str(path)],
                                  '/demo_node', declared('x'))
    assert warnings == [
        f"{path}: section '/**/demo_node': /demo_node has no parameter 'wrong', so its value is ignored; misspelt?",
        f"{path}: section '/**/demo_node': /demo_node has no parameter 'nested.deeper', so its value is ignored; "
        'misspelt?',
    ]


def test_a_renamed_node_warns_about_neither_its_kinds_section_nor_the_wildcard(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_text(ROBOT)
    assert parameter_warnings(['--ros-args', '--params-file', str(path)], '/renamed', declared(),
                              node_names=('demo_node',)) == []


def test_a_shadowed_override_is_said_once_with_the_section_that_wins(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_text(ROBOT)
    argv = ['--ros-args', '--params-file', str(path), '-p', 'x:=1', '-p', 'parameter_set:=paper_a1']
    assert parameter_warnings(argv, '/demo_node', declared('x', 'parameter_set')) == [
        f"-p x:=1 is overridden by {path}, section '/**/demo_node' (x: 2): rcl applies section '/**/demo_node' "
        "after '/**', where this -p goes (sections in the order they first appear); "
        '-p demo_node:x:=1 at the end would win',
    ]
    # In a namespace no -p can name the node; a -p before the file loses to the file's /** value.
    argv = ['--ros-args', '-p', 'parameter_set:=paper_a1', '--params-file', str(path)]
    assert parameter_warnings(argv, '/ns/demo_node', declared('x', 'parameter_set')) == [
        f"-p parameter_set:=paper_a1 is overridden by {path}, section '/**' (parameter_set: 'mr_struggles_v1_1'): "
        'it comes later on the command line',
    ]


def test_a_later_file_overridden_by_an_earlier_files_section_is_said_once(tmp_path):
    robot, mine = tmp_path / 'robot.yaml', tmp_path / 'mine.yaml'
    robot.write_text(ROBOT)
    mine.write_text('/**:\n  ros__parameters:\n    x: 7\n    parameter_set: paper_a1\n')
    argv = ['--ros-args', '--params-file', str(robot), '--params-file', str(mine)]
    assert parameter_warnings(argv, '/demo_node', declared('x', 'parameter_set')) == [
        f"{mine}: section '/**' (x: 7) is overridden by the earlier {robot}, section '/**/demo_node' (x: 2): "
        "rcl applies section '/**/demo_node' after '/**' (sections in the order they first appear), whichever "
        'file comes last',
    ]  # parameter_set: the same section, the later value: mine wins, nothing to say
    assert winning_rules([*read_params_file(robot),
                          *read_params_file(mine)], '/demo_node')['parameter_set'].value == 'paper_a1'
    argv = ['--ros-args', '--params-file', str(mine), '--params-file', str(robot)]  # mine first: expected to lose
    assert parameter_warnings(argv, '/demo_node', declared('x', 'parameter_set')) == []


def test_nothing_is_said_about_the_robot_file_alone(tmp_path):
    path = tmp_path / 'robot.yaml'
    path.write_text(ROBOT)
    assert parameter_warnings(['--ros-args', '--params-file', str(path)], '/demo_node',
                              declared('x', 'parameter_set')) == []


def test_a_section_given_twice_merges_into_the_first_as_in_rcl(tmp_path):
    # rcl, tried here: x from the first /**/demo_node, y from /** (placed after it), though the repeated
    # /**/demo_node says y: 5. PyYAML alone would keep only {y: 5} and lose x.
    path = tmp_path / 'twice.yaml'
    path.write_text('/**/demo_node:\n  ros__parameters:\n    x: 2\n/**:\n  ros__parameters:\n    y: 3\n'
                    '/**/demo_node:\n  ros__parameters:\n    y: 5\n')
    winners = winning_rules(read_params_file(path), '/demo_node')
    assert {name: rule.value for name, rule in winners.items()} == {'x': 2, 'y': 3}


def test_a_file_that_changed_since_rcl_read_it_is_one_warning(tmp_path):
    path = tmp_path / 'gone.yaml'
    warnings = parameter_warnings(['--ros-args', '--params-file', str(path)], '/demo_node', declared())
    assert len(warnings) == 1 and warnings[0].startswith(f'cannot check params file {path}: ')
    path.write_text('? [a, b]\n: 1\n')
    warnings = parameter_warnings(['--ros-args', '--params-file', str(path)], '/demo_node', declared())
    assert len(warnings) == 1 and 'not a name' in warnings[0]
