"""The scene of viz_node: the URDF's shapes posed by θ and φ as the model defines them."""

import math

import numpy as np
import pytest

from balbot_analysis import scene
from balbot_bringup import description
from balbot_model import params
from balbot_model.imu_axes import ImuAxes

SETS = params.available_sets()


@pytest.fixture(scope='module')
def shapes_of():
    return {name: scene.geometry_from_urdf(description.urdf_text(name)) for name in SETS}


def rotation_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def compose(parent, child):
    """The pose ``child`` (relative to ``parent``) in the frame ``parent`` is given in."""
    rotation = rotation_matrix(parent.orientation)
    position = np.array(parent.position) + rotation @ np.array(child.position)
    return position, rotation @ rotation_matrix(child.orientation)


@pytest.mark.parametrize('name', SETS)
def test_the_shapes_read_from_the_urdf_are_the_descriptions(shapes_of, name):
    shape = description.geometry(params.load(name))
    read = shapes_of[name]
    assert read['wheel_radius'] == pytest.approx(shape['wheel_radius'], rel=1e-11)
    assert read['wheel_width'] == pytest.approx(shape['wheel_width'], rel=1e-11)
    assert read['track_width'] == pytest.approx(shape['track_width'], rel=1e-11)
    assert read['body_size'] == pytest.approx((shape['body_depth'], shape['body_width'], shape['body_height']),
                                              rel=1e-11)
    assert read['body_centre'] == pytest.approx(shape['body_height'] / 2, rel=1e-11)
    assert read['imu_height'] == pytest.approx(shape['imu_height'], abs=1e-15)
    assert read['imu_board_size'] == pytest.approx(shape['imu_board_size'])


def test_a_urdf_that_is_not_balbots_is_refused_by_name():
    with pytest.raises(ValueError, match='does not parse'):
        scene.geometry_from_urdf('<robot name="x"><link name=')
    urdf = description.urdf_text()
    with pytest.raises(ValueError, match="no link 'left_wheel_link'"):
        scene.geometry_from_urdf(urdf.replace('left_wheel_link', 'port_wheel_link'))


def test_quaternions_compose_as_rotations_about_y():
    a, b = 0.3, -1.1
    assert scene.quaternion_multiply(scene.pitch_quaternion(a), scene.pitch_quaternion(b)) == \
        pytest.approx(scene.pitch_quaternion(a + b))
    # A positive pitch turns +z towards +x: the top of the body leans forward (balbot_model.dynamics).
    assert rotation_matrix(scene.pitch_quaternion(0.2)) @ np.array([0, 0, 1.0]) == \
        pytest.approx([math.sin(0.2), 0.0, math.cos(0.2)])
    assert scene.rotate_y(0.2, (0.0, 0.0, 1.0)) == pytest.approx((math.sin(0.2), 0.0, math.cos(0.2)))


def test_the_axle_rolls_to_r_phi_and_the_body_leans_forward(shapes_of):
    geometry = shapes_of['mr_struggles_v1_1']
    R, H = geometry['wheel_radius'], geometry['body_size'][2]
    theta, phi = 0.12, 3.0
    shapes = {s.name: s for s in scene.robot_shapes(geometry, theta, phi)}
    body = shapes['body']
    # phi is absolute (state, sim/state): x = R phi with no theta in it; the axle is R above the floor.
    assert scene.link_poses(geometry, theta, phi)['base_link'].position == pytest.approx((R * phi, 0.0, R))
    assert body.pose.position == pytest.approx((R * phi + H / 2 * math.sin(theta), 0.0, R + H / 2 * math.cos(theta)))
    assert body.pose.orientation == pytest.approx(scene.pitch_quaternion(theta))
    assert body.size == pytest.approx(geometry['body_size'])
    for side, sign in (('left', 1), ('right', -1)):
        wheel = shapes[f'{side}_wheel']
        assert wheel.kind == 'cylinder'
        assert wheel.pose.position == pytest.approx((R * phi, sign * geometry['track_width'] / 2, R))
        # A cylinder's axis is its z: the wheel's lies along y, the axle, whatever phi.
        axis = rotation_matrix(wheel.pose.orientation) @ np.array([0, 0, 1.0])
        assert abs(axis[1]) == pytest.approx(1.0)
        assert wheel.size == pytest.approx((2 * R, 2 * R, geometry['wheel_width']))
    imu = shapes['imu']
    h = geometry['imu_height']
    assert imu.pose.position == pytest.approx((R * phi + h * math.sin(theta), 0.0, R + h * math.cos(theta)))


def test_the_spoke_turns_with_phi_not_with_theta(shapes_of):
    geometry = shapes_of['mr_struggles_v1_1']
    hub = scene.link_poses(geometry, 0.0, 0.0)['left_wheel_link'].position

    def spoke_direction(theta, phi):
        shapes = {s.name: s for s in scene.robot_shapes(geometry, theta, phi)}
        axle = np.array(scene.link_poses(geometry, theta, phi)['left_wheel_link'].position)
        offset = np.array(shapes['left_spoke'].pose.position) - axle
        offset[1] = 0.0  # it sits just outside the wheel's face
        return offset / np.linalg.norm(offset)

    assert spoke_direction(0.0, 0.0) == pytest.approx([0.0, 0.0, 1.0])  # up at phi = 0
    # A quarter turn forward (rolling +x) brings the top of the wheel to the front.
    assert spoke_direction(0.0, math.pi / 2) == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)
    assert spoke_direction(0.4, 0.0) == pytest.approx([0.0, 0.0, 1.0])  # the body's tilt does not turn it
    assert hub[1] > 0  # the left wheel is on +y (REP-103)


def test_the_frames_chain_to_the_same_world_poses(shapes_of):
    geometry = shapes_of['mr_struggles_v1_1']
    theta, phi = -0.2, 0.7
    world = {scene.WORLD_FRAME: scene.Pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))}
    transforms = scene.frame_transforms(geometry, theta, phi)
    assert [(p, c) for p, c, _ in transforms] == [
        ('odom', 'base_link'), ('base_link', 'body_link'), ('body_link', 'left_wheel_link'),
        ('body_link', 'right_wheel_link'), ('body_link', 'imu_link')]
    poses = scene.link_poses(geometry, theta, phi)
    for parent, child, relative in transforms:
        position, rotation = compose(world[parent], relative)
        assert position == pytest.approx(poses[child].position, abs=1e-12), child
        assert rotation == pytest.approx(rotation_matrix(poses[child].orientation), abs=1e-12), child
        world[child] = poses[child]
    # The wheel joints carry psi = phi - theta, as joint_states does.
    wheel = dict((c, p) for _, c, p in transforms)['left_wheel_link']
    assert wheel.orientation == pytest.approx(scene.pitch_quaternion(phi - theta))


def test_the_estimate_can_be_drawn_in_one_colour():
    geometry = scene.geometry_from_urdf(description.urdf_text())
    tinted = scene.robot_shapes(geometry, 0.0, 0.0, scene.ESTIMATE_COLOR)
    assert {s.color for s in tinted} == {scene.ESTIMATE_COLOR}
    assert {s.color for s in scene.robot_shapes(geometry, 0.0, 0.0)} == {
        scene.BODY_COLOR, scene.WHEEL_COLOR, scene.SPOKE_COLOR, scene.IMU_COLOR}


def test_the_accelerometer_tilt_is_kalman_nodes():
    theta, g = 0.1, 9.81
    at_rest = (-g * math.sin(theta), 0.0, g * math.cos(theta))  # imu_axes: tilted forward by theta, at rest
    assert scene.accel_tilt(at_rest) == pytest.approx(theta)
    upside = ImuAxes(forward='-x', up='-z', pitch='+y')
    flipped = (-at_rest[0], 0.0, -at_rest[2])
    assert scene.accel_tilt(flipped, upside) == pytest.approx(theta)
    message = scene.accel_tilt_message(12_000_000_345, at_rest)
    assert message == {'timestamp': {'sec': 12, 'nsec': 345}, 'angle': pytest.approx(theta)}
    assert set(message) == set(scene.ACCEL_TILT_SCHEMA['properties'])


def test_the_foxglove_messages_build_and_encode():
    geometry = scene.geometry_from_urdf(description.urdf_text())
    entities = {'robot': scene.robot_shapes(geometry, 0.1, 1.0)}
    update = scene.scene_update(entities, 1_500_000_000, deleted=['estimate'])
    with_ghost = scene.scene_update({**entities, 'estimate': scene.robot_shapes(geometry, 0.2, 1.0)}, 1_500_000_000)
    assert len(with_ghost.encode()) > len(scene.scene_update(entities, 1_500_000_000).encode()) > 0
    assert b'estimate' in update.encode()  # the deletion names the entity
    transforms = scene.transforms_message(scene.frame_transforms(geometry, 0.1, 1.0), 1_500_000_000)
    encoded = transforms.encode()
    assert all(frame in encoded for frame in (b'odom', b'base_link', b'body_link', b'imu_link'))
    stamp = scene.stamp_of(12_000_000_345)
    assert (stamp.sec, stamp.nsec) == (12, 345)
