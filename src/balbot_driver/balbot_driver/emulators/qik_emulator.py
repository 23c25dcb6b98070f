"""A Pololu Qik 2s9v1 on a pseudo-terminal, for testing qik_node without hardware.

It behaves as the user's guide (0J25) describes:

- Automatic baud detection: until the first 0xAA every byte is ignored.
- Both protocols: compact ``cmd, data...`` and Pololu ``0xAA, id, cmd & 0x7F,
  data...``; packets for another device id are ignored. With ``crc=True``
  (the CRC jumper) each packet needs its CRC-7, and one that does not match
  is ignored and sets the CRC error bit.
- Error byte: format error for unknown commands, data bytes out of range
  and packets interrupted by another command byte; CRC error; timeout.
  Reading it (0x82) clears it. With parameter 2 = 1 any error stops the motors.
- Configuration parameters 0-3 kept as if in EEPROM, with a count of writes.
- Serial timeout (parameter 3): without a valid packet for that long it sets
  the timeout bit (and, with parameter 2 = 1, stops the motors).

Assumptions where the guide is silent: the +1 speed commands in a 7-bit PWM
mode are a format error; a 7-bit speed above 127 cannot be sent anyway.
"""

import time
from dataclasses import dataclass

from balbot_driver import qik_protocol as qp
from balbot_driver.emulators.pty_device import PtyDevice

FACTORY_PARAMETERS = (9, 0, 1, 0)  # device id, 7-bit 31.5 kHz PWM, shutdown on error, no timeout


@dataclass(frozen=True)
class Packet:
    """One complete packet as received; ``valid`` is False for a CRC mismatch."""

    time: float
    raw: bytes
    command: int
    data: tuple
    valid: bool


class QikEmulator(PtyDevice):
    """Emulated Qik 2s9v1 behind ``link``.

    :param link: stable symlink path the driver opens.
    :param crc: the CRC-enable jumper is fitted.
    :param parameters: initial configuration parameters 0-3 (EEPROM contents).
    :param firmware_version: ASCII version it reports, '1' or '2'.
    :param autobaud: True if it starts in automatic baud detection (no fixed-baud jumper).
    :param baud: the serial line's rate to model [bit/s] (:class:`PtyDevice`), None for instant bytes.
    """

    def __init__(self, link, crc=False, parameters=FACTORY_PARAMETERS, firmware_version='2', autobaud=True,
                 baud=None):
        super().__init__(link, baud)
        self.crc = crc
        self.parameters = list(parameters)
        self.firmware_version = firmware_version
        self.eeprom_writes = [0, 0, 0, 0]
        self.speeds = [0, 0]
        self.coasting = [True, True]
        self.speed_commands = 0  # motor speed commands executed
        self.error_byte = 0
        self.error_history = 0  # every error bit ever set, for tests
        self.packets = []
        self.raw_received = bytearray()
        self.timed_out = False
        self.answering = True
        self.reply_noise = b''  # bytes a noisy line adds behind every reply, for tests
        self._needs_autobaud = autobaud
        self._packet = bytearray()
        self._last_valid_packet = time.monotonic()

    # --- test controls -------------------------------------------------
    def inject_error(self, bits):
        """Raise error bits the pty cannot produce itself (frame error, data overrun)."""
        with self.lock:
            self._error(bits)

    def motor_state(self):
        """((speed M0, coasting M0), (speed M1, coasting M1))."""
        with self.lock:
            return tuple(zip(self.speeds, self.coasting, strict=True))

    def motor_packets(self, since=0.0):
        """[(time, motor, signed speed)] of valid motor speed packets received after ``since``."""
        with self.lock:
            packets = list(self.packets)
        result = []
        for packet in packets:
            if packet.valid and packet.time >= since and packet.command in _SPEED_COMMANDS:
                result.append((packet.time, *qp.decode_motor_command(packet.command, packet.data[0])))
        return result

    def power_cycle(self):
        """Power off and on: RAM state resets, EEPROM parameters stay."""
        with self.lock:
            self.speeds, self.coasting = [0, 0], [True, True]
            self.error_byte = 0
            self._needs_autobaud = True
            self._packet.clear()

    # --- serial side -----------------------------------------------------
    def received(self, data, now):
        self.raw_received.extend(data)
        for byte in data:
            self._byte(byte, now)

    def tick(self, now):
        timeout = qp.serial_timeout_seconds(self.parameters[qp.PARAM_SERIAL_TIMEOUT])
        if timeout > 0.0 and not self.timed_out and now - self._last_valid_packet > timeout:
            self.timed_out = True
            self._error(1 << 7)

    def _byte(self, byte, now):
        if self._needs_autobaud:
            self._needs_autobaud = byte != qp.AUTOBAUD
            return
        if byte & 0x80:
            if self._packet:
                self._error(1 << 6)  # an unfinished packet interrupted by a new command
            self._packet = bytearray([byte])
            if byte != qp.POLOLU_START and byte not in qp.DATA_LENGTHS:
                self._packet.clear()
                self._error(1 << 6)
                return
        elif self._packet:
            self._packet.append(byte)
        else:
            self._error(1 << 6)  # a data byte with no command
            return
        self._complete_if_whole(now)

    def _complete_if_whole(self, now):
        command, data_start = self._command()
        if command is None:
            return
        if command not in qp.DATA_LENGTHS:
            self._packet.clear()
            self._error(1 << 6)
            return
        needed = data_start + qp.DATA_LENGTHS[command] + (1 if self.crc else 0)
        if len(self._packet) == needed:
            packet, self._packet = bytes(self._packet), bytearray()
            self._complete(packet, command, data_start, now)

    def _command(self):
        """(command byte, index of the first data byte), or (None, 0) until known."""
        if self._packet[0] != qp.POLOLU_START:
            return self._packet[0], 1
        if len(self._packet) < 3:
            return None, 0
        return self._packet[2] | 0x80, 3

    def _complete(self, packet, command, data_start, now):
        body = packet[:-1] if self.crc else packet
        valid = not self.crc or qp.crc7(body) == packet[-1]
        data = tuple(body[data_start:])
        self.packets.append(Packet(now, packet, command, data, valid))
        if not valid:
            self._error(1 << 5)
            return
        if data_start == 3 and packet[1] != self.parameters[qp.PARAM_DEVICE_ID]:
            return  # for another device on the line
        self._last_valid_packet = now
        self.timed_out = False
        self._execute(command, data)

    def _execute(self, command, data):
        if not self.answering:
            return
        if command == qp.GET_FIRMWARE_VERSION:
            self.send(self.firmware_version.encode('ascii'))
        elif command == qp.GET_ERROR_BYTE:
            self.send(bytes([self.error_byte]) + self.reply_noise)
            self.error_byte = 0
        elif command == qp.GET_PARAMETER:
            self._get_parameter(data[0])
        elif command == qp.SET_PARAMETER:
            self._set_parameter(*data)
        elif command in qp.COAST:
            motor = qp.COAST.index(command)
            self.speeds[motor], self.coasting[motor] = 0, True
        else:
            self._set_speed(command, data[0])

    def _get_parameter(self, number):
        if number in qp.PARAMETER_NAMES:
            self.send(bytes([self.parameters[number]]))
        else:
            self.send(b'\xff')
            self._error(1 << 6)

    def _set_parameter(self, number, value, format_1, format_2):
        if (format_1, format_2) != qp.SET_PARAMETER_FORMAT_BYTES:
            self._error(1 << 6)
            return
        if number not in qp.PARAMETER_NAMES:
            self.send(b'\x01')
            self._error(1 << 6)
            return
        if value > qp.PARAMETER_MAXIMA[number]:
            self.send(b'\x02')
            self._error(1 << 6)
            return
        self.parameters[number] = value
        self.eeprom_writes[number] += 1
        if number == qp.PARAM_PWM:
            self.speeds = [0, 0]  # the guide: changing the PWM parameter stops the motors
        self.send(b'\x00')

    def _set_speed(self, command, data_byte):
        motor, speed = qp.decode_motor_command(command, data_byte)
        if abs(speed) > qp.max_speed(self.parameters[qp.PARAM_PWM]):
            self._error(1 << 6)
            return
        self.speeds[motor], self.coasting[motor] = speed, False
        self.speed_commands += 1

    def _error(self, bits):
        self.error_byte |= bits
        self.error_history |= bits
        if self.parameters[qp.PARAM_SHUTDOWN_ON_ERROR] == 1:
            self.speeds = [0, 0]


_SPEED_COMMANDS = {command + offset for command in qp.FORWARD + qp.REVERSE for offset in (0, 1)}
