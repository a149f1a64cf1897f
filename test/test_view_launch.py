"""launch/view.launch.py and rviz/robotics2.rviz, checked statically (rviz2 is not installable).

The launch file is imported with stand-in launch modules (as test_docs does for
demo.launch.py): it must include the installed demo.launch.py, start robot_state_publisher
in each arm's namespace with a model Pinocchio reads as the arm the parameter files describe,
and rviz2 with the installed configuration, whose displays read the topics the nodes publish.
"""

import importlib.util
from pathlib import Path
import sys
import types
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yaml

from executables import REPO
from robotics2_ros.core.arms.planar import PlanarArm, relative_to_absolute
from robotics2_ros.core.rp_dynamics import RPArm, RPArmParams


class _Action:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


KINDS = {'launch.actions': ('DeclareLaunchArgument', 'OpaqueFunction', 'IncludeLaunchDescription'),
         'launch.launch_description_sources': ('PythonLaunchDescriptionSource',),
         'launch.substitutions': ('LaunchConfiguration',),
         'launch_ros.actions': ('Node',)}


@pytest.fixture
def launched(monkeypatch):
    """Return (actions, nodes of the opaque function) of view.launch.py with defaults."""
    for name in ('launch', 'launch_ros', *KINDS):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    sys.modules['launch'].LaunchDescription = lambda actions: list(actions)
    for module, names in KINDS.items():
        for name in names:
            setattr(sys.modules[module], name, type(name, (_Action,), {}))
    spec = importlib.util.spec_from_file_location('view_launch', REPO / 'launch/view.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    actions = module.generate_launch_description()
    defaults = {a.args[0]: a.kwargs['default_value'] for a in actions
                if type(a).__name__ == 'DeclareLaunchArgument'}
    context = types.SimpleNamespace(launch_configurations=defaults)
    nodes = [n for a in actions if type(a).__name__ == 'OpaqueFunction'
             for n in a.kwargs['function'](context)]
    return actions, nodes


def ros_parameters(name):
    doc = yaml.safe_load((REPO / 'config' / name).read_text())
    return next(iter(doc.values()))['ros__parameters']


def test_it_includes_the_installed_suite_launch_file(launched):
    actions, _ = launched
    (include,) = [a for a in actions if type(a).__name__ == 'IncludeLaunchDescription']
    path = Path(include.args[0].args[0])
    assert path.name == 'demo.launch.py' and path.is_file()
    assert path.read_text() == (REPO / 'launch/demo.launch.py').read_text()
    forwarded = {k: v.args[0] for k, v in include.kwargs['launch_arguments']}
    assert forwarded == {'scenario': 'scenario', 'record': 'record'}


def test_robot_state_publishers_get_the_models_of_the_parameter_files(launched):
    _, nodes = launched
    publishers = {n.kwargs['namespace']: n for n in nodes
                  if n.kwargs['package'] == 'robot_state_publisher'}
    assert set(publishers) == {'arm3r', 'rp'}
    models = {ns: pin.buildModelFromXML(n.kwargs['parameters'][0]['robot_description'])
              for ns, n in publishers.items()}
    for model in models.values():
        assert model.existFrame('base_link'), 'the rviz fixed frame is the root of both'
    arm = ros_parameters('arm_simulator.yaml')
    model = models['arm3r']
    assert list(model.names)[1:] == arm['joint_names']
    data = model.createData()
    theta = np.array([0.3, -1.1, 2.0])
    pin.framesForwardKinematics(model, data, theta)
    tip = data.oMf[model.getFrameId('end_effector')].translation[:2]
    expected = PlanarArm(tuple(arm['link_lengths'])).link_tip_positions(
        relative_to_absolute(theta))[-1]
    np.testing.assert_allclose(tip, expected, rtol=0, atol=1e-9)
    rp = ros_parameters('rp_simulator.yaml')
    params = RPArmParams(rp['link1_inertia'], rp['link2_inertia'], rp['link2_mass'],
                         rp['link2_com_offset'], rp['line_x'], rp['link1_mass'],
                         rp['link1_com_distance'])
    q = np.array([0.4, 1.7])
    mass = pin.crba(models['rp'], models['rp'].createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    np.testing.assert_allclose(mass, RPArm(params).inertia_matrix(q), rtol=1e-12, atol=1e-12)


def test_rviz_starts_with_the_installed_configuration(launched):
    _, nodes = launched
    (rviz,) = [n for n in nodes if n.kwargs['package'] == 'rviz2']
    option, path = rviz.kwargs['arguments']
    assert option == '-d'
    assert Path(path).read_text() == (REPO / 'rviz/robotics2.rviz').read_text()


def test_rviz_configuration_draws_both_models_tf_and_markers():
    config = yaml.safe_load((REPO / 'rviz/robotics2.rviz').read_text())
    manager = config['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'base_link'
    displays = manager['Displays']
    by_class = {}
    for display in displays:
        by_class.setdefault(display['Class'], []).append(display)
        assert display['Enabled'] is True
    models = by_class['rviz_default_plugins/RobotModel']
    assert {d['Description Topic']['Value'] for d in models} == {
        '/arm3r/robot_description', '/rp/robot_description'}
    for display in models:
        assert display['Description Source'] == 'Topic'
        # Must match the publisher's transient local, or a viewer started later sees nothing.
        assert display['Description Topic']['Durability Policy'] == 'Transient Local'
    assert len(by_class['rviz_default_plugins/TF']) == 1
    markers = by_class['rviz_default_plugins/MarkerArray']
    assert {d['Topic']['Value'] for d in markers} == {'/arm3r/markers', '/rp/markers'}


def test_package_xml_declares_what_the_view_starts():
    root = ET.parse(REPO / 'package.xml').getroot()
    declared = {e.text for e in root.findall('exec_depend')}
    assert {'robot_state_publisher', 'rviz2', 'launch', 'launch_ros'} <= declared
