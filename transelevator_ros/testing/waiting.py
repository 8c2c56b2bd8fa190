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
Waiting in simulated time: the wait loops of the client, with wall-clock safety deadlines.

Nothing spins in the background: a wait spins the client's executor (one callback at a time,
checking its condition after each) until the condition holds.  Waits that follow the crane
(:meth:`WaitingMixin.wait_until`, :meth:`WaitingMixin.wait_for`, lockstep driving) fail when
no new sample came for the wall-clock deadline; :meth:`WaitingMixin.spin_until` when the
deadline passed.  Failures are :class:`WaitTimeout` (an AssertionError: a test failure) saying
what was awaited and where simulated time stood.
"""

import time
from typing import Callable, Optional

from .process import SimProcessError
from .recording import NS_PER_S

SPIN_STEP = 0.05
"""s: longest single executor wait inside a wait loop."""

START_TIMEOUT = 120.0
"""s of wall time a sim_node process gets to come up (Python, rclpy and DDS on a loaded
machine), whatever the waits' deadline."""


class WaitTimeout(AssertionError):
    """A wait did not end: simulated time ran out, or the wall-clock safety deadline passed."""


class WaitingMixin:
    """Wait loops of :class:`~transelevator_ros.testing.client.SimClient`."""

    def spin_until(self, predicate: Callable[[], object], timeout: Optional[float] = None,
                   message: str = 'condition not met') -> None:
        """
        Spin until ``predicate()`` is true; fail after ``timeout`` s of wall time.

        :raises WaitTimeout: at the deadline (default :attr:`wall_timeout`)
        :raises SimProcessError: the sim process exited meanwhile
        """
        limit = self.wall_timeout if timeout is None else float(timeout)
        deadline = time.monotonic() + limit
        while not predicate():
            self._check_alive()
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise WaitTimeout(f'{message}: waited {limit:g} s of wall time; {self._where()}')
            self.executor.spin_once(timeout_sec=min(SPIN_STEP, remaining))

    def _complete(self) -> bool:
        """Whether the pot_voltages of the latest joint_states sample are in too."""
        return not self.states or bool(self.pots) and self.pots[-1].stamp >= self.states[-1].stamp

    def _progress_wait(self, done: Callable[[], bool], message: str,
                       timeout: Optional[float] = None) -> None:
        """
        Spin until ``done()`` and the latest sample is complete (its pots in too).

        Fails if no new sample arrives for ``timeout`` s of wall time.
        """
        limit = self.wall_timeout if timeout is None else float(timeout)
        count, deadline = -1, 0.0
        while not (done() and self._complete()):
            self._check_alive()
            now = time.monotonic()
            if len(self.states) != count:
                count, deadline = len(self.states), now + limit
            elif now >= deadline:
                hint = (' (lockstep: nothing moved the horizon?)' if self.lockstep else
                        ' (paused?)')
                raise WaitTimeout(f'{message}: no new sample for {limit:g} s of wall time'
                                  f'{hint}; {self._where()}')
            self.executor.spin_once(timeout_sec=min(SPIN_STEP, max(deadline - now, 0.0)))

    def wait_until(self, t: float, timeout: Optional[float] = None):
        """
        Wait for a sample stamped at or after simulated time ``t`` (s); return the first such.

        :raises WaitTimeout: no new sample for ``timeout`` s of wall time
        """
        stamp = round(float(t) * NS_PER_S) - round(NS_PER_S / (2 * self.physics_rate))
        self._progress_wait(lambda: self.states and self.states[-1].stamp >= stamp,
                            f'simulated time did not reach {t:g} s', timeout)
        return _first_at_or_after(self.states, stamp)

    def wait_for(self, predicate: Callable[[], object], sim_timeout: float,
                 timeout: Optional[float] = None, message: Optional[str] = None) -> float:
        """
        Spin until ``predicate()`` holds, for at most ``sim_timeout`` s of simulated time.

        The predicate is checked after every message, so it sees each sample.  Returns the
        simulated time of the latest sample when it held.

        :raises WaitTimeout: simulated time passed ``sim_timeout`` first, or no new sample came
            for ``timeout`` s of wall time
        """
        what = message or getattr(predicate, '__name__', 'predicate')
        start = self.time if self.time is not None else 0.0

        def done() -> bool:
            if predicate():
                return True
            if self.time is not None and self.time > start + sim_timeout:
                raise WaitTimeout(f'{what}: still false at simulated time {self.time:.6g} s, '
                                  f'{sim_timeout:g} s after {start:.6g} s')
            return False
        self._progress_wait(done, what, timeout)
        return self.time

    def _check_alive(self) -> None:
        status = self.process.poll()
        if status is not None:
            raise SimProcessError(f'sim_node exited with status {status}: '
                                  f'{last_line(self.process.output())}')

    def _where(self) -> str:
        t = 'none yet' if self.time is None else f'{self.time:.6g} s'
        return (f'latest sample at simulated time {t}, {len(self.states)} samples received '
                f'(sim {self.fully_qualified_name}, domain {self.domain_id}, log '
                f'{self.process.log_dir})')


def _first_at_or_after(samples, stamp: int):
    """Return the earliest of the trailing samples stamped at or after ``stamp``."""
    i = len(samples) - 1
    while i > 0 and samples[i - 1].stamp >= stamp:
        i -= 1
    return samples[i]


def last_line(text: str) -> str:
    """Return the last non-empty line of ``text`` (a process's output)."""
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else '(no output)'
