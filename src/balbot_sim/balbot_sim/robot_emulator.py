"""The robot in one process: the twin's physics behind the robot's own three devices.

The robot's drivers run unchanged against it, each over the interface it
has on the robot:

- **Pololu Qik 2s9v1** on a pty (:class:`~balbot_driver.emulators.qik_emulator.QikEmulator`:
  protocol, error byte, serial timeout, EEPROM parameters), its line at
  ``qik_baud``. A motor's terminal voltage is its signed speed byte over the
  PWM mode's full scale (127 or 255: the duty's quantization) times the
  battery; speed 0 brakes (terminals shorted, V = 0), coasting opens the
  bridge (no current). The wheels are driven by that voltage through
  :class:`~balbot_sim.twin.MotorDrivenTwin`'s DC-motor model (resistance,
  back-EMF at the wheel's speed relative to the body, inductance, gear ratio
  and efficiency; the rotors' inertia is in the body model).
- **The encoder board** on a pty (ROSArduinoBridge,
  :class:`~balbot_driver.emulators.encoder_board_emulator.EncoderBoardEmulator`),
  its line at ``encoder_baud``: counts of each wheel's angle relative to the
  body, ψ = φ − θ, quantized by counts per motor turn × gear ratio, latched
  when a request's last byte arrives, answered after ``encoder_processing_time``
  and the reply's transmission.
- **The MPU-6050** as a register file (:class:`~balbot_driver.emulators.mpu6050_emulator.Mpu6050Emulator`)
  served on a Unix socket (:class:`~balbot_driver.emulators.i2c_socket.BusServer`)
  at the bus clock ``i2c_clock_hz``; its samples are :class:`~balbot_sim.imu_chip.Mpu6050Physics`'.

How the robot is put together is its :class:`Wiring`: which Qik output
drives which wheel and in which sense, which way each encoder counts, how
the IMU is mounted. The drivers' robot file must describe the same robot;
if it does not, the robot falls, as the real one would.

The physics follows the clock (``time.monotonic``): every device access and
every ground-truth sample first integrates the twin up to now
(:meth:`RobotEmulator.sync`) with the voltages the Qik holds, in
``physics_step`` steps, which are also the IMU's sample instants. One lock
guards it all: the two pty threads, the I2C server's thread and the caller's
(the ROS node's services and ground truth).

Like the twin, the robot starts **held** at its initial state (body and
wheels still, as a hand holds it while the estimator calibrates) until
:meth:`RobotEmulator.release` or ``hold_time``. :meth:`RobotEmulator.reset`
puts it back, held; the encoders go on counting from where they were, as
when a hand stands the robot up without turning its wheels.
"""

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from balbot_driver import mpu6050 as reg
from balbot_driver import qik_protocol as qp
from balbot_driver.emulators.encoder_board_emulator import EncoderBoardEmulator
from balbot_driver.emulators.i2c_socket import BusServer
from balbot_driver.emulators.mpu6050_emulator import Mpu6050Emulator
from balbot_driver.emulators.qik_emulator import QikEmulator
from balbot_model.dynamics import PHI, THETA
from balbot_model.imu_axes import ImuAxes
from balbot_sim.imu_chip import Mpu6050Physics, settings_from_registers
from balbot_sim.twin import MotorDrivenTwin

__all__ = ['DevicePaths', 'EmulatorBusyError', 'Lines', 'RobotEmulator', 'Wiring', 'wheel_outputs']

MAX_CATCH_UP = 0.1  # s of physics one sync may integrate; a longer stall of this process is skipped and counted
HISTORY = 200  # packets and replies the device emulators keep (they are for tests; the emulator runs for hours)


@dataclass(frozen=True)
class Wiring:
    """How the emulated robot is wired and mounted.

    :param left_motor: the Qik output driving the left wheel, ``'M0'`` or ``'M1'``; the right wheel is on
        the other.
    :param motor_signs: (left, right): +1 where a positive Qik speed rolls that wheel forward, −1 where the
        motor is mounted (or wired) the other way round.
    :param encoder_signs: (left, right): +1 where that wheel's channel counts up rolling forward.
    :param imu_axes: the chip's mounting (which of its axes point forward and up, and the pitch axis).
    """

    left_motor: str = 'M0'
    motor_signs: tuple = (1, 1)
    encoder_signs: tuple = (1, 1)
    imu_axes: ImuAxes = field(default_factory=ImuAxes)

    def __post_init__(self):
        if self.left_motor not in ('M0', 'M1'):
            raise ValueError(f"left_motor must be 'M0' or 'M1', got {self.left_motor!r}")
        for name in ('motor_signs', 'encoder_signs'):
            signs = tuple(getattr(self, name))
            if len(signs) != 2 or any(sign not in (1, -1) for sign in signs):
                raise ValueError(f'{name} must be two signs, each 1 or -1, got {list(signs)}')


@dataclass(frozen=True)
class Lines:
    """The devices' links as the robot has them.

    :param qik_baud: the Qik's serial line [bit/s] (it autobauds up to 38400).
    :param encoder_baud: the encoder board's [bit/s] (ROSArduinoBridge's default 57600).
    :param encoder_processing_time: the board's own time from a request to its reply [s].
    :param i2c_clock_hz: the I2C bus clock [Hz] (400 kHz fast mode; the Raspberry Pi's default is 100 kHz).
    """

    qik_baud: float = qp.MAX_BAUD
    encoder_baud: float = 57600
    encoder_processing_time: float = 100e-6
    i2c_clock_hz: float = 400e3


@dataclass(frozen=True)
class DevicePaths:
    """Where the drivers find the devices: two pty links and the I2C socket."""

    qik: str
    encoders: str
    i2c: str


class EmulatorBusyError(RuntimeError):
    """The device paths are in use by another emulator."""


def _serving(socket_path):
    """Whether a live server accepts connections on ``socket_path`` (a stale file from a crash does not)."""
    import socket

    probe = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        probe.connect(str(socket_path))
    except OSError:
        return False
    finally:
        probe.close()
    return True


def wheel_outputs(left_motor):
    """(Qik output of the left wheel, of the right wheel) as indices 0 (M0) and 1 (M1)."""
    left = 0 if left_motor == 'M0' else 1
    return left, 1 - left


class RobotEmulator:
    """One emulated robot; :meth:`start` serves its devices, :meth:`stop` removes them.

    :param robot: the :class:`~balbot_model.params.RobotParameters` it physically is (the drivers and
        the estimator may believe another set).
    :param initial_state: x0 = [φ, θ, φ̇, θ̇] [rad, rad, rad/s, rad/s], where it is held.
    :param paths: :class:`DevicePaths`.
    :param wiring: :class:`Wiring`. :param lines: :class:`Lines`.
    :param seed: of the IMU noise.
    :param physics_step: integration step, and the IMU's sample period [s].
    :param ground_contact_angle: |θ| at which the body lies on the ground [rad].
    :param hold_time: < 0 held until :meth:`release`; 0 free from the start; > 0 let go that long after it [s].
    :param imu_address: the MPU-6050's I2C address (0x68, AD0 low).
    :param clock: the time source [s].
    """

    def __init__(self, robot, initial_state, paths, wiring=Wiring(), lines=Lines(), seed=0, physics_step=0.001,
                 ground_contact_angle=math.pi / 2, hold_time=-1.0, imu_address=0x68, clock=time.monotonic):
        self.robot, self.wiring, self.hold_time, self.clock = robot, wiring, hold_time, clock
        self.lock = threading.RLock()
        self.twin = MotorDrivenTwin(robot, initial_state, physics_step, ground_contact_angle)
        self.chip = Mpu6050Physics(robot.sensors, robot.body.wheel_radius, robot.body.gravity, wiring.imu_axes,
                                   np.random.default_rng(seed))
        self.radians_per_count = 2.0 * math.pi / (robot.sensors.encoder_counts_per_motor_rev * robot.motor.gear_ratio)
        self.outputs = wheel_outputs(wiring.left_motor)
        self.qik = _Qik(self, paths.qik, baud=lines.qik_baud)
        self.encoders = _EncoderBoard(self, paths.encoders, baud=lines.encoder_baud,
                                      processing_time=lines.encoder_processing_time)
        self.register_file = Mpu6050Emulator(address=imu_address, source=self._imu_sample)
        self.i2c = BusServer(paths.i2c, self.register_file, lines.i2c_clock_hz)
        for device in (self.qik, self.encoders):
            device.lock = self.lock  # one lock for the physics and every device that reads or drives it
        self.physics_overruns = 0
        self.wheel_angle_offset = 0.0  # ψ the encoders had counted before the last reset [rad]
        self._start_run()

    # --- life ------------------------------------------------------------
    def start(self):
        """Serve the devices; :class:`EmulatorBusyError` if another emulator serves them already."""
        if _serving(self.i2c.path):
            raise EmulatorBusyError(f'another emulator serves {self.i2c.path} (its devices would be taken from it): '
                                    'stop it, or give this one other device paths')
        self.qik.start()
        self.encoders.start()
        self.i2c.start()
        return self

    def stop(self):
        self.i2c.stop()
        self.encoders.stop()
        self.qik.stop()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _start_run(self):
        self.origin = self.clock()  # clock time of the run's t = 0 [s]
        self.chip.reset()
        if self.hold_time == 0.0:
            self.twin.release()

    # --- what a hand does ---------------------------------------------------
    def release(self):
        with self.lock:
            self.sync(self.clock())
            self.twin.release()

    def push(self, push):
        """Start a :class:`~balbot_sim.twin.Push` now."""
        with self.lock:
            self.sync(self.clock())
            self.twin.start_push(push)

    def reset(self):
        """Back to the initial state, held; the encoders keep their counts."""
        with self.lock:
            self.sync(self.clock())
            before = self.wheel_angle()
            self.twin.reset()
            self.wheel_angle_offset += before - self.wheel_angle()
            self._start_run()

    # --- the physics ---------------------------------------------------------
    def sync(self, now):
        """Integrate the twin up to clock time ``now`` [s] with the voltages the Qik holds."""
        with self.lock:
            twin, dt = self.twin, self.twin.physics_step
            target = now - self.origin
            if target - twin.time > MAX_CATCH_UP:
                self.physics_overruns += 1
                twin.time = target - MAX_CATCH_UP
            voltages = self.wheel_voltages()
            dlpf = min(self.register_file.registers[reg.CONFIG] & 7, max(reg.DLPF_SETTINGS))
            while twin.time + dt <= target:
                if twin.held and 0.0 < self.hold_time <= twin.time:
                    twin.release()
                twin.step(voltages)
                self.chip.update(twin.state, twin.accelerations, twin.time, dt, dlpf)

    def wheel_voltages(self):
        """Per wheel, its motor's terminal voltage in the wheel's forward sense [V], None while coasting."""
        full_scale = qp.max_speed(self.qik.parameters[qp.PARAM_PWM])
        battery = self.robot.drive.battery_voltage
        return [None if self.qik.coasting[output] else sign * self.qik.speeds[output] / full_scale * battery
                for output, sign in zip(self.outputs, self.wiring.motor_signs, strict=True)]

    def wheel_angle(self):
        """ψ = φ − θ as the encoders count it, continuous over resets [rad]."""
        return self.twin.state[PHI] - self.twin.state[THETA] + self.wheel_angle_offset

    def encoder_counts(self, now):
        """(left, right) counts at clock time ``now``, each with its channel's sign."""
        with self.lock:
            self.sync(now)
            counts = self.wheel_angle() / self.radians_per_count
            return tuple(math.floor(sign * counts) for sign in self.wiring.encoder_signs)

    def _imu_sample(self, registers):
        with self.lock:
            self.sync(self.clock())
            if self.chip.accel is None:  # no physics step since the run began: sample the state as it is
                twin = self.twin
                self.chip.update(twin.state, twin.accelerations, twin.time, twin.physics_step, 0)
            return self.chip.raw_sample(settings_from_registers(registers))

    def ground_truth(self, now):
        """(simulated time [s], state [φ, θ, φ̇, θ̇], applied total torque [N·m]) at clock time ``now``."""
        with self.lock:
            self.sync(now)
            return self.twin.time, self.twin.state.tolist(), float(self.twin.applied.sum())


class _Qik(QikEmulator):
    """The Qik whose outputs drive the emulated motors: the physics is brought up to the moment each
    command, and each timeout, changes them."""

    def __init__(self, emulator, link, baud):
        super().__init__(link, baud=baud)
        self.emulator = emulator

    def received(self, data, now):
        self.emulator.sync(now)
        super().received(data, now)
        del self.packets[:-HISTORY]
        del self.raw_received[:-HISTORY]

    def tick(self, now):
        self.emulator.sync(now)
        super().tick(now)


class _EncoderBoard(EncoderBoardEmulator):
    """The encoder board counting the emulated wheels."""

    def __init__(self, emulator, link, baud, processing_time):
        self.emulator = emulator
        self._zero = (0, 0)
        super().__init__(link, baud=baud, processing_time=processing_time)

    def counts(self, now=None):
        left, right = self.emulator.encoder_counts(time.monotonic() if now is None else now)
        return left - self._zero[0], right - self._zero[1]

    def reset_counts(self, now):
        self._zero = self.emulator.encoder_counts(now)

    def _reply(self, line, now):
        super()._reply(line, now)
        del self.replies[:-HISTORY]

