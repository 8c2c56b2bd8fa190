# Copyright 2026 The transelevator_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""ament_python package setup of transelevator_ros (also installable with pip)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'transelevator_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/config', glob('config/*.xml')),   # the DDS profile
        ('share/' + package_name + '/urdf', glob('urdf/*.urdf')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/rviz', glob('rviz/*.rviz')),
    ],
    # ROS packages (rclpy, message packages) come from the ROS install or, on the pip-only
    # path, from requirements/ros-pypi.txt: never from here, so that a colcon build on a
    # full Jazzy install does not pull PyPI ROS wheels over the system ROS.
    # every runtime dependency of every feature (a plain `pip install .` gives them all):
    # the validator's bag (mcap writes it, rosbags' type store and Reader) and figure,
    # simulate's fast CSV and Parquet (polars), the compiled model kernel (numba)
    install_requires=['setuptools', 'numpy', 'scipy', 'PyYAML', 'matplotlib', 'mcap>=1.1',
                      'rosbags>=0.10', 'polars>=1.0', 'numba>=0.59'],
    zip_safe=True,
    maintainer='transelevator_ros developers',
    maintainer_email='dev@transelevator.local',
    description='Transelevator emulator and validator after Rubio et al. (2014).',
    license='Apache-2.0',
    tests_require=['pytest'],
    # view: `transelevator view`, the crane live or from a bag in the Rerun viewer (its wheel
    # carries the native and the web viewer; about 170 MB); the tests of the view need it
    extras_require={'view': ['rerun-sdk>=0.41,<0.42'],
                    'test': ['pytest', 'hypothesis', 'psutil', 'mpmath==1.4.1',
                             'rerun-sdk>=0.41,<0.42']},
    entry_points={
        'console_scripts': [
            'sim_node = transelevator_ros.nodes.sim_node:main',
            'validator_node = transelevator_ros.nodes.validator_node:main',
            'observer_node = transelevator_ros.nodes.observer_node:main',
            'controller_node = transelevator_ros.nodes.controller_node:main',
            'storage_cycle = transelevator_ros.nodes.storage_cycle:main',
            'fleet_node = transelevator_ros.nodes.fleet_node:main',
            'monitor_node = transelevator_ros.nodes.monitor_node:main',
            'transelevator = transelevator_ros.tools.cli:main',
        ],
        # the pytest plugin (fixtures transelevator_sim, transelevator_sim_factory, ros_domain):
        # loaded in every pytest run of the environment, it imports nothing until used
        'pytest11': ['transelevator_ros = transelevator_ros.testing.plugin'],
    },
)
