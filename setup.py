"""`pip install .`: the ROS-free core and trainer (sfda_ros.core, sfda_ros.training) with their
executables (train, imitate, evaluate, compare, baselines, reproduce) and the data they read
(config/, models/ under <prefix>/share/sfda_ros).

The ROS 2 package is built by colcon from CMakeLists.txt (ament_cmake: the msg/ interfaces
and lib/sfda_ros/<exe> wrappers for `ros2 run`); the node executables listed here need rclpy
and the generated messages of that build.
"""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'sfda_ros'


def tree(directory):
    """Return (install dir, [files]) pairs for every folder under `directory`."""
    pairs = []
    for root, _dirs, files in os.walk(directory):
        paths = [os.path.join(root, f) for f in sorted(files)]
        if paths:
            pairs.append((os.path.join('share', package_name, root), paths))
    return pairs


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ] + tree('config') + tree('models'),
    # ROS wheels are never listed here: on a distro they would shadow the system rclpy. torch is
    # pinned as in requirements.txt: an unpinned torch pulls a multi-GB CUDA build.
    install_requires=['numpy>=1.26', 'PyYAML>=6', 'Pillow>=10', 'torch==2.13.0',
                      'matplotlib>=3.8', 'tqdm>=4.60', 'tensorboard>=2.14'],
    zip_safe=False,
    maintainer='sfda_ros maintainers',
    maintainer_email='maintainers@sfda-ros.invalid',
    description='sfDA7-X / sfDA6-X multi-agent object collection with ROS 2 nodes.',
    license='MIT',
    entry_points={
        'console_scripts': [
            'sim = sfda_ros.launcher:sim',
            'manager = sfda_ros.launcher:manager',
            'policy = sfda_ros.launcher:policy',
            'dc = sfda_ros.launcher:dc',
            'fleet_bridge = sfda_ros.launcher:fleet_bridge',
            'standin_robot = sfda_ros.launcher:standin_robot',
            'standin_tasks = sfda_ros.launcher:standin_tasks',
            'viz = sfda_ros.launcher:viz',
            'record = sfda_ros.launcher:record',
            'replay = sfda_ros.launcher:replay',
            'bringup = sfda_ros.launcher:bringup',
            'train = sfda_ros.launcher:train',
            'imitate = sfda_ros.launcher:imitate',
            'evaluate = sfda_ros.launcher:evaluate',
            'compare = sfda_ros.launcher:compare',
            'baselines = sfda_ros.launcher:baselines',
            'reproduce = sfda_ros.launcher:reproduce',
        ],
    },
)
