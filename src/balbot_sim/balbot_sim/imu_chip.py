"""What an MPU-6050 on the emulated robot reads: its data registers, from the physics.

The robot emulator calls :meth:`Mpu6050Physics.update` at every physics step,
which are the chip's sample instants (1 kHz, the chip's rate with its digital
low-pass filter on), and :meth:`Mpu6050Physics.raw_sample` at every burst read,
for the 14 bytes from ACCEL_XOUT_H. Per sample:

1. the truth at the chip's mounting point: specific force (gravity plus the
   point's acceleration, :meth:`balbot_sim.sensors.ImuModel.specific_force`, at
   ``imu_height``) and the pitch rate plus the gyro's zero-rate offset and its
   drift, in body axes (forward, left, up);
2. turned into the chip's axes by the mounting (:class:`balbot_model.imu_axes.ImuAxes`);
3. the DLPF the driver configured (CONFIG's DLPF_CFG): a first-order lag per
   axis whose time constant is the datasheet's delay for that setting (4.9 ms
   accelerometer, 4.8 ms gyro at DLPF_CFG 3). The delay is what matters to the
   loop; the roll-off is a first order's, steeper on the chip;
4. at the read, white noise of the parameter set's statistics (§6.1, A.2:
   the accelerometer's σ gives the tilt its 0.342 deg² variance), then
   quantized to the LSB of the full-scale ranges in GYRO_CONFIG and
   ACCEL_CONFIG and clipped to int16, as the chip saturates.

The noise is drawn per read: the parameter set's figures are of the chip's
output, measured at the paper's read rate, not of its internal samples.
"""

import math

from balbot_driver import mpu6050 as reg
from balbot_driver.mpu6050 import Mpu6050Settings
from balbot_model.dlpf import ACCEL_DELAYS, GYRO_DELAYS
from balbot_model.dynamics import THETA_DOT
from balbot_sim.sensors import ImuModel

__all__ = ['Mpu6050Physics', 'settings_from_registers']

INT16 = (-32768, 32767)
DIE_TEMPERATURE = 25.0  # °C


def settings_from_registers(registers):
    """:class:`~balbot_driver.mpu6050.Mpu6050Settings` as the register file holds them now."""
    gyro = {value: dps for dps, value in reg.GYRO_RANGES_DPS.items()}[(registers[reg.GYRO_CONFIG] >> 3) & 3]
    accel = {value: g for g, value in reg.ACCEL_RANGES_G.items()}[(registers[reg.ACCEL_CONFIG] >> 3) & 3]
    dlpf = registers[reg.CONFIG] & 7
    return Mpu6050Settings(gyro, accel, dlpf if dlpf in reg.DLPF_SETTINGS else 0, registers[reg.SMPLRT_DIV])


class Mpu6050Physics:
    """The chip's view of the robot.

    :param sensors: :class:`~balbot_model.params.SensorParameters` (noise, offset, drift, ``imu_height``).
    :param wheel_radius: R [m]. :param gravity: g [m/s²].
    :param axes: the mounting, :class:`~balbot_model.imu_axes.ImuAxes`.
    :param rng: ``numpy.random.Generator`` for the noise.
    """

    def __init__(self, sensors, wheel_radius, gravity, axes, rng):
        self.model = ImuModel(sensors, wheel_radius, gravity, rng)
        self.axes = axes
        self.rng = rng
        self.reset()

    def reset(self):
        self.accel = None  # low-passed, chip axes [m/s²]
        self.rate = None  # low-passed, chip axes [rad/s]

    def truth(self, state, accelerations, time):
        """(specific force, angular rate) at the mounting, in the chip's axes, before the filter."""
        forward, left, up = self.model.specific_force(state, accelerations).tolist()
        pitch_rate = state[THETA_DOT] + self.model.gyro_offset(time)
        return self.axes.from_body(forward, left, up), self.axes.from_body(0.0, pitch_rate, 0.0)

    def update(self, state, accelerations, time, dt, dlpf):
        """One chip sample: the truth at simulated ``time`` [s] through the DLPF setting ``dlpf`` (0-6)."""
        accel, rate = self.truth(state, accelerations, time)
        if self.accel is None:
            self.accel, self.rate = accel, rate
            return
        self.accel = _lag(self.accel, accel, dt, ACCEL_DELAYS[dlpf])
        self.rate = _lag(self.rate, rate, dt, GYRO_DELAYS[dlpf])

    def raw_sample(self, settings):
        """The 7 raw words (ax, ay, az, temperature, gx, gy, gz) a burst read returns now."""
        if self.accel is None:
            raise RuntimeError('no chip sample yet: update() first')
        accel_noise = self.rng.normal(0.0, self.model.accel_noise_std, 3).tolist()
        rate_noise = self.rng.normal(0.0, self.model.sensors.gyro_noise_std, 3).tolist()
        accel = [_word((value + noise) * settings.accel_lsb_per_m_s2) for value, noise in zip(self.accel,
                                                                                            accel_noise, strict=True)]
        rate = [_word((value + noise) * settings.gyro_lsb_per_rad_s) for value, noise in zip(self.rate, rate_noise,
                                                                                            strict=True)]
        temperature = _word((DIE_TEMPERATURE - reg.TEMPERATURE_OFFSET_DEG_C) * reg.TEMPERATURE_LSB_PER_DEG_C)
        return (*accel, temperature, *rate)


def _lag(filtered, new, dt, time_constant):
    if time_constant <= 0.0:
        return new
    blend = 1.0 - math.exp(-dt / time_constant)
    return [old + blend * (value - old) for old, value in zip(filtered, new, strict=True)]


def _word(value):
    """A reading as the chip's signed 16-bit word: rounded, saturated."""
    return int(min(max(round(value), INT16[0]), INT16[1]))
