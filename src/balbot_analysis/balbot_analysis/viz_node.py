"""viz_node: the running graph, live in the Foxglove app, through foxglove-sdk's WebSocket server.

A thin adapter: :mod:`balbot_analysis.scene` poses the robot; this node
subscribes, and serves these channels on ``ws://host:port``:

===================== ======================================== =================================
channel               schema (encoding)                        content
===================== ======================================== =================================
``/sim/state``        sensor_msgs/msg/JointState (cdr)         the topic as it came: ground truth
``/state``            sensor_msgs/msg/JointState (cdr)         the estimate
``/imu/data_raw``     sensor_msgs/msg/Imu (cdr)                the raw IMU
``/wheel_torque``     sensor_msgs/msg/JointState (cdr)         the torque per wheel
``/viz/scene``        foxglove.SceneUpdate (protobuf)          the robot posed by θ and φ in
                                                               ``odom``, rolling along x
``/viz/tf``           foxglove.FrameTransforms (protobuf)      the URDF's frames, same pose
``/viz/accel_tilt``   JSON (scene.ACCEL_TILT_SCHEMA)           atan2(−a_x, a_z) per IMU sample
===================== ======================================== =================================

Why these names: the first four are the topics themselves, with the schema
text and CDR bytes a rosbag2 MCAP bag holds for them (rosbags writes the
recorder's), so a Foxglove layout's paths on them (``/sim/state.position[1]``
for θ, ``/state.position[1]`` for θ̂, ``/wheel_torque.effort[0]``) open a
recorded bag and this live view alike. The ``/viz/`` channels exist only
here: a bag has no scene, and the accelerometer angle is not a field of any
message (the layout computes it from ``/imu/data_raw`` with a user script,
so that it works on a bag too). A topic's channel takes its resolved name,
so a namespaced graph keeps its prefix.

The scene and the frames are of ``sim/state`` while it arrives (its last
sample younger than ``truth_timeout``), with the estimate drawn beside it
translucent; else of ``state``. They are sent at ``scene_rate`` at most,
each time a new pose has come; a display gains nothing from the 200 Hz of
the loop, and the machine has the loop to run.

The shapes are the URDF's: the ``robot_description`` parameter, as
robot_state_publisher takes it (``--params-file`` balbot_bringup's
``config/robot_description.yaml``); left empty, the installed
``urdf/balbot.urdf``, which is ``mr_struggles_v1_1``'s. For another
parameter set, generate its file: ``python -m balbot_bringup.description
--parameter-set NAME --output desc.yaml``.

Parameters (read-only): ``host`` (127.0.0.1; 0.0.0.0 serves every
interface), ``port`` (8765; 0 takes a free one, logged),
``robot_description``, ``scene_rate`` [Hz], ``truth_timeout`` [s],
``imu_forward_axis``, ``imu_up_axis``, ``imu_pitch_axis`` (as kalman_node's,
for the accelerometer angle).
"""

import math
import time

import foxglove
from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Imu, JointState

from balbot_analysis import scene
from balbot_model import interface
from balbot_model.health import Health
from balbot_model.imu_axes import ImuAxes
from balbot_node.diagnostics import DiagnosticsPublisher
from balbot_node.parameters import declare_parameter
from balbot_node.qos import SENSOR_DATA
from balbot_node.runtime import run_node
from balbot_node.share import bringup_file

__all__ = ['SCENE_TOPIC', 'TRANSFORMS_TOPIC', 'ACCEL_TILT_TOPIC', 'DEFAULT_URDF', 'PASSED_THROUGH', 'VizNode', 'main']

SCENE_TOPIC, TRANSFORMS_TOPIC, ACCEL_TILT_TOPIC = scene.SCENE_TOPIC, scene.TRANSFORMS_TOPIC, scene.ACCEL_TILT_TOPIC
#: The URDF drawn when robot_description is empty, in balbot_bringup's share/ (or source tree).
DEFAULT_URDF = ('urdf', 'balbot.urdf')
#: The topics served as they come: (topic, message class, ROS type name).
PASSED_THROUGH = (
    (interface.TOPIC_SIM_STATE, JointState, 'sensor_msgs/msg/JointState'),
    (interface.TOPIC_STATE, JointState, 'sensor_msgs/msg/JointState'),
    (interface.TOPIC_IMU_RAW, Imu, 'sensor_msgs/msg/Imu'),
    (interface.TOPIC_WHEEL_TORQUE, JointState, 'sensor_msgs/msg/JointState'),
)
_WHEEL, _PITCH = interface.STATE_JOINTS  # the names of phi and theta in state and sim/state
#: Scene entity ids: the robot as drawn (the truth, or the estimate without one) and the estimate beside it.
_ROBOT, _GHOST = 'robot', 'estimate'


class VizNode(Node):
    """Subscribes to the loop's topics and serves them, and the posed robot, to Foxglove."""

    def __init__(self):
        super().__init__('viz_node')

        def declare(name, default, description, unit='', low=None, high=None):
            return declare_parameter(self, name, default, description, unit, low, high)

        urdf = declare('robot_description', '', 'the URDF (XML) whose shapes are drawn; empty: the installed '
                       'urdf/balbot.urdf of balbot_bringup')
        host = declare('host', '127.0.0.1', 'address the WebSocket server binds; 0.0.0.0 for every interface')
        port = declare('port', 8765, 'WebSocket port; 0 takes a free one (logged)', '', 0, 65535)
        scene_rate = declare('scene_rate', 30.0, 'most scene and transform updates sent per second', 'Hz',
                             0.1, 1000.0)
        self.truth_timeout = declare('truth_timeout', 0.5, 'sim/state older than this: draw the estimate', 's',
                                     0.001, 60.0)
        self.axes = ImuAxes(
            declare('imu_forward_axis', '+x', 'IMU axis pointing forward, signed (as kalman_node)'),
            declare('imu_up_axis', '+z', 'IMU axis pointing up, signed (as kalman_node)'),
            declare('imu_pitch_axis', '+y', 'IMU axis of the pitch rotation, signed (as kalman_node)'),
        )
        source = 'robot_description'
        if not urdf:
            source = bringup_file(*DEFAULT_URDF)
            try:
                urdf = source.read_text()
            except OSError as error:
                raise ValueError(f'robot_description is empty and the default URDF does not read: {error}') from error
        self.geometry = scene.geometry_from_urdf(urdf)
        self.poses = {}  # 'truth' / 'estimate' -> (received, monotonic [s]; stamp [ns]; theta; phi [rad])
        self.drawn = set()  # entity ids in the scene now
        self.new_pose = False

        typestore = get_typestore(Stores.ROS2_JAZZY)
        self.scene_channel = SceneUpdateChannel(SCENE_TOPIC)
        self.transforms_channel = FrameTransformsChannel(TRANSFORMS_TOPIC)
        self.accel_channel = foxglove.Channel(ACCEL_TILT_TOPIC, schema=scene.ACCEL_TILT_SCHEMA)
        self.pose_channels = (self.scene_channel, self.transforms_channel)
        for topic, message_type, type_name in PASSED_THROUGH:
            # The schema text rosbags writes into an MCAP bag for this type: a bag and this channel look alike.
            schema = foxglove.Schema(name=type_name, encoding='ros2msg',
                                     data=typestore.generate_msgdef(type_name, ros_version=2)[0].encode())
            channel = foxglove.Channel(self.resolve_topic_name(topic), schema=schema, message_encoding='cdr')
            self.create_subscription(message_type, topic, self._relay(topic, message_type, channel), SENSOR_DATA,
                                     raw=True)
        try:
            self.server = foxglove.start_server(name='balbot viz_node', host=host, port=port)
        except RuntimeError as error:  # the SDK's FoxgloveError: a port in use, an address not ours
            raise ValueError(f'cannot serve on {host}:{port}: {error}') from error
        self.create_timer(1.0 / scene_rate, self.publish_scene)
        self.health = Health()
        self.scenes_sent = 0
        self.diagnostics = DiagnosticsPublisher(self, self.health, f'{self.get_name()}: Foxglove server',
                                                f'ws://{host}:{self.server.port}', self.refresh_diagnostics)
        self.get_logger().info(f'Foxglove WebSocket server at ws://{host}:{self.server.port} (shapes from {source})')

    def _relay(self, topic, message_type, channel):
        """The subscription callback: the CDR bytes to their channel as they came, then what the scene needs."""
        handle, feeds = {
            interface.TOPIC_SIM_STATE: (lambda message: self.on_pose('truth', message), self.pose_channels),
            interface.TOPIC_STATE: (lambda message: self.on_pose('estimate', message), self.pose_channels),
            interface.TOPIC_IMU_RAW: (self.on_imu, (self.accel_channel,)),
        }.get(topic, (None, ()))

        def callback(raw):
            channel.log(raw)
            # Decoding costs more than relaying: only while a client watches what it feeds.
            if handle is not None and any(fed.has_sinks() for fed in feeds):
                handle(deserialize_message(raw, message_type))

        return callback

    def on_pose(self, which, message):
        positions = dict(zip(message.name, message.position, strict=False))
        if _PITCH not in positions or _WHEEL not in positions:
            self.health.reject(f'{which}_names')  # not the state layout: nothing to pose
            return
        if not (math.isfinite(positions[_PITCH]) and math.isfinite(positions[_WHEEL])):
            self.health.reject(f'{which}_not_finite')  # a NaN pose would draw nothing sensible
            return
        self.poses[which] = (time.monotonic(), interface.stamp_ns(message.header), positions[_PITCH], positions[_WHEEL])
        self.new_pose = True

    def on_imu(self, message):
        a = message.linear_acceleration
        self.accel_channel.log(scene.accel_tilt_message(interface.stamp_ns(message.header), (a.x, a.y, a.z), self.axes))

    def publish_scene(self):
        """The posed robot: the truth while it arrives, the estimate beside it or alone."""
        if not self.new_pose:
            return
        self.new_pose = False
        now = time.monotonic()
        truth, estimate = self.poses.get('truth'), self.poses.get('estimate')
        fresh_truth = truth is not None and now - truth[0] <= self.truth_timeout
        drawn = truth if fresh_truth else estimate
        if drawn is None:
            return
        _, stamp, theta, phi = drawn
        entities = {_ROBOT: scene.robot_shapes(self.geometry, theta, phi)}
        if fresh_truth and estimate is not None and now - estimate[0] <= self.truth_timeout:
            entities[_GHOST] = scene.robot_shapes(self.geometry, estimate[2], estimate[3], scene.ESTIMATE_COLOR)
        gone = self.drawn - set(entities)
        self.drawn = set(entities)
        self.scene_channel.log(scene.scene_update(entities, stamp, gone))
        self.scenes_sent += 1
        self.transforms_channel.log(scene.transforms_message(scene.frame_transforms(self.geometry, theta, phi),
                                                             stamp))


    def refresh_diagnostics(self):
        self.health.record('scenes_sent', self.scenes_sent)


def stop_server(node):
    """Close the WebSocket server before the node goes (clients see the connection end)."""
    node.server.stop()


def main(args=None):
    """Run viz_node (``--ros-args`` as every node)."""
    run_node('viz_node', VizNode, args, release=stop_server)


if __name__ == '__main__':
    main()
