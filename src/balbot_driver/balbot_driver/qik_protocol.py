"""Pololu Qik 2s9v1 serial protocol: framing, CRC-7, commands (user's guide 0J25).

Every command starts with a command byte (MSB set) followed by data bytes
(0-127). The compact protocol sends ``command, data...``; the Pololu protocol
sends ``0xAA, device id, command & 0x7F, data...``. With the CRC jumper in
place the Qik expects one more byte, the CRC-7 of everything before it
(polynomial 0x91, LSB first), and ignores packets whose CRC does not match.

This module only builds and decodes bytes; :mod:`balbot_driver.qik_device`
talks to a port, :mod:`balbot_driver.emulators.qik_emulator` answers.
"""

AUTOBAUD = 0xAA
POLOLU_START = 0xAA
DEFAULT_DEVICE_ID = 9
MAX_BAUD = 38400

GET_FIRMWARE_VERSION = 0x81
GET_ERROR_BYTE = 0x82
GET_PARAMETER = 0x83
SET_PARAMETER = 0x84
SET_PARAMETER_FORMAT_BYTES = (0x55, 0x2A)
COAST = (0x86, 0x87)
FORWARD = (0x88, 0x8C)
REVERSE = (0x8A, 0x8E)

#: data bytes that follow each command byte
DATA_LENGTHS = {
    GET_FIRMWARE_VERSION: 0,
    GET_ERROR_BYTE: 0,
    GET_PARAMETER: 1,
    SET_PARAMETER: 4,
    **{command: 0 for command in COAST},
    **{command + offset: 1 for command in FORWARD + REVERSE for offset in (0, 1)},
}

PARAM_DEVICE_ID = 0
PARAM_PWM = 1
PARAM_SHUTDOWN_ON_ERROR = 2
PARAM_SERIAL_TIMEOUT = 3
PARAMETER_NAMES = {
    PARAM_DEVICE_ID: 'device_id',
    PARAM_PWM: 'pwm',
    PARAM_SHUTDOWN_ON_ERROR: 'shutdown_on_error',
    PARAM_SERIAL_TIMEOUT: 'serial_timeout',
}
#: highest valid value of each configuration parameter
PARAMETER_MAXIMA = {PARAM_DEVICE_ID: 127, PARAM_PWM: 3, PARAM_SHUTDOWN_ON_ERROR: 1, PARAM_SERIAL_TIMEOUT: 127}

SET_PARAMETER_RESULTS = {0: 'ok', 1: 'bad parameter', 2: 'bad value'}

#: error byte bit -> name (bits 0-2 are unused on the 2s9v1)
ERROR_BITS = {3: 'data_overrun', 4: 'frame_error', 5: 'crc_error', 6: 'format_error', 7: 'timeout'}
UNUSED_ERROR_BITS = 0x07  # bits 0-2 are always 0 in a real error byte

SERIAL_TIMEOUT_UNIT = 0.262  # s, parameter 3 = x | y << 4 gives 0.262 s * x * 2**y


def _crc7_table():
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc ^ 0x91) >> 1 if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_CRC7_TABLE = _crc7_table()


def crc7(data):
    """CRC-7 of ``data`` as the Qik computes it (guide §6); a value 0-127."""
    crc = 0
    for byte in data:
        crc = _CRC7_TABLE[crc ^ byte]
    return crc


def frame(command, data=(), protocol='compact', device_id=DEFAULT_DEVICE_ID, crc=False):
    """The bytes of one command packet.

    :param command: command byte with the MSB set (e.g. 0x88).
    :param data: data bytes, each 0-127.
    :param protocol: ``'compact'`` or ``'pololu'``.
    :param device_id: device id for the Pololu protocol, 0-127.
    :param crc: append the CRC-7 byte (CRC jumper fitted).
    """
    if not 0x80 <= command <= 0xFF:
        raise ValueError(f'command byte 0x{command:02X} must have its MSB set')
    if any(not 0 <= byte <= 0x7F for byte in data):
        raise ValueError(f'data bytes must be 0-127, got {list(data)}')
    if protocol == 'compact':
        packet = bytes([command, *data])
    elif protocol == 'pololu':
        if not 0 <= device_id <= 0x7F:
            raise ValueError(f'device id must be 0-127, got {device_id}')
        packet = bytes([POLOLU_START, device_id, command & 0x7F, *data])
    else:
        raise ValueError(f"protocol must be 'compact' or 'pololu', got {protocol!r}")
    return packet + bytes([crc7(packet)]) if crc else packet


def max_speed(pwm_parameter):
    """Full-scale motor speed for a PWM parameter: 255 in 8-bit modes, 127 in 7-bit."""
    return 255 if pwm_parameter & 1 else 127


def speed_from_duty(duty, pwm_parameter):
    """Signed motor speed for a duty cycle in [-1, 1], rounded to the PWM resolution."""
    full_scale = max_speed(pwm_parameter)
    return int(round(max(-1.0, min(1.0, duty)) * full_scale))


def motor_command(motor, speed):
    """(command, data) that sets ``motor`` (0 = M0, 1 = M1) to a signed ``speed``.

    Speeds above 127 (8-bit PWM modes) use the command's +1 variant, which
    adds 128 to the data byte. Speed 0 brakes.
    """
    if motor not in (0, 1):
        raise ValueError(f'motor must be 0 (M0) or 1 (M1), got {motor}')
    magnitude = abs(int(speed))
    if magnitude > 255:
        raise ValueError(f'speed must be within +-255, got {speed}')
    command = (REVERSE if speed < 0 else FORWARD)[motor]
    if magnitude > 127:
        return command + 1, magnitude - 128
    return command, magnitude


def decode_motor_command(command, data_byte):
    """(motor, signed speed) of a motor command; the inverse of :func:`motor_command`."""
    for motor in (0, 1):
        for base, sign in ((FORWARD[motor], 1), (REVERSE[motor], -1)):
            if command in (base, base + 1):
                return motor, sign * (data_byte + (128 if command == base + 1 else 0))
    raise ValueError(f'0x{command:02X} is not a motor speed command')


def decode_error_byte(error_byte):
    """Names of the error bits set in ``error_byte``, lowest bit first."""
    return [name for bit, name in sorted(ERROR_BITS.items()) if error_byte & (1 << bit)]


def serial_timeout_seconds(value):
    """Timeout of configuration parameter 3 [s]; 0 means off."""
    x, y = value & 0x0F, (value >> 4) & 0x07
    return SERIAL_TIMEOUT_UNIT * x * 2**y


def serial_timeout_value(seconds):
    """Parameter 3 value whose timeout is closest to ``seconds`` (> 0) [s]."""
    if not seconds > 0.0:
        raise ValueError(f'serial timeout must be > 0 s, got {seconds}')
    candidates = [x | (y << 4) for y in range(8) for x in range(1, 16)]
    return min(candidates, key=lambda value: (abs(serial_timeout_seconds(value) - seconds), value))
