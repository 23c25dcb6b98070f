"""An I2C bus across a process boundary: smbus2.SMBus's calls over a Unix socket.

The robot emulator (balbot_sim) holds an MPU-6050 register file in its own
process, where its physics is; imu_node, in another, reaches it through
:class:`SocketBus`, which has the three calls :class:`balbot_driver.mpu6050.Mpu6050`
makes of ``smbus2.SMBus`` and fails as the kernel's i2c-dev does, with an
``OSError`` carrying the errno (121, EREMOTEIO, for a NACK). imu_node opens one
when its ``bus_socket`` parameter names the socket.

One transaction is one SOCK_SEQPACKET message each way (the kernel keeps
the boundaries):

- request: 4 bytes, ``operation, address, register, argument``, the argument being
  the value to write or the number of bytes to read;
- reply: ``0`` and the data bytes, or ``1`` and the errno.

:class:`BusServer` answers after the time the transfer takes on a real bus
at ``clock_hz`` (start, address and register bytes, a repeated start for a
read, the data, the stop; 9 bits a byte with its acknowledge): a 14-byte
burst read is 156 bit times, 1.56 ms at the Raspberry Pi's default 100 kHz.
The register file latches its sample when the request arrives, as the chip
latches it when the read starts on the bus.
"""

import errno
import os
import socket
import struct
import threading
import time

__all__ = ['BusServer', 'SocketBus', 'transfer_bits']

READ_BYTE, WRITE_BYTE, READ_BLOCK = 1, 2, 3
MAX_BLOCK = 32  # smbus2's (and SMBus's) block limit
_REQUEST = struct.Struct('BBBB')
_OK, _FAILED = 0, 1


def transfer_bits(operation, length=1):
    """Bit times one transaction takes on the bus (9 per byte with its acknowledge, plus start/stop)."""
    if operation == WRITE_BYTE:
        return 1 + 3 * 9 + 1  # S, address+W, register, value, P
    data = length if operation == READ_BLOCK else 1
    return 1 + 2 * 9 + 1 + 9 + 9 * data + 1  # S, address+W, register, Sr, address+R, data, P


class SocketBus:
    """smbus2.SMBus's byte and block calls, served by a :class:`BusServer` on ``path``.

    A lost server (the emulator stopped) fails the call with the socket's OSError, as an unplugged
    bus would; the next call connects again, so a restarted emulator is found without a new bus.

    :param path: the server's socket.
    :param timeout: longest wait for one reply [s]; a late one fails with ETIMEDOUT.
    """

    def __init__(self, path, timeout=0.1):
        self.path, self.timeout = str(path), timeout
        self._socket = None

    def read_byte_data(self, i2c_addr, register, force=None):
        return self._transaction(READ_BYTE, i2c_addr, register, 0)[0]

    def write_byte_data(self, i2c_addr, register, value, force=None):
        self._transaction(WRITE_BYTE, i2c_addr, register, value & 0xFF)

    def read_i2c_block_data(self, i2c_addr, register, length, force=None):
        if not 0 < length <= MAX_BLOCK:
            raise ValueError(f'block length must be 1-{MAX_BLOCK}, got {length}')
        return list(self._transaction(READ_BLOCK, i2c_addr, register, length))

    def close(self):
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def _transaction(self, operation, address, register, argument):
        if self._socket is None:
            connection = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
            connection.settimeout(self.timeout)
            try:
                connection.connect(self.path)
            except OSError:
                connection.close()
                raise
            self._socket = connection
        try:
            self._socket.send(_REQUEST.pack(operation, address & 0x7F, register & 0xFF, argument))
            reply = self._socket.recv(MAX_BLOCK + 1)
        except TimeoutError:
            self.close()  # a reply may still come: it must not answer the next request
            raise OSError(errno.ETIMEDOUT, f'no reply from the I2C bus at {self.path}') from None
        except OSError:
            self.close()
            raise
        if not reply:
            self.close()
            raise OSError(errno.ECONNRESET, f'the I2C bus at {self.path} closed')
        if reply[0] == _FAILED:
            code = reply[1] if len(reply) > 1 else errno.EIO
            raise OSError(code, os.strerror(code))
        return reply[1:]


class BusServer:
    """Serves ``device`` (an object with smbus2.SMBus's byte and block calls) on a Unix socket.

    :param path: socket path to create (an old socket there is replaced).
    :param device: the register file, e.g. :class:`~balbot_driver.emulators.mpu6050_emulator.Mpu6050Emulator`;
        an OSError it raises goes back to the client with its errno.
    :param clock_hz: the bus clock whose transfer times to model [Hz]; None answers at once.
    """

    def __init__(self, path, device, clock_hz=None):
        if clock_hz is not None and not clock_hz > 0:
            raise ValueError(f'clock_hz must be > 0 Hz, got {clock_hz}')
        self.path, self.device, self.clock_hz = str(path), device, clock_hz
        self.transactions = 0
        self._listener = None
        self._running = False
        self._threads = []

    def start(self):
        if os.path.exists(self.path):
            os.unlink(self.path)
        self._listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._listener.bind(self.path)
        self._listener.listen(4)
        self._listener.settimeout(0.1)  # so that stop() is seen
        self._running = True
        self._spawn(self._accept)
        return self

    def stop(self):
        self._running = False
        for thread in self._threads:
            thread.join(timeout=2.0)
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        if os.path.exists(self.path):
            os.unlink(self.path)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _spawn(self, target, *args):
        thread = threading.Thread(target=target, args=args, name=f'{type(self).__name__}', daemon=True)
        self._threads.append(thread)
        thread.start()

    def _accept(self):
        while self._running:
            try:
                connection, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            connection.settimeout(0.1)
            self._spawn(self._serve, connection)

    def _serve(self, connection):
        with connection:
            while self._running:
                try:
                    request = connection.recv(_REQUEST.size + 1)
                except TimeoutError:
                    continue
                except OSError:
                    return
                if not request:
                    return  # the client closed
                started = time.monotonic()
                reply = self._answer(request)
                self.transactions += 1
                if self.clock_hz is not None and len(request) == _REQUEST.size:
                    _sleep_until(started + self._transfer_time(request))
                try:
                    connection.send(reply)
                except OSError:
                    return

    def _answer(self, request):
        if len(request) != _REQUEST.size:
            return bytes([_FAILED, errno.EINVAL])
        operation, address, register, argument = _REQUEST.unpack(request)
        try:
            if operation == READ_BYTE:
                data = [self.device.read_byte_data(address, register)]
            elif operation == WRITE_BYTE:
                self.device.write_byte_data(address, register, argument)
                data = []
            elif operation == READ_BLOCK and 0 < argument <= MAX_BLOCK:
                data = self.device.read_i2c_block_data(address, register, argument)
            else:
                return bytes([_FAILED, errno.EINVAL])
        except OSError as error:
            return bytes([_FAILED, (error.errno or errno.EIO) & 0xFF])
        return bytes([_OK, *data])

    def _transfer_time(self, request):
        operation, _, _, argument = _REQUEST.unpack(request)
        return transfer_bits(operation, argument) / self.clock_hz


def _sleep_until(deadline):
    remaining = deadline - time.monotonic()
    if remaining > 0.0:
        time.sleep(remaining)
