"""A wheel-encoder microcontroller speaking the ROSArduinoBridge protocol, on a pty.

``e\\r`` answers ``<left> <right>\\r\\n``, ``r\\r`` zeroes the counts and
answers ``OK``, anything else ``Invalid Command``. The counts move at
settable rates (counts per second) so that the driver sees wheels turn.

Faults are queued per reply with :meth:`EncoderBoardEmulator.inject`:
``garbage`` (bytes that are no counts line), ``partial`` (a line cut off
before its ending), ``drop`` (no reply) and ``jump`` (one reply with the
left count off by ``JUMP_COUNTS``, as a corrupted digit would give). With
``reset_on_plug`` the counts restart from zero at every :meth:`plug`, as an
Arduino does when its USB port is opened.
"""

import collections
import time

from balbot_driver.emulators.pty_device import PtyDevice
from balbot_driver.encoder_protocol import format_counts

FAULTS = ('garbage', 'partial', 'drop', 'jump')
GARBAGE = b'\x9b\xfe7x\x00 -\r\n'
JUMP_COUNTS = 1_000_000


class EncoderBoardEmulator(PtyDevice):
    """Emulated encoder board behind ``link``.

    :param link: stable symlink path the driver opens.
    :param counts: initial (left, right) counts.
    :param rates: (left, right) count rates [counts/s].
    :param reset_on_plug: zero the counts at every plug (Arduino auto-reset).
    :param baud: the serial line's rate to model [bit/s] (:class:`PtyDevice`), None for instant bytes.
    :param processing_time: from a command's last byte to the reply's first [s] (the firmware's loop).
    """

    def __init__(self, link, counts=(0, 0), rates=(0.0, 0.0), reset_on_plug=False, baud=None, processing_time=0.0):
        super().__init__(link, baud)
        self.processing_time = processing_time
        self._base = [float(c) for c in counts]
        self._rates = [float(r) for r in rates]
        self._since = time.monotonic()
        self.reset_on_plug = reset_on_plug
        self.faults = collections.deque()
        self.requests = 0
        self.replies = []  # (time, bytes) of every reply sent
        self._line = bytearray()

    def counts(self, now=None):
        """Current (left, right) counts as the firmware holds them (integers)."""
        with self.lock:
            elapsed = (time.monotonic() if now is None else now) - self._since
            return tuple(int(base + rate * elapsed) for base, rate in zip(self._base, self._rates, strict=True))

    def set_motion(self, counts=None, rates=None):
        """Set the counts now and/or the rates from now on."""
        with self.lock:
            now = time.monotonic()
            current = self.counts(now) if counts is None else counts
            self._base = [float(c) for c in current]
            self._since = now
            if rates is not None:
                self._rates = [float(r) for r in rates]

    def inject(self, fault, replies=1):
        """Spoil the next ``replies`` replies with ``fault`` (one of :data:`FAULTS`)."""
        if fault not in FAULTS:
            raise ValueError(f'fault must be one of {FAULTS}, got {fault!r}')
        with self.lock:
            self.faults.extend([fault] * replies)

    def reset_counts(self, now):
        """Zero both counts, as ``r`` and an Arduino's reset do."""
        self._base, self._since = [0.0, 0.0], now

    def plugged(self):
        self._line.clear()
        if self.reset_on_plug:
            self.reset_counts(time.monotonic())

    def received(self, data, now):
        for byte in data:
            if byte == ord('\r'):
                self._command(bytes(self._line).strip(), now)
                self._line.clear()
            elif byte != ord('\n') and len(self._line) < 64:
                self._line.append(byte)

    def _command(self, command, now):
        if command == b'e':
            self.requests += 1
            self._reply(format_counts(*self.counts(now)), now)
        elif command == b'r':
            self.reset_counts(now)
            self._reply(b'OK\r\n', now)
        elif command:
            self._reply(b'Invalid Command\r\n', now)

    def _reply(self, line, now):
        fault = self.faults.popleft() if self.faults else None
        if fault == 'drop':
            return
        if fault == 'garbage':
            line = GARBAGE
        elif fault == 'partial':
            line = line[: max(1, len(line) // 2)]
        elif fault == 'jump':
            left, right = self.counts(now)
            line = format_counts(left + JUMP_COUNTS, right)
        self.replies.append((now, line))
        self.send(line, self.processing_time)
