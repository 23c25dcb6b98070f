"""Parameter sets: shipped values in SI, and malformed files rejected by name."""

import math

import pytest
import yaml

from balbot_model import params
from balbot_model.com import com_height, com_inertia, paper_inertia


def test_shipped_sets_load():
    assert params.available_sets() == ['mr_struggles_v1_1', 'mr_struggles_v1_1_perturbed', 'paper_a1', 'simulink_a2']
    for name in params.available_sets():
        assert params.load(name).name == name


def test_paper_a1_is_appendix_a1_in_si():
    robot = params.load('paper_a1')
    body = robot.body
    assert body.mass == pytest.approx(0.5133)
    assert body.wheel_radius == pytest.approx(0.016)
    assert body.wheel_inertia == pytest.approx(2 * 389.6e-9)
    assert body.com_height == pytest.approx(0.08)  # eq. 27 with m2 = 0
    assert body.body_inertia == pytest.approx(0.5133 * (0.02 + 0.06) ** 2)  # eq. 28
    assert body.inertia_convention == 'paper_eq28'
    assert robot.controller.state_weights == (1.0, 1.0, 1.0, 1.0)


def test_mr_struggles_table2_in_si():
    robot = params.load('mr_struggles_v1_1')
    assert robot.body.body_inertia == pytest.approx(13067.6e-7)
    assert robot.body.body_inertia < robot.body.mass * robot.body.com_height**2  # about the COM
    assert robot.motor.speed_constant == pytest.approx(1720 * 2 * math.pi / 60)
    assert robot.motor.torque_constant == pytest.approx(5.57e-3)
    assert robot.body.geared_rotor_inertia == pytest.approx(2 * 9.1**2 * 0.862e-7)
    # §6.1 in radians: R = 0.342 deg², Q = diag(0.035, 0.0007).
    deg2 = (math.pi / 180) ** 2
    assert robot.estimator.angle_measurement_variance == pytest.approx(0.342 * deg2)
    assert robot.estimator.angle_process_variance == pytest.approx(0.035 * deg2)
    assert robot.estimator.bias_process_variance == pytest.approx(0.0007 * deg2)
    assert robot.sensors.gyro_rate_offset == pytest.approx(math.radians(2.87))


def test_com_and_inertia_eq27_eq28():
    # Hand values: m1 = 413.3 g, m2 = 100 g, L1 = 40 mm, L2 = 60 mm.
    assert com_height(0.5133, 0.1, 0.04, 0.06) == pytest.approx(0.03 + 0.05 * 0.4133 / 0.5133)
    assert paper_inertia(0.5133, 0.1, 0.04, 0.06) == pytest.approx(0.4133 * 0.08**2 + 0.1 * 0.06**2 / 12)
    centre = com_height(0.5133, 0.1, 0.04, 0.06)
    about_axle = 0.4133 * 0.08**2 + 0.1 * 0.06**2 / 3
    assert com_inertia(0.5133, 0.1, 0.04, 0.06) == pytest.approx(about_axle - 0.5133 * centre**2)


def _write_modified(tmp_path, change):
    _, document = params.load_document('mr_struggles_v1_1')
    change(document)
    path = tmp_path / 'broken.yaml'
    path.write_text(yaml.safe_dump(document))
    return path


@pytest.mark.parametrize(
    ('change', 'field', 'reason'),
    [
        (lambda d: d['body'].update(mass={'value': -1.0, 'unit': 'kg'}), 'body.mass', 'must be > 0'),
        (lambda d: d['body'].update(wheel_radius={'value': 0.0, 'unit': 'mm'}), 'body.wheel_radius', 'must be > 0'),
        (lambda d: d['body'].update(masss={'value': 1.0, 'unit': 'kg'}), 'body.masss', 'unknown key'),
        (lambda d: d['body'].update(mass={'value': 0.5, 'unit': 'm'}), 'body.mass', 'expected a mass'),
        (lambda d: d['body'].update(mass=0.5), 'body.mass', 'value: ..., unit: ...'),
        (lambda d: d['body'].update(mass={'value': '.nan', 'unit': 'kg'}), 'body.mass', 'not a finite number'),
        (lambda d: d['motor'].update(gear_efficiency={'value': 1.2, 'unit': '1'}), 'motor.gear_efficiency', '(0, 1]'),
        (lambda d: d['drive'].pop('battery_voltage'), 'drive.battery_voltage', 'missing'),
        (lambda d: d['controller'].update(state_weights={'value': [1, 1], 'unit': '1'}), 'controller.state_weights',
         'four weights'),
        (lambda d: d['body'].update(inertia_convention='axle'), 'body.inertia_convention', 'must be one of'),
        (lambda d: d.update(extra={}), 'extra', 'unknown key'),
    ],
)
def test_malformed_file_is_rejected_naming_the_field(tmp_path, change, field, reason):
    path = _write_modified(tmp_path, change)
    with pytest.raises(params.ParameterError) as error:
        params.load(path)
    message = str(error.value)
    assert str(path) in message
    assert f'{field}:' in message
    assert reason in message


def test_unknown_set_lists_the_available_ones():
    with pytest.raises(params.ParameterError, match='mr_struggles_v1_1'):
        params.load('no_such_robot')


def test_not_yaml_is_rejected(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('body: [unclosed')
    with pytest.raises(params.ParameterError, match='not valid YAML'):
        params.load(path)


def test_the_perturbed_set_is_issue_26s_mismatched_robot():
    built, perturbed = params.load('mr_struggles_v1_1'), params.load('mr_struggles_v1_1_perturbed')
    assert perturbed.body.com_height == pytest.approx(1.2 * built.body.com_height)
    assert perturbed.body.body_inertia == pytest.approx(1.2 * built.body.body_inertia, rel=1e-5)
    assert perturbed.motor.terminal_resistance == pytest.approx(1.3 * built.motor.terminal_resistance)
    assert perturbed.body.rolling_damping == pytest.approx(3 * built.body.rolling_damping)
    assert perturbed.body.bearing_damping == built.body.bearing_damping  # x3 made the shipped controller fall
    assert perturbed.drive.actuator_time_constant == pytest.approx(0.008)
    assert perturbed.body.mass == built.body.mass and perturbed.body.wheel_radius == built.body.wheel_radius
