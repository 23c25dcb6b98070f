"""Ctrl-C and SIGTERM as KeyboardInterrupt, for every balbot node's main().

rclpy's own handlers shut the context down from inside the signal, which can
race an executor building its wait set and end in an RCLError traceback, and
leaves no live context to send a last command (zero torque, coast). Nodes
therefore call ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)``
and then :func:`interrupt_on_signals`, catch ``KeyboardInterrupt`` (with
``ExternalShutdownException``, as ros2/examples do), clean up, and shut down.
Installed explicitly because a shell starts background jobs with SIGINT
ignored, and Python then never raises KeyboardInterrupt for it.
"""

import signal


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def interrupt_on_signals():
    """Make SIGINT and SIGTERM raise KeyboardInterrupt in the main thread."""
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
