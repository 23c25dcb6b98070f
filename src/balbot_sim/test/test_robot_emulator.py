"""The emulated robot in this process, through the robot's own device code: the Qik on a pty, the
encoder board on a pty, the MPU-6050 over the I2C socket (no ROS).

Expected values come from Table 2 and the register map, computed here, not through the emulator's model.
"""

import math
import time

import numpy as np
import pytest
import serial

from balbot_driver import qik_protocol as qp
from balbot_driver.emulators.i2c_socket import SocketBus, transfer_bits
from balbot_driver.encoder_protocol import parse_counts, request_counts
from balbot_driver.mpu6050 import Mpu6050, Mpu6050Settings
from balbot_driver.qik_device import QikDevice
from balbot_model import params
from balbot_model.dynamics import PHI
from balbot_model.imu_axes import ImuAxes
from balbot_node.client import wait_until
from balbot_sim.robot_emulator import DevicePaths, EmulatorBusyError, Lines, RobotEmulator, Wiring
from balbot_sim.twin import MotorDrivenTwin

ROBOT = params.load('mr_struggles_v1_1')
G = ROBOT.body.gravity
# Table 2, A-Max 16 with its 9.1:1 gearhead, on the 6 V battery of the parameter set
RESISTANCE, TORQUE_CONSTANT, GEAR, EFFICIENCY = 8.3, 5.57e-3, 9.1, 0.81
SPEED_CONSTANT = 1720 * 2 * math.pi / 60  # rad/s per V at the motor
BATTERY = 6.0
STALL_CURRENT = BATTERY / RESISTANCE  # 0.723 A; the datasheet's 0.72 A (§2.2.2)
STALL_TORQUE = EFFICIENCY * GEAR * TORQUE_CONSTANT * STALL_CURRENT  # at one wheel [N·m]
NO_LOAD_SPEED = BATTERY * SPEED_CONSTANT / GEAR  # at the wheel [rad/s], 118.8 (10320 rpm at the motor)
COUNTS_PER_WHEEL_TURN = 512 * 9.1
HELD_AT_5_DEG = (0.0, math.radians(5.0), 0.0, 0.0)


@pytest.fixture
def emulated(tmp_path):
    """``make(**options)``: a started RobotEmulator held at 5°, with its devices under tmp_path."""
    started = []

    def make(initial_state=HELD_AT_5_DEG, **options):
        paths = DevicePaths(str(tmp_path / 'qik'), str(tmp_path / 'encoders'), str(tmp_path / 'i2c.sock'))
        emulator = RobotEmulator(ROBOT, list(initial_state), paths, **options).start()
        started.append(emulator)
        return emulator

    yield make
    for emulator in started:
        emulator.stop()


def qik(emulator, pwm_mode=1):
    """The Qik as qik_node opens it: autobaud, firmware check, PWM mode configured."""
    port = serial.Serial(emulator.qik.link, qp.MAX_BAUD, timeout=0.2)
    device = QikDevice(port)
    device.autobaud()
    assert device.firmware_version() in ('1', '2')
    device.configure({qp.PARAM_PWM: pwm_mode})
    return device


def wait_for_voltages(emulator, expected):
    def arrived():
        voltages = emulator.wheel_voltages()
        return all((v is None) == (e is None) and (v is None or abs(v - e) < 1e-9) for v, e in
                   zip(voltages, expected, strict=True))
    wait_until(arrived, 2.0, lambda: f'voltages {expected}, have {emulator.wheel_voltages()}')


def test_the_qik_speed_byte_is_a_terminal_voltage_with_the_pwm_modes_resolution(emulated):
    emulator = emulated(wiring=Wiring(motor_signs=(1, -1)))
    device = qik(emulator, pwm_mode=1)  # 8-bit
    assert emulator.wheel_voltages() == [None, None]  # coasting since power-up
    device.set_speeds((255, 255))
    wait_for_voltages(emulator, [BATTERY, -BATTERY])  # the right motor is mounted the other way round
    device.set_speeds((-100, 0))
    wait_for_voltages(emulator, [-100 / 255 * BATTERY, 0.0])  # speed 0 brakes: terminals shorted
    device.coast()
    wait_for_voltages(emulator, [None, None])
    seven_bit = qik(emulator, pwm_mode=0)
    seven_bit.set_speeds((64, -127))
    wait_for_voltages(emulator, [64 / 127 * BATTERY, BATTERY])


def test_a_motor_command_takes_effect_after_its_bytes_crossed_the_line(emulated):
    emulator = emulated()
    device = qik(emulator)
    sent = time.monotonic()
    device.set_speeds((200, 200))  # two commands of two bytes: 40 bit times at 38400 baud
    wait_for_voltages(emulator, [200 / 255 * BATTERY] * 2)
    assert time.monotonic() - sent >= 40 / qp.MAX_BAUD


def test_the_stalled_motor_draws_the_datasheet_stall_current_and_gives_its_torque(emulated):
    emulator = emulated()  # held: the wheels cannot turn
    qik(emulator).set_speeds((255, 255))
    wait_for_voltages(emulator, [BATTERY, BATTERY])

    def settled():  # the set's 5 ms lag of the voltage, then L/R = 37 µs: within 1e-9 after ~0.11 s
        emulator.sync(time.monotonic())
        return (emulator.twin.currents == pytest.approx([STALL_CURRENT] * 2, rel=1e-9)
                and emulator.twin.applied.tolist() == pytest.approx([STALL_TORQUE] * 2, rel=1e-9))

    wait_until(settled, 5.0, lambda: f'the stall current; currents {emulator.twin.currents}')
    np.testing.assert_allclose(emulator.twin.currents, [STALL_CURRENT] * 2, rtol=1e-9)
    assert STALL_CURRENT == pytest.approx(0.72, abs=0.01)
    np.testing.assert_allclose(emulator.twin.applied, [STALL_TORQUE] * 2, rtol=1e-9)


def test_the_terminal_voltage_reaches_the_motor_through_the_sets_actuator_lag():
    """The paper's first-order actuator lag (§6.3), here on the voltage: 1 - 1/e of a step after one time constant."""
    twin = MotorDrivenTwin(ROBOT, [0.0] * 4)  # held: the wheels stand still, so no back-EMF
    tau = ROBOT.drive.actuator_time_constant
    steps = round(tau / twin.physics_step)
    for _ in range(steps):
        twin.step([BATTERY, BATTERY])
    assert twin.voltages == pytest.approx([BATTERY * (1 - math.exp(-1.0))] * 2, rel=1e-12)
    # L/R = 37 µs behind the lagged voltage: the current is that voltage's stall current within 1 %
    assert twin.currents == pytest.approx([twin.voltages[0] / ROBOT.motor.terminal_resistance] * 2, rel=0.01)
    twin.step([None, BATTERY])  # an open bridge: no current, and the lag starts again from 0 V
    assert twin.currents[0] == 0.0 and twin.voltages[0] == 0.0


def test_a_free_wheel_spins_up_to_the_datasheet_no_load_speed():
    """The robot lifted: one wheel and its geared rotor, driven at 6 V through the armature's dynamics."""
    motor = MotorDrivenTwin(ROBOT, [0.0] * 4).motor
    inertia = ROBOT.body.wheel_inertia / 2 + ROBOT.motor.gear_ratio**2 * ROBOT.motor.rotor_inertia
    current, speed, dt = 0.0, 0.0, 1e-5
    for _ in range(200_000):  # 2 s; the mechanical time constant is ~0.1 s
        current = motor.current_step(current, BATTERY, speed, dt)
        speed += motor.torque_from_current(current) / inertia * dt
    assert speed == pytest.approx(NO_LOAD_SPEED, rel=1e-3)
    assert speed * GEAR * 60 / (2 * math.pi) == pytest.approx(1720 * BATTERY, rel=1e-3)  # 10320 rpm at the motor
    assert motor.electrical_time_constant == pytest.approx(0.306e-3 / 8.3)


def imu(emulator):
    chip = Mpu6050(SocketBus(emulator.i2c.path), 0x68, Mpu6050Settings(), 'the emulated bus', sleep=lambda s: None)
    chip.setup()
    return chip


def mean_sample(chip, count=400):
    samples = [chip.read_sample() for _ in range(count)]
    return (np.mean([s.acceleration for s in samples], axis=0), np.mean([s.angular_velocity for s in samples], axis=0),
            np.std([s.acceleration for s in samples], axis=0))


def test_the_imu_at_rest_reads_gravity_at_the_tilt_and_the_gyro_offset(emulated):
    tilt = math.radians(5.0)
    chip = imu(emulated(initial_state=(0.0, tilt, 0.0, 0.0)))
    accel, rate, spread = mean_sample(chip)
    accel_std = G * math.radians(math.sqrt(0.342))  # §6.1: the tilt's variance 0.342 deg², as a force
    np.testing.assert_allclose(accel, [-G * math.sin(tilt), 0.0, G * math.cos(tilt)], atol=4 * accel_std / 20)
    np.testing.assert_allclose(spread, [accel_std] * 3, rtol=0.15)
    np.testing.assert_allclose(rate, [0.0, math.radians(2.87), 0.0], atol=math.radians(0.1) / 4)  # §6.1 offset
    lsb = 9.80665 / 16384  # ±2 g: every reading is a whole number of LSB
    words = chip.read_sample().acceleration / lsb
    np.testing.assert_allclose(words, np.round(words), atol=1e-9)


def test_the_imu_mounted_turned_reads_in_its_own_axes_and_its_ranges(emulated):
    tilt = math.radians(-8.0)
    axes = ImuAxes(forward='+y', up='+z', pitch='-x')  # the chip turned 90° about the vertical
    chip = imu(emulated(initial_state=(0.0, tilt, 0.0, 0.0), wiring=Wiring(imu_axes=axes)))
    accel, rate, _ = mean_sample(chip)
    np.testing.assert_allclose(accel, [0.0, -G * math.sin(tilt), G * math.cos(tilt)], atol=0.05)
    np.testing.assert_allclose(rate, [-math.radians(2.87), 0.0, 0.0], atol=math.radians(0.05))
    assert axes.accel_tilt(accel) == pytest.approx(tilt, abs=math.radians(0.3))
    wide = Mpu6050(SocketBus(chip.bus.path), 0x68, Mpu6050Settings(gyro_range_dps=2000, accel_range_g=16))
    wide.setup()
    coarse = wide.read_sample()  # ±16 g: 2048 LSB/g
    assert coarse.acceleration[2] * 2048 / 9.80665 == pytest.approx(round(coarse.acceleration[2] * 2048 / 9.80665))


def test_the_gyro_follows_the_falling_robot_through_the_dlpf_delay(emulated):
    emulator = emulated(initial_state=(0.0, math.radians(10.0), 0.0, 0.0))
    chip = imu(emulator)
    emulator.release()  # motors coasting: it falls
    wait_until(lambda: emulator.ground_truth(time.monotonic())[1][1] > math.radians(20.0), 5.0, 'a fall past 20°')
    reading = chip.read_sample().angular_velocity[1] - math.radians(2.87)
    _, state, _ = emulator.ground_truth(time.monotonic())
    # DLPF_CFG 3: 4.8 ms behind a pitch rate that grows by tens of rad/s² (the read is earlier still)
    assert 0.7 * state[3] < reading < state[3]


def test_a_burst_read_takes_its_transfer_time_on_the_bus(emulated):
    emulator = emulated(lines=Lines(i2c_clock_hz=100e3))
    chip = imu(emulator)
    started = time.monotonic()
    chip.read_sample()
    assert time.monotonic() - started >= transfer_bits(3, 14) / 100e3  # 156 bit times: 1.56 ms at 100 kHz
    assert transfer_bits(3, 14) == 156


@pytest.mark.parametrize('signs', [(1, 1), (1, -1)])
def test_the_encoders_count_a_wheel_turn_with_their_channels_signs(emulated, signs):
    emulator = emulated(initial_state=(0.0, 0.0, 0.0, 0.0), wiring=Wiring(encoder_signs=signs))
    port = serial.Serial(emulator.encoders.link, 57600, timeout=0.05)
    before = parse_counts(request_counts(port)[0])
    assert before == (0, 0)
    with emulator.lock:
        emulator.twin.state[PHI] += 2 * math.pi  # one turn forward, relative to the (upright) body
    after = parse_counts(request_counts(port)[0])
    for count, sign in zip(after, signs, strict=True):
        assert abs(count - sign * COUNTS_PER_WHEEL_TURN) < 1.0


def test_the_encoder_reply_takes_its_bytes_time_at_57600_baud(emulated):
    emulator = emulated(initial_state=(0.0, 0.0, 0.0, 0.0))
    port = serial.Serial(emulator.encoders.link, 57600, timeout=0.05)
    started = time.monotonic()
    line, _ = request_counts(port)
    assert line == b'0 0\r\n'
    assert time.monotonic() - started >= (2 + len(line)) * 10 / 57600  # 'e\r' and the reply, 10 bits a byte


def test_a_reset_puts_it_back_held_and_the_encoders_go_on_from_where_they_were(emulated):
    emulator = emulated(initial_state=(0.0, 0.0, 0.0, 0.0))
    port = serial.Serial(emulator.encoders.link, 57600, timeout=0.05)
    with emulator.lock:
        emulator.twin.state[PHI] = 1.0
    moved = parse_counts(request_counts(port)[0])
    emulator.release()
    emulator.reset()
    assert emulator.twin.held and emulator.twin.state.tolist() == [0.0, 0.0, 0.0, 0.0]
    assert parse_counts(request_counts(port)[0]) == moved


def test_a_second_emulator_on_the_same_devices_is_refused(emulated, tmp_path):
    emulated()
    paths = DevicePaths(str(tmp_path / 'qik'), str(tmp_path / 'encoders'), str(tmp_path / 'i2c.sock'))
    with pytest.raises(EmulatorBusyError, match='another emulator serves'):
        RobotEmulator(ROBOT, list(HELD_AT_5_DEG), paths).start()
