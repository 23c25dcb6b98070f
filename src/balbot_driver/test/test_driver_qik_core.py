"""Qik 2s9v1 protocol, torque-to-duty conversion and the device class against its emulator."""

import math
import random
import time

import pytest
import serial

from balbot_driver import qik_protocol as qp
from balbot_driver.emulators.qik_emulator import QikEmulator
from balbot_driver.qik_device import QikDevice, QikError
from balbot_driver.wheel_drive import WheelDrive
from balbot_model import params


def crc7_by_long_division(data):
    """CRC-7 as polynomial division: bits LSB first, G = x^7 + x^3 + 1, remainder read reflected.

    Independent of the table in qik_protocol, so the two cannot share a mistake.
    """
    bits = [(byte >> i) & 1 for byte in data for i in range(8)] + [0] * 7
    generator = [1, 0, 0, 0, 1, 0, 0, 1]
    for k in range(len(bits) - 7):
        if bits[k]:
            for j, g in enumerate(generator):
                bits[k + j] ^= g
    return sum(bit << j for j, bit in enumerate(bits[-7:]))


def test_crc7_check_value_from_the_guide():
    assert qp.crc7([0x83, 0x01]) == 0x17
    assert crc7_by_long_division([0x83, 0x01]) == 0x17


def test_crc7_matches_polynomial_division_on_random_packets():
    rng = random.Random(7)
    for _ in range(500):
        data = [rng.randrange(256) for _ in range(rng.randrange(1, 8))]
        assert qp.crc7(data) == crc7_by_long_division(data)


def test_frames_in_both_protocols_with_and_without_crc():
    assert qp.frame(0x88, (0x56,)) == bytes([0x88, 0x56])
    assert qp.frame(0x88, (0x56,), crc=True) == bytes([0x88, 0x56, crc7_by_long_division([0x88, 0x56])])
    assert qp.frame(0x88, (0x56,), protocol='pololu') == bytes([0xAA, 0x09, 0x08, 0x56])
    assert qp.frame(0x83, (0x01,), protocol='pololu', device_id=3, crc=True) == bytes(
        [0xAA, 0x03, 0x03, 0x01, crc7_by_long_division([0xAA, 0x03, 0x03, 0x01])]
    )
    assert qp.frame(0x83, (0x01,), crc=True) == bytes([0x83, 0x01, 0x17])


@pytest.mark.parametrize(
    'command, data, protocol',
    [(0x08, (), 'compact'), (0x88, (0x80,), 'compact'), (0x88, (1,), 'binary')],
)
def test_frame_rejects_what_the_qik_would_misread(command, data, protocol):
    with pytest.raises(ValueError):
        qp.frame(command, data, protocol)


@pytest.mark.parametrize(
    'motor, speed, expected',
    [
        (0, 0, (0x88, 0)),  # speed 0 brakes
        (0, 86, (0x88, 86)),
        (0, 127, (0x88, 127)),
        (0, 128, (0x89, 0)),  # the +1 variant adds 128
        (0, 200, (0x89, 72)),
        (0, -86, (0x8A, 86)),
        (1, 255, (0x8D, 127)),
        (1, -236, (0x8F, 108)),
        (1, -1, (0x8E, 1)),
    ],
)
def test_motor_commands(motor, speed, expected):
    assert qp.motor_command(motor, speed) == expected
    assert qp.decode_motor_command(*expected) == (motor, speed)


def test_motor_command_limits():
    with pytest.raises(ValueError):
        qp.motor_command(0, 256)
    with pytest.raises(ValueError):
        qp.motor_command(2, 10)


def test_speed_from_duty_per_pwm_mode():
    assert qp.speed_from_duty(1.0, 1) == 255  # 8-bit
    assert qp.speed_from_duty(1.0, 0) == 127  # 7-bit
    assert qp.speed_from_duty(-0.5, 3) == -128  # round(-127.5) to even
    assert qp.speed_from_duty(0.336931, 1) == 86
    assert qp.speed_from_duty(-3.0, 1) == -255  # clipped


def test_error_byte_decoding():
    assert qp.decode_error_byte(0x00) == []
    assert qp.decode_error_byte(0x07) == []  # bits 0-2 unused on the 2s9v1
    assert qp.decode_error_byte(0x20) == ['crc_error']
    assert qp.decode_error_byte(0xF8) == ['data_overrun', 'frame_error', 'crc_error', 'format_error', 'timeout']


def test_serial_timeout_encoding():
    assert qp.serial_timeout_seconds(0) == 0.0
    assert qp.serial_timeout_seconds(1) == pytest.approx(0.262)
    assert qp.serial_timeout_seconds(0x5E) == pytest.approx(117.376)  # the guide's example: 117 s
    assert qp.serial_timeout_value(0.262) == 1
    assert qp.serial_timeout_value(117.0) == 0x5E
    assert qp.serial_timeout_seconds(qp.serial_timeout_value(2.0)) == pytest.approx(2.096)


def test_wheel_drive_inverts_the_table_2_motor():
    drive = WheelDrive(params.load('mr_struggles_v1_1').motor, battery_voltage=6.0)
    # Table 2: 8.3 ohm, 5.57 mN*m/A, 1720 rpm/V, 9.1:1 at 81 %.
    torque_per_volt = 0.81 * 9.1 * 5.57e-3 / 8.3  # N*m/V at stall
    volts_per_wheel_speed = 9.1 / (1720 * 2 * math.pi / 60)  # V per rad/s
    assert drive.voltage(0.01, 0.0) == pytest.approx(0.01 / torque_per_volt)
    assert drive.voltage(0.01, 10.0) == pytest.approx(0.01 / torque_per_volt + 10 * volts_per_wheel_speed)
    duty, saturated = drive.duty(0.01, 0.0)
    assert duty == pytest.approx(0.01 / torque_per_volt / 6.0) and not saturated
    assert drive.duty(-0.05, 0.0) == (-1.0, True)
    with pytest.raises(ValueError):
        WheelDrive(params.load('mr_struggles_v1_1').motor, battery_voltage=0.0)


@pytest.fixture
def qik(tmp_path):
    emulator = QikEmulator(tmp_path / 'qik').start()
    port = serial.Serial(emulator.link, 38400, timeout=0.1)
    yield emulator, port
    port.close()
    emulator.stop()


def wait_for(predicate, timeout=2.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    return True


def test_device_configures_only_what_differs(qik):
    emulator, port = qik
    device = QikDevice(port)
    device.autobaud()
    assert device.firmware_version() == '2'
    assert device.configure({1: 1, 2: 1, 3: 1}) == {1: (0, 1), 3: (0, 1)}
    assert emulator.eeprom_writes == [0, 1, 0, 1]
    assert device.configure({1: 1, 2: 1, 3: 1}) == {}
    assert emulator.eeprom_writes == [0, 1, 0, 1]
    assert device.error_byte() == 0


def test_device_drives_and_coasts(qik):
    emulator, port = qik
    device = QikDevice(port)
    device.autobaud()
    device.configure({1: 1})
    assert device.set_speeds((200, -86)) == [2, 2]  # compact: command and data byte (motor_voltage's line time)
    assert wait_for(lambda: emulator.motor_state() == ((200, False), (-86, False)))
    assert QikDevice(port, protocol='pololu', device_id=9, crc=True).set_speeds((0, 0)) == [5, 5]
    device.coast()
    assert wait_for(lambda: emulator.motor_state() == ((0, True), (0, True)))


def test_silent_qik_gives_a_clear_error(qik):
    emulator, port = qik
    emulator.answering = False
    device = QikDevice(port, name='/dev/serial0 at 38400 baud')
    device.autobaud()
    with pytest.raises(QikError, match=r'no firmware version from the Qik on /dev/serial0 at 38400 baud'):
        device.firmware_version()


def test_missing_crc_bytes_are_noticed_and_crc_mismatch_flagged(tmp_path):
    with QikEmulator(tmp_path / 'qik', crc=True) as emulator:
        port = serial.Serial(emulator.link, 38400, timeout=0.1)
        QikDevice(port).autobaud()
        with pytest.raises(QikError, match='crc=true'):
            QikDevice(port, crc=False).firmware_version()
        port.write(bytes([0x88, 0x10, 0x00]))  # wrong CRC byte
        device = QikDevice(port, crc=True)
        assert device.error_byte() & 0x20  # CRC error
        assert device.firmware_version() == '2'
        port.close()


def test_pololu_protocol_and_device_id(tmp_path):
    with QikEmulator(tmp_path / 'qik', parameters=(5, 1, 1, 0)) as emulator:
        port = serial.Serial(emulator.link, 38400, timeout=0.1)
        QikDevice(port).autobaud()
        QikDevice(port, protocol='pololu', device_id=9).set_speeds((50, 50))  # for another device
        QikDevice(port, protocol='pololu', device_id=5).set_speeds((-20, 30))
        assert wait_for(lambda: emulator.motor_state() == ((-20, False), (30, False)))
        port.close()


def test_emulator_watchdog_stops_motors_only_with_shutdown_on_error(tmp_path):
    for shutdown, expected in ((1, 0), (0, 100)):
        with QikEmulator(tmp_path / f'qik{shutdown}', parameters=(9, 1, shutdown, 1)) as emulator:
            port = serial.Serial(emulator.link, 38400, timeout=0.1)
            device = QikDevice(port)
            device.autobaud()
            device.set_speeds((100, 100))
            assert wait_for(lambda: emulator.error_byte & 0x80, timeout=1.5)  # 0.262 s timeout
            assert emulator.motor_state()[0][0] == expected
            assert device.error_byte() == 0x80
            port.close()


def test_set_parameter_failure_is_reported(qik):
    _, port = qik
    device = QikDevice(port)
    device.autobaud()
    with pytest.raises(QikError, match='bad value'):
        device.set_parameter(1, 9)


def test_an_error_byte_with_noise_behind_it_or_unused_bits_set_is_no_error_byte(qik):
    """Garbage on the line was once read as a false data_overrun: only a clean one-byte answer counts."""
    emulator, port = qik
    device = QikDevice(port)
    device.autobaud()
    assert device.firmware_version() == '2'
    emulator.inject_error(1 << 3)
    assert device.error_byte() == 0x08  # a real data overrun, read and cleared
    emulator.reply_noise = b'\x5a\x08\x13'
    emulator.inject_error(1 << 3)
    assert device.error_byte() is None  # the answer came with bytes behind it: not trusted
    emulator.reply_noise = b''
    assert port.in_waiting == 0  # the noise was discarded with it
    emulator.inject_error(0x0C)  # bit 2 is never set by a Qik
    assert device.error_byte() is None
    assert device.error_byte() == 0
