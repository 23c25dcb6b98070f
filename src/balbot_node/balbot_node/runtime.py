"""Every balbot node's ``main()``: start, spin until Ctrl-C or SIGTERM, release, exit.

One runner, so that every node behaves the same at its edges:

- a bad ``--params-file`` (missing, unreadable, not YAML) or a bad parameter
  ends the node with one line naming the problem and exit status 1, never a
  traceback;
- SIGINT/SIGTERM end the spin between two callbacks
  (:mod:`balbot_model.shutdown`), then ``release(node)`` runs with the
  context still alive (zero torque, motors coasted, ports closed), then the
  node is destroyed;
- the node spins on rclpy's EventsExecutor (README, "Nodes of the closed loop").
"""

import sys

__all__ = ['run_node']


def run_node(name, factory, args=None, release=None):
    """Run the node ``factory()`` builds; ``name`` prefixes the one-line error on a bad start.

    :param release: called with the node after the spin, before it is destroyed.
    :returns: never; exits with status 0, or 1 after a bad start.
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    from balbot_model.shutdown import spin_until_stopped, stop_on_signals

    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as error:  # rclpy raises its C layer's RCLError for a bad --params-file
        sys.exit(f'{name}: cannot start: {_one_line(error)}')
    stop_on_signals()
    node = None
    status = 0
    try:
        node = factory()
        spin_until_stopped(EventsExecutor(), node, rclpy.ok)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:  # a bad parameter value or type
        print(f'{name}: bad parameter: {_one_line(error)}', file=sys.stderr)
        status = 1
    finally:
        if node is not None:
            if release is not None:
                release(node)
            node.destroy_node()
        rclpy.try_shutdown()
    sys.exit(status)


def _one_line(error):
    return ' '.join(str(error).split())
