"""A serial device emulated at the master end of a pseudo-terminal.

A thread owns the master fd and hands every byte it reads to
:meth:`PtyDevice.received`; a driver opens the slave end as it would open
``/dev/ttyACM0``. ``link`` is a symlink to the current slave, like a udev
rule's stable name: :meth:`PtyDevice.unplug` closes the pty (the driver's
next read or write fails as with a pulled cable) and :meth:`PtyDevice.plug`
makes a new pty and points the link at it.

A pty moves bytes at once; a UART moves ten bits a byte (start, eight data
bits, stop) at its baud rate. With ``baud`` given, the device models the line:
a byte from the driver reaches :meth:`PtyDevice.received` once its last bit
would have arrived, and a reply reaches the driver once it would have been
sent, each direction one byte after the other. The robot emulator
(balbot_sim) needs that, so that the loop's latency includes what the serial
lines cost on the robot.
"""

import collections
import errno
import os
import pty
import select
import threading
import time
import tty


class PtyDevice:
    """Base class: subclasses implement :meth:`received` and may override :meth:`tick`.

    :param link: path of the stable symlink to create (its directory must exist).
    :param baud: the line's rate [bit/s] to model, or None for a pty's instant bytes.
    """

    POLL_PERIOD = 0.002  # s between tick() calls while the line is idle
    BITS_PER_BYTE = 10  # start, 8 data, stop (8N1)

    def __init__(self, link, baud=None):
        if baud is not None and not baud > 0:
            raise ValueError(f'baud must be > 0 bit/s, got {baud}')
        self.link = str(link)
        self.byte_time = self.BITS_PER_BYTE / baud if baud else 0.0  # [s]
        self._arriving = collections.deque()  # (due, byte) from the driver, still on the line
        self._leaving = collections.deque()  # (due, bytes) to the driver, still on the line
        self._line_in_free = self._line_out_free = 0.0  # when each direction's last byte is through
        self.lock = threading.RLock()
        self.master = None
        self.slave = None
        self.slave_path = None
        self.plugs = 0
        self._running = False
        self._thread = None

    def start(self):
        self.plug()
        self._running = True
        self._thread = threading.Thread(target=self._serve, name=type(self).__name__, daemon=True)
        self._thread.start()
        return self

    def stop(self):
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.unplug()
        if os.path.islink(self.link):
            os.unlink(self.link)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def plug(self):
        """Create a new pty and point :attr:`link` at its slave."""
        with self.lock:
            self.unplug()
            master, slave = pty.openpty()
            tty.setraw(slave)  # no echo or line editing before the driver configures the port
            os.set_blocking(master, False)
            self.master, self.slave = master, slave
            self.slave_path = os.ttyname(slave)
            temporary = f'{self.link}.new'
            if os.path.lexists(temporary):
                os.unlink(temporary)
            os.symlink(self.slave_path, temporary)
            os.replace(temporary, self.link)
            self.plugs += 1
            self.plugged()

    def unplug(self):
        """Close the pty: the driver's port now fails like a pulled cable."""
        with self.lock:
            for fd in (self.master, self.slave):
                if fd is not None:
                    os.close(fd)
            self.master = self.slave = None
            self._arriving.clear()
            self._leaving.clear()

    @property
    def is_plugged(self):
        return self.master is not None

    def send(self, data, after=0.0):
        """Bytes from the device to the driver; dropped when unplugged or nobody reads.

        :param after: the device starts sending this long from now [s] (its own processing time).
            With a modelled line the bytes then take their transmission time too.
        """
        with self.lock:
            if self.master is None:
                return
            if not self.byte_time and not after:
                self._write(bytes(data))
                return
            start = max(time.monotonic() + after, self._line_out_free)
            self._line_out_free = start + len(data) * self.byte_time
            self._leaving.append((self._line_out_free, bytes(data)))

    def _write(self, data):
        try:
            os.write(self.master, data)
        except BlockingIOError:
            pass  # the driver's input buffer is full: a UART would drop these too

    def received(self, data, now):
        """Bytes from the driver, as they arrive."""
        raise NotImplementedError

    def tick(self, now):
        """Called every :attr:`POLL_PERIOD` or after each read, for time-driven behaviour."""

    def plugged(self):
        """Called (with the lock held) after each :meth:`plug`."""

    def _serve(self):
        while self._running:
            with self.lock:
                master = self.master
                wait = self._until_due(time.monotonic())
            if master is None:
                time.sleep(self.POLL_PERIOD)
                self._tick()
                continue
            try:
                readable, _, _ = select.select([master], [], [], wait)
            except (OSError, ValueError):
                continue  # closed by unplug() meanwhile
            data = b''
            if readable:
                with self.lock:
                    if self.master == master:
                        data = self._read(master)
            now = time.monotonic()
            with self.lock:
                if data and self.byte_time:
                    self._on_the_line(data, now)
                    data = b''
                data += self._arrived(now)
                if data:
                    self.received(data, now)
                self._sent(now)
                self.tick(now)

    def _on_the_line(self, data, now):
        """Queue bytes just written by the driver: each arrives one byte time after the one before."""
        due = max(now, self._line_in_free)
        for byte in data:
            due += self.byte_time
            self._arriving.append((due, byte))
        self._line_in_free = due

    def _arrived(self, now):
        """The queued bytes whose last bit is in by ``now``."""
        arrived = bytearray()
        while self._arriving and self._arriving[0][0] <= now:
            arrived.append(self._arriving.popleft()[1])
        return bytes(arrived)

    def _sent(self, now):
        while self._leaving and self._leaving[0][0] <= now and self.master is not None:
            self._write(self._leaving.popleft()[1])

    def _until_due(self, now):
        """How long the serve loop may wait for input: until the next byte is due, at most POLL_PERIOD."""
        due = [queue[0][0] for queue in (self._arriving, self._leaving) if queue]
        return max(0.0, min([self.POLL_PERIOD, *(d - now for d in due)]))

    def _tick(self):
        with self.lock:
            self.tick(time.monotonic())

    @staticmethod
    def _read(master):
        try:
            return os.read(master, 4096)
        except BlockingIOError:
            return b''
        except OSError as error:
            if error.errno == errno.EIO:  # no slave open at the moment
                time.sleep(PtyDevice.POLL_PERIOD)
                return b''
            raise
