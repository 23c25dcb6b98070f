"""The exceptions of balbot's graph-side tools, in one place."""

__all__ = ['GraphError', 'NotReadyError']


class GraphError(RuntimeError):
    """A node, service or parameter that a tool needs is absent or refused."""


class NotReadyError(TimeoutError):
    """The loop did not come up: the message names the missing link and its node."""
