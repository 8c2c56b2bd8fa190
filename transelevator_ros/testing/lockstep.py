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
Driving a crane in lockstep (``lockstep: true``): turn by turn, by schedule, or by a controller.

sim_node in lockstep never advances on its own; commands move its horizon (docs/testing.md):

- a ``voltage_cmd`` message is the command for the latest sample and lets the sim run one
  publish period on: :meth:`LockstepMixin.step`, and any controller that answers each sample;
- a ``voltage_cmd_stamped`` message applies at its stamp and lets the sim run up to it:
  :meth:`LockstepMixin.run_schedule` sends a schedule a window at a time (change points, then a
  boundary command at the window's edge holding the value), never more than a window and a
  half ahead of the samples received, so the sim's writers (history 100) cannot overrun the
  client on any load.  Window edges are fixed on the sample grid from the start, so which
  steps get commands does not depend on when the client got round to sending them.
"""

from typing import Iterable, Optional, Sequence, Tuple

from .recording import NS_PER_S
from ..core.simulation import step_of_time

WINDOW_PERIODS = 20
"""Publish periods per schedule window (under half the sim's output history of 100)."""


class LockstepMixin:
    """Lockstep helpers of :class:`~transelevator_ros.testing.client.SimClient`."""

    def _require_lockstep(self, what: str) -> None:
        if not self.lockstep:
            raise ValueError(f'{what} needs a sim started with lockstep: true (this one is '
                             f'paced; pass parameters={{"lockstep": True}})')

    def _latest_step(self) -> int:
        return round(self.states[-1].stamp * self.physics_rate / NS_PER_S)

    def _stamp_of_step(self, step: int) -> int:
        return round(step * NS_PER_S / self.physics_rate)

    def wait_for_step(self, step: int, timeout: Optional[float] = None):
        """Wait for the sample at physics step ``step`` (or later); return it."""
        return self.wait_until(self._stamp_of_step(step) / NS_PER_S, timeout)

    def next_sample_time(self) -> float:
        """Return the simulated time of the sample after the latest one (s)."""
        return self._stamp_of_step(self.grid.first_after(self._latest_step())) / NS_PER_S

    def step(self, voltages: Optional[Sequence[float]] = None):
        """
        Take one turn: command U1 U2 U3 for the latest sample, return the next sample.

        ``None`` holds the voltages applied now.  Sent as ``voltage_cmd``, so the sim applies
        it from the latest sample's step and runs exactly one publish period.
        """
        self._require_lockstep('step()')
        target = self.grid.first_after(self._latest_step())
        self.send(self.latest_applied if voltages is None else voltages)
        return self.wait_for_step(target)

    def advance(self, until: float, voltages: Optional[Sequence[float]] = None,
                window: int = WINDOW_PERIODS):
        """
        Run to simulated time ``until`` (s), applying ``voltages`` from the latest sample on.

        ``None`` holds the voltages applied now.  Returns the sample at ``until`` (the first on
        the publish grid at or after it).
        """
        schedule = () if voltages is None else [(self.time, voltages)]
        return self.run_schedule(schedule, until, window)

    def run_schedule(self, schedule: Iterable[Tuple[float, Sequence[float]]], until: float,
                     window: int = WINDOW_PERIODS):
        """
        Apply ``schedule`` [(t, (U1, U2, U3)), ...] at its simulated times; run to ``until``.

        Each value holds until the next; a time before the latest sample applies from it.
        Returns the sample at ``until`` (the first on the grid at or after it).
        """
        self._require_lockstep('run_schedule()')
        start = self._latest_step()
        final = self.grid.first_after(step_of_time(until, self.physics_rate) - 1)
        if final <= start:
            return self.states[-1]
        windows = _Windows(self, schedule, start, final, window)
        windows.send_next()
        self._progress_wait(windows.done, f'lockstep schedule to {until:g} s')
        return self.wait_for_step(final)

    def start_turns(self, *nodes) -> Optional[float]:
        """
        Start the turn-taking of controller ``nodes`` with the crane; return its start time.

        The nodes (created with ``context=sim.context``) are added to the client, so every
        wait spins them.  The client makes sure the sim has matched their readers
        (:meth:`wait_matched`), then resets the crane: the sample of the reset state goes to
        the controllers, and each answer moves the crane one period on.  With no nodes (a
        controller in another process), start it first and wait for its endpoints: the sim
        may then not have matched its reader yet, and the first sample may be lost.
        """
        self._require_lockstep('start_turns()')
        for node in nodes:
            self.add_node(node)
        self.wait_matched()
        return self.reset()


class _Windows:
    """A schedule sent a window at a time: the change points, then a boundary holding."""

    def __init__(self, client, schedule, start: int, final: int, window: int):
        self.client = client
        self.points = sorted(((max(step_of_time(t, client.physics_rate), start),
                               tuple(float(v) for v in values)) for t, values in schedule),
                             key=lambda point: point[0])
        self.start, self.final = start, final
        self.window = max(1, round(int(window) * client.physics_rate / client.publish_rate))
        self.edge, self.count, self.next_point = start, 0, 0
        self.held = tuple(client.latest_applied)

    def send_next(self) -> None:
        """Send the next window: its change points, then the boundary at its edge."""
        self.count += 1
        client = self.client
        edge = min(self.final,
                   client.grid.first_after(self.start + self.count * self.window - 1))
        while self.next_point < len(self.points) and self.points[self.next_point][0] <= edge:
            step, values = self.points[self.next_point]
            client._send_at_ns(client._stamp_of_step(step), values)
            self.held = values
            self.next_point += 1
        client._send_at_ns(client._stamp_of_step(edge), self.held)
        self.edge = edge

    def done(self) -> bool:
        """Whether the final sample is in; send the next window when half of this one is."""
        latest = self.client._latest_step()
        if latest >= self.final:
            return True
        if self.edge < self.final and latest >= self.edge - self.window // 2:
            self.send_next()
        return False
