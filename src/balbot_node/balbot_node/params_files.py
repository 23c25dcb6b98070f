"""A node's ``--params-file`` and ``-p`` arguments, checked before rcl reads them and after the node is built; no rclpy.

Every balbot node gets the robot file (balbot_bringup's ``config/balbot.yaml``) as ``--params-file``, and
:func:`balbot_node.runtime.run_node` checks its parameter arguments twice:

Before ``rclpy.init``, :func:`check_params_files` refuses every ``--params-file`` that is not a regular file or
is over :data:`~balbot_model.file_limits.FILE_SIZE_LIMIT` (1 MiB; the robot file is a few kB). rcl's YAML
parser is not to see such a file: its time grows with the square of the number of parameters (26 s of CPU for
2 MB) and it ignores SIGINT meanwhile; a 50 MB file held a node at 100 % CPU for 11.6 min (issue 30).

After the node is built, :func:`parameter_warnings` finds what rcl applies silently, one message each (the
node logs each as one WARN):

- a section of a params file that names no balbot node (:data:`balbot_model.interface.NODE_NAMES`), is not
  a wildcard (its last name is neither ``*`` nor ``**``) and does not match this node: a misspelt node name,
  whose parameters reach nobody;
- a parameter in one of this node's own sections (those that match it, wildcards left out) that the node
  did not declare: a misspelt or retired name, which rclpy ignores;
- a ``-p name:=value`` that a params file's section overrides (below);
- a later params file's value that an earlier file's section overrides: with the robot file first, a file of
  one's own given after it with ``/**: {x: ...}`` loses to the robot file's ``/**/<node>`` section.

A node warns about its own sections and about the sections no balbot node has, never about another balbot
node's section or about the wildcard ones (``/**`` holds ``parameter_set``, which the recorder does not
declare). Each node process says it: by hand with N nodes a misspelt section is said N times, once by each.

Which value wins, found with a node ``demo_node`` declaring ``x`` and ``y`` on rclpy Jazzy (7.1.5) here, e.g.
``--ros-args --params-file p.yaml -p x:=1`` with p.yaml ``/**: {ros__parameters: {y: 3}}`` then
``/**/demo_node: {ros__parameters: {x: 2}}`` gives x = 2:

1. rcl gathers the sections of every ``--params-file`` and every ``-p`` rule, in command-line order, into
   one list of sections keyed by node name. A ``-p name:=value`` goes into the ``/**`` section, a
   ``-p node:name:=value`` into ``/node``. A section keeps the place where its name first appears (a name
   given twice, in two files or in one, is one section); a later value of the same parameter in the same
   section replaces the earlier one in that place.
2. The node applies every section whose name matches its fully qualified name, in that list's order, so a
   section placed later wins. Not "the node's own section over the wildcard": a file with ``demo_node:``
   before ``/**:`` has ``/**``'s value win.

With the robot file, whose ``/**`` comes first, that means: ``-p x:=1`` loses to a ``/**/<node>`` section
that sets x, wherever the ``-p`` is (it joins ``/**``, placed before); ``-p y:=4`` after the file wins over
the file's ``/**`` (the same section, a later value), before it loses; ``-p demo_node:x:=1`` after the file
wins, but only for a node in the root namespace (a ``-p`` rule takes a plain node name, no namespace).

Section names match as in rcl: names separated by ``/``, ``*`` is one name, ``**`` any number of them
(none too), and a section name without a leading ``/`` starts at the root: ``demo_node`` is
``/demo_node``, which a node in namespace ``/ns`` does not match.
"""

from collections.abc import Hashable
from dataclasses import dataclass

import yaml

from balbot_model.file_limits import FILE_SIZE_LIMIT, check_file, read_bytes
from balbot_model.interface import NODE_NAMES

__all__ = [
    'Rule',
    'check_params_files',
    'file_rules',
    'matches',
    'override_rule',
    'parameter_arguments',
    'parameter_warnings',
    'params_file_paths',
    'read_params_file',
    'winning_rules',
]

# rcl's ROS arguments that take the next argument as their value (rcl/arguments.h); the others are flags.
_WITH_VALUE = {'-r', '--remap', '-p', '--param', '--params-file', '-e', '--enclave', '--log-level',
               '--log-config-file', '--log-file-name'}
_PARAM_FLAGS = {'-p', '--param'}
_WILDCARDS = ('*', '**')
_OVERRIDE = '-p'  # a Rule's origin when it is a -p rule, not a file's entry


class _RclLoader(getattr(yaml, 'CSafeLoader', yaml.SafeLoader)):  # libyaml's parser when PyYAML has it
    """YAML as rcl reads a params file: a key given twice in one mapping does not replace the first.

    rcl merges a section given twice (``/**/demo_node`` ... ``/**`` ... ``/**/demo_node``) into the first,
    in its place, a later value of a parameter replacing the earlier one (tried here: the x of the first and
    the y of the second both apply). PyYAML's own loaders would keep only the second mapping, in the first's
    place.
    """


def _merged_mapping(loader, node):
    """A YAML mapping whose repeated keys merge as rcl merges them (:class:`_RclLoader`)."""
    loader.flatten_mapping(node)
    mapping = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if not isinstance(key, Hashable):
            raise yaml.constructor.ConstructorError(None, None, 'a mapping key that is not a name', key_node.start_mark)
        value = loader.construct_object(value_node, deep=True)
        if isinstance(mapping.get(key), dict) and isinstance(value, dict):
            mapping[key] = _merged(mapping[key], value)
        else:
            mapping[key] = value
    return mapping


def _merged(first, second):
    """``second`` over ``first``, nested mappings merged too; each key stays where ``first`` has it."""
    merged = dict(first)
    for key, value in second.items():
        both_mappings = isinstance(merged.get(key), dict) and isinstance(value, dict)
        merged[key] = _merged(merged[key], value) if both_mappings else value
    return merged


_RclLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _merged_mapping)


@dataclass(frozen=True)
class Rule:
    """One parameter value the command line gives: a params file's entry or a ``-p`` rule.

    Attributes
    ----------
    section : str
        The node name pattern it is under, normalised (``'/**'``, ``'/**/sim_node'``, ``'/sim_node'``).
    name : str
        Parameter name, nested ones joined by ``.`` as rclpy names them.
    value : object
        A file's value as YAML gives it; a ``-p`` rule's value as text, as typed.
    origin : str
        The params file's path, or ``'-p'``.
    """

    section: str
    name: str
    value: object
    origin: str

    @property
    def is_override(self):
        """A ``-p`` rule, not a file's entry."""
        return self.origin == _OVERRIDE


def parameter_arguments(argv):
    """The ``--params-file`` and ``-p`` arguments rcl finds in ``argv``, in order.

    Only inside ``--ros-args`` ... ``--`` (there may be several such scopes), as rcl reads them; every ROS
    argument that takes a value consumes it, so a value is never taken for a flag.

    Parameters
    ----------
    argv : sequence of str
        The arguments ``rclpy.init`` gets (``sys.argv`` when it gets none).

    Returns
    -------
    list of (str, str)
        ``('--params-file', path)`` and ``('-p', 'name:=value')`` pairs (``--param`` given as ``-p``).
    """
    found = []
    in_ros_args = False
    items = iter(argv)
    for item in items:
        if item == '--ros-args':
            in_ros_args = True
        elif item == '--':
            in_ros_args = False
        elif in_ros_args and item in _WITH_VALUE:
            value = next(items, None)
            if value is None:
                break  # rcl refuses the dangling flag itself
            if item == '--params-file':
                found.append(('--params-file', value))
            elif item in _PARAM_FLAGS:
                found.append((_OVERRIDE, value))
    return found


def params_file_paths(argv):
    """Every ``--params-file`` path in ``argv``, in order (:func:`parameter_arguments`)."""
    return [value for flag, value in parameter_arguments(argv) if flag == '--params-file']


def check_params_files(argv, limit=FILE_SIZE_LIMIT):
    """Refuse, before rcl parses it, a ``--params-file`` that is over ``limit`` or not a regular file.

    A missing or unreadable file is left to rcl, whose error already names it.

    Parameters
    ----------
    argv : sequence of str
        The arguments ``rclpy.init`` gets.
    limit : int, optional
        Largest params file accepted [bytes].

    Raises
    ------
    balbot_model.file_limits.FileRefusedError
        For the first such file, e.g. ``params file big.yaml is 2000000 bytes, over the 1 MiB limit``.
    """
    for path in params_file_paths(argv):
        try:
            check_file(path, limit, 'params file')
        except OSError:
            continue


def override_rule(text):
    """The :class:`Rule` of one ``-p`` argument (``name:=value`` or ``node:name:=value``); None if malformed."""
    target, separator, value = text.partition(':=')
    if not separator or not target:
        return None  # rcl refuses it at init, before any node is built
    node, _, name = target.rpartition(':')
    return Rule(_normalised(node) if node else '/**', name, value, _OVERRIDE)


def file_rules(path, document):
    """The :class:`Rule` of every parameter of a params file's YAML document, in the file's order.

    Nested keys down to ``ros__parameters`` name the section (``ns: {demo_node: ...}`` is ``/ns/demo_node``);
    nested keys under it name the parameter (``push: {force: 1}`` is ``push.force``).
    """
    rules = []

    def walk(mapping, keys):
        for key, value in mapping.items():
            if key == 'ros__parameters':
                if isinstance(value, dict):
                    section = _normalised('/'.join(keys))
                    rules.extend(Rule(section, name, leaf, str(path)) for name, leaf in _flattened(value))
            elif isinstance(value, dict):
                walk(value, [*keys, str(key)])

    if isinstance(document, dict):
        walk(document, [])
    return rules


def read_params_file(path):
    """The :class:`Rule` of every parameter in the params file ``path`` (:func:`file_rules`), read as rcl reads it.

    Read with the size limit, and a section or key given twice merges into the first as in rcl.

    Raises
    ------
    OSError, ValueError, yaml.YAMLError
        It cannot be read, is refused (:mod:`balbot_model.file_limits`) or is not YAML.
    """
    return file_rules(path, yaml.load(read_bytes(path, what='params file'), Loader=_RclLoader))  # a safe loader


def matches(section, node_name):
    """Whether a section (node name pattern) applies to the node of this fully qualified name, as in rcl.

    >>> matches('/**/sim_node', '/robot1/sim_node'), matches('sim_node', '/robot1/sim_node')
    (True, False)
    """
    return _match(_names(section), _names(node_name))


def winning_rules(rules, node_name):
    """Which rule sets each parameter of the node ``node_name``, by rcl's order (this module's docstring).

    Parameters
    ----------
    rules : sequence of Rule
        Every file entry and ``-p`` rule, in command-line order.
    node_name : str
        The node's fully qualified name.

    Returns
    -------
    dict
        Parameter name -> the Rule whose value the node gets.
    """
    sections = {}  # section -> {name: Rule}; a dict keeps each section where its name first appeared
    for rule in rules:
        sections.setdefault(rule.section, {})[rule.name] = rule
    winners = {}
    for section, entries in sections.items():
        if matches(section, node_name):
            winners.update(entries)
    return winners


def parameter_warnings(argv, node_name, declared, node_names=NODE_NAMES):
    """What the node should warn about in its parameter arguments, one message each (this module's docstring).

    Parameters
    ----------
    argv : sequence of str
        The arguments ``rclpy.init`` got.
    node_name : str
        The node's fully qualified name (``Node.get_fully_qualified_name()``).
    declared : callable
        ``declared(name)`` is true for a parameter the node declared (``Node.has_parameter``).
    node_names : sequence of str, optional
        The balbot nodes' names.

    Returns
    -------
    list of str
        Messages, each said once, in the order of the command line.
    """
    messages = []
    rules = []
    for flag, value in parameter_arguments(argv):
        if flag == _OVERRIDE:
            rule = override_rule(value)
            rules.extend([rule] if rule is not None else [])
            continue
        try:
            entries = read_params_file(value)
        except (OSError, ValueError, yaml.YAMLError) as error:  # rcl read it; changed since?
            messages.append(f'cannot check params file {value}: {" ".join(str(error).split())}')
            continue
        rules.extend(entries)
        messages.extend(_section_messages(value, entries, node_name, declared, node_names))
    messages.extend(_override_messages(rules, node_name))
    return list(dict.fromkeys(messages))  # said once: the same file may be given twice


def _section_messages(path, entries, node_name, declared, node_names):
    """The unknown sections of one file, and the undeclared parameters in this node's own sections."""
    messages = []
    for rule in entries:
        last = _names(rule.section)[-1:] or ['']
        if last[0] in _WILDCARDS:
            continue  # a wildcard reaches nodes of every kind: nobody declares all its parameters
        if not matches(rule.section, node_name):
            if last[0] not in node_names:
                messages.append(f"{path}: section '{rule.section}' names no balbot node ({', '.join(node_names)}) "
                                f'and not this one ({node_name}): its parameters reach none of them; misspelt?')
        elif not declared(rule.name):
            messages.append(f"{path}: section '{rule.section}': {node_name} has no parameter '{rule.name}', "
                            'so its value is ignored; misspelt?')
    return messages


def _override_messages(rules, node_name):
    """A message for each ``-p`` rule of this node that a params file's entry overrides, and for each entry of a
    later params file that an earlier file's entry overrides (a later file looks as if it should win)."""
    winners = winning_rules(rules, node_name)
    place = {id(rule): k for k, rule in enumerate(rules)}
    messages = []
    for rule in rules:
        winner = winners.get(rule.name)
        if winner is None or winner is rule or not matches(rule.section, node_name):
            continue
        if not rule.is_override:
            if not winner.is_override and winner.origin != rule.origin and place[id(rule)] > place[id(winner)]:
                messages.append(f"{rule.origin}: section '{rule.section}' ({rule.name}: {rule.value!r}) is "
                                f"overridden by the earlier {winner.origin}, section '{winner.section}' "
                                f"({rule.name}: {winner.value!r}): rcl applies section '{winner.section}' after "
                                f"'{rule.section}' (sections in the order they first appear), whichever file "
                                'comes last')
            continue
        if winner.is_override:
            continue
        if winner.section == rule.section:
            why = 'it comes later on the command line'
        else:
            why = (f"rcl applies section '{winner.section}' after '{rule.section}', where this -p goes "
                   '(sections in the order they first appear)')
        message = (f"-p {rule.name}:={rule.value} is overridden by {winner.origin}, section '{winner.section}' "
                   f'({rule.name}: {winner.value!r}): {why}')
        node = _names(node_name)
        if len(node) == 1:  # a -p rule can name a node only in the root namespace
            remedy = Rule(_normalised(node[0]), rule.name, rule.value, _OVERRIDE)
            if winning_rules([*rules, remedy], node_name)[rule.name] is remedy:
                message += f'; -p {node[0]}:{rule.name}:={rule.value} at the end would win'
        messages.append(message)
    return messages


def _flattened(parameters, prefix=''):
    """(name, value) of each parameter under ``ros__parameters``, nested mappings joined by ``.``."""
    for key, value in parameters.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            yield from _flattened(value, f'{name}.')
        else:
            yield name, value


def _names(pattern):
    return [name for name in str(pattern).split('/') if name]


def _normalised(pattern):
    """A section name as rcl uses it: from the root, one ``/`` between names."""
    return '/' + '/'.join(_names(pattern))


def _match(pattern, names):
    if not pattern:
        return not names
    head, rest = pattern[0], pattern[1:]
    if head == '**':  # any number of names, none included
        return any(_match(rest, names[skip:]) for skip in range(len(names) + 1))
    return bool(names) and head in ('*', names[0]) and _match(rest, names[1:])
