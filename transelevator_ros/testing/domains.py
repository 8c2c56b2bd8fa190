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
Isolated DDS domains for tests: a ROS_DOMAIN_ID per user, held with a lock file, loopback only.

IDs come from 1..101, the range whose DDS ports stay below Linux's ephemeral port range.  An ID
is held under an exclusive ``flock`` on ``<tmp>/transelevator_ros_domains/<id>.lock`` for as
long as the process keeps it, so parallel test runs on one machine (two developers, CI) never
share a domain, and a run that dies releases its IDs with its file descriptors.  Within a
process, IDs not handed out yet are preferred, so that the tests of one run use distinct
domains while there are enough.  No rclpy here.
"""

import contextlib
import fcntl
import os
from pathlib import Path
import tempfile
from typing import Dict, Iterator, Mapping, Optional

FIRST_DOMAIN = 1
LAST_DOMAIN = 101
LOCK_DIR = Path(tempfile.gettempdir()) / 'transelevator_ros_domains'

ISOLATION = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
"""Environment of an isolated participant (besides ROS_DOMAIN_ID): discovery on loopback.

What every test process of the package sets (its DDS traffic goes to this machine only);
:func:`loopback_variables` is the quick start's stricter form (every socket on 127.0.0.1)."""

LOOPBACK_PROFILE = 'config/fastdds_localhost.xml'
"""The package's Fast DDS profile that puts every socket on 127.0.0.1 (docs/install.md)."""


def loopback_variables() -> Dict[str, str]:
    """
    Return the environment of "this machine only": discovery and every socket on loopback.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` with the package's Fast DDS profile
    (:data:`LOOPBACK_PROFILE`): Jazzy's rmw_fastrtps, for ``LOCALHOST``, adds a UDP transport
    on every interface whatever the profile says.  Without the installed profile (a broken
    install), ``LOCALHOST``: discovery on this machine, sockets not only on loopback.
    """
    from ..core.settings import ConfigError, share_file  # here: it imports numpy
    try:
        profile = share_file(LOOPBACK_PROFILE)
    except ConfigError:
        return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT',
            'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile)}


REMOVED = ('ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY', 'FASTDDS_DEFAULT_PROFILES_FILE',
           'FASTRTPS_DEFAULT_PROFILES_FILE', 'RMW_FASTRTPS_USE_QOS_FROM_XML')
"""Variables that would widen discovery (or conflict with the range), removed."""

_held: Dict[int, object] = {}
_handed_out = set()


class DomainError(RuntimeError):
    """No free domain ID on this machine."""


def _try_lock(domain: int):
    LOCK_DIR.mkdir(exist_ok=True)
    handle = open(LOCK_DIR / f'{domain}.lock', 'w')
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return handle


def allocate_domain_id() -> int:
    """
    Take a ROS domain ID that no other holder on this machine has (held until released).

    :raises DomainError: all 101 IDs are held
    """
    count = LAST_DOMAIN - FIRST_DOMAIN + 1
    start = os.getpid() % count
    order = [FIRST_DOMAIN + (start + offset) % count for offset in range(count)]
    fresh = [d for d in order if d not in _handed_out]
    used = [d for d in order if d in _handed_out]
    for domain in fresh + used:
        if domain in _held:
            continue
        handle = _try_lock(domain)
        if handle is not None:
            _held[domain] = handle
            _handed_out.add(domain)
            return domain
    raise DomainError(f'no free ROS domain ID in {FIRST_DOMAIN}..{LAST_DOMAIN} on this machine '
                      f'(locks in {LOCK_DIR})')


def release_domain_id(domain: int) -> None:
    """Give back an ID taken with :func:`allocate_domain_id` (no-op if not held)."""
    handle = _held.pop(domain, None)
    if handle is not None:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


def held_domain_ids():
    """Return the IDs this process holds now (sorted)."""
    return sorted(_held)


def isolated_environment(domain_id: int, base: Optional[Mapping[str, str]] = None
                         ) -> Dict[str, str]:
    """Return ``base`` (default: this process's environment) set up for ``domain_id``, loopback."""
    env = dict(os.environ if base is None else base)
    for name in REMOVED:
        env.pop(name, None)
    env.update(ISOLATION)
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    return env


@contextlib.contextmanager
def environment(overrides: Mapping[str, Optional[str]]) -> Iterator[None]:
    """Set (or, for None, remove) environment variables for the block; restore them after."""
    saved = {name: os.environ.get(name) for name in overrides}
    try:
        for name, value in overrides.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def isolation_overrides(domain_id: int) -> Dict[str, Optional[str]]:
    """Return the variable changes of :func:`isolated_environment` (None = removed)."""
    overrides: Dict[str, Optional[str]] = dict.fromkeys(REMOVED)
    overrides.update(ISOLATION)
    overrides['ROS_DOMAIN_ID'] = str(int(domain_id))
    return overrides
