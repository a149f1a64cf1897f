"""Watch both arms in RViz on a full ROS 2 install: the suite, robot_state_publisher, rviz2.

    ros2 launch robotics2_ros view.launch.py [scenario:=algorithmic_singularity] [record:=true]

It includes ``demo.launch.py`` (the suite and the scenario, the same processes and parameters
as the ``demo`` executable) and adds, per arm, a robot_state_publisher in the arm's namespace
(``/arm3r``, ``/rp``: it reads that namespace's ``joint_states``, whose positions are URDF
joint positions in the default relative convention) with the URDF the generator makes from
the same parameter files the nodes read, and rviz2 with ``rviz/robotics2.rviz`` (RobotModel,
TF and MarkerArray for both arms, fixed frame ``base_link``, the root of both URDFs).

Not run here: launch_ros, robot_state_publisher and rviz2 are not installable from PyPI; the
tests import this file with stand-in launch modules and check what it would start.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from robotics2_ros.nodes import rp_simulator
from robotics2_ros.ros.urdf_generator import planar_arm_urdf, rp_arm_urdf
from robotics2_ros.tools.processes import dds_overrides
from robotics2_ros.tools.scenario import resolve_scenario_path
from robotics2_ros.tools.scenario_format import load_scenario
from robotics2_ros.tools.suite import node_parameters, suite_processes

PACKAGE = 'robotics2_ros'


def robot_descriptions(config, scenario) -> dict:
    """Return {namespace: URDF} of the arms the suite runs, from its parameter files."""
    out = {}
    for spec in suite_processes(scenario, config):
        if spec.executable == 'arm_simulator':
            values = node_parameters(config, spec)
            out[spec.namespace] = planar_arm_urdf(values['link_lengths'], values['joint_names'])
        elif spec.executable == 'rp_simulator':
            values = {s.name: s.default for s in rp_simulator.PARAMETERS}
            values.update(node_parameters(config, spec))
            out[spec.namespace] = rp_arm_urdf(rp_simulator.build_model(values).params)
    return out


def _viewers(context):
    share = get_package_share_directory(PACKAGE)
    config = os.path.join(share, 'config')
    scenario = load_scenario(resolve_scenario_path(context.launch_configurations['scenario']))
    env = dds_overrides()  # the suite's single-host transport, as demo.launch.py
    actions = [
        Node(package='robot_state_publisher', executable='robot_state_publisher',
             namespace=namespace.strip('/'), parameters=[{'robot_description': urdf}],
             additional_env=env)
        for namespace, urdf in robot_descriptions(config, scenario).items()]
    actions.append(Node(package='rviz2', executable='rviz2',
                        arguments=['-d', os.path.join(share, 'rviz', 'robotics2.rviz')],
                        additional_env=env))
    return actions


def generate_launch_description():
    share = get_package_share_directory(PACKAGE)
    suite = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch', 'demo.launch.py')),
        launch_arguments={'scenario': LaunchConfiguration('scenario'),
                          'record': LaunchConfiguration('record')}.items())
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='algorithmic_singularity',
                              description='config/scenario_<name>.yaml to play (or a path)'),
        DeclareLaunchArgument('record', default_value='false',
                              description='also record every topic (see demo.launch.py)'),
        suite,
        OpaqueFunction(function=_viewers),
    ])
