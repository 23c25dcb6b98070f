"""Spinning a node until Ctrl-C or SIGTERM, for every balbot node's main().

rclpy's own signal handlers shut the context down from inside the signal,
which can race an executor building its wait set and end in an RCLError
traceback, and leave no live context to send a last command (zero torque,
coast). Nodes therefore call ``rclpy.init(...,
signal_handler_options=SignalHandlerOptions.NO)`` and then
:func:`stop_on_signals`; their spin loop is :func:`spin_until_stopped`, and
after it returns they clean up with the context still alive.

A signal only notes the request: the loop ends between two callbacks, so a
callback (a torque computation, a serial write) is never cut off half-way,
and an executor running callbacks from C++ (rclpy's EventsExecutor) never
sees an exception it would log as fatal. The handlers are installed
explicitly because a shell starts background jobs with SIGINT ignored.

Nothing here imports rclpy: the executor is whatever object has
``add_node`` and ``spin_once(timeout_sec=...)``.
"""

import signal

# Longest an idle node waits before it notices a signal [s]. Needed anyway: in these Jazzy
# wheels EventsExecutor.spin_once() without a timeout busy-loops and never runs a callback.
SPIN_TIMEOUT = 0.1
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

_stop_requested = []  # the signals received since stop_on_signals()


def _note_signal(signum, frame):
    _stop_requested.append(signal.Signals(signum).name)


def stop_on_signals():
    """From now on SIGINT and SIGTERM ask :func:`spin_until_stopped` to return."""
    _stop_requested.clear()
    for signum in STOP_SIGNALS:
        signal.signal(signum, _note_signal)


def stop_requested():
    """The first stop signal received since :func:`stop_on_signals` ('SIGINT', 'SIGTERM'), else None."""
    return _stop_requested[0] if _stop_requested else None


def spin_until_stopped(executor, node, context_ok):
    """Run ``node``'s callbacks on ``executor`` until a stop signal, or ``context_ok()`` turns false."""
    executor.add_node(node)
    while stop_requested() is None and context_ok():
        executor.spin_once(timeout_sec=SPIN_TIMEOUT)
