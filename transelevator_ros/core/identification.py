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
Output-error least squares of one axis on the exact ZOH simulation with end stops (no rclpy).

One axis at a time (the axes do not interact, eqs. 40-48): the parameters are the logs of
its identifiable coefficients (:mod:`~transelevator_ros.core.identifiability`) and, unless
the axis starts on its lower stop, its initial output; the residual of each sample is the
reading minus the mean of the clipped noisy reading the model predicts there
(:mod:`~transelevator_ros.core.censored`).  ``scipy.optimize.least_squares`` ('trf',
finite-difference Jacobian) fits growing windows of the record (0.5 s, then x4 up to all of
it) so that a start far from the truth cannot lose the trajectory; each window's residuals
give the noise level used in the next.  docs/identification.md explains the choices.
"""

import math
from typing import Dict, List, Mapping, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from scipy.optimize import least_squares

from .axis_sim import AxisCoefficients, AxisSimulator
from .censored import censored_information, clipped_mean, clipped_variance

FIRST_WINDOW = 0.5
"""s: the first window fitted; each next one is WINDOW_GROWTH times longer."""
WINDOW_GROWTH = 4
BOUND_FACTOR = 100.0
"""Each coefficient is searched within [start / BOUND_FACTOR, start * BOUND_FACTOR]."""
FIRST_STARTS = 3
"""Least-squares runs to convergence in the first window, from the best of :func:`_starts`
(on the lift, whose stop contacts make that window's cost rugged, best after
:data:`FIRST_BUDGET` evaluations from each)."""
FIRST_BUDGET = 4
A0_FROM = 2.0
"""s: a0 is fitted in windows at least this long (and in the last one)."""
A0_GRID_STEP = math.log(1.5)
"""Spacing of the grid on log a0 searched when a0 is first fitted (:func:`_scan_a0`)."""
FIT_SYMBOLS = ('gain', 'lag', 'a0', 'hold', 'vmax')
"""
The fit's coordinates, all logs: the velocity gain b0/a0 (V/s per V), the lag a1/a0 (s), a0,
the holding voltage and Vomax.  The gain and the lag are what an axis's output shows first
and best; a0 is then nearly uncorrelated with them (on x its error is ~15 % where the gain's
is 0.01 %), so the trust region is not stretched along a valley of a1, a0, b0.
"""

LOG_ROWS = {'a1': {'lag': 1.0, 'a0': 1.0}, 'a0': {'a0': 1.0}, 'b0': {'gain': 1.0, 'a0': 1.0},
            'hold': {'hold': 1.0}, 'vmax': {'vmax': 1.0}, 'gain': {'gain': 1.0}}
"""log(coefficient) as a combination of the fit coordinates."""


def _log_values(c: AxisCoefficients) -> Dict[str, float]:
    return {'gain': math.log(c.b0 / c.a0), 'lag': math.log(c.a1 / c.a0),
            'a0': math.log(c.a0), 'hold': math.log(c.hold) if c.hold > 0.0 else -math.inf,
            'vmax': math.log(c.vmax)}


class AxisData(NamedTuple):
    """One axis of a recording: inputs per step, output samples at step indices."""

    u: np.ndarray
    obs: np.ndarray
    y: np.ndarray
    dt: float


class AxisFit(NamedTuple):
    """Result of :func:`fit_axis`."""

    coefficients: AxisCoefficients
    y0: float
    free: Tuple[str, ...]
    """The fitted coordinates (:data:`FIT_SYMBOLS`)."""
    fit_y0: bool
    covariance: np.ndarray
    """Of the coordinates ``free``, then y0 if fitted."""
    sigma: float
    """Noise std estimated from the residuals (V)."""
    predicted: np.ndarray
    """Noise-free model output at the samples (V)."""
    evaluations: int
    cost: float


def noise_estimate(y: np.ndarray) -> float:
    """Robust noise std (V) from second differences (median absolute deviation)."""
    second = np.diff(np.asarray(y, dtype=float), 2)
    if second.size == 0:
        return 0.0
    return float(np.median(np.abs(second - np.median(second))) / 0.6745 / math.sqrt(6.0))


class AxisProblem:
    """
    The least-squares problem of one axis.

    :param data: the axis's samples
    :param start: start coefficients (the held ones stay at these values)
    :param free: coordinates fitted, a subset of :data:`FIT_SYMBOLS` (in that order)
    :param y0: initial output held at this value, or None to fit it
    :param rails: (lower, upper): readings clipped at 0 / at Vomax
    :param plateau: first step at which the data sit on the upper stop (vmax is fitted only in
        windows that contain it), or None
    """

    def __init__(self, data: AxisData, start: AxisCoefficients, free: Sequence[str],
                 y0: Optional[float], rails: Tuple[bool, bool], plateau: Optional[int] = None):
        self.data = data
        self.start = start
        self.free = tuple(s for s in FIT_SYMBOLS if s in free)
        self.fit_y0 = y0 is None
        self.y0 = 0.0 if y0 is None else float(y0)
        self.rails = rails
        self.plateau = plateau
        self.evaluations = 0

    # --- parameter vector ----------------------------------------------------------------
    def x0(self) -> np.ndarray:
        """Start vector: logs of the free coefficients, then y0 if fitted."""
        start = _log_values(self.start)
        logs = [start[s] for s in self.free]
        if self.fit_y0:
            logs.append(min(max(float(self.data.y[0]), 0.0), self.start.vmax))
        return np.array(logs)

    def bounds(self) -> Tuple[np.ndarray, np.ndarray]:
        """Search box of the parameter vector."""
        x0 = self.x0()
        span = math.log(BOUND_FACTOR)
        lower, upper = x0 - span, x0 + span
        if self.fit_y0:
            lower[-1], upper[-1] = 0.0, np.inf
        return lower, upper

    def unpack(self, x) -> Tuple[AxisCoefficients, float]:
        """Coefficients and initial output of a parameter vector."""
        logs = _log_values(self.start)
        logs.update(zip(self.free, x))
        a0 = math.exp(logs['a0'])
        coefficients = AxisCoefficients(math.exp(logs['lag']) * a0, a0,
                                        math.exp(logs['gain']) * a0, self.start.hold,
                                        math.exp(logs['vmax']))
        if 'hold' in self.free:
            coefficients = coefficients._replace(hold=math.exp(logs['hold']))
        y0 = float(x[-1]) if self.fit_y0 else self.y0
        return coefficients, min(max(y0, 0.0), coefficients.vmax)

    # --- model ---------------------------------------------------------------------------
    def predict(self, x, steps: Optional[int] = None) -> np.ndarray:
        """Noise-free output at the samples up to step ``steps`` (default all)."""
        steps = self.data.u.shape[0] if steps is None else steps
        coefficients, y0 = self.unpack(x)
        self.evaluations += 1
        trajectory = AxisSimulator(coefficients, self.data.dt).simulate(
            self.data.u[:steps], y0=y0)
        return trajectory[self.data.obs[self.data.obs <= steps]]

    def rail_values(self, x) -> Tuple[float, float]:
        """(lo, hi) of the reading: 0 / Vomax where the rail is active, else -inf / inf."""
        coefficients, _ = self.unpack(x)
        return (0.0 if self.rails[0] else -math.inf,
                coefficients.vmax if self.rails[1] else math.inf)

    def mean_reading(self, x, sigma: float, steps: Optional[int] = None) -> np.ndarray:
        """Predicted mean reading at the samples (the clipped noisy output's mean)."""
        lo, hi = self.rail_values(x)
        return clipped_mean(self.predict(x, steps), sigma, lo, hi)

    def interior(self, x, predicted: np.ndarray, sigma: float) -> np.ndarray:
        """Mark the samples whose noise-free output is more than 3 sigma from an active rail."""
        lo, hi = self.rail_values(x)
        margin = 3.0 * sigma
        return (predicted > lo + margin) & (predicted < hi - margin)

    def active(self, steps: int) -> np.ndarray:
        """
        Which entries of the parameter vector a window of ``steps`` steps fits.

        vmax only once the window reaches the upper stop.  Off the lift, a0 (with the gain
        and the lag held it moves only the fast pole, the weakest direction: ~15 % on x)
        only from :data:`A0_FROM` on, so that the first window cannot send it astray; on the
        lift, whose fast pole sets how fast the held current releases it from a stop, from
        the start.
        """
        mask = np.ones(len(self.free) + int(self.fit_y0), dtype=bool)
        if 'vmax' in self.free and (self.plateau is None or self.plateau + 3 > steps):
            mask[self.free.index('vmax')] = False
        lift = 'hold' in self.free
        if not lift and steps * self.data.dt < A0_FROM and steps < self.data.u.shape[0]:
            mask[self.free.index('a0')] = False
        return mask


def windows(steps: int, dt: float) -> Tuple[int, ...]:
    """Step counts of the growing windows, the last one being all ``steps``."""
    out = []
    n = max(int(round(FIRST_WINDOW / dt)), 1)
    while n < steps:
        out.append(n)
        n *= WINDOW_GROWTH
    out.append(steps)
    return tuple(out)


def _residual_sigma(problem: AxisProblem, x, sigma: float, steps: int) -> float:
    predicted = problem.predict(x, steps)
    readings = problem.data.y[problem.data.obs <= steps]
    inside = problem.interior(x, predicted, sigma)
    if inside.sum() < 10:
        inside = np.ones_like(inside)
    dof = max(int(inside.sum()) - len(x), 1)
    return float(math.sqrt(np.sum((readings - predicted)[inside] ** 2) / dof))


def _scan_a0(problem: AxisProblem, x: np.ndarray, sigma: float, steps: int,
             readings: np.ndarray) -> None:
    """
    Put a0 at the best of a grid over its search box (the others held), in place.

    With the gain and the lag held, a larger a0 only makes the fast pole faster; past the
    sampling rate the output stops changing, so the cost has a plateau that a local step
    can land on.  The grid (steps of a factor 1.5) starts the search in the right basin.
    """
    j = problem.free.index('a0')
    lower, upper = problem.bounds()
    best = (math.inf, x[j])
    for value in np.arange(lower[j], upper[j] + 1e-9, A0_GRID_STEP):
        trial = x.copy()
        trial[j] = value
        cost = float(np.sum((problem.mean_reading(trial, sigma, steps) - readings) ** 2))
        if cost < best[0]:
            best = (cost, value)
    x[j] = best[1]


def _starts(problem: AxisProblem, x: np.ndarray) -> List[np.ndarray]:
    """
    Start vectors of the first window: the given one and a grid around it.

    The gain times 3^(-1, -1/2, 0, 1/2, 1), and the holding voltage (lift) or the lag
    (other axes) times 2^(-1, 0, 1): a rig 30 % off in every parameter can be a factor 3
    off in its gain, and a short window has local minima far from the truth.
    """
    second = 'hold' if 'hold' in problem.free else 'lag'
    i, j = problem.free.index('gain'), problem.free.index(second)
    out = []
    for gain in np.log(3.0) * np.array([0.0, -1.0, -0.5, 0.5, 1.0]):
        for other in np.log(2.0) * np.array([0.0, -1.0, 1.0]):
            start = x.copy()
            start[i] += gain
            start[j] += other
            out.append(start)
    return out


def _fit_window(problem: AxisProblem, x: np.ndarray, steps: int, sigma: float,
                tight: bool, budget: Optional[int] = None):
    """Least squares on the first ``steps`` steps from ``x`` (its active entries)."""
    active = problem.active(steps)
    readings = problem.data.y[problem.data.obs <= steps]
    lower, upper = problem.bounds()

    def residuals(values):
        full = x.copy()
        full[active] = values
        return problem.mean_reading(full, sigma, steps) - readings

    tolerance = 1e-10 if tight else 1e-4
    start = np.clip(x[active], lower[active], upper[active])
    result = least_squares(residuals, start, bounds=(lower[active], upper[active]),
                           method='trf', x_scale=1.0, ftol=tolerance, xtol=tolerance,
                           max_nfev=budget)
    fitted = x.copy()
    fitted[active] = result.x
    return fitted, result


def _first_window(problem: AxisProblem, x: np.ndarray, steps: int, sigma: float,
                  readings: np.ndarray, tight: bool):
    """
    Fit the first window from the grid of :func:`_starts`.

    Each start is ranked by its cost (on the lift, after :data:`FIRST_BUDGET` evaluations
    of least squares); the :data:`FIRST_STARTS` best run to convergence.
    """
    def cost(start):
        return float(np.sum((problem.mean_reading(start, sigma, steps) - readings) ** 2))

    starts = sorted(_starts(problem, x), key=cost)
    if 'hold' in problem.free:   # the lift's first window is rugged: try every start
        trials = [_fit_window(problem, s, steps, sigma, False, FIRST_BUDGET) for s in starts]
        starts = [f[0] for f in sorted(trials, key=lambda f: f[1].cost)]
    fits = [_fit_window(problem, s, steps, sigma, tight) for s in starts[:FIRST_STARTS]]
    return min(fits, key=lambda f: f[1].cost)


def fit_axis(problem: AxisProblem, sigma: float) -> AxisFit:
    """
    Fit one axis: growing windows (several starts in the first), then the covariance.

    :param sigma: noise std for the first window (e.g. :func:`noise_estimate`)
    """
    x = problem.x0()
    steps_all = problem.data.u.shape[0]
    result = None
    scanned = False
    for steps in windows(steps_all, problem.data.dt):
        readings = problem.data.y[problem.data.obs <= steps]
        if np.ptp(readings) <= 0.0:
            continue
        if problem.active(steps)[problem.free.index('a0')] and not scanned:
            _scan_a0(problem, x, sigma, steps, readings)
            scanned = True
        tight = steps == steps_all
        if result is not None:
            x, result = _fit_window(problem, x, steps, sigma, tight)
        else:
            x, result = _first_window(problem, x, steps, sigma, readings, tight)
        sigma = _residual_sigma(problem, x, sigma, steps)
    coefficients, y0 = problem.unpack(x)
    predicted = problem.predict(x)
    jacobian = np.zeros((predicted.shape[0], x.shape[0]))
    jacobian[:, problem.active(steps_all)] = result.jac
    covariance = sandwich_covariance(jacobian, problem, x, predicted, sigma)
    return AxisFit(coefficients, y0, problem.free, problem.fit_y0, covariance, sigma,
                   predicted, problem.evaluations, float(result.cost))


def sandwich_covariance(jacobian: np.ndarray, problem: AxisProblem, x, predicted, sigma):
    """
    Covariance of the estimate: (J'J)^-1 J' V J (J'J)^-1, V the reading variances.

    Far from the rails V = sigma^2 and this is the usual sigma^2 (J'J)^-1; on a rail the
    clipped reading varies less and its mean moves less (J) than the noise-free output.
    """
    lo, hi = problem.rail_values(x)
    variance = clipped_variance(predicted, sigma, lo, hi) if sigma > 0 else np.full(
        predicted.shape, 0.0)
    inverse = np.linalg.pinv(jacobian.T @ jacobian)
    middle = jacobian.T @ (jacobian * variance[:, None])
    return inverse @ middle @ inverse


def cramer_rao(problem: AxisProblem, x_true, sigma: float, step: float = 1e-6) -> np.ndarray:
    """
    Cramer-Rao lower bound on the covariance of the parameter vector at ``x_true``.

    Readings Gaussian with std ``sigma``, clipped at the problem's rails: Fisher information
    sum_k w_k g_k g_k' / sigma^2 with g_k the sensitivity of the noise-free output (central
    differences) and w_k the censored-sample weight (1 off the rails).
    """
    x_true = np.asarray(x_true, dtype=float)
    columns = []
    for j in range(x_true.shape[0]):
        h = step * max(1.0, abs(x_true[j]))
        up, down = x_true.copy(), x_true.copy()
        up[j] += h
        down[j] -= h
        columns.append((problem.predict(up) - problem.predict(down)) / (2.0 * h))
    sensitivity = np.column_stack(columns)
    lo, hi = problem.rail_values(x_true)
    weights = censored_information(problem.predict(x_true), sigma, lo, hi)
    information = sensitivity.T @ (sensitivity * weights[:, None]) / sigma ** 2
    return np.linalg.pinv(information)


def log_row(free: Sequence[str], fit_y0: bool, terms: Mapping[str, float]) -> np.ndarray:
    """
    Row mapping a fit vector to a log combination ``terms`` (:data:`LOG_ROWS`).

    :param free: the fitted coordinates; ``fit_y0``: whether y0 ends the vector
    """
    row = np.zeros(len(free) + int(fit_y0))
    for symbol, exponent in terms.items():
        row[list(free).index(symbol)] += exponent
    return row


def correlation(covariance: np.ndarray) -> np.ndarray:
    """Correlation matrix of a covariance (zero where a variance is zero)."""
    std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    scale = np.outer(std, std)
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(scale > 0.0, covariance / scale, 0.0)
