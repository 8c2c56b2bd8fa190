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
Input schedules that identify the axes well: PRBS, steps up and down, chirp (no rclpy).

Each axis gets ``offset + amplitude * w(t)`` with w a random binary sequence (``prbs``), a
square wave (``steps``) or a linear cosine sweep (``chirp``).  The offset is 0 on x and y and
the nominal holding voltage m g R / km on the lift z (eq. 44 at rest: km i = m g, i = U/R).

x and y are kept inside a band of their travel on the nominal model: a keeper predicts, with
the exact step map of the axis, where it would come to rest (y_rest = y + (a1 w + a)/a0 in
output units, docs/identification.md) after each PRBS bit or step, and reverses the sign of
the next one when that leaves the band; at the start it drives the axis off its lower stop
into the band.  The lift cannot be kept off its stops open loop (its holding voltage is
uncertain and it moves about 0.5 m/s per volt of error), so it is left to bounce between
them: the identification simulates stop contacts.  :func:`check_schedule` runs the whole
schedule on the nominal model (exact ZOH with end stops) and reports the contacts.
"""

import math
from typing import Dict, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .axis_sim import AxisSimulator
from .discrete import DiscreteModel
from .identifiability import coefficients
from .model import TranselevatorModel
from .params import AXES, TranselevatorParams

SIGNALS = ('prbs', 'steps', 'chirp', 'off')


class ExcitationError(ValueError):
    """An excitation that cannot be built or that drives x or y onto a stop (says which)."""


class AxisExcitation(NamedTuple):
    """How one axis is excited."""

    signal: str
    amplitude: float
    """V around the offset."""
    period: float
    """s: PRBS bit time, or time between two steps."""
    band: Tuple[float, float]
    """Hz: chirp from band[0] to band[1] over the schedule."""


DEFAULT_EXCITATION: Dict[str, AxisExcitation] = {
    'x': AxisExcitation('steps', 24.0, 0.03, (5.0, 40.0)),
    'z': AxisExcitation('prbs', 3.0, 0.02, (0.5, 20.0)),
    'y': AxisExcitation('prbs', 12.0, 0.03, (1.0, 10.0)),
}
"""
Defaults, chosen by the Cramer-Rao bound at 5 mV noise (docs/identification.md,
"Excitation"): x, whose poles (150 and 400 rad/s) show only as millivolt transients, at the
24 V voltage limit in steps every 30 ms; z 3 V around its holding voltage (wider than its
uncertainty) as a 20 ms PRBS; y 12 V as a 30 ms PRBS.
"""

KEEP_BAND: Dict[str, Tuple[float, float]] = {'x': (0.1, 0.3), 'y': (0.15, 0.85)}
"""Fraction of Vomax inside which the keeper holds x and y on the nominal model."""


class Schedule(NamedTuple):
    """Per-step voltages ``u[k]`` applied from ``k * dt`` on."""

    dt: float
    u: np.ndarray
    offsets: Tuple[float, float, float]

    def rows(self) -> np.ndarray:
        """``t,U1,U2,U3`` rows at t = 0 and at every change (what ``simulate --inputs`` reads)."""
        change = np.concatenate(([True], np.any(self.u[1:] != self.u[:-1], axis=1)))
        index = np.flatnonzero(change)
        return np.column_stack((index * self.dt, self.u[index]))


class _Keeper:
    """Predicts x or y on the nominal model and keeps its rest position in a band."""

    def __init__(self, sim: AxisSimulator, band: Tuple[float, float], y0: float):
        self.sim = sim
        self.lo, self.hi = (f * sim.c.vmax for f in band)
        self.state = np.array(sim.rest_state(y0) + (0.0,))
        self._maps: Dict[int, np.ndarray] = {}

    def _map(self, steps: int) -> np.ndarray:
        if steps not in self._maps:
            self._maps[steps] = np.linalg.matrix_power(self.sim.phi, steps)
        return self._maps[steps]

    def rest(self, state) -> float:
        """Where the axis comes to rest if the input drops to 0 (no stop in between)."""
        c = self.sim.c
        return float(state[0] + (c.a1 * state[1] + state[2]) / c.a0)

    def choose(self, value: float, steps: int) -> float:
        """``value`` or ``-value`` for the next ``steps`` steps, whichever stays in band."""
        best = None
        for candidate in (value, -value):
            state = self.state.copy()
            state[3] = candidate
            after = self._map(steps) @ state
            rest = self.rest(after)
            miss = max(self.lo - rest, rest - self.hi, 0.0)
            if best is None or miss < best[0]:
                best = (miss, candidate, after)
            if miss == 0.0:
                break
        self.state = best[2]
        return best[1]


def _binary(excitation: AxisExcitation, steps: int, dt: float, rng, keeper) -> np.ndarray:
    bit = max(int(round(excitation.period / dt)), 1)
    w = np.empty(steps)
    sign = 1.0
    for start in range(0, steps, bit):
        count = min(bit, steps - start)
        if excitation.signal == 'prbs':
            sign = 1.0 if rng.random() < 0.5 else -1.0
        elif start:
            sign = -sign
        if keeper is not None:
            sign = math.copysign(1.0, keeper.choose(sign * excitation.amplitude, count))
        w[start:start + count] = sign
    return w


def _chirp(excitation: AxisExcitation, steps: int, dt: float, keeper) -> np.ndarray:
    w = np.empty(steps)
    lead = 0
    if keeper is not None:   # drive into the band first: the sweep oscillates around there
        while lead < steps and keeper.rest(keeper.state) < 0.5 * (keeper.lo + keeper.hi):
            keeper.choose(excitation.amplitude, 1)
            lead += 1
        w[:lead] = 1.0
    t = np.arange(steps - lead) * dt
    length = max(t[-1], dt) if t.size else dt
    f0, f1 = excitation.band
    w[lead:] = np.cos(2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) * t * t / length))
    return w


def check_excitation(name: str, excitation: AxisExcitation) -> None:
    """
    Check one axis's excitation.

    :raises ExcitationError: an unknown signal or a non-positive/non-finite setting
    """
    if excitation.signal not in SIGNALS:
        raise ExcitationError(f'axis {name}: signal must be one of {", ".join(SIGNALS)}, '
                              f'got {excitation.signal!r}')
    values = (excitation.amplitude, excitation.period) + tuple(excitation.band)
    if not all(math.isfinite(v) and v > 0.0 for v in values):
        raise ExcitationError(f'axis {name}: amplitude, period and chirp band must be '
                              f'positive and finite, got {excitation}')


def design_schedule(duration: float, dt: float = 1e-3, seed: int = 0,
                    excitations: Optional[Dict[str, AxisExcitation]] = None,
                    params: Optional[TranselevatorParams] = None,
                    initial_position: Sequence[float] = (0.0, 0.0, 0.0)) -> Schedule:
    """
    Build a schedule of ``duration`` s on a grid of ``dt`` (see the module docstring).

    :param excitations: per axis name, defaults :data:`DEFAULT_EXCITATION`
    :param params: the nominal model (Table 1 by default)
    """
    params = TranselevatorParams() if params is None else params
    chosen = dict(DEFAULT_EXCITATION)
    chosen.update(excitations or {})
    steps = int(round(duration / dt))
    if steps < 1 or not math.isfinite(duration):
        raise ExcitationError(f'duration {duration!r} s is shorter than one step of {dt!r} s')
    streams = np.random.SeedSequence(seed).spawn(3)
    u = np.zeros((steps, 3))
    offsets = []
    for k, name in enumerate(AXES):
        excitation = chosen[name]
        check_excitation(name, excitation)
        c = coefficients(params, k)
        offsets.append(c.hold)
        if excitation.signal == 'off':
            continue
        keeper = None
        if name in KEEP_BAND:
            y0 = c.vmax * initial_position[k] / params.axes[k].travel
            keeper = _Keeper(AxisSimulator(c, dt), KEEP_BAND[name], y0)
        if excitation.signal == 'chirp':
            w = _chirp(excitation, steps, dt, keeper)
        else:
            w = _binary(excitation, steps, dt, np.random.default_rng(streams[k]), keeper)
        u[:, k] = c.hold + excitation.amplitude * w
    return Schedule(dt, u, tuple(offsets))


class AxisCheck(NamedTuple):
    """What the nominal model does under a schedule, per axis."""

    lowest: float
    highest: float
    """m: extreme positions once the axis is 5 % of its travel away from its start."""
    contacts: int
    """Stop contacts after it first leaves its start."""
    first_contact: Optional[float]
    """s: time of the first of them, or None."""


def check_schedule(schedule: Schedule, params: Optional[TranselevatorParams] = None,
                   initial_position: Sequence[float] = (0.0, 0.0, 0.0)
                   ) -> Dict[str, AxisCheck]:
    """Simulate ``schedule`` on the nominal model (DiscreteModel) and report each axis."""
    model = TranselevatorModel(TranselevatorParams() if params is None else params)
    states = DiscreteModel(model, schedule.dt).simulate(
        model.initial_state(initial_position), schedule.u)
    out = {}
    for k, name in enumerate(AXES):
        q = states[:, 3 * k]
        moved = np.flatnonzero(q != q[0])
        if moved.size == 0:
            out[name] = AxisCheck(float(q[0]), float(q[0]), 0, None)
            continue
        after = q[moved[0]:]
        at_stop = (after <= 0.0) | (after >= model.upper_bounds[k])
        starts = np.flatnonzero(np.diff(at_stop.astype(int)) == 1) + 1
        first = None if starts.size == 0 else float((moved[0] + starts[0]) * schedule.dt)
        away = np.flatnonzero(np.abs(q - q[0]) >= 0.05 * model.upper_bounds[k])
        span = q[away[0]:] if away.size else after
        out[name] = AxisCheck(float(span.min()), float(span.max()), int(starts.size), first)
    return out
