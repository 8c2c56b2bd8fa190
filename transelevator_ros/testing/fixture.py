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
Starting cranes for tests: :func:`launch` one, or a :class:`SimFactory` that stops them all.

The pytest fixtures (:mod:`transelevator_ros.testing.plugin`) are thin wrappers of these, so a
test runner other than pytest can use them too.
"""

from pathlib import Path
import tempfile
from typing import List, Mapping, Optional, Sequence

import yaml

from .client import DEFAULT_WALL_TIMEOUT, SimClient
from .domains import allocate_domain_id, release_domain_id
from .process import SimProcess

DIAGNOSTICS_RATE = 10.0
"""Hz of /diagnostics the fixture asks for unless told otherwise: the client's readiness check
waits for one (sim_node's own default is 1 Hz)."""


def _file_sets(path, name: str) -> bool:
    """Whether the params file at ``path`` sets ``name`` (a top-level parameter) anywhere."""
    try:
        tree = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError):
        return False
    stack = [tree]
    while stack:
        item = stack.pop()
        if isinstance(item, dict):
            if name in item:
                return True
            stack.extend(item.values())
    return False


def launch(parameters: Optional[Mapping[str, object]] = None, *, domain_id: int,
           params_file=None, namespace: str = '', executable: Optional[Sequence[str]] = None,
           arguments: Sequence[str] = (), env: Optional[Mapping[str, str]] = None,
           log_dir=None, wall_timeout: float = DEFAULT_WALL_TIMEOUT) -> SimClient:
    """
    Start a sim_node process on ``domain_id`` and return its connected :class:`SimClient`.

    Close it with :meth:`SimClient.close`.  ``parameters`` are flat names (``x.mass``) to
    values, applied over ``params_file``.

    :raises SimStartError: sim_node exited while starting (nothing is left running)
    """
    values = dict(parameters or {})
    if 'diagnostics_rate' not in values and not (
            params_file is not None and _file_sets(params_file, 'diagnostics_rate')):
        values['diagnostics_rate'] = DIAGNOSTICS_RATE
    process = SimProcess(domain_id, values, params_file, namespace, executable, arguments,
                         log_dir, env).start()
    client = None
    try:
        client = SimClient(process, wall_timeout)
        return client.connect()
    except BaseException:
        if client is not None:
            client.close(expected_status=None)
        else:
            process.stop()
        raise


class SimFactory:
    """
    Start cranes on demand and stop them all at :meth:`close`.

    Each crane gets a domain of its own, unless given one (``domain_id=other.domain_id`` puts
    cranes in different namespaces side by side); domains are released at close.

    :param log_root: directory for the processes' logs (default: a temporary one)
    :param wall_timeout: default wall-clock safety deadline of the clients' waits
    """

    def __init__(self, log_root=None, wall_timeout: float = DEFAULT_WALL_TIMEOUT):
        self.log_root = Path(log_root) if log_root is not None else Path(
            tempfile.mkdtemp(prefix='transelevator_sims_'))
        self.wall_timeout = wall_timeout
        self.clients: List[SimClient] = []
        self.domains: List[int] = []

    def new_domain(self) -> int:
        """Take one more domain ID (held until :meth:`close`), e.g. for the test's own nodes."""
        self.domains.append(allocate_domain_id())
        return self.domains[-1]

    def __call__(self, parameters: Optional[Mapping[str, object]] = None, *,
                 domain_id: Optional[int] = None, wall_timeout: Optional[float] = None,
                 **options) -> SimClient:
        """
        Start a crane and return its client (options: those of :func:`launch`).

        It runs on a new domain, or on ``domain_id`` (another crane's, in another namespace).
        """
        domain = domain_id if domain_id is not None else self.new_domain()
        log_dir = self.log_root / f'sim{len(self.clients) + 1}'
        client = launch(parameters, domain_id=domain, log_dir=log_dir,
                        wall_timeout=self.wall_timeout if wall_timeout is None else wall_timeout,
                        **options)
        self.clients.append(client)
        return client

    def close(self) -> None:
        """Stop every crane (each is stopped even if another fails); raise the first error."""
        errors = []
        for client in reversed(self.clients):
            try:
                client.close()
            except Exception as exc:  # noqa: B902  each crane must be stopped regardless
                errors.append(exc)
        self.clients.clear()
        for domain in self.domains:
            release_domain_id(domain)
        self.domains.clear()
        if errors:
            raise errors[0]
