"""sim_node: the simulated twin, publishing what the robot's drivers publish.

Publishes ``imu/data_raw`` (as imu_node), ``joint_states`` (as encoder_node)
and the ground truth ``sim/state``; consumes ``wheel_torque`` (as qik_node).
Physics follows the wall clock times ``real_time_factor``. Header stamps are
the node's clock at the start of the run plus simulated time, so with a
factor other than 1 they run at simulated speed (stamp differences stay
true sample intervals for the estimator). Sensors are sampled at the
instants t0 + k / ``rate`` (at the last physics step before each instant),
t0 being the first tick of the run, moved back whenever a tick comes before
its instant (the first tick may have been late), so that no sample is ever
taken ahead of the clock: a stamp is never in the future, and latencies
measured against it are never flattered. Each instant is sensed at most
once: a timer tick a little
early or late neither repeats a sample nor skips one, whatever the timer's
phase against the physics steps; ticks late by more than half a period skip
samples, and so does a late tick that finds the twin already moved on by a
torque command to a state it sensed; both are counted (``samples_missed``).
``sim/state`` is only published while someone subscribes to it.

The twin starts **held** at ``initial_state``, as a hand holds the real
robot while the estimator calibrates, until ``sim/release`` (``hold_time``
< 0, the default; 0 starts it free, > 0 lets go after that many seconds).

Services, all std_srvs/Trigger: ``sim/release`` lets go of a held robot;
``sim/push`` applies the ``push_*`` parameters now; ``sim/reset`` puts the
twin back at ``initial_state``, held again (after a fall: ``sim/reset``,
``enable`` on lqr_node, ``sim/release``; kalman_node re-initialises its
tilt from the accelerometer by itself when the twin jumps).

Commands: a ``wheel_torque`` effort that is not finite or beyond
``MAX_PLAUSIBLE_TORQUE_FACTOR`` times the drive's torque limit is rejected
and counted. A command whose stamp is one of the twin's own sample stamps
answers that sample; their count since the run started is the
``commands_answering_samples`` diagnostic of the readiness contract
(:mod:`balbot_node.readiness`). While a node other than ``controller_node``
publishes ``wheel_torque``, only commands that answer a sample are used
(:mod:`balbot_model.command_source`).
"""

import math
from collections import deque

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from balbot_model import interface, params
from balbot_model.dynamics import STATE_NAMES
from balbot_model.health import ERROR, WARN, Health
from balbot_model.interface import STATE_JOINTS, WHEEL_JOINTS, joint_values
from balbot_node.cdr_input import create_cdr_subscription
from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate
from balbot_node.command_sources import CommandSourceWatch
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.parameters import INT64_MAX, declare_parameter
from balbot_node.qos import SENSOR_DATA
from balbot_node.runtime import run_node
from balbot_node.scheduling import declare_realtime
from balbot_sim.push_parameters import configured_push, declare_push_parameters
from balbot_sim.sensors import EncoderModel, ImuModel
from balbot_sim.twin import Twin

HELD = 'held at the initial state'
MAX_CATCH_UP = 0.1  # s of simulated time per callback before we declare an overrun
NO_COMMAND = (0.0, 0.0)  # per wheel [N·m]
# An instant this close to a physics step counts as on it: summed steps drift by ~1e-15 s, and
# after an overrun the twin's steps line up with the sensor instants exactly.
INSTANT_TOLERANCE = 1e-6  # s
# A tick this much before its instant still senses it (timer jitter); an earlier one moves the phase.
EARLY_TOLERANCE = 50e-6  # s
# A wheel command beyond this many times the drive's torque limit is no command the drive could
# follow: rejected, not clipped (1e308 N·m once overflowed the actuator lag to NaN).
MAX_PLAUSIBLE_TORQUE_FACTOR = 10.0
REMEMBERED_SAMPLES = 100  # own sample stamps a command may answer (0.5 s at 200 Hz)


class SimNode(Node):
    def __init__(self):
        super().__init__('sim_node')
        # Every number has a finite, physical range (rclpy refuses a value outside it, at start-up and at run
        # time); check_parameters checks what a range cannot: rate <= physics_rate, a tilt short of the ground.
        # push_* are read at each push, so they stay writable; everything else is read at start-up only.

        def declare(name, default, description, unit='', low=None, high=None, read_only=True):
            return declare_parameter(self, name, default, description, unit, low, high, read_only)

        robot = params.load(declare('parameter_set', 'mr_struggles_v1_1',
                                    'shipped parameter set name or path to a parameter YAML'))
        self.rate = declare('rate', 1.0 / robot.controller.control_period,
                            'sensor sample and publish rate; rate <= physics_rate', 'Hz', 1.0, 10_000.0)
        physics_rate = declare('physics_rate', 1000.0, 'integration rate of the twin (step 1/physics_rate)', 'Hz',
                               100.0, 100_000.0)
        # Up to 100x: beyond, a step no longer advances a float's simulated time (1e308 once looped for ever).
        self.real_time_factor = declare('real_time_factor', 1.0, 'simulated seconds per wall-clock second',
                                        '-', 0.01, 100.0)
        initial_state = declare('initial_state', [0.0, math.radians(5.0), 0.0, 0.0],
                                'state the twin starts and is reset to, held: [phi, theta, phi_dot, theta_dot]',
                                'rad, rad, rad/s, rad/s')
        seed = declare('seed', 0, 'seed of the sensor noise', '-', 0, INT64_MAX)
        self.hold_time = declare('hold_time', -1.0, 'let go this long after the start of a run; < 0 held until '
                                 'sim/release, 0 free from the start', 's', -1.0, 3600.0)
        self.command_timeout = declare('command_timeout', 0.05, 'a wheel_torque older than this is dropped for '
                                       'zero torque', 's', 0.001, 1.0)
        declare_push_parameters(self)
        self.push_time = declare('push_time', -1.0, 'push once at this time of a run (twin clock); < 0 never', 's',
                                 -1.0, 3600.0)
        ground_angle = declare('ground_contact_angle', math.pi / 2, '|theta| at which the body lies on the ground',
                               'rad', 0.1, math.pi / 2)
        self.frame_id = declare('frame_id', 'imu_link', 'frame_id of the imu/data_raw messages')
        self.check_parameters(physics_rate, initial_state, ground_angle)

        self.twin = Twin(robot, initial_state, 1.0 / physics_rate, ground_angle)
        self.imu = ImuModel(robot.sensors, robot.body.wheel_radius, robot.body.gravity, np.random.default_rng(seed))
        self.encoder = EncoderModel(robot.sensors.encoder_counts_per_motor_rev * robot.motor.gear_ratio)
        self.gyro_variance = robot.sensors.gyro_noise_std**2
        self.accel_variance = self.imu.accel_noise_std**2
        self.command = NO_COMMAND
        self.command_received = None  # clock [ns]
        self.max_plausible_torque = MAX_PLAUSIBLE_TORQUE_FACTOR * robot.drive.torque_limit
        self.pushed_automatically = False
        self.health = Health()
        declare_realtime(self, self.health)
        self.command_sources = CommandSourceWatch(self, self.health)
        self.start_run()
        self.prepare_messages()

        self.imu_pub = self.create_publisher(Imu, interface.TOPIC_IMU_RAW, SENSOR_DATA)
        self.joint_pub = self.create_publisher(JointState, interface.TOPIC_JOINT_STATES, SENSOR_DATA)
        self.truth_pub = self.create_publisher(JointState, interface.TOPIC_SIM_STATE, SENSOR_DATA)
        create_cdr_subscription(self, JointState, interface.TOPIC_WHEEL_TORQUE, self.on_wheel_torque, SENSOR_DATA,
                                lambda reason: self.health.reject(f'torque_{reason}'))
        self.create_service(Trigger, interface.SERVICE_SIM_RESET, self.on_reset)
        self.create_service(Trigger, interface.SERVICE_SIM_RELEASE, self.on_release)
        self.create_service(Trigger, interface.SERVICE_SIM_PUSH, self.on_push)
        self.create_timer(1.0 / (self.rate * self.real_time_factor), self.on_sensor_tick)
        self.diagnostics = DiagnosticsPublisher(self, self.health, f'{self.get_name()}: twin', interface.HARDWARE_SIM,
                                                self.refresh_diagnostics)

    def check_parameters(self, physics_rate, initial_state, ground_angle):
        problems = []
        if not self.rate > 0.0 or not physics_rate >= self.rate:
            problems.append(f'need 0 < rate <= physics_rate, got rate={self.rate}, physics_rate={physics_rate}')
        if not self.real_time_factor > 0.0:
            problems.append(f'real_time_factor must be > 0, got {self.real_time_factor}')
        if len(initial_state) != 4 or not all(math.isfinite(v) for v in initial_state):
            problems.append(f'initial_state needs 4 finite values {list(STATE_NAMES)}, got {list(initial_state)}')
        elif not abs(initial_state[1]) < ground_angle:
            problems.append(f'initial tilt {initial_state[1]} rad is already on the ground ({ground_angle} rad)')
        if not self.command_timeout > 0.0:
            problems.append(f'command_timeout must be > 0, got {self.command_timeout}')
        if problems:
            raise ValueError('sim_node parameters: ' + '; '.join(problems))

    def start_run(self):
        self.twin.reset()
        self.encoder.reset()
        self.origin = self.now_ns()  # clock at the start of the run [ns]
        self.first_tick = None  # simulated time of the run's first sensor tick [s]
        self.last_sample = -1  # index k of the last sensor instant published
        self.last_sensed = None  # simulated time of the last state published [s]
        self.samples_missed = 0
        self.sample_stamps = deque(maxlen=REMEMBERED_SAMPLES)  # [ns] of the samples published
        self.answered_commands = 0
        self.pushed_automatically = False
        if self.hold_time == 0.0:
            self.twin.release()

    def prepare_messages(self):
        """The outgoing messages, serialized once: a tick writes only its numbers (balbot_node.cdr_output)."""
        imu = Imu()
        imu.header.frame_id = self.frame_id
        imu.orientation_covariance[0] = -1.0
        for index in (0, 4, 8):
            imu.angular_velocity_covariance[index] = self.gyro_variance
            imu.linear_acceleration_covariance[index] = self.accel_variance
        self.imu_cdr = CdrTemplate(imu, [*STAMP_FIELDS, 'angular_velocity.x', 'angular_velocity.y',
                                         'angular_velocity.z', 'linear_acceleration.x', 'linear_acceleration.y',
                                         'linear_acceleration.z'])
        self.joint_cdr = CdrTemplate(JointState(name=list(WHEEL_JOINTS), position=[0.0, 0.0], velocity=[0.0, 0.0]),
                                     [*STAMP_FIELDS, 'position', 'velocity'])
        truth = JointState(name=list(STATE_JOINTS), position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0])
        self.truth_cdr = CdrTemplate(truth, [*STAMP_FIELDS, 'position', 'velocity', 'effort'])

    def now_ns(self):
        """The node's clock [ns]; plain integers are cheaper than rclpy Time arithmetic at 1 kHz.

        Read once per callback and passed on: one reading costs 9 µs here, most of it building
        the rclpy Time.
        """
        return self.get_clock().now().nanoseconds

    def simulated_target(self, now):
        """Simulated time the twin should have reached at clock ``now`` [ns] [s]."""
        return (now - self.origin) * 1e-9 * self.real_time_factor

    def sync(self, now, target=None):
        """Integrate up to ``target`` [s of simulated time] (default: clock ``now`` [ns]) with the command held."""
        if target is None:
            target = self.simulated_target(now)
        if target - self.twin.time > MAX_CATCH_UP:
            self.health.reject('physics_overrun')
            self.twin.time = target - MAX_CATCH_UP
        command = self.command if self.command_is_fresh(now) else NO_COMMAND
        while self.twin.time + self.twin.physics_step <= target:
            self.release_when_due()
            self.push_when_due()
            was_fallen = self.twin.fallen
            self.twin.step(command)
            if self.twin.fallen and not was_fallen:
                self.get_logger().warning(f'robot fell at t = {self.twin.time:.3f} s; integration stopped')
                self.health.set_fault('fallen: body on the ground', ERROR)

    def release_when_due(self):
        if self.twin.held and 0.0 < self.hold_time <= self.twin.time:
            self.twin.release()

    def push_when_due(self):
        if not self.pushed_automatically and 0.0 <= self.push_time <= self.twin.time:
            self.pushed_automatically = True
            self.twin.start_push(self.configured_push())

    def configured_push(self):
        return configured_push(self)

    def command_is_fresh(self, now):
        """Whether the last command is within ``command_timeout`` of clock ``now`` [ns]."""
        if self.command_received is None:
            return False
        age = (now - self.command_received) * 1e-9
        return age <= self.command_timeout

    def on_wheel_torque(self, message):
        rows = joint_values(message, WHEEL_JOINTS, 'effort')
        if rows is None:
            self.health.reject('torque_names')
            return
        command = tuple(rows[0])  # per wheel [N·m]
        if not all(math.isfinite(torque) for torque in command):
            self.health.reject('torque_not_finite')
            return
        if max(abs(torque) for torque in command) > self.max_plausible_torque:
            self.health.reject('torque_implausible')
            return
        answers_a_sample = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec in self.sample_stamps
        rejection = self.command_sources.rejection(answers_a_sample)
        if rejection is not None:
            self.health.reject(rejection)
            return
        now = self.now_ns()
        self.sync(now)  # the old command holds until this instant
        self.command = command
        self.command_received = now
        if answers_a_sample:
            self.answered_commands += 1

    def on_sensor_tick(self):
        clock = self.now_ns()
        now = self.simulated_target(clock)
        if self.first_tick is None:
            self.first_tick = now  # the timer's phase: instants are first_tick + k / rate
        position = (now - self.first_tick) * self.rate
        sample = round(position)
        if (sample - position) / self.rate > EARLY_TOLERANCE:
            self.first_tick = now - sample / self.rate  # the phase came from a late tick: move it back to now
        if sample <= self.last_sample:
            return  # the timer fired early: this instant was sensed already
        if self.last_sample >= 0:
            self.samples_missed += sample - self.last_sample - 1
        self.last_sample = sample
        self.sync(clock, self.first_tick + sample / self.rate + INSTANT_TOLERANCE)
        if self.last_sensed is not None and self.twin.time <= self.last_sensed:
            # A torque command arriving before this late tick moved the twin past the instant,
            # and that state went out last time: nothing new to sense.
            self.samples_missed += 1
            return
        self.last_sensed = self.twin.time
        stamp_ns = self.origin + int(self.twin.time * 1e9)
        self.stamp = divmod(stamp_ns, 1_000_000_000)  # (sec, nanosec)
        self.sample_stamps.append(stamp_ns)
        self.publish_sensors()
        if self.command_received is not None and not self.command_is_fresh(clock):
            self.health.record('command', 'stale: zero torque')
        else:
            self.health.record('command', 'fresh' if self.command_received is not None else 'none yet')

    def publish_sensors(self):
        """Encoders, IMU and ground truth at ``self.stamp``.

        The encoders go first: the IMU sample is what makes the estimator publish a state, and it
        then combines it with wheel data of the same instant. The other way round it used the
        previous sample's, and after a stall of the twin longer than the estimator's
        ``wheel_timeout`` it found them stale and dropped the first sample.
        """
        state = self.twin.state
        sec, nanosec = self.stamp
        angle, wheel_rate = self.encoder.read(state, self.twin.time)
        self.joint_pub.publish(self.joint_cdr.pack(sec, nanosec, (angle, angle), (wheel_rate, wheel_rate)))

        rate, accel = self.imu.read(state, self.twin.accelerations, self.twin.time)
        self.imu_pub.publish(self.imu_cdr.pack(sec, nanosec, *rate.tolist(), *accel.tolist()))

        if self.truth_pub.get_subscription_count() == 0:
            return
        phi, theta, phi_dot, theta_dot = state.tolist()
        applied = float(self.twin.applied.sum())
        self.truth_pub.publish(self.truth_cdr.pack(sec, nanosec, (phi, theta), (phi_dot, theta_dot), (applied, 0.0)))

    def on_reset(self, request, response):
        self.start_run()
        self.command_received = None
        self.health.clear_fault()
        response.success, response.message = True, 'twin reset to its initial state'
        return response

    def on_release(self, request, response):
        self.twin.release()
        response.success, response.message = True, 'released'
        return response

    def on_push(self, request, response):
        push = self.configured_push()
        if not all(math.isfinite(v) for v in (push.force, push.duration, push.height)) or push.duration <= 0.0:
            response.success, response.message = False, f'invalid push parameters {push}'
            return response
        self.sync(self.now_ns())
        self.twin.start_push(push)
        response.success, response.message = True, f'pushing {push.force} N for {push.duration} s at {push.height} m'
        return response

    def report_hold(self):
        if self.twin.held and self.health.fault is None:
            self.health.set_fault(HELD, WARN)
        elif not self.twin.held and self.health.fault == HELD:
            self.health.clear_fault()

    def refresh_diagnostics(self):
        self.health.record('sim_time', self.twin.time)
        self.health.record('samples_missed', self.samples_missed)
        self.health.record(interface.KEY_HELD, self.twin.held)
        self.health.record(interface.KEY_FALLEN, self.twin.fallen)
        self.health.record(interface.KEY_ANSWERED_COMMANDS, self.answered_commands)
        self.health.record('applied_torque', float(self.twin.applied.sum()))
        self.report_hold()


def main(args=None):
    run_node('sim_node', SimNode, args)


if __name__ == '__main__':
    main()
