"""relay_node: the middleware floor for bench_loop, a trivial rclpy hop.

Three of these stand in for sim_node → kalman_node → lqr_node → sim_node:

* a *source* (``rate`` > 0) publishes sensor_msgs/Imu on ``output`` at
  ``rate`` Hz, stamped with its clock, as sim_node publishes ``imu/data_raw``,
  and subscribes to ``input`` (the end of the chain) as sim_node subscribes to
  ``wheel_torque``;
* a *relay* (``rate`` = 0) republishes every message it receives on
  ``input`` unchanged on ``output``, so the stamp is carried as kalman_node
  and lqr_node carry it.

With ``side_topic`` set, the chain has the twin's shape (bench_loop's
*relays_twin_shape*): the source publishes a sensor_msgs/JointState on it
(two wheels' positions and velocities, as ``joint_states``) just before
each Imu, and a relay subscribes to it and does nothing with it, as
kalman_node takes the encoders beside the IMU.

Same QoS as the balbot graph (``qos_profile_sensor_data``). ``executor``
picks the executor: ``default`` is ``rclpy.spin``'s SingleThreadedExecutor
(the floor the issue asks for), ``events`` the EventsExecutor the balbot
nodes spin on (the floor with their executor). As every balbot node, a relay
freezes its start-up objects out of the garbage collector before it spins
(:func:`balbot_model.realtime.freeze_start_up_objects`), so that the floor
and the nodes are measured alike. Started by bench_loop as
``python -m bench.relay_node --ros-args -p rate:=... -p input:=... -p output:=... -p executor:=...``.
"""

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from balbot_model.realtime import freeze_start_up_objects
from balbot_model.shutdown import spin_until_stopped


class RelayNode(Node):
    def __init__(self):
        super().__init__('relay_node')
        rate = self.declare_parameter('rate', 0.0).value
        self.executor_name = self.declare_parameter('executor', 'default').value
        if self.executor_name not in ('default', 'events'):
            raise ValueError(f"executor must be 'default' or 'events', got {self.executor_name!r}")
        self.output = self.create_publisher(Imu, self.declare_parameter('output', 'relay/out').value,
                                            qos_profile_sensor_data)
        callback = self.on_end if rate > 0.0 else self.output.publish
        self.create_subscription(Imu, self.declare_parameter('input', 'relay/in').value, callback,
                                 qos_profile_sensor_data)
        side_topic = self.declare_parameter('side_topic', '').value
        self.side_output = None
        if side_topic and rate > 0.0:
            self.side_output = self.create_publisher(JointState, side_topic, qos_profile_sensor_data)
            self.side_message = JointState(name=['left_wheel_joint', 'right_wheel_joint'])
        elif side_topic:
            self.create_subscription(JointState, side_topic, self.on_side, qos_profile_sensor_data)
        if rate > 0.0:
            self.create_timer(1.0 / rate, self.on_tick)

    def on_tick(self):
        stamp = self.get_clock().now().to_msg()
        if self.side_output is not None:
            side = self.side_message
            side.header.stamp = stamp
            side.position = side.velocity = [0.0, 0.0]
            self.side_output.publish(side)
        message = Imu()
        message.header.stamp = stamp
        message.header.frame_id = 'imu_link'
        self.output.publish(message)

    def on_end(self, message):
        """The chain's end arrives here, as wheel_torque arrives at sim_node."""

    def on_side(self, message):
        """The side input arrives here, as joint_states arrives at kalman_node."""


def main(args=None):
    rclpy.init(args=args)
    try:
        node = RelayNode()
        freeze_start_up_objects()  # as balbot_node.runtime.run_node does for every balbot node
        if node.executor_name == 'default':
            rclpy.spin(node)
        else:
            spin_until_stopped(EventsExecutor(), node, rclpy.ok)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
