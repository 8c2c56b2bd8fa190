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
pytest plugin of transelevator_ros (entry point ``pytest11``): fixtures and a marker, nothing else.

It is loaded in every pytest run of an environment that has the package installed, so it
imports nothing at load time (no rclpy, no numpy): the fixtures import what they need when a
test uses them.  Disable it with ``-p no:transelevator_ros``.

Fixtures:

- ``transelevator_sim``: one sim_node process on a domain of the test's own, connected
  (:class:`~transelevator_ros.testing.client.SimClient`); options from the
  ``@pytest.mark.transelevator_sim(parameters, **options)`` marker;
- ``transelevator_sim_factory``: call it to start cranes (same options), each on a new domain
  unless given ``domain_id``; all stopped at the end;
- ``ros_domain``: a domain ID of the test's own, with ROS_DOMAIN_ID and loopback discovery set
  in ``os.environ`` for the test (for nodes the test starts itself).
"""

import pytest

MARKER = ('transelevator_sim(parameters=None, **options): sim_node parameters (flat names to '
          'values) and options (params_file, namespace, domain_id, wall_timeout, executable, '
          'arguments, env) of the transelevator_sim fixture (docs/testing.md)')


def pytest_configure(config):
    """Register the marker."""
    config.addinivalue_line('markers', MARKER)


@pytest.fixture
def transelevator_sim_factory(tmp_path_factory):
    """Start sim_node processes on demand: ``factory(parameters, **options)`` -> SimClient."""
    from transelevator_ros.testing.fixture import SimFactory
    factory = SimFactory(tmp_path_factory.mktemp('transelevator_sim'))
    try:
        yield factory
    finally:
        factory.close()


@pytest.fixture
def transelevator_sim(request, transelevator_sim_factory):
    """Return a connected client of one sim_node process (see the marker for options)."""
    marker = request.node.get_closest_marker('transelevator_sim')
    args, kwargs = (marker.args, marker.kwargs) if marker is not None else ((), {})
    return transelevator_sim_factory(*args, **kwargs)


@pytest.fixture
def ros_domain():
    """Yield a ROS domain ID of this test's own, set in the environment with loopback only."""
    from transelevator_ros.testing.domains import (allocate_domain_id, environment,
                                                   isolation_overrides, release_domain_id)
    domain = allocate_domain_id()
    try:
        with environment(isolation_overrides(domain)):
            yield domain
    finally:
        release_domain_id(domain)
