"""Every balbot node's ``main()``: start, spin until Ctrl-C or SIGTERM, release, exit.

One runner, so that every node behaves the same at its edges:

- a bad ``--params-file`` (missing, unreadable, not YAML) or a bad parameter
  ends the node with one line naming the problem and exit status 1, never a
  traceback;
- so does a ``--params-file`` over 1 MiB or not a regular file, refused
  before rcl's parser sees it (:func:`balbot_node.params_files.check_params_files`:
  that parser took 11.6 min of full CPU on 50 MB, deaf to SIGINT);
- once the node is built, what rcl applies silently is said, one WARN line
  each on the node's log: a params file's section that names no balbot node,
  a parameter of the node's own section that it does not declare, a ``-p``
  that the file's node section overrides
  (:func:`balbot_node.params_files.parameter_warnings`, which says which wins);
- ``use_sim_time`` is fixed at start-up (a run-time change is refused with
  the reason), and a node on ``/clock`` that hears none within 2 s says so
  (:mod:`balbot_node.sim_time`);
- SIGINT/SIGTERM end the spin between two callbacks
  (:mod:`balbot_model.shutdown`), then ``release(node)`` runs with the
  context still alive (zero torque, motors coasted, ports closed), then the
  node is destroyed;
- the process ends within ``STOP_DEADLINE`` of the signal even if the
  middleware's teardown hangs: with status 0 if the release was done, else 1;
  a release still running (a bag being closed) gets more time, never cut;
- the node spins on rclpy's EventsExecutor (docs/interfaces.md, "Nodes of the closed loop"),
  with what it built at start-up frozen out of the garbage collector
  (:func:`balbot_model.realtime.freeze_start_up_objects`: otherwise its first
  full collection stops it for up to 67 ms).
"""

import re
import sys

__all__ = ['run_node']


def run_node(name, factory, args=None, release=None, start_errors=()):
    """Run the node ``factory()`` builds; ``name`` prefixes the one-line error on a bad start.

    :param release: called with the node after the spin, before it is destroyed.
    :param start_errors: exception types besides ValueError and rclpy's ParameterException that mean
        a bad configuration (the recorder's BagError: an output path that exists).
    :returns: never; exits with status 0, or 1 after a bad start.
    """
    from balbot_node.params_files import check_params_files

    # What rcl will parse: rclpy.init reads sys.argv only when it is given no arguments.
    argv = sys.argv if args is None else args
    try:
        check_params_files(argv)  # before rclpy is even imported: a refused file costs no start-up time
    except ValueError as error:
        sys.exit(f'{name}: cannot start: {_one_line(error)}')

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor

    from balbot_model.realtime import freeze_start_up_objects
    from balbot_model.shutdown import exit_when_stop_stalls, spin_until_stopped, stop_on_signals
    from balbot_node.sim_time import guard_sim_time

    try:
        _init(rclpy, args)
    except Exception as error:  # rclpy raises its C layer's RCLError for a bad --params-file
        sys.exit(f'{name}: cannot start: {_one_line(error)}')
    stop_on_signals()
    # What a stalled stop exits with: 1 until the release, None (wait longer) while it runs, 0 once it is done.
    stalled_exit = [1]
    exit_when_stop_stalls(lambda: stalled_exit[0])
    node = None
    status = 0
    try:
        node = factory()
        _warn_about_parameters(node, argv)  # before the freeze, which collects what the check left behind
        guard_sim_time(node)
        freeze_start_up_objects()
        spin_until_stopped(EventsExecutor(), node, rclpy.ok)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException, *start_errors) as error:  # a bad parameter value or type
        print(f'{name}: bad parameter: {_one_line(error)}', file=sys.stderr)
        status = 1
    finally:
        if node is not None:
            stalled_exit[0] = None
            if release is not None:
                release(node)
            stalled_exit[0] = 0
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(status)


def _init(rclpy, args):
    """``rclpy.init`` without rclpy's signal handlers (:mod:`balbot_model.shutdown`).

    rcl logs its own "Failed to parse global arguments" line before raising;
    that logger is silenced meanwhile, so the caller's line is the only one.
    A ``--log-level rcl:=...`` given on the command line still applies.
    """
    from rclpy.logging import LoggingSeverity, get_logger_level, set_logger_level
    from rclpy.signals import SignalHandlerOptions

    level = get_logger_level('rcl')
    set_logger_level('rcl', LoggingSeverity.FATAL)
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    finally:
        if get_logger_level('rcl') == LoggingSeverity.FATAL:
            set_logger_level('rcl', level)


def _warn_about_parameters(node, argv):
    """One WARN on the node's log for each thing :func:`~balbot_node.params_files.parameter_warnings` finds."""
    from balbot_node.params_files import parameter_arguments, parameter_warnings

    if not parameter_arguments(argv):
        return  # nothing to look at (and a test's stand-in node need not be an rclpy one)
    logger = node.get_logger()
    for message in parameter_warnings(argv, node.get_fully_qualified_name(), node.has_parameter):
        logger.warning(message)


def _one_line(error):
    """An error message on one line, without the C source locations rcl appends."""
    return re.sub(r'\s*,?\s*at \S+\.c:\d+', '', ' '.join(str(error).split())).strip()
