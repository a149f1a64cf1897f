"""The ament package itself: manifest, install layout, executables, a pure-numpy core."""

import ast
import configparser
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from executables import declared_executables, executable_path, REPO

CORE_MODULES = ('planar_arm', 'tasks', 'singularity', 'velocity_ik', 'rp_dynamics',
                'rp_integration')
# Python packages that come from ROS (so package.xml must declare them).
ROS_PACKAGES = {'rclpy', 'std_msgs', 'std_srvs', 'sensor_msgs', 'geometry_msgs',
                'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces',
                'ament_index_python', 'launch', 'launch_ros', 'rosidl_runtime_py'}


def imported_top_level(path):
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split('.')[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module.split('.')[0])
    return names


def test_package_xml_is_format_3_ament_python_with_a_valid_maintainer():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'robotics2_ros'
    assert root.find('export/build_type').text == 'ament_python'
    email = root.find('maintainer').get('email')
    assert re.fullmatch(r'[^@\s]+@[^@\s]+\.[a-z]{2,}', email)
    assert 'python3-pytest' in {e.text for e in root.findall('test_depend')}


def test_every_ros_package_imported_is_an_exec_depend():
    root = ET.parse(REPO / 'package.xml').getroot()
    declared = {e.text for e in root.findall('exec_depend')}
    used = set()
    for path in list((REPO / 'robotics2_ros').rglob('*.py')) + list(REPO.glob('launch/*.py')):
        used |= imported_top_level(path) & ROS_PACKAGES
    assert used - declared == set()
    assert 'rclpy' in used


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    cfg = configparser.ConfigParser()
    cfg.read(REPO / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/robotics2_ros'
    assert cfg['install']['install_scripts'] == '$base/lib/robotics2_ros'


def test_colcon_build_installed_every_declared_executable_in_the_ament_index():
    exes = declared_executables()
    assert exes, 'no executables declared'
    for name in exes:
        path = executable_path(name)
        assert path.is_file() and os.access(path, os.X_OK), f'{name}: {path}'
    share = executable_path('x').parents[2] / 'share'
    assert (share / 'ament_index/resource_index/packages/robotics2_ros').is_file()
    assert (share / 'robotics2_ros/package.xml').is_file()
    for config in (REPO / 'config').glob('*.yaml'):
        assert (share / 'robotics2_ros/config' / config.name).is_file(), config.name


@pytest.mark.parametrize('module', CORE_MODULES)
def test_core_modules_never_import_ros(module):
    path = REPO / 'robotics2_ros' / f'{module}.py'
    assert imported_top_level(path) & ROS_PACKAGES == set()
    code = (f'import sys; import robotics2_ros.{module}; '
            'sys.exit(sorted(m for m in sys.modules if m.split(".")[0] in '
            f'{sorted(ROS_PACKAGES)!r}) or 0)')
    result = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr


def test_showcase_runs_from_the_install():
    result = subprocess.run([str(executable_path('showcase'))], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'algorithmic_singular=1, algorithmic_case=1' in result.stdout
    assert 'algorithmic_singular=1, algorithmic_case=2' in result.stdout
