"""The colcon workspace: eight ament_python packages that ros2 run can find."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = [
    'balbot_analysis', 'balbot_bringup', 'balbot_controller', 'balbot_driver', 'balbot_estimator', 'balbot_model',
    'balbot_node', 'balbot_sim',
]


def test_colcon_sees_eight_ament_python_packages():
    listing = subprocess.run(['colcon', 'list'], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    found = {line.split()[0]: line.split()[-1] for line in listing.splitlines()}
    assert found == {name: '(ros.ament_python)' for name in PACKAGES}


@pytest.mark.parametrize('name', PACKAGES)
def test_manifest_is_format3_with_a_valid_maintainer(name):
    package = parse_package(ROOT / 'src' / name / 'package.xml')
    assert package.package_format == 3
    assert package.get_build_type() == 'ament_python'
    assert all('@' in m.email for m in package.maintainers)


@pytest.mark.parametrize('name', PACKAGES)
def test_package_is_in_the_ament_index(name):
    prefix = Path(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0]).parent
    marker = prefix / name / 'share' / 'ament_index' / 'resource_index' / 'packages' / name
    assert marker.exists()


def test_design_report_command_prints_table3(tmp_path):
    prefix = Path(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0]).parent
    script = prefix / 'balbot_controller' / 'lib' / 'balbot_controller' / 'design_report'
    figure = tmp_path / 'fig12.png'
    result = subprocess.run([str(script), '--figure', str(figure)], capture_output=True, text=True, check=True)
    assert '[  1.0000   57.4808   -0.1385    7.7517]' in result.stdout
    assert '[  1.0000   21.5065   -0.2366    1.8944]' in result.stdout
    assert 'rank Cont = 4, rank O = 4' in result.stdout
    assert figure.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    module = subprocess.run([sys.executable, '-m', 'balbot_controller.design_report', '--figure', str(figure)],
                            capture_output=True, text=True, check=True)
    assert module.stdout == result.stdout


def test_the_robot_file_is_found_through_the_ament_index():
    from balbot_node.share import SOURCE_BRINGUP, robot_file

    found = robot_file()
    assert found.parts[-4:] == ('share', 'balbot_bringup', 'config', 'balbot.yaml')
    assert str(found).startswith(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0].rsplit('/', 1)[0])
    assert found.read_text() == (SOURCE_BRINGUP / 'config' / 'balbot.yaml').read_text()


# The rosdep key of each import; rosbags, foxglove and websockets have none (docs/robot.md, "On the robot:
# native ROS 2").
ROSDEP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib',
    'serial': 'python3-serial', 'control': 'python-control-pip', 'filterpy': 'python3-filterpy-pip',
    'smbus2': 'python3-smbus2-pip', 'threadpoolctl': 'python3-threadpoolctl', 'xacro': 'xacro',
    'urdf_parser_py': 'urdfdom_py', 'ament_index_python': 'ament_index_python', 'imageio': 'python3-imageio',
}
ROS_PACKAGES = {'rclpy', 'sensor_msgs', 'std_msgs', 'std_srvs', 'diagnostic_msgs', 'rcl_interfaces',
                'builtin_interfaces', 'geometry_msgs', 'visualization_msgs'}


def imported_top_level(package):
    import ast

    names = set()
    for path in (ROOT / 'src' / package / package).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names |= {alias.name.split('.')[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return names


@pytest.mark.parametrize('name', PACKAGES)
def test_package_xml_declares_what_the_package_imports(name):
    package = parse_package(ROOT / 'src' / name / 'package.xml')
    declared = {dependency.name for dependency in package.exec_depends + package.build_export_depends}
    imported = imported_top_level(name) - {name}
    wanted = {ROSDEP_KEYS[module] for module in imported if module in ROSDEP_KEYS}
    wanted |= {module for module in imported if module in ROS_PACKAGES or module.startswith('balbot_')}
    assert wanted <= declared, f'{name}/package.xml lacks {sorted(wanted - declared)}'
