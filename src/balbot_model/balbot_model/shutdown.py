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

A stop must also end the process, whatever the middleware does after it:
:func:`exit_when_stop_stalls` gives the whole stop a deadline. Once in CI a
node's teardown (destroying its DDS entities, shutting the context down) was
still running 10 s after SIGTERM; rclpy and the DDS layers have known rare
hangs there (ros2/rclpy#456, a futex in a capsule destructor). Past the
deadline the process prints where each thread was and exits at once (unless
its release, a bag being closed, is still running: that is never cut). The
watch sees the signal through :func:`signal.set_wakeup_fd`, which the C
handler writes even while the main thread is stuck in C++ and cannot run a
Python handler.

Nothing here imports rclpy: the executor is whatever object has
``add_node`` and ``spin_once(timeout_sec=...)``.
"""

import faulthandler
import os
import signal
import sys
import threading
import time

# Longest an idle node waits before it notices a signal [s]. Needed anyway: in these Jazzy
# wheels EventsExecutor.spin_once() without a timeout busy-loops and never runs a callback.
SPIN_TIMEOUT = 0.1
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
# Longest a stop may take, from the signal to the process's exit [s]. A normal one (end the spin,
# send the last command, destroy the node) takes well under 2 s on a loaded two-core machine.
STOP_DEADLINE = 5.0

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


def exit_when_stop_stalls(status, deadline=STOP_DEADLINE):
    """End the process ``deadline`` s after the first stop signal if it has not ended by itself.

    Call it from the main thread, with :func:`stop_on_signals`'s handlers installed.

    :param status: called when the deadline passes; returns the exit status to end with (a node
        whose last command went out has done its duty, and may report success), or None to give the
        process another ``deadline`` (a release in progress: a bag being closed is not cut off).
    """
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
    threading.Thread(target=_exit_after_deadline, args=(read_fd, status, deadline), name='stop-deadline',
                     daemon=True).start()


def _exit_after_deadline(read_fd, status, deadline):
    while os.read(read_fd, 1)[0] not in STOP_SIGNALS:
        pass
    code, waited = None, 0.0
    while code is None:
        time.sleep(deadline)
        waited += deadline
        code = status()
    print(f'still running {waited:g} s after the stop signal; exiting without the rest of the teardown. '
          'Where each thread was:', file=sys.stderr, flush=True)
    faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
    os._exit(code)
