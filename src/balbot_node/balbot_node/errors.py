"""The exceptions of balbot's graph-side tools, in one place."""

__all__ = ['GraphError', 'NotReadyError', 'OperatorError']


class GraphError(RuntimeError):
    """A node, service or parameter that a tool needs is absent or refused."""


class NotReadyError(TimeoutError):
    """The loop did not come up: the message names the missing link and its node."""


class OperatorError(Exception):
    """An operator command failed (``./balbot op``); the message is the one line the operator sees."""
