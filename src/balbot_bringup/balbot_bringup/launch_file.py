"""A ROS 2 YAML launch file, read as ``ros2 launch`` reads it: parsed, checked and substituted.

ROS 2's ``launch`` has no wheel on the pip path, so :mod:`balbot_bringup.launch_runner`
runs balbot's launch files itself. This module only reads them; it starts no
process. It understands exactly the subset balbot's files use:

- ``launch``: the root, a list of the entities below, in order;
- ``arg`` (``name``, ``default``, ``description``): a launch argument, set on the
  command line as ``name:=value``; without a default it must be given;
- ``let`` (``name``, ``value``): a launch configuration set in the file;
- ``node`` (``pkg``, ``exec``, ``name``, ``namespace``, ``if``, ``unless``, ``param``,
  ``remap``): a node in its own process. ``param`` is a list of ``{from: FILE}`` (a
  parameter file) and ``{name: N, value: V}`` entries, ``remap`` a list of
  ``{from: A, to: B}``. ``if``/``unless`` (true, false, 1 or 0 after substitution,
  any case) start a node or not: the optional recorder and viz_node need them;
- the substitutions ``$(var NAME)`` and ``$(find-pkg-share PKG)``.

Anything else (another tag, attribute or substitution, a nested ``param``, a
substitution inside a list) is refused with a one-line :class:`LaunchFileError`
naming the file, the entity and the thing, so the pip path can never silently
start a different graph from ``ros2 launch``.

Where ``ros2 launch`` has a rule, the same rule applies here (launch 3.4 and
launch_ros 0.26, Jazzy):

- command-line values are set before the file runs; an ``arg`` default is used
  only when none was given;
- a node whose condition is false is not substituted at all;
- a parameter value written as a string is substituted, then read as YAML and
  must give a bool, int, float, string or a non-empty list of one of them
  (launch_ros ``evaluate_parameter_dict``): ``'0.15'`` is a double, ``''`` an
  error;
- parameter files come first, in order, and the ``name``/``value`` parameters
  after all of them: launch_ros gathers those into one file, keyed by the
  node's full name, which it passes last (:meth:`LaunchNode.inline_parameters`),
  so they override the robot file's section for that node;
- a namespace is made absolute (``''`` is ``/``).
"""

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import yaml

__all__ = [
    'Argument',
    'LaunchDescription',
    'LaunchFileError',
    'LaunchNode',
    'PARAM_FORMS',
    'REMAP_KEYS',
    'SUBSTITUTIONS',
    'TAGS',
    'declared_arguments',
    'load',
    'locate',
    'package_share',
    'parse_cli_arguments',
    'read',
    'write_inline_parameters',
    'yaml_text',
]

#: The entities this reader takes: tag -> (required attributes, optional attributes).
TAGS = {
    'arg': ({'name'}, {'default', 'description'}),
    'let': ({'name', 'value'}, set()),
    'node': ({'pkg', 'exec'}, {'name', 'namespace', 'param', 'remap', 'if', 'unless'}),
}
#: The entries of a node's ``param`` list: a parameter file, or one parameter.
PARAM_FORMS = ({'from'}, {'name', 'value'})
#: The entries of a node's ``remap`` list.
REMAP_KEYS = {'from', 'to'}
#: The substitutions this reader resolves, each with exactly one argument.
SUBSTITUTIONS = ('var', 'find-pkg-share')

TRUE, FALSE = ('true', '1'), ('false', '0')  # launch's evaluate_condition_expression, after strip().lower()
NODE_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
NAMESPACE = re.compile(r'/|(/[A-Za-z_][A-Za-z0-9_]*)+')  # rmw's rules, absolute form
SCALARS = (bool, int, float, str)


class LaunchFileError(ValueError):
    """A launch file or argument this reader refuses; the message is one line naming the file and the thing."""


@dataclass(frozen=True)
class Argument:
    """A launch argument the file declares.

    Attributes
    ----------
    name : str
        Set on the command line as ``name:=value``.
    default : str or None
        Text before substitution; None means the argument must be given.
    description : str
        For ``--show-args``.
    """

    name: str
    default: str | None
    description: str


@dataclass(frozen=True)
class LaunchNode:
    """One node to start, every substitution done.

    Attributes
    ----------
    package, executable : str
        Found as ``ros2 run`` finds them (:func:`balbot_bringup.launch_runner.executable`).
    name : str or None
        Node name (``-r __node:=``); None keeps the node's own.
    namespace : str or None
        Absolute namespace (``-r __ns:=``); None when the file gives none.
    parameter_files : tuple of str
        ``--params-file`` paths, in the file's order.
    parameters : tuple of (str, value)
        ``-p`` overrides, after the files; a value is a bool, int, float, str or a list of one of them.
    remaps : tuple of (str, str)
        ``-r from:=to`` rules.
    """

    package: str
    executable: str
    name: str | None
    namespace: str | None
    parameter_files: tuple
    parameters: tuple
    remaps: tuple

    @property
    def label(self):
        """The name the node is known by in messages: its name, else its executable."""
        return self.name or self.executable

    def inline_parameters(self):
        """The ``name``/``value`` parameters as one parameter file's document, as launch_ros writes it; None if none.

        launch_ros (``Node._create_params_file_from_dict``) keys them by the node's fully qualified name when
        the file gives both its name and namespace, else by ``/**``, and passes that file after every other.
        Keyed by the node, they override what an earlier file's ``/**/<node>`` section says: a ``-p`` on the
        command line would lose to that section (rcl applies a node's own section over the wildcard).
        """
        if not self.parameters:
            return None
        key = f'{self.namespace.rstrip("/")}/{self.name}' if self.name and self.namespace else '/**'
        return {key: {'ros__parameters': dict(self.parameters)}}

    def ros_arguments(self, inline_file=None):
        """The node's ROS arguments, in launch_ros's order: name, namespace, parameter files, remaps.

        Parameters
        ----------
        inline_file : str or Path, optional
            Where :meth:`inline_parameters` was written; required when the node has such parameters. It
            is the last ``--params-file``.

        Returns
        -------
        list of str
            Starting with ``--ros-args``.
        """
        arguments = ['--ros-args']
        if self.name is not None:
            arguments += ['-r', f'__node:={self.name}']
        if self.namespace is not None:
            arguments += ['-r', f'__ns:={self.namespace}']
        for path in self.parameter_files:
            arguments += ['--params-file', path]
        if self.parameters:
            if inline_file is None:
                raise ValueError(f'{self.label}: its inline parameters need the file they were written to')
            arguments += ['--params-file', str(inline_file)]
        for source, target in self.remaps:
            arguments += ['-r', f'{source}:={target}']
        return arguments


@dataclass(frozen=True)
class LaunchDescription:
    """A launch file with its arguments applied.

    Attributes
    ----------
    path : Path
        The file.
    arguments : tuple of Argument
        What it declares.
    configurations : dict
        Every launch configuration (arguments and ``let``) after the file ran, as strings.
    nodes : tuple of LaunchNode
        The nodes to start, in the file's order (those whose condition is false left out).
    """

    path: Path
    arguments: tuple
    configurations: dict
    nodes: tuple


def from_ament_index(lookup, package, hint='is the workspace sourced?'):
    """``lookup(package)`` (an ament_index_python.packages function), or a LaunchFileError naming the package."""
    from ament_index_python.packages import PackageNotFoundError

    try:
        return lookup(package)
    except (PackageNotFoundError, ValueError):
        raise LaunchFileError(f'package {package} is not in the ament index ({hint})') from None


def package_share(package):
    """``share/<package>`` from the ament index, as ``$(find-pkg-share)`` resolves it.

    Raises
    ------
    LaunchFileError
        The package is not in the ament index.
    """
    from ament_index_python.packages import get_package_share_directory

    return from_ament_index(get_package_share_directory, package)


def locate(name):
    """The launch file a user means: an existing path, else a bare name in balbot_bringup's ``share/launch``.

    Raises
    ------
    LaunchFileError
        Neither exists.
    """
    path = Path(name)
    if path.is_file():
        return path
    if path.name == name:
        installed = Path(package_share('balbot_bringup')) / 'launch' / name
        if installed.is_file():
            return installed
        raise LaunchFileError(f'{name}: no such file here or in {installed.parent}')
    raise LaunchFileError(f'{name}: no such file')


def parse_cli_arguments(items):
    """``['name:=value', ...]`` as ``ros2 launch`` takes them, into ``{name: value}``.

    Raises
    ------
    LaunchFileError
        An item is not ``name:=value``.
    """
    values = {}
    for item in items:
        name, separator, value = item.partition(':=')
        if not separator or not name:
            raise LaunchFileError(f"argument '{item}' is not name:=value")
        values[name] = value
    return values


def read(path):
    """Parse and check a launch file without substituting anything.

    Parameters
    ----------
    path : str or Path
        A ``.launch.yaml`` file.

    Returns
    -------
    list of (tag, attributes, where)
        The entities in order; ``where`` names one in messages (``node 3 (sim_node)``).

    Raises
    ------
    LaunchFileError
        Not YAML, not a ``launch`` list, or anything outside the subset (module docstring).
    """
    path = Path(path)
    file = path.name
    try:
        tree = yaml.safe_load(path.read_text())
    except OSError as error:
        raise LaunchFileError(f'{path}: cannot read: {error.strerror}') from None
    except yaml.YAMLError as error:
        raise LaunchFileError(f'{file}: not YAML: {" ".join(str(error).split())}') from None
    if not isinstance(tree, dict) or list(tree) != ['launch']:
        found = list(tree) if isinstance(tree, dict) else type(tree).__name__
        raise LaunchFileError(f'{file}: the root must be the one key launch, found {found}')
    if not isinstance(tree['launch'], list):
        raise LaunchFileError(f'{file}: launch must be a list of entities')
    entities = []
    for index, item in enumerate(tree['launch'], start=1):
        if not isinstance(item, dict) or len(item) != 1:
            raise LaunchFileError(f'{file}: entity {index} must be a mapping with one key (its tag)')
        (tag, attributes), = item.items()
        where = f'{tag} {index}'
        if tag not in TAGS:
            raise LaunchFileError(f'{file}: {where}: unsupported tag {tag} (this runner takes {", ".join(TAGS)})')
        if not isinstance(attributes, dict):
            raise LaunchFileError(f'{file}: {where}: its attributes must be a mapping')
        if isinstance(attributes.get('name'), str) and '$(' not in attributes['name']:
            where += f' ({attributes["name"]})'
        _check_keys(file, where, attributes, *TAGS[tag], f'attribute of {tag}')
        _check_entity(file, where, tag, attributes)
        entities.append((tag, attributes, where))
    return entities


def declared_arguments(path):
    """The arguments a launch file declares, in order.

    Raises
    ------
    LaunchFileError
        As :func:`read`.
    """
    return tuple(Argument(a['name'], a.get('default'), a.get('description', ''))
                 for tag, a, _ in read(path) if tag == 'arg')


def load(path, arguments=None, share=package_share):
    """Run a launch file's arguments, ``let``s and conditions; returns the nodes to start.

    Parameters
    ----------
    path : str or Path
        A ``.launch.yaml`` file.
    arguments : dict, optional
        ``{name: value}`` from the command line (strings, as ``ros2 launch`` passes them).
    share : callable, optional
        ``share(package) -> path`` for ``$(find-pkg-share)``; default the ament index.

    Returns
    -------
    LaunchDescription

    Raises
    ------
    LaunchFileError
        As :func:`read`; or an argument the file does not declare, a declared one without a default
        not given, an unknown ``$(var)``, a condition or parameter value ``ros2 launch`` would refuse.
    """
    path = Path(path)
    file = path.name
    entities = read(path)
    declared = [a['name'] for tag, a, _ in entities if tag == 'arg']
    arguments = {str(k): str(v) for k, v in (arguments or {}).items()}
    unknown = sorted(set(arguments) - set(declared))
    if unknown:
        raise LaunchFileError(f'{file}: no argument {", ".join(unknown)} (it declares {", ".join(declared)})')
    configurations = dict(arguments)  # ros2 launch sets the command line's values before the file runs
    nodes = []
    for tag, attributes, where in entities:
        def substitute(text, what, where=where):
            return _substitute(text, configurations, share, f'{file}: {where}: {what}')

        if tag == 'arg':
            name = attributes['name']
            if name not in configurations:
                if 'default' not in attributes:
                    raise LaunchFileError(f'{file}: {where}: required argument {name} not given ({name}:=VALUE)')
                configurations[name] = substitute(attributes['default'], 'default')
        elif tag == 'let':
            configurations[attributes['name']] = substitute(attributes['value'], 'value')
        elif _condition_holds(attributes, substitute, f'{file}: {where}'):
            nodes.append(_node(attributes, substitute, f'{file}: {where}'))
    return LaunchDescription(path, declared_arguments(path), configurations, tuple(nodes))


# --- checking (no substitution) ---------------------------------------------------------------

def _check_keys(file, where, mapping, required, optional, kind):
    unsupported = sorted(set(mapping) - required - optional)
    if unsupported:
        raise LaunchFileError(f'{file}: {where}: unsupported {kind} {", ".join(map(str, unsupported))} '
                              f'(this runner takes {", ".join(sorted(required | optional))})')
    missing = sorted(required - set(mapping))
    if missing:
        raise LaunchFileError(f'{file}: {where}: missing {kind} {", ".join(missing)}')


def _check_entity(file, where, tag, attributes):
    for key, value in attributes.items():
        if key in ('param', 'remap'):
            continue
        if not isinstance(value, str):
            # launch_yaml's get_attr defaults to types='str': ros2 launch refuses it too.
            raise LaunchFileError(f'{file}: {where}: {key} must be a string (quote it), got {value!r}')
        if key == 'description':
            continue  # text for --show-args: ros2 launch does not substitute it
        if key == 'name' and tag in ('arg', 'let'):
            _check_plain(file, where, key, value)
        else:
            _parse_substitutions(value, f'{file}: {where}: {key}')
    if tag != 'node':
        return
    if 'if' in attributes and 'unless' in attributes:
        raise LaunchFileError(f'{file}: {where}: if and unless together (ros2 launch refuses that too)')
    for key, forms_check in (('param', _check_param), ('remap', _check_remap)):
        entries = attributes.get(key)
        if entries is None:
            continue
        if not isinstance(entries, list) or not entries:
            raise LaunchFileError(f'{file}: {where}: {key} must be a non-empty list of mappings')
        for number, entry in enumerate(entries, start=1):
            if not isinstance(entry, dict):
                raise LaunchFileError(f'{file}: {where}: {key} {number} must be a mapping')
            forms_check(file, f'{where}: {key} {number}', entry)


def _check_plain(file, where, key, value):
    if '$(' in value or not value:
        raise LaunchFileError(f'{file}: {where}: {key} must be a plain name, got {value!r}')


def _check_param(file, where, entry):
    if 'from' in entry and 'name' in entry:
        raise LaunchFileError(f'{file}: {where}: name and from together (one or the other)')
    if 'param' in entry:
        raise LaunchFileError(f'{file}: {where}: nested param is not supported (write the full name)')
    if 'from' in entry:
        _check_keys(file, where, entry, PARAM_FORMS[0], set(), 'key of param')
        if not isinstance(entry['from'], str):
            raise LaunchFileError(f'{file}: {where}: from must be a string, got {entry["from"]!r}')
        _parse_substitutions(entry['from'], f'{file}: {where}: from')
        return
    _check_keys(file, where, entry, PARAM_FORMS[1], set(), 'key of param')
    if not isinstance(entry['name'], str):
        raise LaunchFileError(f'{file}: {where}: name must be a string, got {entry["name"]!r}')
    _check_plain(file, where, 'name', entry['name'])
    value = entry['value']
    if isinstance(value, str):
        _parse_substitutions(value, f'{file}: {where}: value')
    elif isinstance(value, list):
        if any(isinstance(item, str) and '$(' in item for item in value):
            # launch_ros does not substitute inside a list: the text would reach the node as written.
            raise LaunchFileError(f'{file}: {where}: a substitution inside a list is not substituted by '
                                  "ros2 launch; write the whole list as one string, e.g. '[0.0, $(var x)]'")
    elif not isinstance(value, (bool, int, float)):
        raise LaunchFileError(f'{file}: {where}: value must be a scalar or a list, got {value!r}')


def _check_remap(file, where, entry):
    _check_keys(file, where, entry, REMAP_KEYS, set(), 'key of remap')
    for key in ('from', 'to'):
        if not isinstance(entry[key], str):
            raise LaunchFileError(f'{file}: {where}: {key} must be a string, got {entry[key]!r}')
        _parse_substitutions(entry[key], f'{file}: {where}: {key}')


def _parse_substitutions(text, where):
    """``text`` as [(kind, argument)]: kind None for literal text, else a substitution."""
    parts = []
    rest = text
    while True:
        start = rest.find('$(')
        if start < 0:
            if rest:
                parts.append((None, rest))
            return parts
        if start:
            parts.append((None, rest[:start]))
        end = rest.find(')', start)
        inner_start = rest.find('$(', start + 2)
        if end < 0:
            raise LaunchFileError(f'{where}: unterminated substitution in {text!r}')
        if 0 <= inner_start < end:
            raise LaunchFileError(f'{where}: nested substitutions are not supported, in {text!r}')
        words = rest[start + 2:end].split()
        if not words or words[0] not in SUBSTITUTIONS:
            raise LaunchFileError(f'{where}: unsupported substitution {rest[start:end + 1]} '
                                  f'(this runner takes $(var NAME) and $(find-pkg-share PKG))')
        if len(words) != 2:
            raise LaunchFileError(f'{where}: {rest[start:end + 1]} takes exactly one argument')
        parts.append((words[0], words[1]))
        rest = rest[end + 1:]


# --- substitution and evaluation -----------------------------------------------------------------

def _substitute(text, configurations, share, where):
    pieces = []
    for kind, argument in _parse_substitutions(text, where):
        if kind is None:
            pieces.append(argument)
        elif kind == 'var':
            if argument not in configurations:
                raise LaunchFileError(f'{where}: $(var {argument}): no argument or let {argument} '
                                      f'(known: {", ".join(configurations) or "none"})')
            pieces.append(configurations[argument])
        else:
            try:
                pieces.append(str(share(argument)))
            except LaunchFileError as error:
                raise LaunchFileError(f'{where}: {error}') from None
    return ''.join(pieces)


def _condition_holds(attributes, substitute, where):
    for key, wanted in (('if', True), ('unless', False)):
        if key in attributes:
            value = substitute(attributes[key], key).strip().lower()
            if value not in TRUE + FALSE:
                raise LaunchFileError(f'{where}: {key}: {attributes[key]!r} is {value!r}, expected true, false, 1 or 0')
            return (value in TRUE) == wanted
    return True


def _node(attributes, substitute, where):
    name = substitute(attributes['name'], 'name') if 'name' in attributes else None
    if name is not None and not NODE_NAME.fullmatch(name):
        raise LaunchFileError(f'{where}: invalid node name {name!r}')
    namespace = None
    if 'namespace' in attributes:
        namespace = substitute(attributes['namespace'], 'namespace')
        namespace = namespace if namespace.startswith('/') else '/' + namespace
        if not NAMESPACE.fullmatch(namespace):
            raise LaunchFileError(f'{where}: invalid namespace {namespace!r}')
    files, parameters = [], []
    for number, entry in enumerate(attributes.get('param', ()), start=1):
        if 'from' in entry:
            files.append(substitute(entry['from'], f'param {number}: from'))
        else:
            value = _parameter_value(entry['value'], substitute, f'param {number} ({entry["name"]})', where)
            parameters.append((entry['name'], value))
    remaps = tuple((substitute(r['from'], f'remap {n}: from'), substitute(r['to'], f'remap {n}: to'))
                   for n, r in enumerate(attributes.get('remap', ()), start=1))
    return LaunchNode(substitute(attributes['pkg'], 'pkg'), substitute(attributes['exec'], 'exec'), name, namespace,
                      tuple(files), tuple(parameters), remaps)


def _parameter_value(value, substitute, what, where):
    """A parameter's value as launch_ros evaluates it (module docstring)."""
    if isinstance(value, (bool, int, float)):
        return value
    if isinstance(value, str):
        text = substitute(value, what)
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError:
            raise LaunchFileError(f'{where}: {what}: {text!r} is not YAML') from None
        if isinstance(value, SCALARS):
            return value
        if isinstance(value, list):
            return _uniform(value, what, where)
        raise LaunchFileError(f'{where}: {what}: {text!r} gives {type(value).__name__}, not a bool, int, float, '
                              'string or list (ros2 launch refuses it too; an empty string is written "\'\'")')
    # A list written as YAML: strings in it are read as YAML one by one, numbers widen to float.
    items = [yaml.safe_load(item) if isinstance(item, str) else item for item in value]
    if items and all(isinstance(item, (int, float)) and not isinstance(item, bool) for item in items):
        if any(isinstance(item, float) for item in items):
            items = [float(item) for item in items]
    return _uniform(items, what, where)


def _uniform(items, what, where):
    kinds = {type(item) for item in items}
    if not items or len(kinds) != 1 or not kinds <= set(SCALARS):
        raise LaunchFileError(f'{where}: {what}: {items!r} is not a non-empty list of one type '
                              '(bool, int, float or string), which ros2 launch requires')
    return list(items)


def write_inline_parameters(node, path):
    """Write ``node``'s :meth:`~LaunchNode.inline_parameters` to ``path``; returns ``path``.

    Each value as :func:`yaml_text` writes it, so that rcl reads back the type the launch file gave.
    """
    document = node.inline_parameters()
    (key, section), = document.items()
    lines = [f'{json.dumps(key)}:', '  ros__parameters:']
    lines += [f'    {json.dumps(name)}: {yaml_text(value)}' for name, value in section['ros__parameters'].items()]
    Path(path).write_text('\n'.join(lines) + '\n')
    return path


def yaml_text(value):
    """``value`` as YAML text that reads back with the same type: rcl's ``-p name:=TEXT``, or a launch argument.

    Parameters
    ----------
    value : bool, int, float, str or list of one of them

    Returns
    -------
    str
        Strings double-quoted (``"5"`` stays a string), floats with every digit and a dot.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return '.nan' if math.isnan(value) else ('.inf' if value > 0 else '-.inf')
        # repr keeps every digit. rcl reads 1e-06 as a double (strtod), YAML 1.1 readers need the dot: 1.0e-06.
        text = repr(value)
        return text if '.' in text else text.replace('e', '.0e')
    if isinstance(value, str):
        return json.dumps(value)  # double-quoted: a string even when it reads as a number or bool
    return '[' + ', '.join(yaml_text(item) for item in value) + ']'
