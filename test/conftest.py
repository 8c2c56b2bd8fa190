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

"""
DDS isolation for every test module: its own ROS_DOMAIN_ID, discovery on loopback only.

The IDs come from the public allocator (:mod:`transelevator_ros.testing.domains`: 1..101, an
``flock`` per ID, so parallel runs on one machine never share a domain); node subprocesses
inherit the environment.  Tests that use the ``transelevator_sim`` fixture get a further
domain per crane from the same allocator.
"""

import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # before numpy: see the package __init__

import pytest  # noqa: E402

from transelevator_ros.testing.domains import (allocate_domain_id, environment,  # noqa: E402
                                               isolation_overrides, release_domain_id)

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


def _rerun_without_analytics():
    """
    Point Rerun (the view's viewer and SDK) at a config with its usage analytics off.

    Rerun sends anonymous usage events to its own server unless its ``analytics.json`` (under
    ``$XDG_CONFIG_HOME/rerun``) says otherwise or ``CI`` is set; a test sends nothing but
    loopback traffic, so every test process and its children read this config instead.
    """
    import atexit
    import json
    import shutil
    import tempfile
    home = tempfile.mkdtemp(prefix='transelevator_tests_config_')
    atexit.register(shutil.rmtree, home, True)
    os.makedirs(os.path.join(home, 'rerun'))
    path = os.path.join(home, 'rerun', 'analytics.json')
    with open(path, 'w') as stream:
        json.dump({'analytics_enabled': False, 'analytics_id': 'transelevator-tests',
                   'metadata': {}, 'config_file_path': path,
                   'data_dir_path': os.path.join(home, 'rerun-data')}, stream)
    os.environ['XDG_CONFIG_HOME'] = home


_rerun_without_analytics()
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')


def pytest_configure(config):
    """Load the package's pytest plugin when it is not installed (a bare source checkout)."""
    manager = config.pluginmanager
    if not manager.has_plugin('transelevator_ros') and not manager.is_blocked(
            'transelevator_ros'):
        from transelevator_ros.testing import plugin
        manager.register(plugin, 'transelevator_ros')


@pytest.fixture(scope='module', autouse=True)
def isolated_dds():
    """Give each test module its own ROS_DOMAIN_ID (set before any rclpy.init in it)."""
    domain = allocate_domain_id()
    try:
        with environment(isolation_overrides(domain)):
            yield domain
    finally:
        release_domain_id(domain)
