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
Runs of one axis under any per-step input: the compiled machine, or numpy blocks between events.

Where numba is installed (a declared dependency), an axis runs step by step through
:func:`~transelevator_ros.core.stop_events.run_axis` compiled (loaded by
:mod:`.kernel_loader`, compiled by :mod:`.axis_kernel`), events included, whatever the
run's length.  Without it, the numpy
path below, calling the same functions of :mod:`.stop_events` interpreted at every event:

Between events an axis in one mode follows the exact recursion
``x[k+1] = Phi x[k] + gamma u[k] + f`` (3 states, scalar input; ``Phi, gamma, f`` the rows
of the mode's 5x5 step map).  :class:`BlockRecursion` computes ``N`` steps of it with a few
matrix products instead of ``N`` Python steps: the steps are cut into blocks of ``n0``; the
response of every block to its own inputs from rest is one product with a lower-triangular
Toeplitz matrix of ``Phi^j gamma``; the states at the block starts obey the same kind of
recursion with ``Phi^n0`` and are solved the same way one level up, and so on.  The
arithmetic is that of the step-by-step recursion regrouped (sums of at most ``n0`` or 16
products per level), so the results agree with it to rounding.

:class:`ModeRuns` restarts a mode from any state at any step with one product: the
recursion is linear, so from ``x_s`` at step ``s``
``x[s + j] = y[s + j] + Phi^j (x_s - y[s])``, with ``y`` a reference run of the mode (from
the state at a step ``start <= s``, continued as if no event came), computed by one block
recursion per :data:`SPAN` steps at most and shared by every stretch of the mode inside it,
and ``Phi^j`` from a table built once.

:class:`AxisRunner` runs one axis over a run of inputs.  Where events are sparse, in
windows: each computed in the axis's current mode; its first sample where the mode would
change (a position on or past a bound moving outward, or a held axis whose net force turned
inward) is redone exactly by :func:`~transelevator_ros.core.stop_events.event_step`, and the
next window starts there; windows double while no event occurs.  Where events are dense (an
axis chattering on a stop), step by step by the interpreted
:func:`~transelevator_ros.core.stop_events.run_axis`, until :data:`SCALAR_RUN` steps pass
without an event.
"""

from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from .axis_parameters import AxisStops
from .kernel_loader import compiled_kernel
from .model import FREE, HELD_LOWER
from .stop_events import run_axis

FIRST_BLOCK = 32
"""Steps per block at the first level."""

NEXT_BLOCK = 16
"""Blocks of the level below per block at every further level."""

SPAN = 4096
"""Longest reference run of a mode computed at once (steps; 4 s at 1 kHz)."""

MIN_WINDOW = 256
"""Shortest window (a product over 256 steps costs about what one over 32 does)."""

DENSE_GAP = 16
"""An event this few steps into a window starts a step-by-step burst."""

SCALAR_RUN = 16
"""Steps without an event after which a step-by-step burst hands over to windows (half as many
before the burst's first event)."""

BURST = 128
"""Longest step-by-step burst (steps written at once; a dense run takes several)."""


def _powers(matrix: np.ndarray, count: int) -> np.ndarray:
    """Return ``matrix^j`` for j = 0..count as an array (count + 1, 3, 3)."""
    out = np.empty((count + 1,) + matrix.shape)
    out[0] = np.eye(matrix.shape[0])
    for j in range(1, count + 1):
        out[j] = matrix @ out[j - 1]
    return out


def _power_table(phi: np.ndarray, count: int) -> np.ndarray:
    """
    Return ``T`` (3, 3 count) with ``(d @ T[:, :3 n]).reshape(n, 3)[j - 1] = Phi^j d``.

    The powers come by doubling: ``Phi^(m + j) = Phi^j Phi^m``.
    """
    powers = np.empty((count + 1, 3, 3))
    powers[0] = np.eye(3)
    powers[1] = phi
    filled = 1
    while filled < count:
        extra = min(filled, count - filled)
        powers[filled + 1:filled + 1 + extra] = powers[1:extra + 1] @ powers[filled]
        filled += extra
    return np.ascontiguousarray(powers[1:].transpose(2, 0, 1)).reshape(3, 3 * count)


def _toeplitz(blocks: np.ndarray) -> np.ndarray:
    """
    Lower block-Toeplitz matrix acting on row vectors: block (l, j) = blocks[j - l], j >= l.

    :param blocks: (n, p, 3): the contribution of an input p-vector at position l to the
        state after position j, for j - l = 0..n-1 (as row-vector factors)
    """
    n, width, size = blocks.shape
    out = np.zeros((n, width, n, size))
    for lag in range(n):
        rows = np.arange(n - lag)
        out[rows, :, rows + lag, :] = blocks[lag]
    return out.reshape(n * width, n * size)


class BlockRecursion:
    """
    States of ``x[k+1] = Phi x[k] + gamma u[k] + f`` over many steps by blocks of products.

    :param step_map: the 5x5 (or 3x5) step map on ``[x, u, 1]``: ``Phi = M[:3, :3]``,
        ``gamma = M[:3, 3]``, ``f = M[:3, 4]``
    :param states: the states recursed (their rows of ``Phi`` may not involve the others):
        all three, or ``(2,)`` for the current alone of a held mode
    """

    def __init__(self, step_map: np.ndarray, states: Tuple[int, ...] = (0, 1, 2)):
        rows = list(states)
        self._size = len(rows)
        phi = np.array(np.asarray(step_map)[np.ix_(rows, rows)], dtype=float)
        gamma = np.array(np.asarray(step_map)[rows, 3], dtype=float)
        offset = np.array(np.asarray(step_map)[rows, 4], dtype=float)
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
        steps, dim = inputs.shape[0], self._size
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
            starts = np.empty((blocks, dim))
            starts[0] = x0
            starts[1:] = self._run(level + 1, x0, states[:-1, -dim:])
            states += starts @ self._free[level]
        return states.reshape(blocks * size, dim)[:steps]

    def states(self, x0: np.ndarray, inputs: np.ndarray) -> np.ndarray:
        """Return the states after each of the ``len(inputs)`` steps from ``x0``: (N, size)."""
        return self._run(0, np.asarray(x0, dtype=float), np.asarray(inputs, dtype=float))


class ModeRuns:
    """
    States of one axis in one mode from any state at any step of a run: one product each.

    Keeps a reference run of the mode (from the state at some step, continued as if no
    event came, :data:`SPAN` steps at most); a stretch from another state at a later step
    is the reference plus the free response ``Phi^j (x_s - y[s])``.

    :param step_map: the mode's 5x5 (or 3x5) step map on ``[x, u, 1]``
    :param span: longest reference run (the positions it reaches past a stop grow with it,
        and their rounding in the sum)
    """

    def __init__(self, step_map: np.ndarray, span: int):
        rows = np.asarray(step_map, dtype=float)[:3]
        self.held = bool(np.array_equal(rows[:2], np.eye(5)[:2]) and rows[2, 0] == 0.0
                         and rows[2, 1] == 0.0)
        """Whether q and v stay and the current alone moves (a held mode's map)."""
        self.recursion = BlockRecursion(step_map, (2,) if self.held else (0, 1, 2))
        self.span = max(int(span), 1)
        self._powers = _power_table(np.array(step_map[:3, :3], dtype=float), self.span)
        self.reset()

    def reset(self) -> None:
        """Forget the reference run (before a new run of inputs)."""
        self._start = 0
        self._reference = np.zeros((1, 3))

    def states(self, inputs: np.ndarray, step: int, x, count: int, out: np.ndarray) -> int:
        """
        Write the states after steps ``step .. step + n - 1`` from ``x`` into ``out[:n]``.

        :param inputs: the run's (N,) inputs (the same array since the last :meth:`reset`)
        :param x: (q, v, i) before ``step``
        :returns: n: ``count``, or fewer where the reference run ends
        """
        offset = step - self._start
        if not 0 <= offset < self._reference.shape[0] - 1:
            steps = min(self.span, inputs.shape[0] - step)
            reference = np.empty((steps + 1, 3))
            reference[0] = x
            if self.held:   # q and v stay: the current alone, a scalar recursion
                reference[1:, :2] = reference[0, :2]
                reference[1:, 2] = self.recursion.states(
                    reference[0, 2:], inputs[step:step + steps])[:, 0]
            else:
                reference[1:] = self.recursion.states(reference[0], inputs[step:step + steps])
            self._start, self._reference, offset = step, reference, 0
        count = min(count, self._reference.shape[0] - 1 - offset)
        y0, y1, y2 = self._reference[offset].tolist()
        d = (x[0] - y0, x[1] - y1, x[2] - y2)
        if d == (0.0, 0.0, 0.0):   # on the reference run
            out[:count] = self._reference[offset + 1:offset + 1 + count]
        else:
            np.add(self._reference[offset + 1:offset + 1 + count],
                   np.dot(d, self._powers[:, :3 * count]).reshape(count, 3), out=out[:count])
        return count


class AxisRunner:
    """
    One axis over a run of per-step inputs: exact runs between exactly located events.

    :param stops: the axis's parameters and interpreted event step
    :param step_map: ``mode -> `` exact 5x5 step map over dt
    :param window: longest window computed at once (steps)
    """

    def __init__(self, stops: AxisStops, step_map: Callable[[int], np.ndarray], window: int):
        self.stops = stops
        self.step_map = step_map
        self.window = max(int(window), 1)
        self._runs: Dict[int, ModeRuns] = {}
        self.event_steps = 0
        """Number of steps this axis took through the event solver (for benchmarks)."""

    def mode_runs(self, mode: int) -> ModeRuns:
        """Return the runs of ``mode`` (built on first use; equal stops share theirs)."""
        if mode not in self._runs:
            step_map = self.step_map(mode)
            other = self._runs.get(-mode) if mode != FREE else None   # the other stop
            if other is None or not np.array_equal(self.step_map(-mode), step_map):
                other = ModeRuns(step_map, min(self.window, SPAN))
            self._runs[mode] = other
        return self._runs[mode]

    def first_event(self, states: np.ndarray, mode: int) -> int:
        """Return the first sample of ``states`` (n, 3) where ``mode`` no longer holds."""
        stops = self.stops
        count = states.shape[0]
        if mode != FREE:
            i = states[:, 2]
            bad = i > stops.balance if mode == HELD_LOWER else i < stops.balance
            first = int(bad.argmax())
            return first if bad[first] else count
        lower, upper = stops.lower, stops.upper
        start = 0
        while start < count:
            q = states[start:, 0]
            reached = (q <= lower) | (q >= upper)
            first = start + int(reached.argmax())
            if not reached[first - start]:
                break
            # an event unless on a bound and not moving outward
            q, v = states[first, :2].tolist()
            if not ((q == lower and v >= 0.0) or (q == upper and v <= 0.0)):
                return first
            start = first + 1
        return count

    def run(self, x0, inputs: np.ndarray, out: np.ndarray) -> np.ndarray:
        """
        Write the states after each step into ``out`` (N, 3); return the last state.

        The numpy path (no numba needed).

        :param x0: (q, v, i) at the start, inside the travel
        :param inputs: (N,) voltages, ``inputs[k]`` held over step k
        """
        for runs in self._runs.values():
            runs.reset()
        steps = inputs.shape[0]
        q, v, i = (float(c) for c in x0)
        done = 0
        window = min(MIN_WINDOW, self.window)
        dense = steps <= SCALAR_RUN
        while done < steps:
            if dense:
                done, (q, v, i), dense = self._burst(q, v, i, inputs, done, out)
                window = min(MIN_WINDOW, self.window)
            else:
                done, (q, v, i), window, dense = self._window(q, v, i, inputs, done, window,
                                                              out)
        return np.array((q, v, i))

    def run_compiled(self, x0, inputs: np.ndarray, out: np.ndarray,
                     carry: float = 0.0) -> Tuple[np.ndarray, float]:
        """
        :meth:`run` by the compiled kernel (loaded by :func:`compiled_kernel`).

        :param carry: what the position's compensated sum lost so far (0.0 on a new run)
        :returns: the last state, and the carry to continue the run with
        """
        q, v, i = (float(c) for c in x0)
        steps = inputs.shape[0]
        _, q, v, i, carry, events, _ = compiled_kernel()(
            self.stops.parameters, q, v, i, float(carry), inputs, out, 0, steps, 0)
        self.event_steps += events
        return np.array((q, v, i)), carry

    def _window(self, q: float, v: float, i: float, inputs: np.ndarray, done: int,
                window: int, out: np.ndarray):
        """Run one window from ``done``; return (steps done, state, next window, dense)."""
        stops = self.stops
        mode, q, v = stops.mode(q, v, i)
        count = self.mode_runs(mode).states(inputs, done, (q, v, i),
                                            min(window, inputs.shape[0] - done), out[done:])
        first = self.first_event(out[done:done + count], mode)
        if first == count:
            return (done + count, out[done + count - 1].tolist(), min(2 * window, self.window),
                    False)
        if first:
            q, v, i = out[done + first - 1].tolist()
        q, v, i = stops.step(q, v, i, float(inputs[done + first]), stops.dt)
        self.event_steps += 1
        out[done + first] = (q, v, i)
        # the next event is likely about as far: a window of twice that
        window = min(self.window, max(MIN_WINDOW, 2 * first))
        return done + first + 1, (q, v, i), window, first < DENSE_GAP

    def _burst(self, q: float, v: float, i: float, inputs: np.ndarray, done: int,
               out: np.ndarray):
        """
        Step one by one from step ``done`` by the interpreted ``run_axis``, events included.

        Ends after :data:`SCALAR_RUN` steps without an event (half as many before the
        first), or :data:`BURST` steps; returns (steps done, state, events still dense).
        """
        part = inputs[done:done + BURST].tolist()
        count, q, v, i, _, events, calm = run_axis(
            self.stops.scalars, q, v, i, 0.0, part, out[done:done + len(part)], 0, len(part),
            SCALAR_RUN)
        self.event_steps += events
        return done + count, (q, v, i), not calm


def run_axes(runners: List[AxisRunner], x0: np.ndarray, inputs: np.ndarray,
             out: np.ndarray, compiled: bool, carries=None) -> Optional[Tuple[float, ...]]:
    """
    Run every axis of ``x0`` (9,) under ``inputs`` (N, 3) into ``out`` (N, 9).

    :param compiled: True: the compiled kernel (loaded: the caller checked); False: the
        numpy path
    :param carries: the compiled path's per-axis carries to continue with (None: zeros)
    :returns: the compiled path's carries after the run (None on the numpy path)
    """
    steps = inputs.shape[0]
    states = np.empty((steps, 3))   # contiguous: products write whole blocks
    after = []
    kernel = compiled_kernel() if compiled else None
    for k, runner in enumerate(runners):
        u = np.ascontiguousarray(inputs[:, k])
        if compiled:   # run_compiled, inline: a short advance is mostly this overhead
            q, v, i = x0[3 * k:3 * k + 3].tolist()
            _, q, v, i, carry, events, _ = kernel(
                runner.stops.parameters, q, v, i, 0.0 if carries is None else carries[k], u,
                states, 0, steps, 0)
            runner.event_steps += events
            after.append(carry)
        else:
            runner.run(x0[3 * k:3 * k + 3], u, states)
        out[:, 3 * k:3 * k + 3] = states
    return tuple(after) if compiled else None
