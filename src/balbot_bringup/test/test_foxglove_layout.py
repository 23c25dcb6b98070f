"""The Foxglove layout: generated, on topics a recorder bag has, and plotting the right fields."""

import json
import math
import re
import shutil
import subprocess

import pytest

from balbot_analysis import scene
from balbot_analysis.recording import BALBOT_TOPICS
from balbot_bringup import description, foxglove_layout
from balbot_model import params
from balbot_model.imu_axes import ImuAxes

BAG_TOPICS = {'/' + topic for topic in BALBOT_TOPICS}


@pytest.fixture(scope='module')
def layout():
    return json.loads((description.SOURCE_ROOT / foxglove_layout.LAYOUT_FILE).read_text())


def panels(content):
    """Every panel in a layout's content tree."""
    if content['type'] == 'panel':
        return [content]
    return [panel for item in content['items'] for panel in panels(item['content'])]


def plotted(layout):
    return {series['label']: series['value']
            for panel in panels(layout['content']) if panel['panelType'] == 'Plot'
            for series in panel['config']['paths']}


def topic_of(path):
    return re.match(r'(/[\w/]+?)\.', path).group(1)


def evaluate(path, messages):
    """A plot path of the subset the layout uses (field, [index], .@degrees, .@mul(k)) on a message dict."""
    topic = topic_of(path)
    value = messages[topic]
    for step in re.findall(r'\.(@?\w+(?:\([^)]*\))?)(?:\[(\d+)\])?', path[len(topic):]):
        name, index = step
        if name == '@degrees':
            value = math.degrees(value)
        elif name.startswith('@mul('):
            value *= float(name[5:-1])
        else:
            value = value[name]
        if index:
            value = value[int(index)]
    return value


def test_the_checked_in_layout_is_what_the_generator_gives_now(layout, capsys):
    assert layout == json.loads(foxglove_layout.layout_text())
    assert foxglove_layout.main(['--check']) == 0
    assert 'up to date' in capsys.readouterr().out


def test_check_fails_on_a_stale_layout(tmp_path, monkeypatch):
    (tmp_path / 'foxglove').mkdir()
    monkeypatch.setattr(description, 'SOURCE_ROOT', tmp_path)
    assert foxglove_layout.main(['--check']) == 1  # missing
    (tmp_path / foxglove_layout.LAYOUT_FILE).write_text('{}\n')
    assert foxglove_layout.main(['--check']) == 1  # stale
    assert foxglove_layout.main(['--update']) == 0
    assert foxglove_layout.main(['--check']) == 0


def test_a_3d_panel_on_the_scene_and_plots_on_bag_topics(layout):
    assert layout['version'] == 1
    kinds = [panel['panelType'] for panel in panels(layout['content'])]
    assert kinds.count('ThreeDee') == 1 and kinds.count('Plot') == 3
    three_d = next(p for p in panels(layout['content']) if p['panelType'] == 'ThreeDee')['config']
    assert three_d['topics'] == {scene.SCENE_TOPIC: {'visible': True}}
    assert three_d['followTf'] == 'base_link'
    # Every plotted topic is one a recorder bag holds, or the layout's own script output.
    scripts = layout['userScripts']
    outputs = {re.search(r'export const output = "([^"]+)"', s['sourceCode']).group(1) for s in scripts.values()}
    assert outputs == {foxglove_layout.ACCEL_TILT_OUTPUT}
    for label, path in plotted(layout).items():
        assert topic_of(path) in BAG_TOPICS | outputs, f'{label}: {path} is on neither a bag topic nor a script'
    for script in scripts.values():
        inputs = json.loads(re.search(r'export const inputs = (\[[^]]*\])', script['sourceCode']).group(1))
        assert set(inputs) <= BAG_TOPICS


def test_the_plot_paths_read_theta_phi_and_the_torque_from_the_right_fields(layout):
    # Messages as a bag (or viz_node) gives them: state and sim/state are [phi, theta] (balbot_model.interface).
    phi, theta, phi_hat, theta_hat = 2.0, 0.05, 1.9, 0.04
    messages = {
        '/sim/state': {'name': ['wheel', 'pitch'], 'position': [phi, theta]},
        '/state': {'name': ['wheel', 'pitch'], 'position': [phi_hat, theta_hat]},
        '/wheel_torque': {'name': ['left_wheel_joint', 'right_wheel_joint'], 'effort': [0.01, -0.02]},
        foxglove_layout.ACCEL_TILT_OUTPUT: {'angle': 0.03},
    }
    values = {label: evaluate(path, messages) for label, path in plotted(layout).items()}
    R = params.load(description.DEFAULT_PARAMETER_SET).body.wheel_radius
    assert values == pytest.approx({
        'θ (sim/state)': math.degrees(theta), 'θ̂ (state)': math.degrees(theta_hat),
        'accelerometer atan2(−a_x, a_z)': math.degrees(0.03),
        'left': 0.01, 'right': -0.02,
        'x (sim/state)': R * phi, 'x̂ (state)': R * phi_hat,
    })


@pytest.mark.skipif(shutil.which('node') is None, reason='needs node to run the user script')
def test_the_user_script_computes_the_accelerometer_tilt_as_kalman_node(layout):
    source = layout['userScripts']['accel_tilt']['sourceCode']
    # Its TypeScript less the types is JavaScript: strip exactly the three typed lines it has.
    javascript = source
    for typed, plain in [('import { Input } from "./types";\n', ''), ('type Output = { angle: number };\n', ''),
                         ('(event: Input<"/imu/data_raw">): Output {', '(event) {'),
                         ('export const ', 'const '), ('export default function', 'function')]:
        assert typed in javascript, f'the script changed: {typed!r} is gone; update this test'
        javascript = javascript.replace(typed, plain)
    samples = [(-0.8, 9.7), (0.8, 9.7), (-9.81, 0.0), (3.0, -9.0), (-3.0, -9.0)]
    calls = ''.join(
        f'console.log(script({{message: {{linear_acceleration: {{x: {x}, y: 0.1, z: {z}}}}}}}).angle);\n'
        for x, z in samples)
    result = subprocess.run(['node', '-e', javascript + calls], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stderr
    angles = [float(line) for line in result.stdout.split()]
    axes = ImuAxes()
    assert angles == pytest.approx([axes.accel_tilt((x, 0.1, z)) for x, z in samples], abs=1e-12)
    assert angles[0] > 0  # leaning forward, the accelerometer reads -g sin(theta) on x: a positive tilt
