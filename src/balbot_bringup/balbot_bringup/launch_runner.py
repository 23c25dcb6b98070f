"""launch_runner: start a launch file's nodes as processes, for the pip path where ``ros2 launch`` is not installable.

::

    launch_runner twin.launch.yaml [name:=value ...]     # ./balbot launch twin.launch.yaml ...
    launch_runner path/to/file.launch.yaml --show-args

The file is read by :mod:`balbot_bringup.launch_file`, which refuses anything
outside the subset balbot's files use, so ``ros2 launch balbot_bringup
twin.launch.yaml`` and this runner start the same graph. A bare file name is
looked up in balbot_bringup's ``share/launch``; a path also works.

Each node's executable is found as ``ros2 run`` finds it,
``<prefix of the package in the ament index>/lib/<package>/<executable>``, and
every one is found before the first starts, so a missing package stops the
launch with its name and nothing running. The exceptions are
:data:`NO_PIP_WHEEL`, the ROS packages the pip path cannot install
(robot_state_publisher, joint_state_publisher): their nodes are left out with
one line saying so, and the graph runs without TF. A node's ``name``/``value``
parameters are written to a parameter file keyed by its full name and passed
last, as launch_ros does, so that they override the robot file's section for
that node. The nodes start in the file's order as
:class:`~balbot_node.processes.NodeProcess` es, each in its own session with its
output in a log file (``BALBOT_LOG_DIR``, default ``/tmp/balbot-logs``); the
runner prints each one's pid and log.

Ctrl-C or SIGTERM stops them all with SIGINT, as Ctrl-C stops a node, in the
reverse order of their start: the recorder, started first, stops last and keeps
what the others sent until then. A second Ctrl-C kills what is still running.
When a node exits by itself the others are stopped the same way, the runner
prints the node's exit code and the end of its log, and exits 1. Exit status 0
means every node stopped as asked (exit 0, or ended by the SIGINT itself when it
came before the node had its handler, while it was still starting); 2 is a
launch file or argument the runner refuses (one line naming the file and the
thing).

Unlike ``ros2 launch``, an argument the file does not declare is an error, and
node output goes to the log files, not the terminal.
"""

import argparse
import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from balbot_bringup import launch_file
from balbot_bringup.launch_file import LaunchFileError
from balbot_node.processes import NodeProcess

__all__ = ['Launch', 'LaunchedNode', 'command', 'executable', 'main', 'package_prefix']

STOP_TIMEOUT = 10.0  # s a node gets after SIGINT before it is killed (NodeProcess's own default)
LOG_TAIL = 15  # lines of a dead node's log to print
# Exit codes of a node that stopped as asked: 0, or the SIGINT itself when it came before the node's own
# handler was in place (a node still importing when Ctrl-C came).
STOPPED = (0, -signal.SIGINT)
# ROS packages with no wheel for the pip path (REFERENCE §3): where one is not installed, its nodes are left
# out, with one line saying so; on the robot (apt) they are installed and run. Any other missing package
# still stops the launch.
NO_PIP_WHEEL = ('joint_state_publisher', 'robot_state_publisher')


def package_prefix(package):
    """The install prefix of ``package`` in the ament index, as ``ros2 run`` looks it up.

    Raises
    ------
    LaunchFileError
        The package is not in the ament index.
    """
    from ament_index_python.packages import get_package_prefix

    return launch_file.from_ament_index(get_package_prefix, package,
                                        'is the workspace sourced? on the pip path it may have no wheel')


def executable(package, name, prefix=package_prefix):
    """``<prefix>/lib/<package>/<name>``, checked to be an executable file.

    Parameters
    ----------
    package, name : str
        A node's ``pkg`` and ``exec``.
    prefix : callable, optional
        ``prefix(package) -> path``; default the ament index.

    Raises
    ------
    LaunchFileError
        No such package, or no such executable in it (the message lists the ones there are).
    """
    folder = Path(prefix(package)) / 'lib' / package
    path = folder / name
    if path.is_file() and os.access(path, os.X_OK):
        return path
    there = sorted(p.name for p in folder.iterdir() if p.is_file() and os.access(p, os.X_OK)) if folder.is_dir() else []
    raise LaunchFileError(f'package {package} has no executable {name} in {folder} '
                          f'(it has: {", ".join(there) or "none"})')


def command(node, prefix=package_prefix, inline_file=None):
    """The command line of a :class:`~balbot_bringup.launch_file.LaunchNode`: its executable and ROS arguments.

    ``inline_file`` is where its inline parameters were written
    (:func:`balbot_bringup.launch_file.write_inline_parameters`).
    """
    return [str(executable(node.package, node.executable, prefix)), *node.ros_arguments(inline_file)]


class LaunchedNode(NodeProcess):
    """A :class:`~balbot_node.processes.NodeProcess` that runs a launch file's command line.

    NodeProcess starts ``python -m <module>``; a launch file names a package and an executable, so
    this starts the given command instead and keeps NodeProcess's stop (SIGINT, then SIGKILL after
    the timeout), kill and log.

    Parameters
    ----------
    node : LaunchNode
        What the file says.
    argv : list of str
        Its command line (:func:`command`).
    log_dir : str or Path, optional
        Where the log goes; default ``BALBOT_LOG_DIR`` or ``/tmp/balbot-logs``, as NodeProcess.
    """

    def __init__(self, node, argv, log_dir=None):
        self.node = node
        self.module = node.label  # NodeProcess's name for the process in messages
        self.command = list(argv)
        log_dir = _log_dir(log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'{node.label}-{time.monotonic_ns()}.log'
        self._log = open(self.log_path, 'w')
        self.process = subprocess.Popen(self.command, stdout=self._log, stderr=subprocess.STDOUT,
                                        start_new_session=True)


class Launch:
    """The processes of one :class:`~balbot_bringup.launch_file.LaunchDescription`.

    Parameters
    ----------
    description : LaunchDescription
        From :func:`balbot_bringup.launch_file.load`.
    log_dir : str or Path, optional
        For the nodes' logs (see :class:`LaunchedNode`).
    prefix : callable, optional
        ``prefix(package) -> path`` for the executables; default the ament index.
    """

    def __init__(self, description, log_dir=None, prefix=package_prefix):
        self.log_dir = log_dir
        # Every executable before the first start: a missing one must leave nothing running.
        self.left_out = []  # packages the pip path cannot install, whose nodes run only where they are
        nodes, self.commands = [], []
        for node in description.nodes:
            if node.package in NO_PIP_WHEEL and not _installed(node.package, prefix):
                self.left_out.append(node.package)
                continue
            try:
                self.commands.append(command(node, prefix, self._inline_file(node)))
            except LaunchFileError as error:
                raise LaunchFileError(f'{description.path.name}: node {node.label}: {error}') from None
            nodes.append(node)
        if not nodes:
            raise LaunchFileError(f'{description.path.name}: no node to start with these arguments')
        self.description = dataclasses.replace(description, nodes=tuple(nodes))
        self.nodes = []

    def _inline_file(self, node):
        """Where ``node``'s inline parameters go, written now (None when it has none), as launch_ros does."""
        if not node.parameters:
            return None
        folder = _log_dir(self.log_dir)
        folder.mkdir(parents=True, exist_ok=True)
        return launch_file.write_inline_parameters(node, folder / f'{node.label}-{time.monotonic_ns()}-params.yaml')

    def start(self, report=None):
        """Start every node in the file's order; returns the :class:`LaunchedNode` s.

        Parameters
        ----------
        report : callable, optional
            Called with one line per started node (label, pid, log).
        """
        try:
            for node, argv in zip(self.description.nodes, self.commands, strict=True):
                launched = LaunchedNode(node, argv, self.log_dir)
                self.nodes.append(launched)
                if report:
                    report(f'started {node.label} (pid {launched.process.pid}), log {launched.log_path}')
        except OSError:
            self.stop()
            raise
        return list(self.nodes)

    def exited(self):
        """The nodes that are no longer running."""
        return [node for node in self.nodes if not node.alive()]

    def wait(self):
        """Block until a node exits; returns those that have.

        Blocks in ``waitid`` (nothing polls); a signal whose handler raises, as Ctrl-C's
        KeyboardInterrupt does, ends the wait.
        """
        ours = {node.process.pid for node in self.nodes}
        while True:
            exited = self.exited()
            if exited:
                return exited
            # WNOWAIT leaves the child for Popen to reap; a child that is not a node is reaped here.
            info = os.waitid(os.P_ALL, 0, os.WEXITED | os.WNOWAIT)
            if info is not None and info.si_pid not in ours:
                os.waitpid(info.si_pid, 0)

    def stop(self, timeout=STOP_TIMEOUT):
        """SIGINT every node, the last started first, each waited for; returns ``{label: exit code}``.

        A KeyboardInterrupt meanwhile (a second Ctrl-C) kills the rest without waiting.
        """
        codes = {}
        pending = list(reversed(self.nodes))
        try:
            while pending:
                node = pending[0]
                codes[node.node.label] = node.stop(timeout=timeout)
                pending.pop(0)
        except KeyboardInterrupt:
            for node in pending:
                if node.alive():
                    node.kill()
                codes[node.node.label] = node.stop(timeout=0)  # gone already: closes the log, returns the code
        return codes


def _log_dir(log_dir):
    return Path(log_dir or os.environ.get('BALBOT_LOG_DIR', '/tmp/balbot-logs'))


def _installed(package, prefix):
    try:
        prefix(package)
    except LaunchFileError:
        return False
    return True


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _say(line):
    print(f'[launch_runner] {line}', flush=True)


def _tail(path, lines=LOG_TAIL):
    text = Path(path).read_text(errors='replace').splitlines()
    return '\n'.join('    ' + line for line in text[-lines:])


def _show_arguments(path):
    for argument in launch_file.declared_arguments(path):
        default = '(required)' if argument.default is None else f"(default: '{argument.default}')"
        print(f"    '{argument.name}':\n        {argument.description}\n        {default}")


def main(argv=None):
    """Run a launch file until Ctrl-C, SIGTERM or a node's exit; returns the exit status."""
    parser = argparse.ArgumentParser(prog='launch_runner', description=__doc__.splitlines()[0])
    parser.add_argument('file', help='a .launch.yaml path, or a file name in balbot_bringup share/launch')
    parser.add_argument('arguments', nargs='*', metavar='name:=value', help='launch arguments, as ros2 launch')
    parser.add_argument('-s', '--show-args', action='store_true', help="print the file's arguments and exit")
    options = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        path = launch_file.locate(options.file)
        if options.show_args:
            _show_arguments(path)
            return 0
        description = launch_file.load(path, launch_file.parse_cli_arguments(options.arguments))
        launch = Launch(description)
    except LaunchFileError as error:
        print(f'launch_runner: {error}', file=sys.stderr)
        return 2
    # Both stop the launch, even when this process was started with SIGINT ignored (a shell's `&`):
    # the nodes then inherit the default disposition, not the ignored one.
    if launch.left_out:
        _say(f'{", ".join(launch.left_out)}: not installed (no pip wheel), running without '
             f'{"them" if len(launch.left_out) > 1 else "it"}: no TF from this graph')
    previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    died = []
    try:
        launch.start(_say)
        died = launch.wait()
        for node in died:
            _say(f'{node.node.label} exited with code {node.process.returncode}; stopping the others. '
                 f'End of {node.log_path}:\n{_tail(node.log_path)}')
    except KeyboardInterrupt:
        _say('stopping')
    finally:
        codes = launch.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    _say('exit codes: ' + ', '.join(f'{label} {code}' for label, code in codes.items()))
    return 1 if died or any(code not in STOPPED for code in codes.values()) else 0


if __name__ == '__main__':
    sys.exit(main())
