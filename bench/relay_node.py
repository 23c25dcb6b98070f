"""relay_node: the middleware floor for bench_loop, a trivial rclpy hop.

Three of these stand in for sim_node → kalman_node → lqr_node → sim_node:

* a *source* (``rate`` > 0) publishes sensor_msgs/Imu on ``output`` at
  ``rate`` Hz, stamped with its clock, as sim_node publishes ``imu/data_raw``,
  and subscribes to ``input`` (the end of the chain) as sim_node subscribes to
  ``wheel_torque``;
* a *relay* (``rate`` = 0) republishes every message it receives on
  ``input`` unchanged on ``output``, so the stamp is carried as kalman_node
  and lqr_node carry it.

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
from sensor_msgs.msg import Imu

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
        if rate > 0.0:
            self.create_timer(1.0 / rate, self.on_tick)

    def on_tick(self):
        message = Imu()
        message.header.stamp = self.get_clock().now().to_msg()
        message.header.frame_id = 'imu_link'
        self.output.publish(message)

    def on_end(self, message):
        """The chain's end arrives here, as wheel_torque arrives at sim_node."""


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
