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
A sim_node process on an isolated domain: start it, read its output, stop it and its group.

The process runs in its own session (process group), its output goes to files (a pipe that
nobody reads would block it), it dies with the test process (``PR_SET_PDEATHSIG`` on Linux,
and an ``atexit`` hook), and :meth:`SimProcess.stop` returns only once no process of its group
is left.  Parameters are written to a params file keyed ``/**`` so that any namespace takes
them.  No rclpy here.
"""

import atexit
import ctypes
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Mapping, Optional, Sequence

import yaml

from .domains import isolated_environment

STOP_TIMEOUT = 30.0
"""s of wall time a process gets to exit after SIGINT before it is killed."""

_live: Dict[int, 'SimProcess'] = {}


class SimProcessError(RuntimeError):
    """The sim_node process did something it should not (exited, would not stop)."""


class SimStartError(SimProcessError):
    """
    sim_node exited while starting (bad parameters, bad params file).

    :ivar returncode: its exit status (1: cannot start, 2: bad usage)
    :ivar output: what it printed (stdout then stderr)
    """

    def __init__(self, message: str, returncode: int, output: str):
        super().__init__(message)
        self.returncode = returncode
        self.output = output


def params_yaml(parameters: Mapping[str, object]) -> str:
    """Return a params file keyed ``/**`` setting the flat ``name.sub`` parameters given."""
    tree: Dict[str, object] = {}
    for name, value in parameters.items():
        node = tree
        *parents, leaf = str(name).split('.')
        for part in parents:
            node = node.setdefault(part, {})
        if isinstance(value, tuple):
            value = list(value)
        node[leaf] = value
    return yaml.safe_dump({'/**': {'ros__parameters': tree}}, default_flow_style=False)


def death_signal_hook():
    """Return a function for the child (between fork and exec): die with the parent (Linux)."""
    if not sys.platform.startswith('linux'):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl  # loaded here, not in the child
    except (AttributeError, OSError):
        return None

    def die_with_parent() -> None:
        prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG = 1
    return die_with_parent


def _kill_all_at_exit() -> None:
    for process in list(_live.values()):
        process.kill()


atexit.register(_kill_all_at_exit)


class SimProcess:
    """
    One sim_node process.

    :param domain_id: its ROS_DOMAIN_ID (discovery on loopback only)
    :param parameters: flat parameter names to values (``{'lockstep': True, 'x.mass': 3.0}``)
    :param params_file: a params file given before those parameters (they override it)
    :param namespace: the node's namespace (``/aisle1``), '' for the root
    :param executable: the command that starts it (default ``python -m
        transelevator_ros.nodes.sim_node`` with this interpreter); e.g. ``['sim_node']``
    :param arguments: sim_node's own arguments (``['--executor', 'events']``)
    :param log_dir: where its output and params file go (default: a new temporary directory)
    :param env: extra environment variables
    """

    def __init__(self, domain_id: int, parameters: Optional[Mapping[str, object]] = None,
                 params_file=None, namespace: str = '', executable: Optional[Sequence[str]] = None,
                 arguments: Sequence[str] = (), log_dir=None,
                 env: Optional[Mapping[str, str]] = None):
        self.domain_id = int(domain_id)
        self.parameters = dict(parameters or {})
        self.params_file = None if params_file is None else Path(params_file)
        self.namespace = namespace
        self.log_dir = Path(log_dir) if log_dir is not None else Path(
            tempfile.mkdtemp(prefix='transelevator_sim_'))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.environment = isolated_environment(self.domain_id)
        self.environment.setdefault('PYTHONUNBUFFERED', '1')
        self.environment.update(env or {})
        self._generated = self.log_dir / 'parameters.yaml'
        self._generated.write_text(params_yaml(self.parameters), encoding='utf-8')
        base = list(executable) if executable else [
            sys.executable, '-m', 'transelevator_ros.nodes.sim_node']
        ros = ['--ros-args']
        if self.params_file is not None:
            ros += ['--params-file', str(self.params_file)]
        ros += ['--params-file', str(self._generated)]
        if namespace and namespace != '/':
            ros += ['-r', f'__ns:={namespace}']
        self.command: List[str] = base + list(arguments) + ros
        self._popen: Optional[subprocess.Popen] = None
        self._out = self._err = None

    # --- life cycle --------------------------------------------------------------------------
    def start(self) -> 'SimProcess':
        """Start the process (returns at once; see :meth:`SimClient.connect` for readiness)."""
        self._out = open(self.log_dir / 'stdout.log', 'w', encoding='utf-8')
        self._err = open(self.log_dir / 'stderr.log', 'w', encoding='utf-8')
        self._popen = subprocess.Popen(
            self.command, env=self.environment, stdin=subprocess.DEVNULL, stdout=self._out,
            stderr=self._err, start_new_session=True,
            preexec_fn=death_signal_hook())
        _live[self._popen.pid] = self
        return self

    @property
    def pid(self) -> int:
        """Return the process ID (also its process group ID)."""
        return self._popen.pid

    def poll(self) -> Optional[int]:
        """Return the exit status, or None while it runs."""
        return None if self._popen is None else self._popen.poll()

    @property
    def returncode(self) -> Optional[int]:
        """Return the exit status (None while it runs)."""
        return self.poll()

    def output(self) -> str:
        """Return everything it printed so far (stdout, then stderr)."""
        texts = []
        for name in ('stdout.log', 'stderr.log'):
            path = self.log_dir / name
            if path.exists():
                texts.append(path.read_text(encoding='utf-8', errors='replace'))
        return ''.join(texts)

    def wait(self, timeout: float = STOP_TIMEOUT) -> int:
        """
        Wait for the process to exit by itself (``--help``, a bad start); return its status.

        :raises SimProcessError: it still runs after ``timeout`` s (it is then killed)
        """
        try:
            status = self._popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise SimProcessError(f'sim_node still ran after {timeout:g} s: killed') from None
        self._reap_group(timeout)
        return status

    def group_alive(self) -> bool:
        """Whether any process of its process group is left."""
        if self._popen is None:
            return False
        try:
            os.killpg(self._popen.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the process (not its group)."""
        if self.poll() is None:
            self._popen.send_signal(sig)

    def suspend(self) -> None:
        """Stop the process (SIGSTOP) until :meth:`resume`: it falls behind the wall clock."""
        self.send_signal(signal.SIGSTOP)

    def resume(self) -> None:
        """Continue a suspended process (SIGCONT)."""
        self.send_signal(signal.SIGCONT)

    def stop(self, sig: int = signal.SIGINT, timeout: float = STOP_TIMEOUT) -> int:
        """
        Stop it with ``sig`` (killing it after ``timeout`` s) and its whole group; return status.

        :raises SimProcessError: a process of its group survived SIGKILL
        """
        if self._popen is None:
            raise SimProcessError('the sim_node process was never started')
        if self._popen.poll() is None:
            self._popen.send_signal(signal.SIGCONT)
            self._popen.send_signal(sig)
            try:
                self._popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self._popen.kill()
                self._popen.wait(timeout=timeout)
        self._reap_group(timeout)
        return self._popen.returncode

    def kill(self) -> None:
        """Kill the process group at once (SIGKILL) and reap the process."""
        if self._popen is None:
            return
        try:
            os.killpg(self._popen.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            self._popen.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            pass
        self._close_logs()

    def _reap_group(self, timeout: float) -> None:
        if self.group_alive():
            try:
                os.killpg(self._popen.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + timeout
        while self.group_alive():
            if time.monotonic() > deadline:
                raise SimProcessError(f'process group {self._popen.pid} survived SIGKILL')
            time.sleep(0.01)  # the kernel tears the group down: nothing to wait on
        self._close_logs()

    def _close_logs(self) -> None:
        _live.pop(self._popen.pid, None)
        for handle in (self._out, self._err):
            if handle is not None and not handle.closed:
                handle.close()

    def __repr__(self) -> str:
        state = 'not started' if self._popen is None else (
            'running' if self.poll() is None else f'exited {self.poll()}')
        return f'<SimProcess pid={getattr(self._popen, "pid", None)} {state} ' \
               f'domain={self.domain_id} ns={self.namespace!r}>'
