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

r"""
Vectorised runs of one axis under any per-step input: block recursions between stop events.

Pure numpy.  Between events an axis in one mode follows the exact recursion
``x[k+1] = Phi x[k] + gamma u[k] + f`` (3 states, scalar input; ``Phi, gamma, f`` the rows
of the mode's 5x5 step map).  :class:`BlockRecursion` computes ``N`` steps of it with a few
matrix products instead of ``N`` Python steps: the steps are cut into blocks of ``n0``; the
response of every block to its own inputs from rest is one product with a lower-triangular
Toeplitz matrix of ``Phi^j gamma``; the states at the block starts obey the same kind of
recursion with ``Phi^n0`` and are solved the same way one level up, and so on.  The
arithmetic is that of the step-by-step recursion regrouped (sums of at most ``n0`` or 16
products per level), so the results agree with it to rounding.

:class:`AxisRunner` runs one axis over a run of inputs in windows: each window is computed in
the axis's current mode, its first sample where the mode would change (a position on or past
a bound moving outward, or a held axis whose net force turned inward) is redone exactly by
:class:`~transelevator_ros.core.stop_events.AxisStops`, and the next window starts there.
Windows double while no event occurs; after one, the next window is twice the distance to
it (rounded up to whole blocks), so little is computed in vain.
"""

from typing import Callable, Dict, List

import numpy as np

from .model import FREE, HELD_LOWER
from .stop_events import AxisStops

FIRST_BLOCK = 32
"""Steps per block at the first level."""

NEXT_BLOCK = 16
"""Blocks of the level below per block at every further level."""


def _powers(matrix: np.ndarray, count: int) -> np.ndarray:
    """Return ``matrix^j`` for j = 0..count as an array (count + 1, 3, 3)."""
    out = np.empty((count + 1,) + matrix.shape)
    out[0] = np.eye(matrix.shape[0])
    for j in range(1, count + 1):
        out[j] = matrix @ out[j - 1]
    return out


def _toeplitz(blocks: np.ndarray) -> np.ndarray:
    """
    Lower block-Toeplitz matrix acting on row vectors: block (l, j) = blocks[j - l], j >= l.

    :param blocks: (n, p, 3): the contribution of an input p-vector at position l to the
        state after position j, for j - l = 0..n-1 (as row-vector factors)
    """
    n, width, _ = blocks.shape
    out = np.zeros((n, width, n, 3))
    for lag in range(n):
        rows = np.arange(n - lag)
        out[rows, :, rows + lag, :] = blocks[lag]
    return out.reshape(n * width, n * 3)


class BlockRecursion:
    """
    States of ``x[k+1] = Phi x[k] + gamma u[k] + f`` over many steps by blocks of products.

    :param step_map: the 5x5 (or 3x5) step map on ``[x, u, 1]``: ``Phi = M[:3, :3]``,
        ``gamma = M[:3, 3]``, ``f = M[:3, 4]``
    """

    def __init__(self, step_map: np.ndarray):
        phi = np.array(step_map[:3, :3], dtype=float)
        gamma = np.array(step_map[:3, 3], dtype=float)
        offset = np.array(step_map[:3, 4], dtype=float)
        powers = _powers(phi, FIRST_BLOCK)
        # level 0: scalar inputs; row l of the Toeplitz matrix holds Phi^(j-l) gamma
        self._forced = [_toeplitz((powers[:FIRST_BLOCK] @ gamma)[:, None, :])]
        self._constant = np.cumsum(powers[:FIRST_BLOCK] @ offset, axis=0).reshape(-1)
        self._free = [np.concatenate(list(powers[1:].transpose(0, 2, 1)), axis=1)]
        self._sizes = [FIRST_BLOCK]
        self._carry = powers[FIRST_BLOCK]

    def _level(self, level: int) -> None:
        """Build the tables of ``level`` (blocks of blocks) if not yet built."""
        while len(self._forced) <= level:
            powers = _powers(self._carry, NEXT_BLOCK)
            transposed = powers.transpose(0, 2, 1)
            self._forced.append(_toeplitz(transposed[:NEXT_BLOCK]))
            self._free.append(np.concatenate(list(transposed[1:]), axis=1))
            self._sizes.append(NEXT_BLOCK)
            self._carry = powers[NEXT_BLOCK]

    def _run(self, level: int, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        size = self._sizes[level]
        steps = inputs.shape[0]
        blocks = -(-steps // size)
        if blocks * size != steps:
            padded = np.zeros((blocks * size,) + inputs.shape[1:])
            padded[:steps] = inputs
            inputs = padded
        states = inputs.reshape(blocks, -1) @ self._forced[level]
        if level == 0:
            states += self._constant
        if blocks == 1:
            states += x0 @ self._free[level]
        else:
            self._level(level + 1)
            starts = np.empty((blocks, 3))
            starts[0] = x0
            starts[1:] = self._run(level + 1, x0, states[:-1, -3:])
            states += starts @ self._free[level]
        return states.reshape(blocks * size, 3)[:steps]

    def states(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Return the states after each of the ``len(inputs)`` steps from ``x0``: (N, 3)."""
        return self._run(0, np.asarray(x0, dtype=float), np.asarray(inputs, dtype=float))


class AxisRunner:
    """
    One axis over a run of per-step inputs: block recursions between exactly located events.

    :param stops: the axis's stops and event solver
    :param step_map: ``mode -> `` exact 5x5 step map over dt
    :param window: longest window computed at once (steps)
    """

    def __init__(self, stops: AxisStops, step_map: Callable[[int], np.ndarray], window: int):
        self.stops = stops
        self.step_map = step_map
        self.window = max(int(window), 1)
        self._recursions: Dict[int, BlockRecursion] = {}
        self.event_steps = 0
        """Number of steps this axis took through the event solver (for benchmarks)."""

    def recursion(self, mode: int) -> BlockRecursion:
        """Block recursion of ``mode`` (built on first use)."""
        if mode not in self._recursions:
            self._recursions[mode] = BlockRecursion(self.step_map(mode))
        return self._recursions[mode]

    def first_event(self, states: np.ndarray, mode: int) -> int:
        """Index of the first sample of ``states`` (n, 3) where ``mode`` no longer holds."""
        stops = self.stops
        if mode == FREE:
            q = states[:, 0]
            if q.min() > stops.lower and q.max() < stops.upper:
                return states.shape[0]
            v = states[:, 1]
            bad = (q < stops.lower) | (q > stops.upper) | (
                (q == stops.lower) & (v < 0.0)) | ((q == stops.upper) & (v > 0.0))
        else:
            i = states[:, 2]
            bad = i > stops.balance if mode == HELD_LOWER else i < stops.balance
        if not bad.any():
            return states.shape[0]
        return int(bad.argmax())

    def run(self, x0: np.ndarray, inputs: np.ndarray, out: np.ndarray) -> np.ndarray:
        """
        Write the states after each step into ``out`` (N, 3); return the last state.

        :param x0: (q, v, i) at the start, inside the travel
        :param inputs: (N,) voltages, ``inputs[k]`` held over step k
        """
        steps = inputs.shape[0]
        stops = self.stops
        q, v, i = float(x0[0]), float(x0[1]), float(x0[2])
        done = 0
        window = self.window
        while done < steps:
            mode, q, v = stops.mode(q, v, i)
            count = min(window, steps - done)
            states = self.recursion(mode).states(np.array((q, v, i)),
                                                 inputs[done:done + count])
            first = self.first_event(states, mode)
            out[done:done + first] = states[:first]
            if first == count:
                q, v, i = states[-1].tolist()
                done += count
                window = min(2 * window, self.window)
                continue
            if first > 0:
                q, v, i = states[first - 1].tolist()
            q, v, i = stops.step(q, v, i, float(inputs[done + first]), stops.dt)
            self.event_steps += 1
            out[done + first] = (q, v, i)
            done += first + 1
            # the next event is likely about as far: a window of twice that, at least 32
            window = min(self.window, max(FIRST_BLOCK, 2 * FIRST_BLOCK * (first // FIRST_BLOCK
                                                                          + 1)))
        return np.array((q, v, i))


def run_axes(runners: List[AxisRunner], x0: np.ndarray, inputs: np.ndarray,
             out: np.ndarray) -> None:
    """Run every axis of ``x0`` (9,) under ``inputs`` (N, 3) into ``out`` (N, 9)."""
    for k, runner in enumerate(runners):
        runner.run(x0[3 * k:3 * k + 3], np.ascontiguousarray(inputs[:, k]),
                   out[:, 3 * k:3 * k + 3])
