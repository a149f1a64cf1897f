"""Launch the robotics2_ros suite with the parameter files from config/ (full ROS 2 installs).

    ros2 launch robotics2_ros demo.launch.py [scenario:=algorithmic_singularity] [record:=true]

The same node processes, with the same parameters, as the first stage of the `demo`
executable (the bare-machine equivalent: launch_ros is not installable from PyPI): both take
them from ``robotics2_ros.tools.suite``, so the 3R arm starts at the scenario's initial positions
and the controller runs with the demo's overrides.  Unlike the demo, the scenario plays once,
with the controller's configured method (no method comparison), and the demo's later parts
(joint limits, the URDF arms, the wipe) are not launched: each runs its own pairs of nodes for
a few seconds, which ``robotics2_ros/tools/{limits,urdf,wipe}_demo.py`` describe.  With
``record:=true`` the bag goes to a new folder per launch,
``$ROS_HOME/robotics2_ros/launch/<date-time>/bag`` (ROS_HOME defaults to ~/.ros), beside a
``run.json`` for ``plot``.  Ctrl-C stops everything.
Every node runs on the single-host DDS transport (``share/robotics2_ros/dds/localhost_only.xml``)
unless ``FASTRTPS_DEFAULT_PROFILES_FILE`` is set or ``ROBOTICS2_DDS=multi_host``
(docs/security.md).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node

from robotics2_ros.tools.processes import dds_overrides
from robotics2_ros.tools.scenario import resolve_scenario_path
from robotics2_ros.tools.scenario_format import load_scenario
from robotics2_ros.tools.suite import (
    new_output_folder, record_arguments, run_parameters, suite_processes, write_run_parameters)

PACKAGE = 'robotics2_ros'


def _suite(context):
    """Build the actions once the launch arguments are known (the scenario decides them)."""
    config = os.path.join(get_package_share_directory(PACKAGE), 'config')
    name = context.launch_configurations['scenario']
    scenario = load_scenario(resolve_scenario_path(name))
    env = dds_overrides()
    actions = [
        Node(package=PACKAGE, executable=spec.executable, namespace=spec.namespace.strip('/'),
             parameters=[os.path.join(config, spec.config), dict(spec.params)],
             additional_env=env)
        for spec in suite_processes(scenario, config)]
    actions.append(Node(package=PACKAGE, executable='scenario', arguments=[name],
                        additional_env=env))
    if context.launch_configurations['record'].lower() in ('true', '1', 'yes'):
        # A new folder per launch: record never overwrites, so a fixed one fails the 2nd time.
        folder = new_output_folder('launch')
        write_run_parameters(folder, run_parameters(config, scenario))
        actions.append(Node(package=PACKAGE, executable='record',
                            arguments=record_arguments(folder / 'bag'), additional_env=env))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='algorithmic_singularity',
                              description='config/scenario_<name>.yaml to play (or a path)'),
        DeclareLaunchArgument('record', default_value='false',
                              description='also record every topic with the record executable'),
        OpaqueFunction(function=_suite),
    ])
