"""A serial port that may disappear: open, notice the loss, reopen with backoff.

A USB adapter that is pulled, or a board that resets, makes pyserial raise
``serial.SerialException``, a bare ``OSError`` or ``termios.error`` on the
next read, write or buffer flush. The caller reports that with :meth:`SerialLink.lost`; the next
:meth:`SerialLink.connect` after the backoff delay opens the port again,
by name, so a udev symlink that now points to a new device is followed.
"""

import termios

import serial

from balbot_driver.timing import Backoff

#: what a vanished or unusable port raises; pyserial lets termios.error (not an OSError) through
#: from reset_input_buffer() and flush()
PORT_ERRORS = (serial.SerialException, OSError, termios.error)


class SerialLink:
    """One serial port by name, reopened with backoff after a loss.

    :param path: device path, e.g. ``/dev/ttyACM0`` or a udev symlink.
    :param baud: baud rate [bit/s].
    :param timeout: read timeout [s]; bounds every reply wait.
    :param backoff: :class:`balbot_driver.timing.Backoff` between attempts.
    :param opener: ``serial.Serial``-like factory (tests may pass another).
    """

    def __init__(self, path, baud, timeout, backoff=None, opener=serial.Serial):
        self.path, self.baud, self.timeout = path, baud, timeout
        self.backoff = backoff or Backoff(0.1, 2.0)
        self.opener = opener
        self.port = None
        self.last_error = None
        self.connections = 0

    @property
    def is_open(self):
        return self.port is not None

    def describe(self):
        return f'{self.path} at {self.baud} baud'

    def connect(self, now):
        """Open the port if it is closed and a retry is due; True when just opened."""
        if self.port is not None or not self.backoff.ready(now):
            return False
        try:
            self.port = self.opener(self.path, self.baud, timeout=self.timeout, write_timeout=1.0, exclusive=True)
        except PORT_ERRORS as error:
            self.last_error = f'cannot open {self.describe()}: {error}'
            self.backoff.failed(now)
            return False
        self.backoff.succeeded()
        self.connections += 1
        return True

    def lost(self, error, now):
        """The port failed with ``error``: close it and retry after the backoff."""
        self.last_error = f'lost {self.describe()}: {error}'
        self.close()
        self.backoff.failed(now)

    def close(self):
        if self.port is not None:
            try:
                self.port.close()
            except PORT_ERRORS:
                pass  # already gone: nothing left to release
            self.port = None
