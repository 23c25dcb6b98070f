"""Sensor-to-output latency as a loop node sees it, in constant time per sample.

lqr_node stamps each torque with the stamp of the state it answers, and the
state carries the stamp of the IMU sample it came from, so ``now − stamp``
in the state callback is the loop's latency from sensor to torque (driver or
twin, estimator, two DDS hops, controller), without any recorder's hop.
qik_node measures the same stamp to the end of its serial write of the
command that answers it: the whole chain up to the Qik's wire.

A fixed-bin histogram (10 µs bins up to 100 ms, one overflow bin) keeps
every sample since start at one list increment each; percentiles are read
from it at the diagnostics rate, to within one bin.
"""

import math

from balbot_model import interface

__all__ = ['LatencyHistogram']


class LatencyHistogram:
    """Counts of latencies [s] in bins of ``resolution`` up to ``limit``.

    :param resolution: bin width [s].
    :param limit: upper end of the last regular bin [s]; longer ones share an overflow bin.
    """

    def __init__(self, resolution=1e-5, limit=0.1):
        self.resolution = resolution
        self.bins = int(round(limit / resolution))
        self.counts = [0] * (self.bins + 1)
        self.samples = 0
        self.maximum = 0.0

    def add(self, latency):
        """Count one latency [s]; a negative one (a clock mismatch) counts in the first bin."""
        index = int(latency / self.resolution) if latency > 0.0 else 0
        self.counts[min(index, self.bins)] += 1
        self.samples += 1
        if latency > self.maximum:
            self.maximum = latency

    def percentile(self, share):
        """The latency below which ``share`` (0-1) of the samples lie [s], to one bin; NaN if empty.

        The bin's upper edge: a conservative figure. The overflow bin reports the maximum.
        """
        if self.samples == 0:
            return math.nan
        wanted = share * self.samples
        seen = 0
        for index, count in enumerate(self.counts):
            seen += count
            if seen >= wanted and count:
                return self.maximum if index == self.bins else min((index + 1) * self.resolution, self.maximum)
        return self.maximum

    def record(self, health):
        """Report p50, p99, max and the count in ``health`` under the contract's ``KEY_LATENCY_*`` keys."""
        if self.samples:
            health.record(interface.KEY_LATENCY_P50, self.percentile(0.5))
            health.record(interface.KEY_LATENCY_P99, self.percentile(0.99))
            health.record(interface.KEY_LATENCY_MAX, self.maximum)
            health.record(interface.KEY_LATENCY_SAMPLES, self.samples)
