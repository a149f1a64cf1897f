"""Launch the robotics2_ros suite with the parameter files from config/ (full ROS 2 installs).

    ros2 launch robotics2_ros demo.launch.py [scenario:=algorithmic_singularity] [record:=true]

The same processes as the `demo` executable, which is the bare-machine equivalent (launch_ros
is not installable from PyPI).  The scenario plays once; Ctrl-C stops everything.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    config = os.path.join(get_package_share_directory('robotics2_ros'), 'config')

    def params(name):
        return [os.path.join(config, f'{name}.yaml')]

    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='algorithmic_singularity',
                              description='config/scenario_<name>.yaml to play'),
        DeclareLaunchArgument('record', default_value='false',
                              description='also record every topic with the record executable'),
        Node(package='robotics2_ros', executable='kinematics_node', namespace='arm3r',
             parameters=params('kinematics')),
        Node(package='robotics2_ros', executable='task_priority_controller',
             namespace='arm3r', parameters=params('task_priority_controller')),
        Node(package='robotics2_ros', executable='arm_simulator', namespace='arm3r',
             parameters=params('arm_simulator')),
        Node(package='robotics2_ros', executable='rp_simulator', namespace='rp',
             parameters=params('rp_simulator')),
        Node(package='robotics2_ros', executable='scenario',
             arguments=[LaunchConfiguration('scenario')]),
        Node(package='robotics2_ros', executable='record', arguments=['--all', '--output',
                                                                      'robotics2_bag'],
             condition=IfCondition(LaunchConfiguration('record'))),
    ])
