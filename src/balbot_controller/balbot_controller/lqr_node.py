"""lqr_node: ``state`` → ``wheel_torque``, event-driven.

The torque is computed in the ``state`` callback, u = −Kx saturated at
``max_torque``, split evenly over both wheels and stamped with the state's
stamp, so sensor-to-torque latency can be measured downstream. K is designed
at start-up from the parameter set's model and the weights; setting
``state_weights`` or ``input_weight`` at run time redesigns it (this replaces
the paper's LCD-and-buttons tuning), and invalid weights are refused with
the reason.

Safety: the controller starts disarmed unless ``autostart`` is true; the
``enable`` service (std_srvs/SetBool) arms and disarms it. |θ| > ``fall_angle``
disarms it and latches until re-enabled. A watchdog sends zero torque when
``state`` is older than ``state_timeout``, and zero torque is sent on
shutdown.
"""

import math
import sys

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from balbot_controller.balance_controller import BalanceController
from balbot_controller.lqr_design import WeightError, design_lqr
from balbot_controller.watchdog import Watchdog
from balbot_model import params
from balbot_model.actuator import stall_limited_torque
from balbot_model.dynamics import WheeledPendulum
from balbot_model.health import ERROR, Health, to_diagnostic_status
from balbot_model.interface import STATE_JOINTS, WHEEL_JOINTS
from balbot_model.linearization import linearize
from balbot_model.shutdown import spin_until_stopped, stop_on_signals

default_max_torque = stall_limited_torque  # the max_torque default [N·m]


class LqrNode(Node):
    def __init__(self):
        super().__init__('lqr_node')
        robot = params.load(self.declare_parameter('parameter_set', 'mr_struggles_v1_1').value)
        self.model = linearize(WheeledPendulum(robot.body))
        weights = self.declare_parameter('state_weights', list(robot.controller.state_weights)).value
        input_weight = self.declare_parameter('input_weight', robot.controller.input_weight).value
        max_torque = self.declare_parameter('max_torque', default_max_torque(robot)).value
        fall_angle = self.declare_parameter('fall_angle', math.radians(45.0)).value
        period = robot.controller.control_period
        timeout = self.declare_parameter('state_timeout', 2.0 * period).value
        autostart = self.declare_parameter('autostart', False).value
        for name, value in (('max_torque', max_torque), ('fall_angle', fall_angle), ('state_timeout', timeout)):
            if not value > 0.0:
                raise ValueError(f'{name} must be > 0, got {value}')
        design = design_lqr(self.model, weights, input_weight)
        self.weights = (list(weights), input_weight)
        self.controller = BalanceController(design.gain, max_torque, fall_angle)
        if autostart:
            self.controller.arm()
        self.watchdog = Watchdog(timeout)
        self.period = period
        self.health = Health()
        self.latencies = []
        self.outputs = 0
        self.saturated = 0
        self.zero_sent_at = None
        self.torque_message = JointState(name=list(WHEEL_JOINTS))  # built once, filled per output
        self.get_logger().info(f'K = {np.round(design.gain, 4).tolist()} (u = -Kx), max torque {max_torque:.4f} N*m')

        self.torque_pub = self.create_publisher(JointState, 'wheel_torque', qos_profile_sensor_data)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(JointState, 'state', self.on_state, qos_profile_sensor_data)
        self.create_service(SetBool, 'enable', self.on_enable)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        # Restarted by every state, so it only fires when states are late (not 400 times a second at
        # 1 kHz); the first check after the timeout still comes within period / 2 of it.
        self.watchdog_timer = self.create_timer(period / 2.0, self.on_watchdog)
        self.create_timer(1.0, self.publish_diagnostics)

    def now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def on_state(self, message):
        positions = dict(zip(message.name, message.position, strict=False))
        velocities = dict(zip(message.name, message.velocity, strict=False))
        if not all(joint in positions and joint in velocities for joint in STATE_JOINTS):
            self.health.reject('state_layout')
            return
        state = [positions[name] for name in STATE_JOINTS] + [velocities[name] for name in STATE_JOINTS]  # [φ, θ, φ̇, θ̇]
        was_fallen = self.controller.fallen
        output = self.controller.compute(state)
        if output.reason == 'state_not_finite':
            self.health.reject('state_not_finite')
        if self.controller.fallen and not was_fallen:
            self.get_logger().error(f'fall detected at theta = {state[1]:.3f} rad: disarmed until re-enabled')
        self.watchdog.feed(self.now())
        self.watchdog_timer.reset()
        self.publish_torque(output.torque, message.header.stamp)
        stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        self.latencies.append(self.now() - stamp)
        self.outputs += 1
        self.saturated += output.saturated

    def publish_torque(self, torque, stamp):
        message = self.torque_message
        message.header.stamp = stamp
        message.effort = [torque / 2.0, torque / 2.0]
        self.torque_pub.publish(message)

    def publish_zero(self):
        self.publish_torque(0.0, self.get_clock().now().to_msg())

    def on_watchdog(self):
        now = self.now()
        if not self.watchdog.expired(now):
            self.zero_sent_at = None
            return
        if self.zero_sent_at is None or now - self.zero_sent_at >= self.period:
            if self.zero_sent_at is None and self.watchdog.last_fed is not None:
                self.health.reject('state_stale')
            self.publish_zero()
            self.zero_sent_at = now

    def on_enable(self, request, response):
        if request.data:
            self.controller.arm()
            response.message = 'armed'
        else:
            self.controller.disarm()
            self.publish_zero()
            response.message = 'disarmed'
        response.success = True
        return response

    def on_set_parameters(self, parameters):
        weights, input_weight = self.weights
        changed = False
        for parameter in parameters:
            if parameter.name == 'state_weights':
                weights, changed = list(parameter.value), True
            elif parameter.name == 'input_weight':
                input_weight, changed = parameter.value, True
            elif parameter.name in ('max_torque', 'fall_angle') and not parameter.value > 0.0:
                return SetParametersResult(successful=False, reason=f'{parameter.name} must be > 0')
            elif parameter.name in ('parameter_set', 'state_timeout', 'autostart'):
                return SetParametersResult(successful=False, reason=f'{parameter.name} is read at start-up only')
        if changed:
            try:
                design = design_lqr(self.model, weights, input_weight)
            except WeightError as error:
                return SetParametersResult(successful=False, reason=str(error))
            self.controller.set_gain(design.gain)
            self.weights = (weights, input_weight)
            self.get_logger().info(f'new weights: K = {np.round(design.gain, 4).tolist()}')
        for parameter in parameters:
            if parameter.name == 'max_torque':
                self.controller.max_torque = parameter.value
            elif parameter.name == 'fall_angle':
                self.controller.fall_angle = parameter.value
        return SetParametersResult(successful=True)

    def publish_diagnostics(self):
        if self.controller.fallen:
            self.health.set_fault('fallen: disarmed until enable', ERROR)
        elif self.health.fault is not None:
            self.health.clear_fault()
        self.health.record('armed', self.controller.armed)
        self.health.record('gain', np.round(self.controller.gain, 4).tolist())
        self.health.record('outputs', self.outputs)
        self.health.record('saturated_share', self.saturated / self.outputs if self.outputs else 0.0)
        if self.latencies:
            self.health.record('latency_p50', float(np.percentile(self.latencies, 50)))
            self.health.record('latency_max', float(np.max(self.latencies)))
            self.latencies.clear()
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [to_diagnostic_status(self.health, f'{self.get_name()}: controller', 'balbot_controller')]
        self.diagnostics_pub.publish(array)


def main(args=None):
    # See balbot_model.shutdown: the context stays alive to send zero torque.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop_on_signals()
    node = None
    try:
        node = LqrNode()
        spin_until_stopped(EventsExecutor(), node, rclpy.ok)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, WeightError) as error:  # a bad parameter or parameter file
        sys.exit(f'lqr_node: {error}')
    finally:
        if node is not None and rclpy.ok():
            node.publish_zero()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
