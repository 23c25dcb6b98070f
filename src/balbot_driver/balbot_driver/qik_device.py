"""A Pololu Qik 2s9v1 on an open serial port: start-up, motor commands, queries.

The port is anything with pyserial's ``write``, ``read(size)`` (returning
fewer bytes on timeout), ``flush`` and ``reset_input_buffer``. A lost port
shows up as ``serial.SerialException`` or ``OSError`` from those calls; this
class lets them through so that the caller can reconnect.
"""

from balbot_driver import qik_protocol as qp


class QikError(RuntimeError):
    """The Qik did not answer, or answered something it should not."""


class QikDevice:
    """Commands and queries for one Qik on ``port``.

    :param port: an open pyserial-like port whose read timeout bounds each reply.
    :param protocol: ``'compact'`` or ``'pololu'``.
    :param device_id: Qik device id for the Pololu protocol (default 9).
    :param crc: append CRC-7 bytes (the CRC jumper is fitted).
    :param name: how errors name the port, e.g. ``'/dev/serial0 at 38400 baud'``.
    """

    def __init__(self, port, protocol='compact', device_id=qp.DEFAULT_DEVICE_ID, crc=False, name='the port'):
        self.port = port
        self.protocol = protocol
        self.device_id = device_id
        self.crc = crc
        self.name = name

    def send(self, command, data=()):
        """Write one command's frame; returns its length in bytes."""
        frame = qp.frame(command, data, self.protocol, self.device_id, self.crc)
        self.port.write(frame)
        return len(frame)

    def query(self, command, data=(), what='reply'):
        """Send a command that answers one byte; returns it."""
        self.port.reset_input_buffer()
        self.send(command, data)
        reply = self.port.read(1)
        if len(reply) != 1:
            raise QikError(
                f'no {what} from the Qik on {self.name} (command 0x{command:02X}): check power, '
                f'TX/RX wiring, a common ground, the baud rate (at most {qp.MAX_BAUD}), the '
                f'{self.protocol} protocol and, with the CRC jumper fitted, crc=true'
            )
        return reply[0]

    def autobaud(self):
        """Send 0xAA so a Qik in automatic baud detection locks onto our baud rate."""
        self.port.write(bytes([qp.AUTOBAUD]))
        self.port.flush()

    def firmware_version(self):
        """'1' or '2'; raises :class:`QikError` on silence or anything else."""
        version = self.query(qp.GET_FIRMWARE_VERSION, what='firmware version')
        if version not in (ord('1'), ord('2')):
            raise QikError(
                f'the device on {self.name} answered 0x{version:02X} to the firmware version query; '
                "a Qik 2s9v1 answers '1' or '2'"
            )
        return chr(version)

    def error_byte(self):
        """The error byte, or None when what came back cannot be the Qik's answer alone.

        Reading it clears it on the Qik. Garbage on the line once read as a
        false ``data_overrun``: a byte with the unused bits 0-2 set, or with
        more bytes already behind it (the Qik answers exactly one), is no
        error byte; the input is discarded and None returned.
        """
        value = self.query(qp.GET_ERROR_BYTE, what='error byte')
        if value & qp.UNUSED_ERROR_BITS or getattr(self.port, 'in_waiting', 0):
            self.port.reset_input_buffer()
            return None
        return value

    def get_parameter(self, number):
        value = self.query(qp.GET_PARAMETER, (number,), what=f'value of parameter {number}')
        if value > qp.PARAMETER_MAXIMA.get(number, -1):
            raise QikError(f'parameter {number} read back as {value}, outside its range')
        return value

    def set_parameter(self, number, value):
        """Write one configuration parameter (an EEPROM write)."""
        result = self.query(qp.SET_PARAMETER, (number, value, *qp.SET_PARAMETER_FORMAT_BYTES), what='set result')
        if result != 0:
            meaning = qp.SET_PARAMETER_RESULTS.get(result, 'unknown result')
            raise QikError(f'setting parameter {number} to {value} failed: {result} ({meaning})')

    def configure(self, wanted):
        """Make the configuration parameters equal ``wanted`` ({number: value}).

        Reads each one and writes only those that differ: each write costs
        one of the EEPROM's rated ~100,000 cycles. Returns {number: (old, new)}
        of the parameters written.
        """
        written = {}
        for number, value in sorted(wanted.items()):
            current = self.get_parameter(number)
            if current != value:
                self.set_parameter(number, value)
                written[number] = (current, value)
        return written

    def set_speeds(self, speeds):
        """Signed speeds for (M0, M1); 0 brakes. Returns each command's length in bytes, in the order sent."""
        sizes = []
        for motor, speed in enumerate(speeds):
            command, data_byte = qp.motor_command(motor, speed)
            sizes.append(self.send(command, (data_byte,)))
        return sizes

    def coast(self):
        """Let both motors spin freely."""
        for command in qp.COAST:
            self.send(command)
        self.port.flush()
