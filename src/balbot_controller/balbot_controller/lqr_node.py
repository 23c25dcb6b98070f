"""lqr_node: ``state`` → ``wheel_torque``, event-driven.

The torque is computed in the ``state`` callback, u = −Kx saturated at
``max_torque``, split evenly over both wheels and stamped with the state's
stamp, so sensor-to-torque latency can be measured downstream (and is
measured here: ``latency_p50/p99/max`` in diagnostics, since start or since
the last ``enable``, :mod:`balbot_controller.latency`). K is designed at start-up from the
parameter set's model and the weights; setting ``state_weights`` or
``input_weight`` at run time redesigns it (this replaces the paper's
LCD-and-buttons tuning), and invalid weights are refused with the reason.

Safety:

- the controller starts disarmed unless ``autostart`` is true; the
  ``enable`` service (std_srvs/SetBool) arms and disarms it, and arming
  clears a fall latch. Arming is refused, with the reason, while the last
  state is fallen (|θ| > ``fall_angle``: hold it upright first) and while a
  loop topic has more than one writer (:mod:`balbot_model.topic_writers`;
  this node also watches the writers of ``state`` and of its own
  ``wheel_torque``);
- |θ| > ``fall_angle`` disarms it and latches until re-enabled;
- disarmed, it is silent: one zero torque when it disarms (on ``enable``
  false, or answering the state that showed the fall), then nothing. A
  second lqr_node started by mistake once answered every state with a zero,
  halving the gain of the armed one; the wheel nodes' own command timeouts
  stop the motors of a silent controller;
- an identification experiment (``excite``, std_srvs/Trigger; armed only)
  adds a known PRBS torque (:mod:`balbot_controller.excitation`:
  ``excitation_amplitude``, ``excitation_band``, ``excitation_duration``,
  read when it starts) to −Kx before the saturation, and publishes what it
  added on ``excitation``, stamped like the torque. It ends after its
  duration, on disarm and on a fall;
- a gap in ``state`` is bridged (:mod:`balbot_controller.watchdog`): the
  last torque is held for ``state_timeout``, ramped to zero over
  ``ramp_time``, then zero; while the gap lasts, the torque is re-sent every
  control period, stamped with this node's clock (so it never counts as an
  answer to a state), and diagnostics hold an ERROR "no state for X s"
  once the bridge has run out;
- zero torque on disarm and on shutdown;
- a torque publish that takes longer than one control period is counted
  (``publish_stalls``, ``longest_publish`` in diagnostics) and logged: the
  middleware held the loop. Fast DDS does so for up to 1 s when a process
  dies inside a shared-memory write to a reader this node also writes to
  (docs/reliability.md); meanwhile the motor side's own command timeout
  brakes the wheels.

``max_torque`` and ``fall_angle`` can be changed at run time within their
ranges (at most the drive's stall torque, at most 90°); the rest is read at
start-up only.
"""

import math
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from balbot_controller.balance_controller import DEFAULT_FALL_ANGLE, BalanceController
from balbot_controller.excitation import Excitation
from balbot_controller.lqr_design import WeightError, design_lqr
from balbot_controller.watchdog import GapBridge
from balbot_model import interface, params
from balbot_model.actuator import stall_limited_torque
from balbot_model.dynamics import WheeledPendulum
from balbot_model.health import ERROR, Health
from balbot_model.interface import STATE_JOINTS, WHEEL_JOINTS, joint_values
from balbot_model.latency import LatencyHistogram
from balbot_model.linearization import linearize
from balbot_node.cdr_input import create_cdr_subscription
from balbot_node.cdr_output import STAMP_FIELDS, CdrTemplate
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.parameters import declare_parameter
from balbot_node.qos import SENSOR_DATA, SENSOR_STREAM
from balbot_node.runtime import run_node
from balbot_node.scheduling import declare_realtime
from balbot_node.timed_publish import TimedPublisher
from balbot_node.writer_watch import WriterWatch, loop_writer_faults

default_max_torque = stall_limited_torque  # the max_torque default and upper bound [N·m]
LATE_FACTOR = 1.5  # a state later than this many periods starts the bridge's outputs
# How long the node stays in the graph after its shutdown zero [s]. The zero goes out best effort, and over
# shared memory a reader fetches it from this process's segment: when the process went at once, a reader busy
# at that moment lost it (test_lqr_node_sends_zero_torque_when_it_shuts_down beside two CPU-bound processes:
# 3 of 10 stops lost it; with the linger none of 25, and none of 10 unloaded).
SHUTDOWN_LINGER = 0.2


class LqrNode(Node):
    def __init__(self, node_name='lqr_node'):
        super().__init__(node_name)

        def declare(name, default, description, unit='', low=None, high=None, read_only=True):
            return declare_parameter(self, name, default, description, unit, low, high, read_only)

        robot = params.load(declare('parameter_set', 'mr_struggles_v1_1',
                                    'shipped parameter set name or path to a parameter YAML'))
        self.robot = robot
        self.model = linearize(WheeledPendulum(robot.body))
        stall = default_max_torque(robot)
        weights = declare('state_weights', list(robot.controller.state_weights),
                          'LQR Q diagonal for [phi, theta, phi_dot, theta_dot]; setting it redesigns K',
                          read_only=False)
        input_weight = declare('input_weight', robot.controller.input_weight,
                               'LQR R; setting it redesigns K', low=1e-12, high=1e12, read_only=False)
        max_torque = declare('max_torque', stall, 'saturation of the total wheel torque', 'N*m', 1e-6, stall,
                             read_only=False)
        fall_angle = declare('fall_angle', DEFAULT_FALL_ANGLE, '|theta| beyond which the robot has fallen',
                             'rad', 0.01, math.pi / 2, read_only=False)
        self.period = robot.controller.control_period
        hold = declare('state_timeout', 4 * self.period, 'the last torque is held this long without a state',
                       's', self.period, 1.0)
        ramp = declare('ramp_time', 6 * self.period, 'then ramped to zero over this', 's', 0.0, 1.0)
        autostart = declare('autostart', False, 'arm at start-up instead of waiting for enable')
        # The experiment's settings, read when excite starts one; at most half the stall torque, so that the
        # controller keeps at least as much to balance with as the excitation takes.
        declare('excitation_amplitude', min(0.005, stall / 2), 'identification PRBS: added total torque',
                'N*m', 1e-4, stall / 2, read_only=False)
        declare('excitation_band', 10.0, 'identification PRBS: flat (-3 dB) up to', 'Hz', 0.5,
                0.4 / self.period, read_only=False)
        declare('excitation_duration', 30.0, 'identification PRBS: length', 's', 1.0, 600.0, read_only=False)
        declare('excitation_seed', 1, 'identification PRBS: which stretch of the sequence', '', 0, 2**31 - 1,
                read_only=False)
        self.excitation = None  # the running experiment's Excitation, else None
        self.excitation_runs = 0
        self.declare_law_parameters(declare)
        gain, law = self.design(weights, input_weight)
        self.weights = (list(weights), input_weight)
        self.controller = BalanceController(gain, max_torque, fall_angle, law)
        if autostart:
            self.controller.arm()
        self.bridge = GapBridge(hold, ramp)
        self.health = Health()
        declare_realtime(self, self.health)
        self.latency = LatencyHistogram()
        self.states = 0  # finite states received, answered or not (disarmed, it answers none)
        self.outputs = 0
        self.saturated = 0
        self.state_gaps = 0
        self.bridged_outputs = 0
        self.in_gap = False  # the watchdog is bridging a gap in state
        self.last_theta = None  # θ of the last finite state [rad]: arming is refused while it is fallen
        # Built once; an output writes its stamp and efforts into the bytes (balbot_node.cdr_output)
        self.torque_cdr = CdrTemplate(JointState(name=list(WHEEL_JOINTS), effort=[0.0, 0.0]),
                                      [*STAMP_FIELDS, 'effort'])
        self.excitation_cdr = CdrTemplate(JointState(name=list(WHEEL_JOINTS), effort=[0.0, 0.0]),
                                          [*STAMP_FIELDS, 'effort'])
        self.get_logger().info(f'{self.describe_law()}, max torque {max_torque:.4f} N*m')

        self.torque_pub = self.create_publisher(JointState, interface.TOPIC_WHEEL_TORQUE, SENSOR_DATA)
        self.torque_out = TimedPublisher(self.torque_pub, self.period, self.get_logger())
        self.excitation_pub = self.create_publisher(JointState, interface.TOPIC_EXCITATION, SENSOR_DATA)
        create_cdr_subscription(self, JointState, interface.TOPIC_STATE, self.on_state, SENSOR_STREAM,
                                lambda reason: self.health.reject(f'state_{reason}'))
        self.create_service(SetBool, interface.SERVICE_ENABLE, self.on_enable)
        self.create_service(Trigger, interface.SERVICE_EXCITE, self.on_excite)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.writers = WriterWatch(self, self.health, [interface.TOPIC_STATE, interface.TOPIC_WHEEL_TORQUE])
        # Restarted by every state, so it fires only when a state is LATE_FACTOR periods late, never on time;
        # during a gap, every period. (A shorter first period fired once between every two states.)
        self.late_period_ns = round(LATE_FACTOR * self.period * 1e9)
        self.gap_period_ns = round(self.period * 1e9)
        self.watchdog_timer = self.create_timer(self.late_period_ns * 1e-9, self.on_watchdog)
        self.diagnostics = DiagnosticsPublisher(self, self.health, f'{self.get_name()}: controller',
                                                interface.HARDWARE_CONTROLLER, self.refresh_diagnostics)

    # --- the law: -Kx here; mpc_node's is its MPC (balbot_controller.mpc_node) ---------------------------

    def declare_law_parameters(self, declare):
        """Parameters the law needs besides the weights (none for -Kx)."""

    def design(self, weights, input_weight):
        """(gain for diagnostics, law or None for -Kx) from the weights; raises WeightError for bad ones."""
        return design_lqr(self.model, weights, input_weight).gain, None

    def describe_law(self):
        return f'K = {np.round(self.controller.gain, 4).tolist()} (u = -Kx)'

    def record_law(self):
        """Diagnostics of the law (none for -Kx besides the gain)."""

    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def on_state(self, message):
        coordinates = joint_values(message, STATE_JOINTS, 'position', 'velocity')
        if coordinates is None:
            self.health.reject('state_layout')
            return
        positions, velocities = coordinates
        state = positions + velocities  # [φ, θ, φ̇, θ̇]
        was_fallen = self.controller.fallen
        stamp = message.header.stamp
        seconds = stamp.sec + stamp.nanosec * 1e-9
        added = self.excitation_at(seconds)
        output = self.controller.compute(state, added, seconds)
        if output.reason == 'state_not_finite':
            self.health.reject('state_not_finite')
            return  # not an answer: the bridge goes on from the last good state
        self.last_theta = state[1]
        self.states += 1
        just_fell = self.controller.fallen and not was_fallen
        if not self.controller.armed and not just_fell:
            return  # disarmed: silent (the fall's own state still gets its zero, below)
        self.publish_torque(output.torque, stamp)  # first: the wheels wait for it, not the books
        if self.excitation is not None:
            if self.controller.armed:
                self.excitation_pub.publish(self.excitation_cdr.pack(stamp.sec, stamp.nanosec,
                                                                     (added / 2.0, added / 2.0)))
            else:
                self.end_excitation('the robot fell')
        now = self.now()
        self.bridge.feed(now, output.torque)
        if self.in_gap:  # the gap is over: back to firing only when a state is late
            self.in_gap = False
            self.watchdog_timer.timer_period_ns = self.late_period_ns
        self.watchdog_timer.reset()
        self.latency.add(now - (message.header.stamp.sec + message.header.stamp.nanosec * 1e-9))
        if just_fell:
            self.get_logger().error(f'fall detected at theta = {state[1]:.3f} rad: disarmed until re-enabled')
        self.outputs += 1
        self.saturated += output.saturated

    def publish_torque(self, torque, stamp):
        half = torque / 2.0
        self.torque_out.publish(self.torque_cdr.pack(stamp.sec, stamp.nanosec, (half, half)))

    def publish_zero(self):
        self.bridge.cut()
        self.publish_torque(0.0, self.get_clock().now().to_msg())

    def on_watchdog(self):
        """Bridge a gap in ``state``: re-send the held, ramped or zero torque once per period."""
        now = self.now()
        if not self.controller.armed:
            return  # disarmed: silent; its one zero went out as it disarmed
        if self.bridge.last_fed is not None and self.bridge.age(now) < self.period:
            return  # a state came in while this call was queued: no gap
        if not self.in_gap:  # the gap begins: one output now, then one every period
            self.in_gap = True
            if self.bridge.last_fed is not None:  # not the wait for the first state
                self.state_gaps += 1
            self.watchdog_timer.timer_period_ns = self.gap_period_ns
            self.watchdog_timer.reset()
        self.bridged_outputs += 1
        self.publish_torque(self.bridge.torque(now), self.get_clock().now().to_msg())

    def on_enable(self, request, response):
        if request.data:
            refusal = self.arming_refusal()
            if refusal is not None:
                self.get_logger().warning(f'enable refused: {refusal}')
                response.success, response.message = False, refusal
                return response
            self.controller.arm()
            self.latency = LatencyHistogram()  # the figures describe the run that arming starts
            response.message = 'armed'
        else:
            self.controller.disarm()
            self.publish_zero()
            if self.excitation is not None:
                self.end_excitation('disarmed')
            response.message = 'disarmed'
        response.success = True
        return response

    def on_excite(self, request, response):
        """Start an identification experiment with the excitation_* parameters, if armed and none runs."""
        if not self.controller.armed:
            response.success, response.message = False, 'not armed: enable the controller (and let it balance) first'
        elif self.excitation is not None:
            response.success, response.message = False, 'an excitation is running already'
        else:
            value = {name: self.get_parameter(f'excitation_{name}').value
                     for name in ('amplitude', 'band', 'duration', 'seed')}
            self.excitation = Excitation(**value)  # the parameters' ranges make it valid
            self.excitation_runs += 1
            response.success = True
            response.message = (f"excitation: PRBS +-{value['amplitude']:g} N*m up to {value['band']:g} Hz for "
                                f"{value['duration']:g} s")
            self.get_logger().info(response.message)
        return response

    def excitation_at(self, now):
        """The running experiment's torque at state time ``now`` [s] (it starts at its first state), else 0."""
        if self.excitation is None:
            return 0.0
        if not self.excitation.running:
            self.excitation.begin(now)
        added = self.excitation.value(now)
        if not self.excitation.running:
            self.end_excitation('done')
        return added

    def end_excitation(self, why):
        self.excitation = None
        self.get_logger().info(f'excitation ended: {why}')

    def arming_refusal(self):
        """Why arming now would be unsafe, or None: the robot lies fallen, or a loop topic has two writers."""
        fall_angle = self.controller.fall_angle
        if self.last_theta is not None and abs(self.last_theta) > fall_angle:
            return (f'fallen: |theta| = {abs(self.last_theta):.3f} rad > fall_angle {fall_angle:.3f} rad; '
                    'hold it upright first')
        faults = loop_writer_faults(self)
        return '; '.join(faults) if faults else None

    def on_set_parameters(self, parameters):
        """Redesign K for new weights; apply new limits. Ranges and read-only are rclpy's checks."""
        weights, input_weight = self.weights
        changed = False
        for parameter in parameters:
            if parameter.name == 'state_weights':
                weights, changed = list(parameter.value), True
            elif parameter.name == 'input_weight':
                input_weight, changed = parameter.value, True
        if changed:
            try:
                gain, law = self.design(weights, input_weight)
            except WeightError as error:
                return SetParametersResult(successful=False, reason=str(error))
            self.controller.set_law(gain, law)
            self.weights = (weights, input_weight)
            self.get_logger().info(f'new weights: {self.describe_law()}')
        for parameter in parameters:
            if parameter.name == 'max_torque':
                self.controller.max_torque = parameter.value
            elif parameter.name == 'fall_angle':
                self.controller.fall_angle = parameter.value
        return SetParametersResult(successful=True)

    def refresh_diagnostics(self):
        now = self.now()
        if self.controller.fallen:
            self.health.set_fault('fallen: disarmed until enable', ERROR)
        elif self.controller.armed and self.bridge.last_fed is not None and self.bridge.gone(now):
            self.health.set_fault(f'no state for {self.bridge.age(now):.1f} s: zero torque', ERROR)
        elif self.health.fault is not None:
            self.health.clear_fault()
        self.health.record(interface.KEY_ARMED, self.controller.armed)
        self.health.record(interface.KEY_FALLEN, self.controller.fallen)
        self.health.record('gain', np.round(self.controller.gain, 4).tolist())
        self.health.record('states', self.states)
        self.health.record('excitation', self.excitation is not None)
        self.health.record('excitation_runs', self.excitation_runs)
        self.health.record('outputs', self.outputs)
        self.health.record('saturated_share', self.saturated / self.outputs if self.outputs else 0.0)
        self.health.record('state_gaps', self.state_gaps)
        self.health.record('bridged_outputs', self.bridged_outputs)
        self.torque_out.record(self.health)
        self.latency.record(self.health)
        self.record_law()


def release(node):
    """Zero torque as the node goes, while its context is alive (it is after a signal: balbot_node.runtime)."""
    if node.context.ok():
        node.publish_zero()
        time.sleep(SHUTDOWN_LINGER)  # nothing to wait on: a best-effort reader sends no acknowledgement


def main(args=None):
    run_node('lqr_node', LqrNode, args, release)


if __name__ == '__main__':
    main()
