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
Test your controller against the crane in pytest: sim_node processes on isolated domains.

Public API (docs/testing.md); names are imported on first use, so that importing this package
(the pytest plugin does) loads neither rclpy nor numpy:

- :class:`SimClient`, :class:`WaitTimeout` (client); :func:`launch`, :class:`SimFactory`
  (fixture); :class:`SimProcess`, :class:`SimProcessError`, :class:`SimStartError`,
  :func:`params_yaml` (process); :class:`JointSample`, :class:`VectorSample`,
  :func:`between` (recording); :func:`allocate_domain_id`, :func:`release_domain_id`,
  :func:`isolated_environment` (domains); :func:`busy_loops` (load);
  :data:`WINDOW_PERIODS` (lockstep).
"""

import importlib

_EXPORTS = {
    'SimClient': 'client', 'WaitTimeout': 'waiting', 'DEFAULT_WALL_TIMEOUT': 'client',
    'launch': 'fixture', 'SimFactory': 'fixture',
    'SimProcess': 'process', 'SimProcessError': 'process', 'SimStartError': 'process',
    'params_yaml': 'process',
    'JointSample': 'recording', 'VectorSample': 'recording', 'between': 'recording',
    'allocate_domain_id': 'domains', 'release_domain_id': 'domains',
    'isolated_environment': 'domains',
    'busy_loops': 'load',
    'WINDOW_PERIODS': 'lockstep',
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    """Import a public name from its module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'{__name__}.{module}'), name)
    globals()[name] = value
    return value


def __dir__():
    """List the public names."""
    return __all__
