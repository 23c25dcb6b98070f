"""InvenSense MPU-6050 over I2C: register map, set-up and conversion to SI.

Register facts from the register map RM-MPU-6000A (REFERENCE §5):

- WHO_AM_I (0x75) reads 0x68 whatever the AD0 pin; PWR_MGMT_1 (0x6B)
  comes up as 0x40, asleep.
- SMPLRT_DIV (0x19), CONFIG (0x1A, DLPF_CFG in bits 2-0), GYRO_CONFIG
  (0x1B) and ACCEL_CONFIG (0x1C) hold the full-scale selections in bits 4-3.
- ACCEL_XOUT_H (0x3B) starts a 14-byte block of big-endian signed 16-bit
  words: accel x, y, z, temperature, gyro x, y, z. One burst read gives one
  coherent sample; reading the words separately could mix two samples.
- 131 LSB/(°/s) at ±250 °/s and 16384 LSB/g at ±2 g, halving with each
  range step. Temperature is raw / 340 + 36.53 °C.

The paper's IMU (§2.2.3) is this chip at 131 LSB/(°/s), ±250 °/s.

:class:`Mpu6050` needs only an object with smbus2.SMBus's
``read_byte_data``, ``write_byte_data`` and ``read_i2c_block_data``, so the
emulator in :mod:`balbot_driver.emulators.mpu6050_emulator` can stand in.
"""

import math
import struct
import time
from dataclasses import dataclass

import numpy as np

SMPLRT_DIV = 0x19
CONFIG = 0x1A
GYRO_CONFIG = 0x1B
ACCEL_CONFIG = 0x1C
ACCEL_XOUT_H = 0x3B
PWR_MGMT_1 = 0x6B
WHO_AM_I = 0x75

DATA_BLOCK_LENGTH = 14
EXPECTED_WHO_AM_I = 0x68
ADDRESSES = (0x68, 0x69)  # AD0 low, AD0 high

DEVICE_RESET = 0x80
SLEEP = 0x40
CLOCK_PLL_X_GYRO = 0x01  # the datasheet's recommended clock: more stable than the 8 MHz oscillator
RESET_TIME = 0.1  # s, after DEVICE_RESET before the chip answers reliably

#: full-scale range -> FS_SEL / AFS_SEL (bits 4-3)
GYRO_RANGES_DPS = {250: 0, 500: 1, 1000: 2, 2000: 3}
ACCEL_RANGES_G = {2: 0, 4: 1, 8: 2, 16: 3}
GYRO_LSB_PER_DPS_AT_250 = 131.0
ACCEL_LSB_PER_G_AT_2G = 16384.0
DLPF_SETTINGS = range(0, 7)  # DLPF_CFG 7 is reserved
STANDARD_GRAVITY = 9.80665  # m/s², the chip's "g"

TEMPERATURE_LSB_PER_DEG_C = 340.0
TEMPERATURE_OFFSET_DEG_C = 36.53


class Mpu6050Error(RuntimeError):
    """The chip is absent, another chip answers, or it did not take its settings."""


@dataclass(frozen=True)
class Mpu6050Settings:
    """Full-scale ranges, filter and sample rate.

    :param gyro_range_dps: ±full scale of the gyro [°/s]: 250, 500, 1000 or 2000.
    :param accel_range_g: ±full scale of the accelerometer [g]: 2, 4, 8 or 16.
    :param dlpf: DLPF_CFG 0-6; 0 is off (gyro 256 Hz, 8 kHz output), 6 is 5 Hz.
    :param sample_rate_divider: SMPLRT_DIV 0-255; sample rate = gyro output rate / (1 + divider).
    """

    gyro_range_dps: int = 250
    accel_range_g: int = 2
    dlpf: int = 3
    sample_rate_divider: int = 0

    def __post_init__(self):
        if self.gyro_range_dps not in GYRO_RANGES_DPS:
            raise ValueError(f'gyro_range must be one of {sorted(GYRO_RANGES_DPS)} deg/s, got {self.gyro_range_dps}')
        if self.accel_range_g not in ACCEL_RANGES_G:
            raise ValueError(f'accel_range must be one of {sorted(ACCEL_RANGES_G)} g, got {self.accel_range_g}')
        if self.dlpf not in DLPF_SETTINGS:
            raise ValueError(f'dlpf must be 0-6, got {self.dlpf}')
        if not 0 <= self.sample_rate_divider <= 255:
            raise ValueError(f'sample_rate_divider must be 0-255, got {self.sample_rate_divider}')

    def registers(self):
        """{register: value} that configure the chip, in writing order."""
        return {
            SMPLRT_DIV: self.sample_rate_divider,
            CONFIG: self.dlpf,
            GYRO_CONFIG: GYRO_RANGES_DPS[self.gyro_range_dps] << 3,
            ACCEL_CONFIG: ACCEL_RANGES_G[self.accel_range_g] << 3,
        }

    @property
    def sample_rate(self):
        """Rate at which the chip refreshes its data registers [Hz]."""
        gyro_output_rate = 8000.0 if self.dlpf == 0 else 1000.0
        return gyro_output_rate / (1 + self.sample_rate_divider)

    @property
    def gyro_lsb_per_rad_s(self):
        steps = GYRO_RANGES_DPS[self.gyro_range_dps]
        return GYRO_LSB_PER_DPS_AT_250 / 2**steps * 180.0 / math.pi

    @property
    def accel_lsb_per_m_s2(self):
        steps = ACCEL_RANGES_G[self.accel_range_g]
        return ACCEL_LSB_PER_G_AT_2G / 2**steps / STANDARD_GRAVITY


@dataclass(frozen=True)
class ImuSample:
    """One coherent sample in the chip's axes.

    :param acceleration: specific force, including gravity [m/s²], shape (3,).
    :param angular_velocity: [rad/s], shape (3,).
    :param temperature: die temperature [°C].
    """

    acceleration: np.ndarray
    angular_velocity: np.ndarray
    temperature: float


def convert(block, settings):
    """:class:`ImuSample` from the 14 data bytes starting at ACCEL_XOUT_H."""
    if len(block) != DATA_BLOCK_LENGTH:
        raise ValueError(f'expected {DATA_BLOCK_LENGTH} bytes, got {len(block)}')
    ax, ay, az, temperature, gx, gy, gz = struct.unpack('>7h', bytes(block))
    return ImuSample(
        acceleration=np.array([ax, ay, az], dtype=float) / settings.accel_lsb_per_m_s2,
        angular_velocity=np.array([gx, gy, gz], dtype=float) / settings.gyro_lsb_per_rad_s,
        temperature=temperature / TEMPERATURE_LSB_PER_DEG_C + TEMPERATURE_OFFSET_DEG_C,
    )


class Mpu6050:
    """One MPU-6050 on an SMBus-like ``bus``.

    :param bus: object with smbus2.SMBus's byte and block methods.
    :param address: 7-bit I2C address, 0x68 or 0x69.
    :param settings: :class:`Mpu6050Settings`.
    :param bus_name: how errors name the bus, e.g. ``/dev/i2c-1``.
    :param sleep: ``time.sleep``-like, for the wait after the reset.
    """

    def __init__(self, bus, address, settings, bus_name='the I2C bus', sleep=time.sleep):
        if address not in ADDRESSES:
            raise ValueError(f'MPU-6050 address must be 0x68 or 0x69, got 0x{address:02X}')
        self.bus, self.address, self.settings = bus, address, settings
        self.bus_name = bus_name
        self.sleep = sleep

    def where(self):
        return f'{self.bus_name} address 0x{self.address:02X}'

    def setup(self):
        """Check the identity, reset, wake on the gyro clock, configure and verify.

        :raises Mpu6050Error: no answer, wrong WHO_AM_I, or registers that do not read back.
        """
        try:
            self.check_identity()
            self.bus.write_byte_data(self.address, PWR_MGMT_1, DEVICE_RESET)
            self.sleep(RESET_TIME)
            self.bus.write_byte_data(self.address, PWR_MGMT_1, CLOCK_PLL_X_GYRO)
            wanted = {**self.settings.registers(), PWR_MGMT_1: CLOCK_PLL_X_GYRO}
            for register, value in self.settings.registers().items():
                self.bus.write_byte_data(self.address, register, value)
            for register, value in wanted.items():
                actual = self.bus.read_byte_data(self.address, register)
                if actual != value:
                    raise Mpu6050Error(
                        f'MPU-6050 on {self.where()}: register 0x{register:02X} reads 0x{actual:02X} '
                        f'after writing 0x{value:02X}'
                    )
        except OSError as error:
            raise Mpu6050Error(
                f'no MPU-6050 answers on {self.where()} ({error}); check wiring, power, the '
                'address (AD0 low = 0x68, high = 0x69) and that I2C is enabled'
            ) from error

    def check_identity(self):
        who_am_i = self.bus.read_byte_data(self.address, WHO_AM_I)
        if who_am_i != EXPECTED_WHO_AM_I:
            raise Mpu6050Error(
                f'the chip on {self.where()} is not an MPU-6050: WHO_AM_I (0x{WHO_AM_I:02X}) reads '
                f'0x{who_am_i:02X}, expected 0x{EXPECTED_WHO_AM_I:02X}'
            )

    def read_sample(self):
        """One burst read of the data block; OSError on a bus error."""
        block = self.bus.read_i2c_block_data(self.address, ACCEL_XOUT_H, DATA_BLOCK_LENGTH)
        return convert(block, self.settings)
