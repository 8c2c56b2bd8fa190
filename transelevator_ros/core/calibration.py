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
Calibrate the model from a recording: check it, fit every axis, return parameters (no rclpy).

:func:`identify` is the entry point: a :class:`~transelevator_ros.core.recording_io.Recording`
(arrays, CSV or bag) and the given parameters (Table 1, a params file, ``--fix`` values) in;
per axis the fitted identifiable combinations with standard errors and correlations, the
physical parameters that realise them, and eq. 52's e_y before and after, out.
"""

import math
from typing import Dict, Iterable, List, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .axis_sim import AxisCoefficients, AxisSimulator
from .identifiability import (choose_solved, coefficients, COMBINATIONS, identifiable,
                              solve_axis)
from .identification import (AxisData, AxisFit, AxisProblem, correlation, fit_axis,
                             log_row, LOG_ROWS, noise_estimate)
from .metrics import ErrorMeasure, make_signal, rmse
from .params import AXES, TranselevatorParams
from .recording_io import Recording, RecordingError

CLIPPED_SAMPLES = 10
"""Noisy readings equal to their maximum this often are clipped at the ADC's full scale."""
NEXT_READINGS = 10
"""Distinct readings below the top whose counts the top's must exceed threefold (a clip)."""
MIN_OFF_STOP_FRACTION = 0.05
"""An axis with fewer of its readings between its stops is saturated."""


class Estimate(NamedTuple):
    """One fitted combination."""

    symbol: str
    name: str
    unit: str
    value: float
    start: float
    standard_error: float
    correlated_with: str
    correlation: float


class AxisResult(NamedTuple):
    """Everything identified on one axis."""

    axis: str
    fit: AxisFit
    estimates: Dict[str, Estimate]
    derived: Dict[str, Tuple[float, float]]
    """name: (value, standard error)."""
    solved: Dict[str, float]
    upper_stop: bool
    problem: AxisProblem


class Calibration(NamedTuple):
    """Result of :func:`identify`."""

    params: TranselevatorParams
    start: TranselevatorParams
    axes: Dict[str, AxisResult]
    e_y_before: ErrorMeasure
    e_y_after: ErrorMeasure
    predicted_before: np.ndarray
    predicted_after: np.ndarray
    recording: Recording


def _runs(mask: np.ndarray) -> List[Tuple[int, int]]:
    """(first, end) of each run of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(int), [0]))))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist()))


def _plateau(y: np.ndarray, obs: np.ndarray, sigma: float, u: np.ndarray, dt: float,
             start: AxisCoefficients) -> Tuple[Optional[int], float, bool]:
    """
    (first step on the upper stop or None, its level, readings clipped there?) of one axis.

    A stop holds the output exactly, so (1) three consecutive readings equal to the maximum,
    under a nonzero net input (not an axis at rest), are a stop; (2) noisy readings (noise
    above 1e-4 Vomax) equal to their maximum at least :data:`CLIPPED_SAMPLES` times, three
    times as often as any of the :data:`NEXT_READINGS` groups of readings below it (within
    1e-9 Vomax), are an ADC's full scale (a periodic noise-free orbit repeats every value
    alike); (3) raw noisy readings (some below 0, so nothing clips them) need a run near the
    maximum, as flat as the noise, while the net input pushes up over 90 % of it, enough to
    move a free axis by 10 noise std.
    (1) and (2) set the level to the maximum and the upper rail on; (3) to the run's mean.
    """
    top = float(np.max(y))
    at_top = y == top
    for first, end in _runs(at_top):
        if end - first >= 3 and np.any(u[obs[first]:obs[end - 1]] != start.hold):
            return int(obs[first]), top, True
    if sigma > 1e-4 * start.vmax and int(np.sum(at_top)) >= CLIPPED_SAMPLES:
        # readings grouped to 1e-9 Vomax (far below an ADC step and the noise), and the
        # next groups below the top: a periodic orbit, which the machine repeats to the last
        # bits, repeats them as often as its top
        counts = np.unique(np.round(y / (1e-9 * start.vmax)), return_counts=True)[1]
        others = counts[-1 - NEXT_READINGS:-1]
        if others.size == 0 or counts[-1] >= 3 * others.max():
            return int(obs[int(np.argmax(at_top))]), top, True
    if np.min(y) >= 0.0:
        return None, top, False
    gain = start.b0 / start.a0
    for first, end in _runs(y >= top - 6.0 * sigma):
        run = y[first:end]
        net = u[obs[first]:obs[end - 1]] - start.hold
        if (run.size >= 3 and np.std(run) <= 1.5 * sigma and np.mean(net > 0.0) >= 0.9
                and gain * float(np.sum(net)) * dt > 10.0 * sigma):
            return int(obs[first]), float(np.mean(run)), False
    return None, top, False


def axis_problem(recording: Recording, k: int, params: TranselevatorParams) -> AxisProblem:
    """
    Check axis ``k`` of a recording and set up its least-squares problem.

    :raises RecordingError: the axis never moved, sits on a stop the whole time, or rises
        above the given Vomax without reaching a stop
    """
    name, channel, source = AXES[k], f'Y{k + 1}', recording.source
    y = recording.y[:, k]
    sigma = noise_estimate(y)
    start = coefficients(params, k)
    spread = float(np.percentile(y, 99) - np.percentile(y, 1))
    if spread <= 8.0 * sigma + 1e-6 * start.vmax:
        raise RecordingError(f'{source}: axis {name} never moved ({channel} spans '
                             f'{spread:.3g} V, noise {sigma:.2g} V); excite it or leave it '
                             'out with --axes')
    plateau, level, clipped = _plateau(y, recording.obs_index, sigma, recording.u[:, k],
                                       recording.dt, start)
    top = level if plateau is not None else math.inf
    margin = 3.0 * sigma + 1e-9
    off = int(np.sum((y > margin) & (y < top - margin)))
    if off < MIN_OFF_STOP_FRACTION * y.shape[0]:
        raise RecordingError(f'{source}: {channel} is saturated at a stop (only {off} of '
                             f'{y.shape[0]} readings between the stops)')
    if plateau is None and float(np.max(y)) > start.vmax + 5.0 * sigma + 1e-9:
        raise RecordingError(f'{source}: {channel} reaches {float(np.max(y)):.4g} V, above '
                             f'Vomax = {start.vmax:.4g} V of the given parameters, without '
                             f'sitting on the upper stop; give --fix {name}.pot_max_voltage')
    free: List[str] = ['gain', 'lag', 'a0']
    if start.hold > 0.0:
        free.append('hold')
    if plateau is not None:
        free.append('vmax')
        start = start._replace(vmax=level)
    y0 = 0.0 if y[0] <= margin else None
    rails = (bool(np.min(y) >= 0.0), clipped)
    data = AxisData(recording.u[:, k], recording.obs_index, y, recording.dt)
    return AxisProblem(data, start, free, y0, rails, plateau)


def combination_rows(free: Sequence[str], fit_y0: bool, symbols: Iterable[str]) -> np.ndarray:
    """Rows mapping a fit vector (coordinates ``free``, then y0) to log combinations."""
    rows = []
    for symbol in symbols:
        if symbol == 'c':          # c = hold b0 / (a1 g), g known
            terms = dict(LOG_ROWS['hold'])
            for name, exponent in LOG_ROWS['b0'].items():
                terms[name] = terms.get(name, 0.0) + exponent
            for name, exponent in LOG_ROWS['a1'].items():
                terms[name] = terms.get(name, 0.0) - exponent
        else:
            terms = LOG_ROWS['vmax' if symbol == 'Vomax' else symbol]
        rows.append(log_row(free, fit_y0, terms))
    return np.array(rows)


def _estimates(fit: AxisFit, symbols, values, starts) -> Dict[str, Estimate]:
    rows = combination_rows(fit.free, fit.fit_y0, symbols)
    cov = rows @ fit.covariance @ rows.T
    corr = correlation(cov)
    out = {}
    for j, symbol in enumerate(symbols):
        others = [i for i in range(len(symbols)) if i != j]
        partner = max(others, key=lambda i: abs(corr[j, i])) if others else j
        combo = COMBINATIONS[symbol]
        out[symbol] = Estimate(symbol, combo.name, combo.unit, values[symbol], starts[symbol],
                               values[symbol] * math.sqrt(max(cov[j, j], 0.0)),
                               symbols[partner], float(corr[j, partner]))
    return out


def _axis_result(k: int, problem: AxisProblem, fit: AxisFit, params: TranselevatorParams,
                 held: Iterable[str]) -> AxisResult:
    gravity = params.gravity
    upper = 'vmax' in fit.free
    symbols = identifiable(k, gravity, upper)
    c = fit.coefficients
    values = {'a1': c.a1, 'a0': c.a0, 'b0': c.b0, 'Vomax': c.vmax}
    start_values = {'a1': problem.start.a1, 'a0': problem.start.a0, 'b0': problem.start.b0,
                    'Vomax': coefficients(params, k).vmax}
    if 'c' in symbols:
        values['c'] = c.hold * c.b0 / (c.a1 * gravity)
        start_values['c'] = params.axes[k].pot_max_voltage / params.axes[k].travel
    estimates = _estimates(fit, symbols, values, start_values)
    derived = {}
    for name, terms, value in (('velocity_gain', LOG_ROWS['gain'], c.b0 / c.a0),
                               ('holding_voltage', LOG_ROWS['hold'], c.hold)):
        if all(t in fit.free for t in terms):
            row = log_row(fit.free, fit.fit_y0, terms)
            derived[name] = (value, value * math.sqrt(max(float(row @ fit.covariance @ row),
                                                          0.0)))
    solved_fields = choose_solved(symbols, held)
    solved = solve_axis(params, k, {s: values[s] for s in symbols}, solved_fields)
    return AxisResult(AXES[k], fit, estimates, derived, solved, upper, problem)


def simulate_outputs(recording: Recording, params: TranselevatorParams,
                     initial: Mapping[int, float]) -> np.ndarray:
    """Noise-free Y1..Y3 of ``params`` at the recording's samples, from rest at ``initial``."""
    out = np.empty_like(recording.y)
    for k in range(3):
        trajectory = AxisSimulator(coefficients(params, k), recording.dt).simulate(
            recording.u[:, k], y0=initial.get(k, 0.0))
        out[:, k] = trajectory[recording.obs_index]
    return out


def e_y(recording: Recording, predicted: np.ndarray) -> ErrorMeasure:
    """Eq. 52 over Y1..Y3: recording (real) against ``predicted`` (model)."""
    stamps = np.round(recording.times * 1e9).astype(np.int64)
    real = [make_signal(f'Y{k + 1}', stamps, recording.y[:, k]) for k in range(3)]
    model = [make_signal(f'model Y{k + 1}', stamps, predicted[:, k]) for k in range(3)]
    return rmse(real, model)


def identify(recording: Recording, params: Optional[TranselevatorParams] = None,
             held: Iterable[str] = (), axes: Iterable[str] = AXES) -> Calibration:
    """
    Identify the axes ``axes`` of ``recording``; every other parameter stays at ``params``.

    :param params: the given parameters (Table 1 by default), with any ``--fix`` applied
    :param held: flat names the user fixed: they never absorb a fitted combination
    :raises RecordingError: a recording that cannot be identified from (one line)
    :raises SolveError: combinations that the free physical parameters cannot realise
    """
    params = TranselevatorParams() if params is None else params
    held = set(held)
    results: Dict[str, AxisResult] = {}
    initial: Dict[int, float] = {}
    flat: Dict[str, float] = {}
    for name in axes:
        k = AXES.index(name)
        problem = axis_problem(recording, k, params)
        fit = fit_axis(problem, noise_estimate(recording.y[:, k]))
        axis_held = {f.split('.', 1)[1] for f in held if f.startswith(name + '.')}
        results[name] = _axis_result(k, problem, fit, params, axis_held)
        initial[k] = fit.y0
        flat.update(results[name].solved)
    for k in range(3):
        if k not in initial:
            initial[k] = max(float(recording.y[0, k]), 0.0)
    identified = params.with_flat(flat)
    before = simulate_outputs(recording, params, initial)
    after = simulate_outputs(recording, identified, initial)
    return Calibration(identified, params, results, e_y(recording, before),
                       e_y(recording, after), before, after, recording)
