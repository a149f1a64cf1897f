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

# Each layer of the package and the layers it may import.  Nodes never import one another
# (shared parameter tables live in ros/), and only tools start other executables.
LAYERS = {
    'core': {'core'},
    'ros': {'core', 'ros'},
    'nodes': {'core', 'ros'},
    'tools': {'core', 'ros', 'tools'},
}
# Python packages that come from ROS (so package.xml must declare them).
ROS_PACKAGES = {'rclpy', 'std_msgs', 'std_srvs', 'sensor_msgs', 'geometry_msgs',
                'diagnostic_msgs', 'rosgraph_msgs', 'rcl_interfaces', 'builtin_interfaces',
                'visualization_msgs',
                'ament_index_python', 'launch', 'launch_ros', 'rosidl_runtime_py'}


# Third-party Python modules and their rosdep keys.  A module imported by the package or its
# tests that is in neither this map nor NO_ROSDEP_KEY fails the test below, so a new import
# is either declared or explicitly known to come from pip only (requirements.txt).
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest',
               'hypothesis': 'python3-hypothesis', 'scipy': 'python3-scipy',
               'psutil': 'python3-psutil'}
# pip only: rosbags has no rosdep key; Pinocchio's pip wheel `pin` is not the rosdep
# `pinocchio` package (a ROS build of the C++ library); mcap and mcap_ros2 (PyPI mcap,
# mcap-ros2-support: the mcap project's reader, a test oracle for the bags) have none either.
# eigenpy is Pinocchio's numpy-Eigen binding, installed with pin (requirements.txt); mujoco
# (PyPI mujoco, the tests' dynamics oracle) has no rosdep key either.
NO_ROSDEP_KEY = {'rosbags', 'pinocchio', 'eigenpy', 'mcap', 'mcap_ros2', 'mujoco'}
# The tests' own helper modules (test/*.py imported by name).
TEST_HELPERS = {p.stem for p in (REPO / 'test').glob('*.py')}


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


def _third_party_imports(paths):
    names = set()
    for path in paths:
        names |= imported_top_level(path)
    return {n for n in names - ROS_PACKAGES - TEST_HELPERS - {'robotics2_ros'}
            if n not in sys.stdlib_module_names}


def test_every_third_party_import_has_its_rosdep_key_in_package_xml():
    root = ET.parse(REPO / 'package.xml').getroot()
    runtime = {e.text for e in root.findall('exec_depend')}
    test = {e.text for e in root.findall('test_depend')} | runtime
    package = _third_party_imports(list((REPO / 'robotics2_ros').rglob('*.py'))
                                   + list(REPO.glob('launch/*.py')))
    tests = _third_party_imports(list((REPO / 'test').glob('*.py')))
    unknown = (package | tests) - set(ROSDEP_KEYS) - NO_ROSDEP_KEY
    assert unknown == set(), f'imports without a known rosdep key (add them to the map): {unknown}'
    assert {'numpy', 'yaml', 'matplotlib'} <= package
    missing_exec = {ROSDEP_KEYS[m] for m in package - NO_ROSDEP_KEY} - runtime
    assert missing_exec == set(), f'package.xml lacks exec_depend {sorted(missing_exec)}'
    missing_test = {ROSDEP_KEYS[m] for m in tests - NO_ROSDEP_KEY} - test
    assert missing_test == set(), f'package.xml lacks test_depend {sorted(missing_test)}'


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


def _modules(layer):
    folder = REPO / 'robotics2_ros' / layer
    return sorted(p for p in folder.rglob('*.py'))


def _package_imports(path):
    """Return the robotics2_ros layers (core, ros, nodes, tools) that ``path`` imports."""
    layers = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f'{path}: relative import'
            names = [node.module] + [f'{node.module}.{a.name}' for a in node.names]
        for name in names:
            parts = name.split('.')
            if parts[0] == 'robotics2_ros' and len(parts) > 1:
                layers.add(parts[1])
    return layers


def test_the_package_is_made_of_the_four_layers_and_nothing_else():
    package = REPO / 'robotics2_ros'
    loose = sorted(p.name for p in package.glob('*.py') if p.name != '__init__.py')
    assert loose == [], f'modules outside a layer folder: {loose}'
    folders = sorted(p.name for p in package.iterdir() if p.is_dir() and p.name != '__pycache__')
    assert folders == sorted(LAYERS), folders
    for layer in LAYERS:
        assert (package / layer / '__init__.py').is_file(), layer
        assert _modules(layer), f'{layer} is empty'


def test_no_module_under_core_imports_ros_or_another_layer():
    # Walks the folder: a module added to core/ is checked without anyone listing it.
    for path in _modules('core'):
        assert imported_top_level(path) & ROS_PACKAGES == set(), path


#: What the core may import besides the standard library: numpy, Pinocchio (the engine of
#: the URDF arm model, core/arms/serial.py), eigenpy (Pinocchio's binding of Eigen, installed
#: with it: core/solvers/velocity_ik.py takes Eigen's small symmetric solvers where it is there,
#: numpy where not), and itself.
CORE_THIRD_PARTY = {'numpy', 'pinocchio', 'eigenpy', 'robotics2_ros'}
#: Standard-library modules of file and text formats: a core module importing one reads or
#: writes a format (a scenario file, URDF), which belongs to ros/ or tools/, not to the math.
FORMAT_MODULES = {'yaml', 'json', 'xml', 'csv', 'pathlib', 'io', 'html', 'tomllib'}


def test_core_is_math_numpy_and_the_standard_library_without_file_formats():
    for path in _modules('core'):
        used = imported_top_level(path)
        third_party = used - set(sys.stdlib_module_names)
        assert third_party <= CORE_THIRD_PARTY, f'{path.relative_to(REPO)}: {third_party}'
        assert used & FORMAT_MODULES == set(), (
            f'{path.relative_to(REPO)} reads or writes a format: {used & FORMAT_MODULES}')


def test_bench_modules_import_one_another_without_a_cycle():
    # The driver (run.py) imports the figures; a figure importing the driver (or another
    # figure importing back) is a cycle: what both need belongs in bench/common.py.
    bench = REPO / 'bench'
    names = {p.stem for p in bench.glob('*.py')}
    graph = {p.stem: imported_top_level(p) & names for p in bench.glob('*.py')}
    assert graph['run'] >= {'fig_stack', 'common'}, graph['run']   # the walk sees the driver

    def cycle_from(node, path):
        if node in path:
            return path[path.index(node):] + [node]
        for nxt in sorted(graph[node]):
            found = cycle_from(nxt, path + [node])
            if found:
                return found
        return None
    cycles = [c for c in (cycle_from(n, []) for n in sorted(graph)) if c]
    assert cycles == [], f'bench import cycles: {cycles}'


def test_importing_the_whole_core_loads_no_ros_module():
    core = REPO / 'robotics2_ros' / 'core'
    modules = ['robotics2_ros.core.' + '.'.join(p.relative_to(core).with_suffix('').parts)
               for p in _modules('core') if p.stem != '__init__']
    code = ('import importlib, sys\n'
            f'for m in {modules!r}: importlib.import_module(m)\n'
            'sys.exit(sorted(m for m in sys.modules if m.split(".")[0] in '
            f'{sorted(ROS_PACKAGES)!r}) or 0)')
    result = subprocess.run([sys.executable, '-c', code], cwd=REPO, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr or result.stdout


@pytest.mark.parametrize('layer', sorted(LAYERS))
def test_each_layer_imports_only_the_layers_below_it(layer):
    for path in _modules(layer):
        used = _package_imports(path)
        assert used <= LAYERS[layer], (
            f'{path.relative_to(REPO)} imports {sorted(used)}; {layer} may use '
            f'{sorted(LAYERS[layer])}')


def test_showcase_runs_from_the_install():
    result = subprocess.run([str(executable_path('showcase'))], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'algorithmic_singular=1, algorithmic_case=1' in result.stdout
    assert 'algorithmic_singular=1, algorithmic_case=2' in result.stdout


def _bare_shell_env(home):
    """Return the environment of a shell that never sourced scripts/env.sh (system PATH)."""
    return {'PATH': '/usr/bin:/bin', 'HOME': str(home)}


def test_ros2run_sources_env_sh_itself_in_a_shell_that_did_not(tmp_path):
    result = subprocess.run([str(REPO / 'scripts/ros2run'), 'robotics2_ros', 'showcase'],
                            capture_output=True, text=True, timeout=120,
                            env=_bare_shell_env(tmp_path))
    assert result.returncode == 0, result.stderr
    assert 'ModuleNotFoundError' not in result.stderr
    assert 'sourcing' in result.stderr and 'env.sh' in result.stderr, result.stderr
    assert 'algorithmic_singular=1, algorithmic_case=1' in result.stdout


def test_ros2run_in_a_checkout_that_is_not_built_says_to_run_setup(tmp_path):
    (tmp_path / 'scripts').mkdir()
    copy = tmp_path / 'scripts/ros2run'
    copy.write_bytes((REPO / 'scripts/ros2run').read_bytes())
    copy.chmod(0o755)
    result = subprocess.run([str(copy), 'robotics2_ros', 'showcase'], capture_output=True,
                            text=True, timeout=60, env=_bare_shell_env(tmp_path))
    assert result.returncode != 0
    assert 'Traceback' not in result.stderr, result.stderr
    assert 'scripts/setup.sh' in result.stderr and 'not built' in result.stderr, result.stderr
