"""The robot in a Foxglove 3D scene, posed by θ and φ, and the plot values beside it (no rclpy).

The shapes are the URDF's, read from its text by :func:`geometry_from_urdf`
(balbot_bringup generates the URDF from the parameter set): a box for the
body, a cylinder per wheel, a board at the IMU. Reading the URDF, rather
than calling balbot_bringup.description, keeps this package below
balbot_bringup, which depends on it; it is also what ROS viewers do with a
``robot_description``. Poses follow :mod:`balbot_model.dynamics` and REP-103 (x forward,
y left, z up):

- φ in ``state`` and ``sim/state`` is the wheel's **absolute** rotation (the
  estimator forms it as ψ + θ from the encoders' ψ = φ − θ), so the axle
  rolls to x = R·φ, with no θ in it; the axle centre (``base_link``) is at
  height R;
- θ > 0 is a rotation about +y, which turns +z towards +x: the top of the
  body leans forward;
- a wheel is turned by φ about +y in the world; relative to the body, which
  is what the URDF's wheel joints carry, by ψ = φ − θ.

:func:`frame_transforms` gives the URDF's frames in the same pose (``odom``
→ ``base_link`` → ``body_link`` → wheels, IMU), as robot_state_publisher
would from the joint angles; :func:`robot_shapes` gives the shapes directly
in the world frame ``odom``, so a scene needs no transforms to be drawn.
:func:`scene_update` and :func:`transforms_message` turn them into
foxglove.SceneUpdate and foxglove.FrameTransforms.

A thin spoke on each wheel's outer face shows the wheel turning, which a
plain cylinder would not.
"""

import math
from dataclasses import dataclass

from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    FrameTransform,
    FrameTransforms,
    Quaternion,
    SceneEntity,
    SceneEntityDeletion,
    SceneUpdate,
    Timestamp,
    Vector3,
)
from foxglove.messages import Pose as FoxglovePose

from balbot_model.imu_axes import ImuAxes

__all__ = [
    'WORLD_FRAME', 'SCENE_TOPIC', 'TRANSFORMS_TOPIC', 'ACCEL_TILT_TOPIC',
    'BODY_COLOR', 'WHEEL_COLOR', 'IMU_COLOR', 'SPOKE_COLOR', 'ESTIMATE_COLOR', 'SPOKE_FRACTION', 'ACCEL_TILT_SCHEMA',
    'Pose', 'Shape', 'geometry_from_urdf', 'pitch_quaternion', 'quaternion_multiply', 'rotate_y', 'wheel_travel',
    'link_poses', 'frame_transforms', 'robot_shapes', 'accel_tilt', 'accel_tilt_message',
    'scene_update', 'transforms_message', 'stamp_of',
]

#: The fixed frame the robot rolls in (REP-105's odom: continuous, from the wheels).
WORLD_FRAME = 'odom'
#: viz_node's channels of its own (it also serves the loop's topics under their names, as a bag has them).
SCENE_TOPIC = '/viz/scene'
TRANSFORMS_TOPIC = '/viz/tf'
ACCEL_TILT_TOPIC = '/viz/accel_tilt'
#: RGBA, 0-1: the URDF's materials, and a translucent orange for the estimate drawn beside the truth.
BODY_COLOR = (0.55, 0.57, 0.62, 1.0)
WHEEL_COLOR = (0.12, 0.12, 0.12, 1.0)
IMU_COLOR = (0.15, 0.35, 0.85, 1.0)
ESTIMATE_COLOR = (1.0, 0.55, 0.1, 0.35)
SPOKE_COLOR = (0.95, 0.95, 0.95, 1.0)
#: The spoke's length, as a fraction of the wheel radius, and its thickness, as a fraction of its length.
SPOKE_FRACTION = 0.9
_SPOKE_THICKNESS = 0.15
#: A cylinder lies along its z axis; this quaternion (a roll of -π/2) lays it along +y, the axle.
_AXLE_ALONG_Y = (-math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))
_WHEEL_SIDES = (('left', 1.0), ('right', -1.0))

#: JSON schema of the accelerometer tilt channel: what :func:`accel_tilt_message` gives.
ACCEL_TILT_SCHEMA = {
    'title': 'balbot accelerometer tilt',
    'type': 'object',
    'properties': {
        'timestamp': {
            'type': 'object',
            'description': 'stamp of the IMU sample',
            'properties': {'sec': {'type': 'integer'}, 'nsec': {'type': 'integer'}},
        },
        'angle': {'type': 'number', 'description': 'atan2(-a_forward, a_up), as kalman_node measures the tilt [rad]'},
    },
}


def geometry_from_urdf(urdf):
    """The shapes and offsets the scene needs, read from a balbot URDF.

    Parameters
    ----------
    urdf : str
        URDF text as balbot_bringup.description writes it (links ``body_link``,
        ``left_wheel_link``, ``right_wheel_link``, ``imu_link``; joints
        ``left_wheel_joint``, ``right_wheel_joint``, ``imu_joint``).

    Returns
    -------
    dict
        All SI: ``wheel_radius``, ``wheel_width`` (the left wheel's cylinder),
        ``track_width`` (between the wheel joints), ``body_size`` (the body box, x y z),
        ``body_centre`` (its centre up the body axis from the axle), ``imu_height``
        (the IMU joint up the body axis), ``imu_board_size`` (the IMU's box, x y z).

    Raises
    ------
    ValueError
        The URDF does not parse, or lacks one of those links, joints or shapes.
    """
    from urdf_parser_py.urdf import URDF

    try:
        robot = URDF.from_xml_string(urdf)
    except Exception as error:  # urdf_parser_py raises bare exceptions of several kinds for bad XML
        raise ValueError(f'robot_description does not parse as URDF: {error}') from error

    def part(table, name, kind):
        if name not in table:
            raise ValueError(f'robot_description has no {kind} {name!r} (a balbot URDF has it)')
        return table[name]

    def visual(link_name, shape):
        link = part(robot.link_map, link_name, 'link')
        if link.visual is None or type(link.visual.geometry).__name__ != shape:
            raise ValueError(f'robot_description: {link_name} needs a {shape} visual')
        return link.visual

    wheel = visual('left_wheel_link', 'Cylinder').geometry
    body = visual('body_link', 'Box')
    left = part(robot.joint_map, 'left_wheel_joint', 'joint').origin.xyz
    right = part(robot.joint_map, 'right_wheel_joint', 'joint').origin.xyz
    return {
        'wheel_radius': wheel.radius,
        'wheel_width': wheel.length,
        'track_width': left[1] - right[1],
        'body_size': tuple(body.geometry.size),
        'body_centre': body.origin.xyz[2] if body.origin is not None else 0.0,
        'imu_height': part(robot.joint_map, 'imu_joint', 'joint').origin.xyz[2],
        'imu_board_size': tuple(visual('imu_link', 'Box').geometry.size),
    }


@dataclass(frozen=True)
class Pose:
    """A position and an orientation.

    Attributes
    ----------
    position : tuple of float
        (x, y, z) [m].
    orientation : tuple of float
        Unit quaternion (x, y, z, w).
    """

    position: tuple
    orientation: tuple


@dataclass(frozen=True)
class Shape:
    """One primitive of the robot, posed in the world frame.

    Attributes
    ----------
    kind : str
        ``'cube'`` or ``'cylinder'``.
    name : str
        What it is: ``'body'``, ``'left_wheel'``, ``'left_spoke'``, ``'imu'``...
    pose : Pose
        Its centre and orientation in :data:`WORLD_FRAME`.
    size : tuple of float
        Extent along its own x, y, z [m]; a cylinder's z is its axis, x and y its diameter.
    color : tuple of float
        RGBA, 0-1.
    """

    kind: str
    name: str
    pose: Pose
    size: tuple
    color: tuple


def pitch_quaternion(angle):
    """The rotation by ``angle`` about +y, as a quaternion.

    Parameters
    ----------
    angle : float
        [rad]; positive turns +z towards +x.

    Returns
    -------
    tuple of float
        (x, y, z, w).
    """
    return (0.0, math.sin(angle / 2.0), 0.0, math.cos(angle / 2.0))


def quaternion_multiply(a, b):
    """The Hamilton product a·b: the rotation b, then a (both (x, y, z, w)).

    Parameters
    ----------
    a, b : tuple of float
        Quaternions (x, y, z, w).

    Returns
    -------
    tuple of float
        a·b, (x, y, z, w).
    """
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def rotate_y(angle, vector):
    """A vector rotated by ``angle`` about +y.

    Parameters
    ----------
    angle : float
        [rad].
    vector : tuple of float
        (x, y, z).

    Returns
    -------
    tuple of float
        The rotated (x, y, z).
    """
    x, y, z = vector
    c, s = math.cos(angle), math.sin(angle)
    return (c * x + s * z, y, -s * x + c * z)


def wheel_travel(phi, radius):
    """How far the axle has rolled: x = R·φ, φ being the wheel's absolute rotation [m].

    Parameters
    ----------
    phi : float
        φ of ``state`` or ``sim/state`` [rad] (absolute, not the encoders' ψ).
    radius : float
        Wheel radius R [m].

    Returns
    -------
    float
        x [m], + forward.
    """
    return radius * phi


def _offset(origin, vector):
    return tuple(o + v for o, v in zip(origin, vector, strict=True))


def _rotate(quaternion, vector):
    """``vector`` turned by the unit ``quaternion`` (x, y, z, w): q·v·q⁻¹."""
    x, y, z, w = quaternion
    return quaternion_multiply(quaternion_multiply(quaternion, (*vector, 0.0)), (-x, -y, -z, w))[:3]


def link_poses(geometry, theta, phi):
    """Every URDF link's pose in the world frame: :func:`frame_transforms` chained from ``odom``.

    Parameters
    ----------
    geometry : dict
        :func:`geometry_from_urdf` of the robot's URDF.
    theta, phi : float
        Body pitch θ and absolute wheel rotation φ [rad].

    Returns
    -------
    dict of str to Pose
        ``base_link``, ``body_link``, ``left_wheel_link``, ``right_wheel_link``, ``imu_link``.
    """
    poses = {WORLD_FRAME: Pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))}
    for parent, child, pose in frame_transforms(geometry, theta, phi):  # a parent comes before its children
        above = poses[parent]
        poses[child] = Pose(_offset(above.position, _rotate(above.orientation, pose.position)),
                            quaternion_multiply(above.orientation, pose.orientation))
    del poses[WORLD_FRAME]
    return poses


def frame_transforms(geometry, theta, phi):
    """The URDF's frames as parent → child transforms, as robot_state_publisher would give them.

    Parameters
    ----------
    geometry : dict
        :func:`geometry_from_urdf` of the robot's URDF.
    theta, phi : float
        Body pitch θ and absolute wheel rotation φ [rad].

    Returns
    -------
    list of (str, str, Pose)
        (parent, child, child's pose in the parent): ``odom`` → ``base_link`` (x = Rφ,
        height R), ``base_link`` → ``body_link`` (the ``pitch`` joint, θ), ``body_link`` →
        each wheel (its joint, ψ = φ − θ) and ``body_link`` → ``imu_link`` (fixed).
    """
    radius = geometry['wheel_radius']
    identity = (0.0, 0.0, 0.0, 1.0)
    transforms = [
        (WORLD_FRAME, 'base_link', Pose((wheel_travel(phi, radius), 0.0, radius), identity)),
        ('base_link', 'body_link', Pose((0.0, 0.0, 0.0), pitch_quaternion(theta))),
    ]
    relative = pitch_quaternion(phi - theta)
    for side, sign in _WHEEL_SIDES:
        transforms.append(('body_link', f'{side}_wheel_link',
                           Pose((0.0, sign * geometry['track_width'] / 2.0, 0.0), relative)))
    transforms.append(('body_link', 'imu_link', Pose((0.0, 0.0, geometry['imu_height']), identity)))
    return transforms


def robot_shapes(geometry, theta, phi, tint=None):
    """The robot's primitives in the world frame, posed by θ and φ.

    Parameters
    ----------
    geometry : dict
        :func:`geometry_from_urdf` of the robot's URDF.
    theta, phi : float
        Body pitch θ and absolute wheel rotation φ [rad].
    tint : tuple of float, optional
        One RGBA for every shape (the estimate drawn beside the truth); None keeps the
        URDF's colours.

    Returns
    -------
    list of Shape
        ``body`` (the box, its centre ``body_centre`` up the body axis), ``left_wheel`` and ``right_wheel``
        (cylinders along y), a spoke on each wheel, ``imu`` (the board).
    """
    poses = link_poses(geometry, theta, phi)
    radius = geometry['wheel_radius']
    axle = poses['base_link'].position
    body = poses['body_link'].orientation

    def color(own):
        return own if tint is None else tint

    centre = _offset(axle, rotate_y(theta, (0.0, 0.0, geometry['body_centre'])))
    shapes = [Shape('cube', 'body', Pose(centre, body), tuple(geometry['body_size']), color(BODY_COLOR))]
    spoke_length = SPOKE_FRACTION * radius
    for side, sign in _WHEEL_SIDES:
        wheel = poses[f'{side}_wheel_link']
        shapes.append(Shape('cylinder', f'{side}_wheel',
                            Pose(wheel.position, quaternion_multiply(wheel.orientation, _AXLE_ALONG_Y)),
                            (2.0 * radius, 2.0 * radius, geometry['wheel_width']), color(WHEEL_COLOR)))
        # From the hub along the wheel's own +z (straight up at φ = 0, turning with the wheel), just
        # outside its outer face so that the cylinder does not hide it.
        outer_face = (0.0, sign * (geometry['wheel_width'] / 2.0 + spoke_length * _SPOKE_THICKNESS / 2.0), 0.0)
        centre = _offset(_offset(wheel.position, outer_face), rotate_y(phi, (0.0, 0.0, spoke_length / 2.0)))
        thickness = spoke_length * _SPOKE_THICKNESS
        shapes.append(Shape('cube', f'{side}_spoke', Pose(centre, wheel.orientation),
                            (thickness, thickness, spoke_length), color(SPOKE_COLOR)))
    shapes.append(Shape('cube', 'imu', poses['imu_link'], tuple(geometry['imu_board_size']), color(IMU_COLOR)))
    return shapes


def accel_tilt(accel, axes=None):
    """The accelerometer's tilt, as kalman_node measures it.

    Parameters
    ----------
    accel : sequence of float
        Specific force (x, y, z) in ``imu_link`` [m/s²], as ``imu/data_raw`` carries it.
    axes : balbot_model.imu_axes.ImuAxes, optional
        The IMU's mounting; the default is REP-103 (x forward, z up), kalman_node's default.

    Returns
    -------
    float
        θ_acc = atan2(−a_forward, a_up) [rad].
    """
    return (axes or ImuAxes()).accel_tilt(accel)


def accel_tilt_message(stamp_ns, accel, axes=None):
    """The accelerometer tilt channel's message (:data:`ACCEL_TILT_SCHEMA`).

    Parameters
    ----------
    stamp_ns : int
        The IMU sample's header stamp [ns].
    accel : sequence of float
        Specific force (x, y, z) [m/s²].
    axes : balbot_model.imu_axes.ImuAxes, optional
        As :func:`accel_tilt`.

    Returns
    -------
    dict
        ``{'timestamp': {'sec', 'nsec'}, 'angle': rad}``, ready for JSON.
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return {'timestamp': {'sec': sec, 'nsec': nsec}, 'angle': accel_tilt(accel, axes)}


def stamp_of(stamp_ns):
    """A foxglove Timestamp for a time in nanoseconds.

    Parameters
    ----------
    stamp_ns : int
        [ns].

    Returns
    -------
    foxglove.messages.Timestamp
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return Timestamp(sec=sec, nsec=nsec)


def _foxglove_pose(pose):
    x, y, z = pose.position
    qx, qy, qz, qw = pose.orientation
    return FoxglovePose(position=Vector3(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def _primitive(shape):
    size = Vector3(x=shape.size[0], y=shape.size[1], z=shape.size[2])
    color = Color(r=shape.color[0], g=shape.color[1], b=shape.color[2], a=shape.color[3])
    pose = _foxglove_pose(shape.pose)
    if shape.kind == 'cylinder':
        # Scales of 1 at both ends: a cylinder, not a cone (the message's defaults are 0).
        return CylinderPrimitive(pose=pose, size=size, bottom_scale=1.0, top_scale=1.0, color=color)
    return CubePrimitive(pose=pose, size=size, color=color)


def scene_update(entities, stamp_ns, deleted=()):
    """A foxglove.SceneUpdate with one entity per pose drawn.

    Parameters
    ----------
    entities : dict of str to list of Shape
        Entity id (``'robot'``, ``'estimate'``) to its shapes, as :func:`robot_shapes` gives.
    stamp_ns : int
        The instant the poses are of [ns].
    deleted : iterable of str, optional
        Ids of entities drawn before and not any more.

    Returns
    -------
    foxglove.messages.SceneUpdate
        Entities in :data:`WORLD_FRAME`, replacing those of the same id, kept until replaced.
    """
    timestamp = stamp_of(stamp_ns)
    scene = []
    for entity_id, shapes in entities.items():
        scene.append(SceneEntity(
            timestamp=timestamp, frame_id=WORLD_FRAME, id=entity_id,
            cubes=[_primitive(s) for s in shapes if s.kind == 'cube'],
            cylinders=[_primitive(s) for s in shapes if s.kind == 'cylinder'],
        ))
    deletions = [SceneEntityDeletion(timestamp=timestamp, id=entity_id) for entity_id in deleted]
    return SceneUpdate(entities=scene, deletions=deletions)


def transforms_message(transforms, stamp_ns):
    """foxglove.FrameTransforms for :func:`frame_transforms`.

    Parameters
    ----------
    transforms : list of (str, str, Pose)
        As :func:`frame_transforms` gives.
    stamp_ns : int
        The instant they are of [ns].

    Returns
    -------
    foxglove.messages.FrameTransforms
    """
    timestamp = stamp_of(stamp_ns)
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=timestamp, parent_frame_id=parent, child_frame_id=child,
                       translation=Vector3(x=pose.position[0], y=pose.position[1], z=pose.position[2]),
                       rotation=Quaternion(x=pose.orientation[0], y=pose.orientation[1], z=pose.orientation[2],
                                           w=pose.orientation[3]))
        for parent, child, pose in transforms
    ])
