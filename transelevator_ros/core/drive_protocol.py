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
The validator's drive protocol without rclpy: the input schedule, the reset marker, the window.

Simulated time only: every time here is an integer number of nanoseconds, either relative to
the drive's origin ``t0`` (the schedule) or absolute simulated time (the stamps).

- :class:`DriveSchedule`: piecewise-constant voltages, ``values[j]`` from ``times[j]`` on
  (zero-order hold), from a ``t,U1,U2,U3`` CSV (:func:`schedule_from_csv`, the format of
  ``transelevator simulate --inputs``) or from a reference's input signals
  (:func:`schedule_from_reference`).
- :class:`ResetMarker`: ``t0`` from the stamps.  The validator stops the simulator (lockstep,
  or paused) and requests two resets; each publishes a sample of the reset state at the reset
  step, and with time stopped both lie at the same step.  Stamps on one topic arrive in order
  and rise strictly between resets, so two consecutive samples with the same stamp mark the
  reset step: ``t0`` is that stamp.
- :class:`WindowedSender`: the schedule as stamped commands, sent at most ``window`` ahead
  of the latest sample received: the change points, then a boundary command at the window's
  edge holding the value there.  In lockstep the simulator runs only up to the latest stamp
  (its horizon), so it is never more than the window ahead of the validator; paced, the
  commands wait in the simulator's queue until their stamps.  At ``end`` the stop, 0 V.
"""

from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .files import read_time_table
from .metrics import NS_PER_S

SCHEDULE_COLUMNS = ('t', 'U1', 'U2', 'U3')
Command = Tuple[int, Tuple[float, float, float]]
"""A stamped command: (absolute simulated time in ns, (U1, U2, U3) V)."""
STOP = (0.0, 0.0, 0.0)
DEFAULT_HOLD_NS = NS_PER_S // 10
"""Spacing of hold commands when the simulator's command_timeout is unknown."""
GRID_TOLERANCE_NS = 1000
"""Stamps within this of a publish-grid point count as on it (rounding of step times)."""


class ScheduleError(ValueError):
    """A schedule file that cannot be used (one line: which file, where, what)."""


class DriveSchedule(NamedTuple):
    """Voltages ``values[j]`` (V, U1 U2 U3) held from ``times[j]`` (ns after t0) on."""

    times: np.ndarray
    values: np.ndarray
    source: str

    def value_at(self, t_ns: int) -> Tuple[float, float, float]:
        """Return the voltages held at ``t_ns`` after t0 (the first row's before it)."""
        row = max(int(np.searchsorted(self.times, int(t_ns), side='right')) - 1, 0)
        return tuple(float(v) for v in self.values[row])

    def index_after(self, t_ns: int) -> int:
        """Index of the first change point strictly after ``t_ns``."""
        return int(np.searchsorted(self.times, int(t_ns), side='right'))


def _schedule(times_ns: np.ndarray, values: np.ndarray, source: str) -> DriveSchedule:
    """Start at t = 0: rows at or before it collapse into the value at 0."""
    first = max(int(np.searchsorted(times_ns, 0, side='right')) - 1, 0)
    times = np.asarray(times_ns[first:], dtype=np.int64).copy()
    times[0] = 0
    return DriveSchedule(times, np.asarray(values[first:], dtype=float).reshape(-1, 3), source)


def schedule_from_csv(path) -> DriveSchedule:
    """
    Read a ``t,U1,U2,U3`` CSV (t in s from the drive's start, V; extra columns ignored).

    :raises ScheduleError: unreadable file, missing column, a cell not a finite number,
        times not strictly increasing, the first time after 0, two rows within 1 ns
    """
    table = read_time_table(path, SCHEDULE_COLUMNS, ScheduleError)
    if table[0, 0] > 0.0:
        raise ScheduleError(f'{path} line 2: the first time must be <= 0 (voltages from t = 0 '
                            f'on), got {table[0, 0]!r}')
    times = np.round(table[:, 0] * NS_PER_S).astype(np.int64)
    if np.any(np.diff(times) <= 0):
        raise ScheduleError(f'{path}: two rows less than 1 ns apart')
    return _schedule(times, table[:, 1:], f'inputs file {path}')


def schedule_from_reference(reference) -> DriveSchedule:
    """Return the input profile of a :class:`~transelevator_ros.core.reference.Reference`."""
    times = np.unique(np.concatenate([np.asarray(s.stamps, dtype=np.int64)
                                      for s in reference.inputs] + [np.zeros(1, np.int64)]))
    times = times[times >= 0]
    values = np.array([reference.input_at(int(t)) for t in times], dtype=float)
    return _schedule(times, values, f'reference {reference.name} inputs')


class ResetMarker:
    """
    Find the reset step: the first two consecutive samples with the same stamp.

    Feed it the stamps of one output topic in arrival order (one topic: DDS keeps the order
    of one writer), from before the first reset request was sent on.
    """

    def __init__(self):
        self.previous: Optional[int] = None
        self.t0: Optional[int] = None
        self.seen = 0

    def add(self, stamp: int) -> Optional[int]:
        """Take the next stamp; return t0 once found (and from then on)."""
        stamp = int(stamp)
        self.seen += 1
        if self.t0 is None and self.previous is not None and stamp == self.previous:
            self.t0 = stamp
        self.previous = stamp
        return self.t0


class WindowedSender:
    """
    The schedule from ``t0`` to ``end`` as stamped commands, a window ahead of the samples.

    Between change points, hold commands (the value held) every ``hold`` ns keep the
    simulator's command watchdog fed (``hold`` below its ``command_timeout``; 0 = none).

    :param schedule: the voltages, times after t0
    :param t0: absolute simulated time of the drive's origin (ns)
    :param end: absolute simulated time of the stop (ns), after t0
    :param window: ns of simulated time sent ahead of the latest sample received
    :param hold: ns between hold commands (0: only the one at each window's edge)
    """

    def __init__(self, schedule: DriveSchedule, t0: int, end: int, window: int,
                 hold: int = 0):
        if window <= 0 or end <= t0:
            raise ValueError(f'window must be > 0 and end after t0, got {window}, {t0}, {end}')
        self.schedule = schedule
        self.t0, self.end, self.window = int(t0), int(end), int(window)
        self.hold = max(int(hold), 0)
        self.next_index = 0
        self.sent_until: Optional[int] = None
        self.last_sent: Optional[int] = None
        self.sent = 0

    @property
    def done(self) -> bool:
        """Whether the stop at ``end`` was sent."""
        return self.sent_until is not None and self.sent_until >= self.end

    def due(self, latest: int) -> bool:
        """Whether the commands sent reach less than 3/4 of a window past ``latest``."""
        if self.done:
            return False
        return self.sent_until is None or self.sent_until - int(latest) < self.window * 3 // 4

    def _holds(self, until: int) -> List[Command]:
        """Hold commands after the last one sent, every ``hold`` ns, before ``until``."""
        commands = []
        if not self.hold or self.last_sent is None:
            return commands
        t = self.last_sent + self.hold
        while t < until:
            commands.append((t, self.schedule.value_at(t - self.t0)))
            t += self.hold
        return commands

    def _emit(self, commands: List[Command], command: Command) -> None:
        commands.extend(self._holds(command[0]))
        commands.append(command)
        self.last_sent = command[0]

    def advance(self, latest: int) -> List[Command]:
        """Return the commands to send now that samples up to ``latest`` (ns) arrived."""
        if not self.due(latest):
            return []
        edge = min(max(int(latest), self.t0) + self.window, self.end)
        commands: List[Command] = []
        limit = edge - self.t0
        times, values = self.schedule.times, self.schedule.values
        while self.next_index < len(times) and times[self.next_index] <= limit and \
                self.t0 + int(times[self.next_index]) < self.end:
            t = self.t0 + int(times[self.next_index])
            self._emit(commands, (t, tuple(float(v) for v in values[self.next_index])))
            self.next_index += 1
        if edge >= self.end:
            self._emit(commands, (self.end, STOP))
        elif self.last_sent != edge:
            self._emit(commands, (edge, self.schedule.value_at(limit)))
        self.sent_until = edge
        self.sent += len(commands)
        return commands

    def stop(self, latest: int) -> List[Command]:
        """
        Return the commands that stop the crane from ``latest`` on.

        0 V there and at every change point already sent beyond it (a later command for the
        same step wins, so each queued one is overridden), and at the last edge sent.
        """
        latest = max(int(latest), self.t0)
        commands: List[Command] = [(latest, STOP)]
        if self.sent_until is None:
            return commands
        first = self.schedule.index_after(latest - self.t0)
        for j in range(first, self.next_index):
            commands.append((self.t0 + int(self.schedule.times[j]), STOP))
        if self.sent_until > latest:
            commands.append((self.sent_until, STOP))
        return commands


def hold_for(command_timeout_s: Optional[float]) -> int:
    """Return the spacing of hold commands (ns): half the watchdog's timeout, 0 when it is off."""
    if command_timeout_s is None:
        return DEFAULT_HOLD_NS
    return int(round(command_timeout_s * NS_PER_S / 2)) if command_timeout_s > 0 else 0


def window_for(window_s: float, period_ns: Optional[int], lockstep: bool,
               lead_s: float) -> Tuple[int, str]:
    """
    Return the window (ns) and why.

    Lockstep: ``window_s``, kept within 2..50 publish periods when the period is known (at
    least one sample per window; at most half the simulator's output history of 100, so a
    burst of samples is not overwritten before it is taken).  Paced: ``lead_s``.
    """
    if not lockstep:
        return int(round(lead_s * NS_PER_S)), f'paced: schedule_lead {lead_s:g} s'
    window = int(round(window_s * NS_PER_S))
    if period_ns:
        bounded = min(max(window, 2 * period_ns), 50 * period_ns)
        if bounded != window:
            return bounded, (f'lockstep: schedule_window {window_s:g} s kept within 2..50 '
                             f'publish periods: {bounded / NS_PER_S:g} s')
    return window, f'lockstep: schedule_window {window_s:g} s'


def commands_in(commands: Sequence[Command]) -> str:
    """Return a short description of a batch of commands (for the log)."""
    if not commands:
        return 'none'
    return (f'{len(commands)} commands {commands[0][0] / NS_PER_S:.6f}..'
            f'{commands[-1][0] / NS_PER_S:.6f} s')


def grid_end(end: int, period_ns: Optional[int], latest: int) -> bool:
    """
    Whether the sample stamped ``latest`` is the last one at or before ``end``.

    Samples come every ``period_ns`` (each stamp rounded to the physics step, within a
    nanosecond or so; :data:`GRID_TOLERANCE_NS` absorbs that).
    """
    if latest >= end:
        return True
    return bool(period_ns) and latest + period_ns > end + GRID_TOLERANCE_NS
