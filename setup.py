"""Build script of the robotics2_ros ament_python package."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'robotics2_ros'

# Every executable that `ros2 run robotics2_ros <exe>` can start: name -> module:function.
EXECUTABLES = {
    'kinematics_node': 'robotics2_ros.nodes.kinematics_node:main',
    'task_priority_controller': 'robotics2_ros.nodes.task_priority_controller:main',
    'arm_simulator': 'robotics2_ros.nodes.arm_simulator:main',
    'rp_simulator': 'robotics2_ros.nodes.rp_simulator:main',
    'rp_hybrid_controller': 'robotics2_ros.nodes.rp_hybrid_controller:main',
    'hybrid_force_controller': 'robotics2_ros.nodes.hybrid_force_controller:main',
    'constrained_arm_simulator': 'robotics2_ros.nodes.constrained_arm_simulator:main',
    'command_watchdog': 'robotics2_ros.nodes.command_watchdog:main',
    'scenario': 'robotics2_ros.tools.scenario:main',
    'record': 'robotics2_ros.tools.record:main',
    'plot': 'robotics2_ros.tools.plot:main',
    'demo': 'robotics2_ros.tools.demo:main',
    'showcase': 'robotics2_ros.tools.showcase:main',
}

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
        (os.path.join('share', package_name, 'dds'), glob('dds/*.xml')),
        (os.path.join('share', package_name, 'urdf'), glob('urdf/*.urdf')),
        (os.path.join('share', package_name, 'rviz'), glob('rviz/*.rviz')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='robotics2_ros maintainers',
    maintainer_email='maintainers@robotics2-ros.org',
    description='Task-priority kinematics of a planar 3R arm and constrained RP arm dynamics.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
    },
)
