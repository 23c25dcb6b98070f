"""Timing policies shared by the drivers: retry backoff and input freshness.

Both take the current time as an argument (seconds on any monotonic clock),
so they are tested without sleeping.
"""


class Backoff:
    """Exponential retry delay: ``initial``, doubling per failure up to ``maximum``.

    :param initial: delay after the first failure [s].
    :param maximum: longest delay [s].
    """

    def __init__(self, initial, maximum):
        if not 0.0 < initial <= maximum:
            raise ValueError(f'backoff needs 0 < initial <= maximum, got {initial}, {maximum}')
        self.initial, self.maximum = initial, maximum
        self.delay = 0.0
        self.next_attempt = float('-inf')
        self.failures = 0

    def ready(self, now):
        """True when the next attempt is due."""
        return now >= self.next_attempt

    def failed(self, now):
        """Record a failed attempt; the next one waits longer."""
        self.failures += 1
        self.delay = self.initial if self.delay == 0.0 else min(2.0 * self.delay, self.maximum)
        self.next_attempt = now + self.delay

    def succeeded(self):
        """Record a success; the next failure starts from ``initial`` again."""
        self.failures = 0
        self.delay = 0.0
        self.next_attempt = float('-inf')


class Freshness:
    """Age of the latest accepted input against a timeout.

    :param timeout: age above which the input is stale [s].
    """

    def __init__(self, timeout):
        if not timeout > 0.0:
            raise ValueError(f'timeout must be > 0 s, got {timeout}')
        self.timeout = timeout
        self.last = None

    def received(self, now):
        self.last = now

    def forget(self):
        """Treat the input as never received (e.g. after a reconnect)."""
        self.last = None

    def age(self, now):
        """Seconds since the latest input, infinite if none."""
        return float('inf') if self.last is None else now - self.last

    def fresh(self, now):
        return self.age(now) <= self.timeout
