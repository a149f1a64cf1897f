"""The README and the launch file stay in step with the code."""

import importlib.util
from pathlib import Path
import re
import subprocess
import sys
import types

import numpy as np
import pytest
import yaml

from executables import declared_executables, REPO

README = (REPO / 'README.md').read_text()


def test_readme_parameter_tables_are_generated_from_the_code():
    result = subprocess.run([sys.executable, str(REPO / 'scripts/readme_tables.py'), '--check'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    # Every node has one: the check above regenerates only the tables the README has.
    for target in declared_executables().values():
        if not target.startswith('robotics2_ros.nodes.'):
            continue
        module = target.split(':')[0].rsplit('.', 1)[1]
        assert f'<!-- parameters:{module} -->' in README, f'{module} has no parameter table'
        block = README.split(f'<!-- parameters:{module} -->')[1].split('<!-- /parameters')[0]
        assert block.count('\n|') > 3, f'{module} table is empty'


def test_readme_lists_every_executable():
    table = README.split('## Executables')[1].split('##')[0]
    listed = set(re.findall(r'^\| `(\w+)` \|', table, re.M))
    assert listed == set(declared_executables())


def test_readme_gives_the_two_commands_and_they_exist():
    for script in ('scripts/demo.sh', 'scripts/test.sh'):
        assert f'./{script}' in README
        assert (REPO / script).is_file()
    assert 'scripts/test.sh' in (REPO / '.ci/run').read_text()


class _Action:
    """Stand-in for a launch action: keeps its arguments for the checks."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _load_launch_file(monkeypatch):
    """Import launch/demo.launch.py with stub launch/launch_ros modules (not installable)."""
    kinds = {'launch.actions': ('DeclareLaunchArgument', 'OpaqueFunction', 'ExecuteProcess'),
             'launch.conditions': ('IfCondition', 'UnlessCondition'),
             'launch.substitutions': ('LaunchConfiguration',),
             'launch_ros.actions': ('Node',)}
    for name in ('launch', 'launch_ros', *kinds):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    sys.modules['launch'].LaunchDescription = lambda actions: list(actions)
    for module, names in kinds.items():
        for name in names:
            setattr(sys.modules[module], name, type(name, (_Action,), {}))
    spec = importlib.util.spec_from_file_location('demo_launch', REPO / 'launch/demo.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _launched_nodes(module, **arguments):
    """Node actions of the launch description, opaque functions run with ``arguments``."""
    actions = module.generate_launch_description()
    defaults = {a.args[0]: a.kwargs['default_value'] for a in actions
                if type(a).__name__ == 'DeclareLaunchArgument'}
    context = types.SimpleNamespace(launch_configurations={**defaults, **arguments})
    nodes = []
    for action in actions:
        if type(action).__name__ == 'OpaqueFunction':
            nodes += action.kwargs['function'](context)
        else:
            nodes.append(action)
    return [n for n in nodes if type(n).__name__ == 'Node'], context.launch_configurations


def _node_settings(node):
    """Return (executable, namespace, config file names, parameter overrides) of a Node."""
    files, overrides = [], {}
    for entry in node.kwargs.get('parameters', []):
        if isinstance(entry, dict):
            overrides.update(entry)
        else:
            files.append(str(entry))
    for path in files:
        assert Path(path).is_file(), path
    namespace = '/' + node.kwargs['namespace'].strip('/') if node.kwargs.get('namespace') else None
    return (node.kwargs['executable'], namespace, [Path(f).name for f in files] or [None],
            overrides)


def _demo_processes(tmp_path):
    """Return what the demo starts, (name, args, namespace, config, params), from ``_start``."""
    from robotics2_ros.tools.scenario_format import load_scenario
    from robotics2_ros.tools.demo import Demo, parse_args

    class Started(Exception):
        pass

    demo = Demo(parse_args(['--output', str(tmp_path / 'demo')]))
    started = []
    demo._start = lambda name, *args, namespace=None, config=None, params=None, tag=None: (
        started.append((name, args, namespace, config, dict(params or {}))))

    def stop(*_args, **_kwargs):
        raise Started()
    demo._wait = stop
    scenario = load_scenario(REPO / 'config/scenario_algorithmic_singularity.yaml')
    try:
        demo._run(scenario)
    except Started:
        pass
    return started


def test_launch_file_starts_what_the_demo_starts_with_the_same_parameters(
        monkeypatch, tmp_path):
    monkeypatch.setenv('ROS_HOME', str(tmp_path / 'ros_home'))
    module = _load_launch_file(monkeypatch)
    nodes, arguments = _launched_nodes(module, record='true')
    assert arguments['scenario'] == 'algorithmic_singularity'
    for node in nodes:
        assert node.kwargs['executable'] in declared_executables(), node.kwargs
    launched = {_node_settings(n)[0]: _node_settings(n) for n in nodes}
    demo = {name: (name, ns, [config], params)
            for name, _args, ns, config, params in _demo_processes(tmp_path)
            if name != 'record'}
    assert set(demo) <= set(launched), (sorted(demo), sorted(launched))
    for name, settings in demo.items():
        assert launched[name] == settings, name
    # The scenario's start, read here from the YAML file itself (an oracle for both).
    scenario = yaml.safe_load((REPO / 'config/scenario_algorithmic_singularity.yaml')
                              .read_text())['scenario']
    # It gives absolute link angles; the simulator takes relative ones (config/*.yaml).
    assert np.cumsum(launched['arm_simulator'][3]['initial_positions']) == pytest.approx(
        scenario['arm3r']['initial_positions'], abs=1e-12)
    assert launched['task_priority_controller'][3], 'the demo overrides are not applied'


def test_launch_file_records_each_launch_into_a_new_folder(monkeypatch, tmp_path):
    home = tmp_path / 'ros_home'
    monkeypatch.setenv('ROS_HOME', str(home))
    module = _load_launch_file(monkeypatch)
    outputs = []
    for _ in range(2):
        nodes, _ = _launched_nodes(module, record='true')
        (record,) = [n for n in nodes if n.kwargs['executable'] == 'record']
        arguments = [str(a) for a in record.kwargs['arguments']]
        outputs.append(Path(arguments[arguments.index('--output') + 1]))
    assert outputs[0] != outputs[1], outputs
    for bag in outputs:
        assert not bag.exists(), f'{bag} exists: record would refuse it'
        assert bag.parent.is_dir() and home in bag.parents, bag
        assert (bag.parent / 'run.json').is_file()
    nodes, _ = _launched_nodes(module)
    assert 'record' not in {n.kwargs['executable'] for n in nodes}


GUIDE = (REPO / 'docs/ros2-control.md').read_text()


def _config(name):
    return yaml.safe_load((REPO / 'config' / name).read_text())


def test_ros2_control_guide_shows_the_shipped_file_and_its_joints_are_the_controllers():
    shipped = _config('ros2_control_velocity.yaml')
    blocks = re.findall(r'```yaml\n(.*?)```', GUIDE, re.S)
    assert yaml.safe_load(blocks[0]) == shipped, 'the guide and the shipped file differ'
    manager = shipped['controller_manager']['ros__parameters']
    assert isinstance(manager['update_rate'], int)  # controller_manager declares an integer
    assert manager['joint_state_broadcaster']['type'] == \
        'joint_state_broadcaster/JointStateBroadcaster'
    assert manager['velocity_controller']['type'] == \
        'velocity_controllers/JointGroupVelocityController'
    controller = _config('task_priority_controller.yaml')['/**/task_priority_controller']
    assert shipped['velocity_controller']['ros__parameters']['joints'] == \
        controller['ros__parameters']['joint_names']
    # The relay's timeout plus one controller-manager update fits in the command's lifetime.
    relay = _config('command_watchdog.yaml')['/**/command_watchdog']['ros__parameters']
    lifetime = relay['command_timeout'] + 1.0 / manager['update_rate']
    assert lifetime < controller['ros__parameters']['command_lifetime']
    assert relay['num_joints'] == len(controller['ros__parameters']['joint_names'])


def test_ros2_control_guide_states_the_task_defaults_as_the_code_forms_them():
    from robotics2_ros.ros.stack_parameters import task_specs
    n = 5
    defaults = {s.name: s.default for s in task_specs(['ee', 'height', 'tip'], n,
                                                      ('desired', 'reference'))}
    table = GUIDE.split('| task | `<task>.type`')[1].split('\n\n')[0]
    rows = [[c.strip() for c in line.strip('|').split('|')]
            for line in table.splitlines()[2:]]
    assert len(rows) == 3, rows
    for (task, kind, link, desired, reference), name in zip(rows, ('ee', 'height', 'tip')):
        def code(text, name=name):
            return re.sub(r'`', '', text).replace('<task>', name)
        assert code(task).endswith(name), (name, task)
        assert code(desired) == defaults[f'{name}.desired_topic'], (name, desired)
        assert code(reference) == defaults[f'{name}.reference_topic'], (name, reference)
        if defaults[f'{name}.type']:
            assert code(kind) == defaults[f'{name}.type'], (name, kind)
        else:
            assert 'required' in kind, (name, kind)
        assert (defaults[f'{name}.link'] == n) == link.startswith('n '), (name, link)
        if not link.startswith('n '):
            assert code(link) == str(defaults[f'{name}.link']), (name, link)
