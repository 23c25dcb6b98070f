"""A serial device emulated at the master end of a pseudo-terminal.

A thread owns the master fd and hands every byte it reads to
:meth:`PtyDevice.received`; a driver opens the slave end as it would open
``/dev/ttyACM0``. ``link`` is a symlink to the current slave, like a udev
rule's stable name: :meth:`PtyDevice.unplug` closes the pty (the driver's
next read or write fails as with a pulled cable) and :meth:`PtyDevice.plug`
makes a new pty and points the link at it.
"""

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
    """

    POLL_PERIOD = 0.002  # s between tick() calls while the line is idle

    def __init__(self, link):
        self.link = str(link)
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

    @property
    def is_plugged(self):
        return self.master is not None

    def send(self, data):
        """Bytes from the device to the driver; dropped when unplugged or nobody reads."""
        with self.lock:
            if self.master is None:
                return
            try:
                os.write(self.master, bytes(data))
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
            if master is None:
                time.sleep(self.POLL_PERIOD)
                self._tick()
                continue
            try:
                readable, _, _ = select.select([master], [], [], self.POLL_PERIOD)
            except (OSError, ValueError):
                continue  # closed by unplug() meanwhile
            data = b''
            if readable:
                with self.lock:
                    if self.master == master:
                        data = self._read(master)
            now = time.monotonic()
            with self.lock:
                if data:
                    self.received(data, now)
                self.tick(now)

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
