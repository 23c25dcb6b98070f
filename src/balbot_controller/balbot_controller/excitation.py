"""A known torque added to the balancing controller's, for identifying the robot (issue 26).

Plain Python; :mod:`balbot_controller.lqr_node` adds it to u = −Kx while an
experiment runs, and publishes it on ``excitation`` so that the recording
holds the signal itself (:mod:`balbot_analysis.identify` fits the robot's
parameters to the run).

The signal is a pseudo-random binary sequence (PRBS): ±``amplitude``,
switching on a clock of ``bit_time``, the bits of a maximum-length sequence
(``scipy.signal.max_len_seq``). Its power is flat up to about
0.44 / ``bit_time`` (−3 dB) and has its first null at 1 / ``bit_time``, so a
band of ``band`` Hz takes ``bit_time = 0.44 / band``. A PRBS excites every
frequency of the band at once with the smallest peak for its power, which is
what a robot that must keep balancing needs: the controller stays in
charge, and the excitation's peak is bounded by construction.

Safety, as the node applies it: the sum is saturated at the controller's
``max_torque`` like any other torque; the experiment only starts while the
controller is armed, and it ends on disarm, on a fall, and after
``duration``.
"""

import math

import numpy as np
from scipy.signal import max_len_seq

__all__ = ['BAND_PER_BIT', 'Excitation', 'bit_time_for_band']

BAND_PER_BIT = 0.443  # a PRBS's −3 dB frequency × its bit time (sinc² of the bit's hold)
SEQUENCE_BITS = 10  # register length: 1023 bits before it repeats (at 44 ms a bit, 45 s)


def bit_time_for_band(band):
    """The PRBS clock period [s] whose power is flat (within 3 dB) up to ``band`` [Hz]."""
    if not (math.isfinite(band) and band > 0.0):
        raise ValueError(f'excitation band must be a positive frequency, got {band!r} Hz')
    return BAND_PER_BIT / band


class Excitation:
    """One experiment: a PRBS of ``amplitude`` over ``band`` for ``duration``, from a start time.

    :param amplitude: the added total wheel torque's magnitude [N·m].
    :param band: the frequency up to which it excites evenly [Hz].
    :param duration: how long it runs [s].
    :param seed: chooses the register's initial state, so which stretch of the sequence runs.
    """

    def __init__(self, amplitude, band, duration, seed=1):
        for name, value in (('amplitude', amplitude), ('duration', duration)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'excitation {name} must be positive and finite, got {value!r}')
        self.amplitude = float(amplitude)
        self.bit_time = bit_time_for_band(band)
        self.duration = float(duration)
        register = np.random.default_rng(seed).integers(0, 2, SEQUENCE_BITS)
        register[0] = 1  # an all-zero register would stay zero
        self.bits = max_len_seq(SEQUENCE_BITS, state=register)[0].astype(float) * 2.0 - 1.0  # ±1
        self.start = None

    def begin(self, now):
        """Start at ``now`` [s] (the time base the caller will ask in)."""
        self.start = now

    @property
    def running(self):
        return self.start is not None

    def stop(self):
        self.start = None

    def value(self, now):
        """The torque to add at ``now`` [N·m]; 0 and stopped once ``duration`` is over (or before a start)."""
        if self.start is None:
            return 0.0
        elapsed = now - self.start
        if elapsed >= self.duration:
            self.stop()
            return 0.0
        bit = int(max(0.0, elapsed) // self.bit_time) % len(self.bits)
        return self.amplitude * float(self.bits[bit])
