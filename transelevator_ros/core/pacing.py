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
When to publish and how far to run, without rclpy: the publish grid and the wall-clock pacer.

The publish grid is the set of physics steps at which an output sample is published:
``base + round(index * ratio)`` with ``ratio = physics_rate / publish_rate``.  It restarts
at a reset (a sample at the reset step, index 0) and when the publish rate changes.

The pacer maps wall time to the step due: ``anchor_step + floor((wall - anchor_wall) *
real_time_factor * physics_rate)``, computed from the clock on every tick rather than by
counting ticks, so late ticks are caught up and simulated time cannot drift.

The command wait (:class:`CommandWait`) tells how long a lockstep simulator has waited at its
horizon for a command, so that a driver that vanished is reported instead of looking like
one that is thinking.
"""

import math
from typing import List, Optional

STEP_TOLERANCE = 1e-6
"""Fraction of a physics step by which a tick may come early and still count the step due."""


class PublishGrid:
    """
    The physics steps at which samples are published.

    :param physics_rate: Hz
    :param publish_rate: Hz of simulated time, at most ``physics_rate``
    """

    def __init__(self, physics_rate: float, publish_rate: float):
        self.physics_rate = float(physics_rate)
        self.base = 0
        self.index = 0
        self.ratio = self.physics_rate / float(publish_rate)

    def restart(self, step: int, publish_rate: float = None, first_index: int = 0) -> None:
        """Start a new grid at ``step`` (sample ``first_index`` of it is the next due)."""
        if publish_rate is not None:
            self.ratio = self.physics_rate / float(publish_rate)
        self.base = int(step)
        self.index = int(first_index)

    def step_of(self, index: int) -> int:
        """Step of sample ``index`` of the current grid."""
        return self.base + round(index * self.ratio)

    @property
    def next_step(self) -> int:
        """Step of the next sample due."""
        return self.step_of(self.index)

    @property
    def last_step(self) -> int:
        """Step of the last sample published on this grid (the base before the first)."""
        return self.step_of(self.index - 1) if self.index > 0 else self.base

    def first_after(self, step: int) -> int:
        """Step of the first sample of the grid strictly after ``step``."""
        index = max(self.index, math.floor((step - self.base) / self.ratio) + 1)
        while self.step_of(index) <= step:
            index += 1
        while index > self.index and self.step_of(index - 1) > step:
            index -= 1
        return self.step_of(index)

    def due_until(self, target: int, limit: int = 0) -> List[int]:
        """Return the steps of the samples due up to ``target`` (at most ``limit``), unconsumed."""
        steps = []
        while not limit or len(steps) < limit:
            step = self.step_of(self.index + len(steps))
            if step > target:
                break
            steps.append(step)
        return steps

    def consume(self, count: int) -> None:
        """Mark ``count`` samples as published."""
        self.index += int(count)


class Pacer:
    """
    Wall-clock pacing of the physics steps.

    :param physics_rate: Hz
    :param real_time_factor: simulated seconds per wall second (> 0)
    """

    def __init__(self, physics_rate: float, real_time_factor: float):
        self.physics_rate = float(physics_rate)
        self.anchor_step = 0
        self.anchor_wall = 0.0
        self.set_factor(real_time_factor)

    def set_factor(self, real_time_factor: float) -> None:
        """Set the real-time factor (call :meth:`anchor` after)."""
        self.factor = float(real_time_factor)
        self.steps_per_wall_second = self.factor * self.physics_rate

    def anchor(self, step: int, wall: float) -> None:
        """Make ``step`` due at monotonic time ``wall``."""
        self.anchor_step = int(step)
        self.anchor_wall = float(wall)

    def due_step(self, wall: float) -> int:
        """Step due at monotonic time ``wall``."""
        elapsed = (wall - self.anchor_wall) * self.steps_per_wall_second
        return self.anchor_step + math.floor(elapsed + STEP_TOLERANCE)


class CommandWait:
    """
    Lockstep: since when the simulator has waited at its horizon for a command.

    :param limit: wall seconds of waiting after which the wait is a stall (reported)
    """

    def __init__(self, limit: float):
        self.limit = float(limit)
        self.since_wall: Optional[float] = None
        self.since_step: Optional[int] = None
        self.reported = False

    def waiting(self, step: int, wall: float) -> None:
        """Note that the horizon is reached at ``step`` (the first call of a wait counts)."""
        if self.since_wall is None:
            self.since_wall, self.since_step = float(wall), int(step)

    def moved(self) -> None:
        """End the wait: a command moved the horizon (or the simulator paused)."""
        self.since_wall = self.since_step = None
        self.reported = False

    def waited(self, wall: float) -> float:
        """Return the wall seconds the current wait has lasted (0 when not waiting)."""
        return 0.0 if self.since_wall is None else max(0.0, wall - self.since_wall)

    def stalled(self, wall: float) -> bool:
        """Whether the current wait has lasted at least :attr:`limit`."""
        return self.since_wall is not None and self.waited(wall) >= self.limit

    def report_due(self, wall: float) -> bool:
        """Return whether a stall is to be reported now: once per stall (to log it once)."""
        if self.stalled(wall) and not self.reported:
            self.reported = True
            return True
        return False
