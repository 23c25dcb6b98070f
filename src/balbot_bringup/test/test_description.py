"""The robot description: generated from the parameter set, loadable, and saying what the model says."""

import math

import numpy as np
import pytest
import yaml
from urdf_parser_py.urdf import URDF

from balbot_bringup import description
from balbot_model import params
from balbot_model.interface import STATE_JOINTS, WHEEL_JOINTS

SETS = params.available_sets()
LINKS = {'base_link', 'body_link', 'left_wheel_link', 'right_wheel_link', 'imu_link'}
PITCH_JOINT = STATE_JOINTS[1]
REL = 1e-11  # the file holds 12 significant digits (description.SIGNIFICANT_DIGITS)


@pytest.fixture(scope='module')
def robots():
    """{set name: (RobotParameters, parsed URDF)} for every shipped set, expanded once."""
    return {name: (params.load(name), URDF.from_xml_string(description.urdf_text(name))) for name in SETS}


def rotation_y(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rotation(axis, angle):
    """Rodrigues: a rotation about a unit ``axis``."""
    axis = np.asarray(axis, dtype=float)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * k @ k


def joint_transform(joint, angle=0.0):
    """(R, p) of the child frame in the parent frame, for a joint with identity rpy (as all of ours are)."""
    assert joint.origin.rpy == [0.0, 0.0, 0.0]
    turn = rotation(joint.axis, angle) if joint.type != 'fixed' else np.eye(3)
    return turn, np.array(joint.origin.xyz)


def test_xacro_expands_and_urdf_parser_loads_every_set(robots):
    for name, (_, urdf) in robots.items():
        assert urdf.name == 'balbot', name
        assert urdf.get_root() == 'base_link', name


def test_links_and_joints_are_named_and_typed_as_the_interface(robots):
    _, urdf = robots['mr_struggles_v1_1']
    assert {link.name for link in urdf.links} == LINKS
    joints = urdf.joint_map
    assert set(joints) == {PITCH_JOINT, *WHEEL_JOINTS, 'imu_joint'}
    pitch = joints[PITCH_JOINT]
    assert (pitch.type, pitch.parent, pitch.child, pitch.axis) == ('continuous', 'base_link', 'body_link', [0, 1, 0])
    for name, side in zip(WHEEL_JOINTS, (1.0, -1.0), strict=True):
        wheel = joints[name]
        assert (wheel.type, wheel.parent, wheel.axis) == ('continuous', 'body_link', [0, 1, 0])
        assert wheel.child == name.replace('_joint', '_link')
        assert np.sign(wheel.origin.xyz[1]) == side  # REP-103: y is left
        assert wheel.origin.xyz[0] == wheel.origin.xyz[2] == 0.0  # on the axle
    imu = joints['imu_joint']
    assert (imu.type, imu.parent, imu.child) == ('fixed', 'body_link', 'imu_link')


@pytest.mark.parametrize('name', SETS)
def test_masses_inertias_and_com_height_are_the_parameter_sets(robots, name):
    robot, urdf = robots[name]
    body = urdf.link_map['body_link'].inertial
    assert body.mass == pytest.approx(robot.body.mass, rel=REL)
    assert body.origin.xyz == pytest.approx([0.0, 0.0, robot.body.com_height], rel=REL)
    # iyy is the I of eq. 12 under either convention (the module docstring says why for paper_eq28).
    assert body.inertia.iyy == pytest.approx(robot.body.body_inertia, rel=REL)
    wheels = [urdf.link_map[j.replace('_joint', '_link')] for j in WHEEL_JOINTS]
    assert sum(w.inertial.mass for w in wheels) == pytest.approx(robot.body.wheel_mass, rel=REL)
    assert sum(w.inertial.inertia.iyy for w in wheels) == pytest.approx(robot.body.wheel_inertia, rel=REL)
    for wheel in wheels:
        assert wheel.visual.geometry.radius == pytest.approx(robot.body.wheel_radius, rel=REL)
        assert wheel.collision.geometry.radius == pytest.approx(robot.body.wheel_radius, rel=REL)
    imu = urdf.joint_map['imu_joint'].origin.xyz
    assert imu == pytest.approx([0.0, 0.0, robot.sensors.imu_height], abs=1e-15)
    damping = sum(urdf.joint_map[j].dynamics.damping for j in WHEEL_JOINTS)
    assert damping == pytest.approx(robot.body.bearing_damping, rel=REL)


def test_the_shipped_sets_give_different_bodies(robots):
    # Two sets must not collapse to one URDF (the geometry really is read from the set): each differs in its
    # mass or in its centre of mass.
    bodies = {name: (urdf.link_map['body_link'].inertial.mass, tuple(urdf.link_map['body_link'].inertial.origin.xyz))
              for name, (_, urdf) in robots.items()}
    assert len(set(bodies.values())) == len(SETS), bodies


@pytest.mark.parametrize('name', SETS)
def test_every_inertia_is_physical(robots, name):
    _, urdf = robots[name]
    for link in urdf.links:
        if link.inertial is None:
            continue
        i = link.inertial.inertia
        moments = sorted([i.ixx, i.iyy, i.izz])
        assert moments[0] > 0.0, link.name
        assert moments[0] + moments[1] >= moments[2] * (1 - 1e-12), link.name  # triangle inequality


def test_positive_theta_leans_the_top_forward_and_the_wheel_angle_chains_to_phi(robots):
    robot, urdf = robots['mr_struggles_v1_1']
    theta, psi = 0.1, 0.3
    pitch_rot, pitch_pos = joint_transform(urdf.joint_map[PITCH_JOINT], theta)
    com = pitch_rot @ np.array(urdf.link_map['body_link'].inertial.origin.xyz) + pitch_pos
    # dynamics.py: theta > 0 leans the top forward (+x); the COM is at (L sin theta, 0, L cos theta).
    L = robot.body.com_height
    assert com == pytest.approx([L * math.sin(theta), 0.0, L * math.cos(theta)], rel=1e-9)
    wheel_rot, wheel_pos = joint_transform(urdf.joint_map['left_wheel_joint'], psi)
    absolute = pitch_rot @ wheel_rot
    # joint_states carries psi = phi - theta; chained after the pitch the wheel turns by phi = theta + psi.
    assert absolute == pytest.approx(rotation_y(theta + psi), abs=1e-12)
    # Rolling without slip, x = R phi: the rim's lowest point moves back by R sin(phi) relative to the
    # axle, so it stays put while the axle moves forward by R phi (to first order).
    phi, R = 1e-4, robot.body.wheel_radius
    rim = rotation_y(phi) @ np.array([0.0, 0.0, -R])
    assert rim[0] + R * phi == pytest.approx(0.0, abs=1e-12)


def test_geometry_rules_for_what_the_model_does_not_give():
    robot = params.load('mr_struggles_v1_1')
    shape = description.geometry(robot)
    mass, height, depth = shape['body_mass'], shape['body_height'], shape['body_depth']
    assert height == pytest.approx(2.0 * robot.body.com_height)  # the COM is the box's middle
    # The uniform box drawn has the set's pitch inertia (Table 2's 13067.6 g cm^2 needs a 12 cm depth).
    assert mass * (height**2 + depth**2) / 12.0 == pytest.approx(robot.body.body_inertia)
    assert depth == pytest.approx(0.11995, abs=1e-5)
    wheel = shape['wheel_mass']
    volume = math.pi * shape['wheel_radius'] ** 2 * shape['wheel_width']
    assert wheel / volume == pytest.approx(description.WHEEL_DENSITY)
    assert shape['track_width'] == pytest.approx(shape['body_width'] + shape['wheel_width']
                                                 + 2 * description.WHEEL_CLEARANCE)
    # The effort limit is the smaller of a motor's stall torque at 6 V and the drive's cap per motor.
    assert shape['wheel_effort_limit'] == pytest.approx(0.02968, abs=1e-5)
    assert shape['wheel_effort_limit'] < robot.drive.torque_limit / robot.motor.count


def test_a_changed_parameter_set_changes_the_urdf(tmp_path):
    _, document = params.load_document('mr_struggles_v1_1')
    document['body']['mass'] = {'value': 600.0, 'unit': 'g'}
    document['body']['com_height'] = {'value': 70.0, 'unit': 'mm'}
    document['body']['wheel_radius'] = {'value': 20.0, 'unit': 'mm'}
    changed = tmp_path / 'heavier.yaml'
    changed.write_text(yaml.safe_dump(document))
    urdf = URDF.from_xml_string(description.urdf_text(str(changed)))
    body = urdf.link_map['body_link']
    assert body.inertial.mass == pytest.approx(0.6)
    assert body.inertial.origin.xyz[2] == pytest.approx(0.07)
    assert body.visual.geometry.size[2] == pytest.approx(0.14)
    assert urdf.link_map['left_wheel_link'].visual.geometry.radius == pytest.approx(0.02)
    assert description.urdf_text(str(changed)) != description.urdf_text('mr_struggles_v1_1')


def test_the_xacro_refuses_to_expand_without_the_geometry():
    import xacro

    document = xacro.parse(None, str(description.SOURCE_ROOT / 'urdf' / 'balbot.urdf.xacro'))
    args = description.xacro_args(description.geometry(params.load('mr_struggles_v1_1')))
    del args['body_mass']
    with pytest.raises(xacro.XacroException, match='missing arg: body_mass'):
        xacro.process_doc(document, mappings=args)


def test_the_checked_in_generated_files_are_what_the_generator_gives_now(capsys):
    urdf = description.urdf_text(description.DEFAULT_PARAMETER_SET)
    assert (description.SOURCE_ROOT / 'urdf' / 'balbot.urdf').read_text() == urdf
    launch_params = yaml.safe_load((description.SOURCE_ROOT / 'config' / 'robot_description.yaml').read_text())
    assert launch_params == {'/**': {'ros__parameters': {'robot_description': urdf}}}
    assert description.main(['--check']) == 0
    assert 'up to date' in capsys.readouterr().out


def test_check_fails_on_a_stale_file(tmp_path, monkeypatch, capsys):
    for name in description.GENERATED:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text((description.SOURCE_ROOT / name).read_text())
    monkeypatch.setattr(description, 'SOURCE_ROOT', tmp_path)
    assert description.main(['--check']) == 0
    stale = tmp_path / 'urdf' / 'balbot.urdf'
    stale.write_text(stale.read_text().replace('0.513', '0.600'))
    assert description.main(['--check']) == 1
    assert 'urdf/balbot.urdf' in capsys.readouterr().err
    assert description.main(['--update']) == 0
    assert description.main(['--check']) == 0


def test_cli_writes_a_urdf_or_a_parameter_file(tmp_path, capsys):
    assert description.main(['--parameter-set', 'paper_a1']) == 0
    assert capsys.readouterr().out == description.urdf_text('paper_a1')
    urdf_path, params_path = tmp_path / 'a1.urdf', tmp_path / 'a1.yaml'
    assert description.main(['--parameter-set', 'paper_a1', '--output', str(urdf_path)]) == 0
    assert description.main(['--parameter-set', 'paper_a1', '--output', str(params_path)]) == 0
    assert urdf_path.read_text() == description.urdf_text('paper_a1')
    loaded = yaml.safe_load(params_path.read_text())
    assert loaded['/**']['ros__parameters']['robot_description'] == urdf_path.read_text()
    assert description.main(['--parameter-set', 'no_such_set']) == 1
    assert "no parameter set 'no_such_set'" in capsys.readouterr().err
