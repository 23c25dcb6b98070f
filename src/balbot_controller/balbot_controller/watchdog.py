"""Staleness of the state stream, on the receiving node's clock."""


class Watchdog:
    """Expires when nothing was fed for longer than ``timeout`` [s]."""

    def __init__(self, timeout):
        self.timeout = timeout
        self.last_fed = None

    def feed(self, now):
        """Note an input at ``now`` [s]."""
        self.last_fed = now

    def expired(self, now):
        """True before the first input and once the input is older than ``timeout``."""
        return self.last_fed is None or now - self.last_fed > self.timeout
