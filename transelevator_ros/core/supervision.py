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
How late the controller is: command delays from the applied-input record, gaps, the limit.

Pure Python.  A command computed from the sample taken at ``t_s`` takes effect at ``t_a``,
which the simulator's ``applied_voltages`` says (every change of the applied input, stamped
with the simulated time it applies from).  :class:`DelayWatch` keeps the last commands sent
with the stamp of the sample each answered and matches each applied record to the oldest
sent command with the same three voltages (float64 over the wire is exact): its delay is
``t_a - t_s``.  A record matching none (a watchdog cut-off, a reset, another publisher) is
not a delay.  The limit it is held to is a share of the delay margin of the servo loops
(:func:`~transelevator_ros.core.control_design.delay_margin`), docs/controller.md.
"""

from collections import deque
from typing import Deque, NamedTuple, Optional, Sequence, Tuple

SENT_DEPTH = 256
"""Commands remembered for matching (a bound on memory whatever the lag)."""


class Abort(NamedTuple):
    """Why a goal was aborted: simulated time s, reason, axis name ('' for all), error, limit."""

    time: float
    reason: str
    axis: str = ''
    error: float = 0.0
    limit: float = 0.0


class DelayWatch:
    """The delay of each command, from the sample it answered to the time it took effect."""

    def __init__(self, depth: int = SENT_DEPTH):
        self._sent: Deque[Tuple[int, Tuple[float, float, float]]] = deque(maxlen=depth)
        self.last: Optional[float] = None
        self.worst = 0.0
        self.count = 0
        self.total = 0.0

    def sent(self, sample_ns: int, voltages: Sequence[float]) -> None:
        """Remember a command answering the sample stamped ``sample_ns``."""
        values = tuple(float(v) for v in voltages)
        if self._sent and self._sent[-1][1] == values:
            return  # the same input again: the simulator records no change for it
        self._sent.append((int(sample_ns), values))

    def forget(self) -> None:
        """Forget the commands sent (a command sent again without a sample: not a delay)."""
        self._sent.clear()

    def applied(self, stamp_ns: int, voltages: Sequence[float]) -> Optional[float]:
        """Return the delay (s) of the command an applied record shows, or None (no match)."""
        values = tuple(float(v) for v in voltages)
        for index, (sample, sent) in enumerate(self._sent):
            if sent == values:
                for _ in range(index + 1):
                    self._sent.popleft()
                delay = max(0.0, (int(stamp_ns) - sample) * 1e-9)
                self.last = delay
                self.worst = max(self.worst, delay)
                self.count += 1
                self.total += delay
                return delay
        return None

    def mean(self) -> float:
        """Return the mean delay (s) of the matched commands (0 before the first)."""
        return self.total / self.count if self.count else 0.0
