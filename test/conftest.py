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
DDS isolation for every test module: its own ROS_DOMAIN_ID, discovery on localhost only.

Domain IDs are taken from 1..101 (the range whose ports stay below Linux's ephemeral range)
under an exclusive ``flock`` on a file per ID, so parallel pytest runs on one machine (a
developer's and CI's) never share a domain.  Node subprocesses inherit the environment.
"""

import fcntl
import os
from pathlib import Path
import tempfile

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')  # before numpy: see the package __init__

import pytest  # noqa: E402

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '1')

_LOCK_DIR = Path(tempfile.gettempdir()) / 'transelevator_ros_domains'
_held = {}


def allocate_domain_id() -> int:
    """Take a free ROS domain ID in 1..101 for this process (held until it exits)."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % 101
    for offset in range(101):
        domain = 1 + (start + offset) % 101
        handle = open(_LOCK_DIR / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held[domain] = handle
        return domain
    raise RuntimeError('no free ROS domain ID in 1..101 on this machine')


def release_domain_id(domain: int) -> None:
    """Give back a domain ID taken with :func:`allocate_domain_id`."""
    handle = _held.pop(domain, None)
    if handle is not None:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


@pytest.fixture(scope='module', autouse=True)
def isolated_dds():
    """Give each test module its own ROS_DOMAIN_ID (set before any rclpy.init in it)."""
    domain = allocate_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    yield domain
    release_domain_id(domain)
