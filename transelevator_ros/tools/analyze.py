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
Linear analysis of the transelevator model, beside what section 6 of Rubio et al. printed.

Usage: ``analyze [--params FILE.yaml] [--json FILE.json]`` prints a readable report of the
model built from the same parameter file as the nodes (default: Table 1): A, B, C, F;
eigenvalues computed from A itself (per axis and together) with time constants; the
characteristic polynomial beside the paper's printed one and the roots of the printed one; a
stability verdict with its reason; controllability and observability; static gains; and
step-response facts at the paper's input voltages.  Malformed input exits with status 2 and
one line.  This module never imports rclpy.
"""

import argparse
import json
import math
import sys
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from scipy.linalg import expm, matrix_balance
from scipy.optimize import brentq

from .simulate import constant_schedule, InputError, run
from ..core import paper
from ..core.files import atomic_write
from ..core.model import FREE, ModelError, N_INPUTS, N_STATES, TranselevatorModel
from ..core.params import AXES, AxisParams, ParameterError, TranselevatorParams
from ..core.settings import ConfigError, load_params_file, SIM_SETTINGS

PAPER_POLYNOMIAL = paper.SECTION6_POLYNOMIAL
PAPER_ROOTS = paper.SECTION6_ROOTS
PAPER_FINAL_OUTPUTS = paper.FIG6_FINAL_OUTPUTS
PAPER_RMSE = paper.TABLE2_RMSE
PAPER_INPUT_VOLTAGES = paper.EXPERIMENT_INPUTS

VERDICT_TOLERANCE = 1e-10
"""Relative tolerance of the stability verdict (times max(1, ||A||_2), see stability_verdict)."""

RANK_TOLERANCE = 1e-10
"""Relative threshold of the staircase rank (times ||[A, B]||_2 after balancing)."""

RMSE_WINDOWS = (1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0)
"""Windows 0..T (s) of the offline eq. 52 RMSE against the paper's constant final outputs."""

RMSE_DT = 1e-3
"""Step (s) of the offline simulation behind the RMSE (simulate.run, exact ZOH)."""

RISE_LOW, RISE_HIGH = 0.1, 0.9
"""Fractions of the final velocity that define the rise time."""

CROSSING_SAMPLES = 4096
"""Grid points on which a first crossing is bracketed before brentq refines it."""


class AnalysisError(ValueError):
    """An input to the analysis is malformed (a matrix shape, a voltage, a window)."""


class Verdict(NamedTuple):
    """Stability of ``x' = A x``: verdict, reason, and the on-axis eigenvalue clusters."""

    verdict: str
    reason: str
    tolerance: float
    clusters: Tuple[Tuple[complex, int, int], ...]


ASYMPTOTICALLY_STABLE = 'asymptotically stable'
MARGINALLY_STABLE = 'marginally stable'
UNSTABLE = 'unstable'


# --- linear algebra ---------------------------------------------------------------------------
def _square(a) -> np.ndarray:
    a = np.array(a, dtype=complex if np.iscomplexobj(a) else float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise AnalysisError(f'state matrix must be square and non-empty, got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise AnalysisError('state matrix must be finite')
    return a


def matrix_scale(a) -> float:
    """``max(1, ||a||_2)``: the scale the verdict's tolerances are relative to."""
    return max(1.0, float(np.linalg.norm(a, 2)))


def svd_rank(m, threshold: Optional[float] = None) -> Tuple[int, np.ndarray, float]:
    """
    Numerical rank of ``m``: the number of singular values above ``threshold``.

    ``threshold`` None is numpy's default ``sigma_max * max(rows, cols) * eps``.
    Returns (rank, singular values, threshold used).
    """
    m = np.atleast_2d(np.asarray(m))
    sv = np.linalg.svd(m, compute_uv=False)
    if threshold is None:
        threshold = (sv[0] if sv.size else 0.0) * max(m.shape) * np.finfo(float).eps
    return int(np.sum(sv > threshold)), sv, float(threshold)


def _clusters(values: np.ndarray, radius: float) -> List[np.ndarray]:
    """Group ``values`` whose chain distance is at most ``radius`` (single linkage)."""
    groups: List[List[complex]] = []
    for value in values:
        near = [g for g in groups if min(abs(value - w) for w in g) <= radius]
        merged = [value]
        for g in near:
            merged.extend(g)
            groups.remove(g)
        groups.append(merged)
    return [np.array(g) for g in groups]


def _fmt(value: complex, digits: int = 6) -> str:
    value = complex(value)
    if value.imag == 0.0:
        return f'{value.real:.{digits}g}'
    return f'{value.real:.{digits}g}{value.imag:+.{digits}g}i'


def stability_verdict(a, tol: float = VERDICT_TOLERANCE) -> Verdict:
    """
    Lyapunov stability of the equilibrium of ``x' = a x``, with its reason.

    With ``s = max(1, ||a||_2)``: an eigenvalue is on the imaginary axis when
    ``|Re| <= tol*s``; any eigenvalue with ``Re > tol*s`` makes the verdict unstable.  Otherwise
    the on-axis eigenvalues are grouped (clusters of radius ``sqrt(tol)*s``, wide enough to
    gather a Jordan block that rounding split) and each cluster with centre ``c`` must be
    semisimple: geometric multiplicity ``n - rank(a - c I)`` (SVD rank, threshold
    ``max(tol*s, 2*spread)``) equal to its algebraic multiplicity (its size).  All semisimple:
    marginally stable (bounded, not convergent); a Jordan block: unstable (``t^k`` growth,
    e.g. the double integrator); no eigenvalue on the axis: asymptotically stable.

    :param a: square state matrix
    :param tol: relative tolerance (> 0, < 1)
    :raises AnalysisError: not a finite square matrix, or a bad tolerance
    """
    a = _square(a)
    if not (isinstance(tol, (int, float)) and 0.0 < tol < 1.0):
        raise AnalysisError(f'tolerance must be in (0, 1), got {tol!r}')
    n = a.shape[0]
    scale = matrix_scale(a)
    axis_tol = tol * scale
    eig = np.linalg.eigvals(a)
    worst = eig[int(np.argmax(eig.real))]
    if worst.real > axis_tol:
        return Verdict(UNSTABLE, f'eigenvalue {_fmt(worst)} has a positive real part '
                       f'(> {axis_tol:.3g}): its mode grows as exp({worst.real:.6g} t)',
                       axis_tol, ())
    on_axis = eig[np.abs(eig.real) <= axis_tol]
    if on_axis.size == 0:
        return Verdict(ASYMPTOTICALLY_STABLE, f'every eigenvalue has Re < -{axis_tol:.3g}; the '
                       f'slowest, {_fmt(worst)}, decays with time constant '
                       f'{-1.0 / worst.real:.6g} s', axis_tol, ())
    clusters = []
    radius = math.sqrt(tol) * scale
    for group in _clusters(on_axis, radius):
        centre = complex(np.mean(group))
        spread = float(np.max(np.abs(group - centre)))
        threshold = max(axis_tol, 2.0 * spread)
        rank, _, _ = svd_rank(a - centre * np.eye(n), threshold)
        clusters.append((centre, int(group.size), n - rank))
    clusters.sort(key=lambda c: (c[0].imag, c[0].real))
    listing = ', '.join(f'{_fmt(c)} (algebraic {alg}, geometric {geo})'
                        for c, alg, geo in clusters)
    defective = [(c, alg, geo) for c, alg, geo in clusters if geo < alg]
    if defective:
        c, alg, geo = defective[0]
        return Verdict(UNSTABLE, f'eigenvalue {_fmt(c)} on the imaginary axis is not '
                       f'semisimple: algebraic multiplicity {alg} > geometric {geo} (a Jordan '
                       f'block: its mode grows like t^{alg - geo}); on the axis: {listing}',
                       axis_tol, tuple(clusters))
    return Verdict(MARGINALLY_STABLE, f'no eigenvalue has Re > {axis_tol:.3g}; those on the '
                   f'imaginary axis are semisimple (geometric = algebraic multiplicity): '
                   f'{listing}; the free response stays bounded but does not decay to zero',
                   axis_tol, tuple(clusters))


def controllability_matrix(a, b) -> np.ndarray:
    """Kalman matrix ``[b, a b, ..., a^(n-1) b]``."""
    a = np.asarray(a, dtype=float)
    cols = [np.asarray(b, dtype=float).reshape(a.shape[0], -1)]
    for _ in range(a.shape[0] - 1):
        cols.append(a @ cols[-1])
    return np.hstack(cols)


def observability_matrix(a, c) -> np.ndarray:
    """Kalman matrix ``[c; c a; ...; c a^(n-1)]``."""
    a = np.asarray(a, dtype=float)
    return controllability_matrix(a.T, np.asarray(c, dtype=float).reshape(-1, a.shape[0]).T).T


def pbh_rank(a, m, side: str = 'input') -> Dict[str, Any]:
    """
    Popov-Belevitch-Hautus test: min over eigenvalues of rank ``[a - l I, m]`` (or stacked).

    ``side`` 'input' tests controllability with ``m`` = B, 'output' observability with
    ``m`` = C.  Rank by SVD with numpy's default threshold of each test matrix.  Returns the
    minimum rank, the eigenvalue where it occurs, and the smallest relative singular value
    ``sigma_min / sigma_max`` (a distance-to-uncontrollability measure).
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    worst = (n + 1, None, math.inf)
    for lam in np.linalg.eigvals(a):
        shifted = a - lam * np.eye(n)
        test = np.hstack([shifted, m]) if side == 'input' else np.vstack([shifted, m])
        rank, sv, _ = svd_rank(test)
        relative = float(sv[-1] / sv[0]) if sv[0] > 0.0 else 0.0
        if (rank, relative) < (worst[0], worst[2]):
            worst = (rank, complex(lam), relative)
    return {'rank': worst[0], 'at_eigenvalue': worst[1], 'min_relative_singular_value': worst[2]}


def controllable_dimension(a, b, tol: float = RANK_TOLERANCE) -> Tuple[int, List[float]]:
    """
    Dimension of the controllable subspace of (a, b): balancing, then an orthogonal staircase.

    First an exact diagonal similarity by powers of 2 (``scipy.linalg.matrix_balance``)
    evens out the scales of the states; then each stage takes the SVD of the current input
    block, keeps the directions whose singular value exceeds ``tol * ||[a, b]||_2`` (of the
    balanced pair), rotates them to the front and continues with the coupling block into the
    rest.  Unlike the Kalman matrix ``[b, a b, ...]``, whose columns span tens of decades
    here, only orthogonal transforms of ``a`` itself are used.  Returns (dimension, the
    smallest kept singular value of each stage relative to the norm: the margin to ``tol``).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float).reshape(a.shape[0], -1)
    _, (scale, _) = matrix_balance(a, permute=False, separate=True)
    a = a * (1.0 / scale)[:, None] * scale[None, :]
    b = b / scale[:, None]
    norm = float(np.linalg.norm(np.hstack([a, b]), 2)) or 1.0
    margins: List[float] = []
    dimension = 0
    rest, block = a, b
    while rest.shape[0] > 0:
        u, sv, _ = np.linalg.svd(block)
        rank = int(np.sum(sv > tol * norm))
        if rank == 0:
            break
        dimension += rank
        margins.append(float(sv[rank - 1] / norm))
        rotated = u.T @ rest @ u
        rest, block = rotated[rank:, rank:], rotated[rank:, :rank]
    return dimension, margins


def observable_dimension(a, c, tol: float = RANK_TOLERANCE) -> Tuple[int, List[float]]:
    """Rank of the observability map by duality: :func:`controllable_dimension` (a^T, c^T)."""
    a = np.asarray(a, dtype=float)
    return controllable_dimension(a.T, np.asarray(c, dtype=float).reshape(-1, a.shape[0]).T,
                                  tol)


def kalman_rank(k) -> Dict[str, Any]:
    """SVD rank of a Kalman matrix at numpy's default threshold, with its conditioning."""
    rank, sv, threshold = svd_rank(k)
    return {'rank': rank, 'threshold': threshold, 'sigma_max': float(sv[0]),
            'sigma_min': float(sv[-1]),
            'sigma_min_over_max': float(sv[-1] / sv[0]) if sv[0] > 0.0 else 0.0}


# --- closed forms of one axis ------------------------------------------------------------------
def axis_characteristic_polynomial(axis: AxisParams) -> np.ndarray:
    """
    det(sI - A_axis) in closed form: s (s^2 + (R/L) s + km kb thmax / (m L qmax)).

    Coefficients of s^3 .. s^0.
    """
    damping = axis.resistance / axis.inductance
    stiffness = (axis.torque_constant * axis.back_emf_constant * axis.pot_max_angle
                 / (axis.mass * axis.inductance * axis.travel))
    return np.array([1.0, damping, stiffness, 0.0])


def axis_closed_form_eigenvalues(axis: AxisParams) -> np.ndarray:
    """Roots of :func:`axis_characteristic_polynomial` by the quadratic formula, and 0."""
    _, b, c, _ = axis_characteristic_polynomial(axis)
    root = np.sqrt(complex(b * b - 4.0 * c))
    # the numerically stable pair: the larger root first, the smaller from the product c
    big = -(b + root) / 2.0 if b >= 0 else -(b - root) / 2.0
    small = c / big if big != 0 else 0j
    return np.array([0j, big, small])


def implied_torque_constant(params: TranselevatorParams, coefficient: float = PAPER_POLYNOMIAL[5],
                            axis: int = 1) -> float:
    """
    Return the km of axis ``axis`` for which det(sI - A) has the given s^4 coefficient.

    With each block ``s (s^2 + a_i s + b_i)``, the s^4 coefficient of the 9th-degree
    polynomial is ``sum_i a_i b_j b_k`` (j, k the other two axes), linear in the block's
    ``b = km kb thmax / (m L qmax)``; solved for it with the other axes as given.  Applied to
    the paper's printed 1.7440e12 with Table 1's x and y, it gives the lift's km the paper's
    section 6 used.
    """
    polys = [axis_characteristic_polynomial(ax) for ax in params.axes]
    a = [p[1] for p in polys]
    b = [p[2] for p in polys]
    j, k = [n for n in range(N_INPUTS) if n != axis]
    stiffness = (coefficient - a[axis] * b[j] * b[k]) / (a[j] * b[k] + a[k] * b[j])
    ax = params.axes[axis]
    return float(stiffness * ax.mass * ax.inductance * ax.travel
                 / (ax.back_emf_constant * ax.pot_max_angle))


def _first_crossing(matrix: np.ndarray, z0: np.ndarray, index: int, level: float,
                    horizon: float) -> Optional[float]:
    """First t in (0, horizon] where (expm(matrix t) z0)[index] reaches ``level`` from below."""
    if z0[index] >= level:
        return 0.0
    h = horizon / CROSSING_SAMPLES
    phi = expm(matrix * h)
    z = z0.copy()
    for k in range(1, CROSSING_SAMPLES + 1):
        previous = z
        z = phi @ z
        if z[index] >= level:
            def gap(t):
                return (expm(matrix * t) @ previous)[index] - level
            return (k - 1) * h + brentq(gap, 0.0, h, xtol=1e-12 * max(1.0, horizon),
                                        rtol=4 * np.finfo(float).eps)
    return None


def velocity_rise_time(axis: AxisParams) -> Dict[str, Any]:
    """
    10-90 % rise time of the velocity's step response to the voltage (gravity excluded).

    Closed form: the exact solution ``expm`` of the (v, i) subsystem from rest, crossings
    located by brentq.  Gravity only adds a constant force, so by superposition it does not
    change the input-to-velocity response.
    """
    a = axis.torque_constant / axis.mass
    b = axis.back_emf_constant * axis.transmission / axis.inductance
    r = axis.resistance / axis.inductance
    matrix = np.array([[0.0, a, 0.0], [-b, -r, 1.0 / axis.inductance], [0.0, 0.0, 0.0]])
    final = axis.travel / (axis.back_emf_constant * axis.pot_max_angle)
    poles = np.linalg.eigvals(matrix[:2, :2])
    slowest = 1.0 / float(np.min(np.abs(poles.real)))
    z0 = np.array([0.0, 0.0, 1.0])
    horizon = 20.0 * slowest
    t_low = _first_crossing(matrix, z0, 0, RISE_LOW * final, horizon)
    t_high = _first_crossing(matrix, z0, 0, RISE_HIGH * final, horizon)
    return {
        'final_velocity_per_volt': final,
        'poles': [complex(p) for p in sorted(poles, key=lambda p: -p.real)],
        't10': t_low, 't90': t_high,
        'rise_time': None if t_low is None or t_high is None else t_high - t_low,
        'ramp_lag': r / (a * b),
        'method': 'closed form: expm of the (v, i) subsystem from rest, brentq on 10/90 %',
    }


def time_to_position(model: TranselevatorModel, axis: int, voltage: float,
                     target: float) -> Dict[str, Any]:
    """
    Time for axis ``axis`` to reach position ``target`` from rest at its lower bound.

    Closed form, with gravity and the lower end stop: the axis is held while its net force
    ``km i - m g`` is <= 0 (held current ``i = (U/R)(1 - exp(-R t / L))``, released in closed
    form when it reaches ``m g / km``); after release the free motion is the exact ``expm``
    solution of the axis, and the first crossing of ``target`` is located by brentq.
    ``time`` None means never (with the reason).
    """
    ax = model.params.axes[axis]
    balance = float(model.balance_currents[axis])
    held = voltage / ax.resistance
    if target <= 0.0:
        return {'time': 0.0, 'release_time': 0.0, 'reason': 'already there'}
    if not held > balance:
        return {'time': None, 'release_time': None,
                'reason': f'held at the lower stop: held current U/R = {held:.6g} A does not '
                          f'exceed the current m g / km = {balance:.6g} A needed to move'}
    release = 0.0 if balance <= 0.0 else (
        -ax.inductance / ax.resistance * math.log(1.0 - balance / held))
    matrix = model.augmented_axis_matrix(axis, FREE)
    z0 = np.array([0.0, 0.0, balance, voltage, 1.0])
    speed = (voltage - ax.resistance * balance) * ax.travel / (
        ax.back_emf_constant * ax.pot_max_angle)
    poles = np.linalg.eigvals(model.axis_block(axis))
    nonzero = np.abs(poles) > 0.0
    slowest = 1.0 / float(np.min(np.abs(poles[nonzero].real))) if nonzero.any() else 0.0
    horizon = min(2.0 * target / speed + 20.0 * slowest, 1e12)
    hit = _first_crossing(matrix, z0, 0, target, horizon)
    if hit is None:
        return {'time': None, 'release_time': release,
                'reason': f'not reached within {horizon:.6g} s'}
    grid = np.linspace(0.0, hit, 257)[1:-1]
    if any((expm(matrix * t) @ z0)[0] < 0.0 for t in grid):
        return {'time': None, 'release_time': release,
                'reason': 'falls back to the lower stop before reaching it (not closed form)'}
    return {'time': release + hit, 'release_time': release, 'reason': ''}


# --- the report -------------------------------------------------------------------------------
def _eigen_entries(values) -> List[Dict[str, Any]]:
    entries = []
    for lam in sorted((complex(v) for v in values), key=lambda v: (-v.real, v.imag)):
        entry = {'value': lam, 'time_constant': None, 'meaning': 'integrator'}
        if lam.real < 0.0:
            entry['time_constant'] = -1.0 / lam.real
            entry['meaning'] = 'decaying mode'
        elif lam.real > 0.0:
            entry['meaning'] = 'growing mode'
        elif lam.imag != 0.0:
            entry['meaning'] = 'undamped oscillation'
        if lam.imag != 0.0:
            entry['natural_frequency'] = abs(lam)
            entry['damping_ratio'] = -lam.real / abs(lam)
        entries.append(entry)
    return entries


def _relative_difference(ours: float, theirs: float) -> Optional[float]:
    if ours == 0.0 and theirs == 0.0:
        return None
    return (theirs - ours) / max(abs(ours), abs(theirs)) if ours == 0.0 else (
        (theirs - ours) / abs(ours))


def _match_roots(reference: Sequence[complex], values: Sequence[complex]
                 ) -> List[Tuple[complex, complex]]:
    """Pair each reference root with the nearest unused value (greedy)."""
    left = list(values)
    pairs = []
    for ref in reference:
        k = int(np.argmin([abs(v - ref) for v in left]))
        pairs.append((ref, left.pop(k)))
    return pairs


def read_voltage_limit(flat: Dict[str, Any], source: str) -> List[float]:
    """Return the per-axis ``voltage_limit`` of a params file (SIM_SETTINGS default)."""
    setting = SIM_SETTINGS['voltage_limit']
    value = flat.get('voltage_limit', setting.default)
    if not isinstance(value, (list, tuple)) or len(value) != N_INPUTS or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise ConfigError(f'{source}: voltage_limit must be 3 numbers (V), got {value!r}')
    limits = [float(v) for v in value]
    if any(not math.isfinite(v) or v < setting.lower or v > setting.upper for v in limits):
        raise ConfigError(f'{source}: voltage_limit must be in [{setting.lower}, '
                          f'{setting.upper}] V, got {limits}')
    return limits


def _static_gains(model: TranselevatorModel, k: int, limit: float,
                  voltage: float) -> Dict[str, Any]:
    ax = model.params.axes[k]
    g = model.params.axis_gravity(k)
    per_volt = ax.travel / (ax.back_emf_constant * ax.pot_max_angle)
    gains = {
        'terminal_velocity_per_volt': per_volt,
        'output_rate_per_volt': model.C[k, 3 * k] * per_volt,
        'held_current_per_volt': 1.0 / ax.resistance,
        'held_force_per_volt': ax.torque_constant / ax.resistance,
        'gravity': g,
        'voltage_limit': limit,
    }
    if g > 0.0:
        weight = ax.mass * g
        current = weight / ax.torque_constant
        damping = (ax.torque_constant * ax.back_emf_constant * ax.transmission
                   / (ax.mass * ax.resistance))
        gains.update({
            'weight': weight,
            'current_to_hold': current,
            'voltage_to_hold': ax.resistance * current,
            'max_force_at_limit': ax.torque_constant * limit / ax.resistance,
            'can_hold_own_weight': ax.torque_constant * limit / ax.resistance >= weight,
            'torque_constant_to_hold_at_limit': (
                weight * ax.resistance / limit if limit > 0.0 else None),
            'free_steady_velocity_at_input': (voltage - ax.resistance * current) * per_volt,
            'velocity_damping_rate': damping,
        })
    return gains


def _rmse_windows(model: TranselevatorModel, voltages: Sequence[float],
                  windows: Sequence[float]) -> Dict[str, Any]:
    """Eq. 52 against the paper's constant final outputs, simulated with simulate.run."""
    longest = max(windows)
    result = run(model, constant_schedule(voltages), longest, RMSE_DT)
    reference = np.array(PAPER_FINAL_OUTPUTS)
    e_y2 = np.sum((reference - result.outputs) ** 2, axis=1)
    e_u2 = np.sum((np.asarray(voltages, dtype=float) - result.inputs) ** 2, axis=1)
    rows = []
    for window in windows:
        n = int(round(window / RMSE_DT))
        t = result.times[:n + 1]
        rows.append({
            'T': float(window),
            'e_y': math.sqrt(np.trapezoid(e_y2[:n + 1], t) / window),
            'e_u': math.sqrt(np.trapezoid(e_u2[:n + 1], t) / window),
            'e_y_zero_order_hold': math.sqrt(float(np.sum(e_y2[:n])) * RMSE_DT / window),
            'outputs_at_T': result.outputs[n].tolist(),
        })
    return {
        'reference_outputs': list(PAPER_FINAL_OUTPUTS),
        'inputs': [float(v) for v in voltages],
        'dt': RMSE_DT,
        'method': 'eq. 52 by the trapezoid rule over 0..T (e_y_zero_order_hold: each sample '
                  'held for one step, as a sampled recording is integrated); reference = the '
                  "paper's constant final outputs of Fig. 6 (no measured time series is "
                  'printed); model = '
                  'simulate.run (exact ZOH, end stops) from rest at 0 with constant inputs',
        'windows': rows,
    }


def _explain(params: TranselevatorParams, axis_verdicts, subsystem_verdicts,
             near_integrators) -> List[str]:
    """Say in words what the eigenvalues mean for each axis."""
    lines = []
    for k, name in enumerate(AXES):
        ax = params.axes[k]
        if (axis_verdicts[name]['verdict'] == MARGINALLY_STABLE
                and subsystem_verdicts[name]['verdict'] == ASYMPTOTICALLY_STABLE):
            lines.append(f'{name}: the zero eigenvalue is the position integrating the '
                         'velocity (an integrator): the position is marginally stable, the '
                         '(velocity, current) pair asymptotically stable')
        else:
            lines.append(f'{name}: block {axis_verdicts[name]["verdict"]}, (velocity, current) '
                         f'{subsystem_verdicts[name]["verdict"]}')
        for item in near_integrators:
            if item['axis'] != name:
                continue
            rate = (ax.torque_constant * ax.back_emf_constant * ax.transmission
                    / (ax.mass * ax.resistance))
            lines.append(
                f'{name}: eigenvalue {_fmt(item["eigenvalue"])} 1/s (tau '
                f'{item["time_constant"]:.4g} s = {item["time_constant"] / 3600.0:.3g} h, '
                f'{item["relative_to_norm"]:.2g} x ||A||) is numerically distinct from 0 but '
                'practically a second integrator: the back-emf damps the velocity only at '
                f'km kb thmax / (m R qmax) = {rate:.4g} 1/s, so over any experiment the '
                'velocity integrates the net force (km i - m g_axis) / m: without the end '
                'stops a constant net force accelerates the axis for hours (a double '
                'integrator; for the Table 1 lift, a free fall), with them it ends on a stop')
    return lines


def _paper_forensics(params: TranselevatorParams, output_map: str, tol: float
                     ) -> Dict[str, Any]:
    """Find the lift km that the printed polynomial implies, and the model it gives."""
    km_implied = implied_torque_constant(params)
    rounded = float(f'{km_implied:.1g}')
    section: Dict[str, Any] = {
        'implied_z_torque_constant': km_implied,
        'implied_z_torque_constant_rounded': rounded,
        'method': 'the printed s^4 coefficient 1.7440e12 solved for the lift block (x, y '
                  'from the parameter file); then det(sI - A) with that km2 rounded to one '
                  'significant digit, beside the printed coefficients',
    }
    try:
        rounded_params = params.with_flat({'z.torque_constant': rounded})
    except ParameterError as exc:
        section['note'] = f'not a physical km for these parameters: {exc}'
        return section
    poly = np.array([1.0])
    for ax in rounded_params.axes:
        poly = np.polymul(poly, axis_characteristic_polynomial(ax))
    rounded_model = TranselevatorModel(rounded_params, output_map)
    corrected = list(PAPER_POLYNOMIAL)
    corrected[6] = float(poly[6])
    section.update({
        'polynomial_with_rounded': poly,
        'relative_difference_paper_vs_rounded': [
            _relative_difference(float(o), float(p)) for o, p in zip(poly, PAPER_POLYNOMIAL)],
        'printed_s3_over_computed_s3': PAPER_POLYNOMIAL[6] / float(poly[6]),
        'eigenvalues_with_rounded': sorted(
            (complex(v) for v in np.linalg.eigvals(rounded_model.A)),
            key=lambda v: (v.real, v.imag)),
        'verdict_with_rounded': stability_verdict(rounded_model.A, tol).verdict,
        'roots_of_printed_polynomial_with_computed_s3': sorted(
            (complex(r) for r in np.roots(corrected)), key=lambda v: (v.real, v.imag)),
    })
    return section


def analyze(params: TranselevatorParams = None, output_map: str = 'sensor',
            voltage_limit: Sequence[float] = None, voltages: Sequence[float] = None,
            tol: float = VERDICT_TOLERANCE, windows: Sequence[float] = RMSE_WINDOWS
            ) -> Dict[str, Any]:
    """
    Build the whole analysis as a dict (complex numbers as complex, see :func:`to_json`).

    :param params: physical parameters (Table 1 by default)
    :param output_map: the output map the model uses ('sensor' or 'printed')
    :param voltage_limit: per-axis |U| limit, V (default: SIM_SETTINGS' 24 V)
    :param voltages: the step inputs, V (default: the paper's 14 10 4)
    :param tol: relative tolerance of the stability verdict
    :param windows: windows 0..T (s) of the offline RMSE; empty to skip the simulation
    """
    model = TranselevatorModel(params, output_map)
    params = model.params
    limits = [float(v) for v in (voltage_limit if voltage_limit is not None
                                 else SIM_SETTINGS['voltage_limit'].default)]
    if len(limits) != N_INPUTS or not all(math.isfinite(v) and v >= 0.0 for v in limits):
        raise AnalysisError(f'voltage_limit must be 3 finite numbers >= 0, got {limits}')
    voltages = [float(v) for v in (voltages if voltages is not None else PAPER_INPUT_VOLTAGES)]
    if len(voltages) != N_INPUTS or not all(math.isfinite(v) for v in voltages):
        raise AnalysisError(f'voltages must be 3 finite numbers, got {voltages}')
    windows = [float(w) for w in windows]
    for window in windows:
        if not math.isfinite(window) or window <= 0.0 or window > 3600.0 or abs(
                round(window / RMSE_DT) * RMSE_DT - window) > 1e-9:
            raise AnalysisError(f'RMSE window must be a multiple of {RMSE_DT} s in (0, 3600] '
                                f's, got {window!r}')
    a = model.A
    report: Dict[str, Any] = {
        'parameters': params.to_flat(),
        'output_map': output_map,
        'voltage_limit': limits,
        'inputs': voltages,
        'matrices': {
            'A': a, 'B': model.B, 'F': model.F, 'C': model.C,
            'C_sensor': model.output_matrix('sensor'),
            'C_printed': model.output_matrix('printed'),
        },
    }

    # eigenvalues: from A, per block and together, and the closed form
    together = np.linalg.eigvals(a)
    per_axis = {}
    closed = {}
    for k, name in enumerate(AXES):
        per_axis[name] = _eigen_entries(np.linalg.eigvals(model.axis_block(k)))
        closed[name] = [complex(v) for v in axis_closed_form_eigenvalues(params.axes[k])]
    union = sorted((e['value'] for name in AXES for e in per_axis[name]),
                   key=lambda v: (v.real, v.imag))
    mismatch = max(abs(u - v) for u, v in zip(
        union, sorted((complex(v) for v in together), key=lambda v: (v.real, v.imag))))
    report['eigenvalues'] = {
        'together': _eigen_entries(together),
        'per_axis': per_axis,
        'closed_form_per_axis': closed,
        'max_difference_blocks_vs_together': mismatch,
    }

    # characteristic polynomial and the paper's
    from_eig = np.real_if_close(np.poly(a), tol=1000).real
    closed_poly = np.array([1.0])
    for ax in params.axes:
        closed_poly = np.polymul(closed_poly, axis_characteristic_polynomial(ax))
    paper_roots_recomputed = [complex(r) for r in np.roots(PAPER_POLYNOMIAL)]
    pairs = _match_roots(PAPER_ROOTS, paper_roots_recomputed)
    report['characteristic_polynomial'] = {
        'powers': list(range(N_STATES, -1, -1)),
        'from_eigenvalues': from_eig,
        'closed_form': closed_poly,
        'paper': list(PAPER_POLYNOMIAL),
        'relative_difference_paper_vs_ours': [
            _relative_difference(float(o), float(p)) for o, p in zip(closed_poly,
                                                                     PAPER_POLYNOMIAL)],
    }
    report['paper_roots'] = {
        'printed': list(PAPER_ROOTS),
        'recomputed_from_printed_coefficients': [r for _, r in pairs],
        'relative_difference': [abs(r - p) / abs(p) if p != 0 else abs(r)
                                for p, r in pairs],
    }

    # what the printed polynomial is: the s^4 coefficient solved for the lift's km
    report['paper_forensics'] = _paper_forensics(params, output_map, tol)

    # stability
    verdict = stability_verdict(a, tol)
    scale = matrix_scale(a)
    radius = math.sqrt(tol) * scale
    axis_verdicts = {}
    subsystem_verdicts = {}
    near_integrators = []
    for k, name in enumerate(AXES):
        block = model.axis_block(k)
        v_block = stability_verdict(block, tol)
        axis_verdicts[name] = {'verdict': v_block.verdict, 'reason': v_block.reason}
        v_sub = stability_verdict(block[1:, 1:], tol)
        subsystem_verdicts[name] = {'verdict': v_sub.verdict, 'reason': v_sub.reason}
        for lam in np.linalg.eigvals(block):
            if lam != 0.0 and abs(lam) <= radius:
                near_integrators.append({'axis': name, 'eigenvalue': complex(lam),
                                         'time_constant': -1.0 / lam.real,
                                         'relative_to_norm': abs(lam) / scale})
    report['stability'] = {
        'verdict': verdict.verdict,
        'reason': verdict.reason,
        'tolerance_relative': tol,
        'tolerance_absolute': verdict.tolerance,
        'cluster_radius': radius,
        'on_axis_clusters': [{'centre': c, 'algebraic': alg, 'geometric': geo}
                             for c, alg, geo in verdict.clusters],
        'per_axis': axis_verdicts,
        'velocity_current_per_axis': subsystem_verdicts,
        'near_integrators': near_integrators,
        'explanation': _explain(params, axis_verdicts, subsystem_verdicts, near_integrators),
        'paper_verdict': 'not guaranteed to be stable (its printed roots 103.34 +- 167.10i '
                         'have positive real parts)',
        'paper_roots_verdict': stability_verdict(np.diag(PAPER_ROOTS), tol).verdict,
        'bibo_input_to_position': 'not BIBO stable: each position integrates its velocity, '
                                  'so a constant voltage gives a ramp (bounded only by the '
                                  'end stops)',
    }

    # controllability and observability
    ctrl_dim, ctrl_margins = controllable_dimension(a, model.B)
    ctrl = {'whole_staircase': ctrl_dim, 'staircase_margin': min(ctrl_margins),
            'staircase_tolerance': RANK_TOLERANCE,
            'whole_pbh': pbh_rank(a, model.B, 'input'),
            'whole_kalman': kalman_rank(controllability_matrix(a, model.B)), 'per_axis': {}}
    obs = {}
    for k, name in enumerate(AXES):
        rows = slice(3 * k, 3 * k + 3)
        block = model.axis_block(k)
        b = model.B[rows, k:k + 1]
        ctrl['per_axis'][name] = {'staircase': controllable_dimension(block, b)[0],
                                  'kalman': kalman_rank(controllability_matrix(block, b)),
                                  'pbh': pbh_rank(block, b, 'input')}
    for output_name in ('sensor', 'printed'):
        c = model.output_matrix(output_name)
        obs_dim, obs_margins = observable_dimension(a, c)
        entry = {'whole_staircase': obs_dim, 'staircase_margin': min(obs_margins),
                 'staircase_tolerance': RANK_TOLERANCE,
                 'whole_pbh': pbh_rank(a, c, 'output'),
                 'whole_kalman': kalman_rank(observability_matrix(a, c)), 'per_axis': {}}
        for k, name in enumerate(AXES):
            rows = slice(3 * k, 3 * k + 3)
            block = model.axis_block(k)
            ck = c[k:k + 1, rows]
            entry['per_axis'][name] = {'staircase': observable_dimension(block, ck)[0],
                                       'kalman': kalman_rank(observability_matrix(block, ck)),
                                       'pbh': pbh_rank(block, ck, 'output')}
        obs[output_name] = entry
    ctrl['rank'] = ctrl['whole_staircase']
    ctrl['pbh_full_rank'] = ctrl['whole_pbh']['rank'] == N_STATES
    for entry in obs.values():
        entry['rank'] = entry['whole_staircase']
        entry['pbh_full_rank'] = entry['whole_pbh']['rank'] == N_STATES
    report['controllability'] = ctrl
    report['observability'] = obs

    # static gains and step-response facts
    gains = {}
    steps = {}
    for k, name in enumerate(AXES):
        ax = params.axes[k]
        gains[name] = _static_gains(model, k, limits[k], voltages[k])
        rise = velocity_rise_time(ax)
        to_bound = time_to_position(model, k, voltages[k], ax.travel)
        target = PAPER_FINAL_OUTPUTS[k] / model.C[k, 3 * k]
        if target > ax.travel:
            to_paper = {'time': None, 'release_time': None,
                        'reason': 'above the full-travel output '
                                  f'{model.C[k, 3 * k] * ax.travel:.6g} V'}
        else:
            to_paper = time_to_position(model, k, voltages[k], target)
        final_q = ax.travel if to_bound['time'] is not None else 0.0
        steps[name] = {
            'input': voltages[k],
            'velocity': rise,
            'time_to_upper_bound': to_bound,
            'paper_output': PAPER_FINAL_OUTPUTS[k],
            'position_of_paper_output': target,
            'time_to_paper_output': to_paper,
            'final_output': model.C[k, 3 * k] * final_q,
            'full_travel_output': model.C[k, 3 * k] * ax.travel,
        }
    report['static_gains'] = gains
    report['step_response'] = steps
    if windows:
        report['paper_experiment'] = _rmse_windows(model, voltages, windows)
    report['paper'] = {'final_outputs': list(PAPER_FINAL_OUTPUTS), 'rmse': dict(PAPER_RMSE),
                       'polynomial': list(PAPER_POLYNOMIAL), 'roots': list(PAPER_ROOTS)}
    return report


# --- output -----------------------------------------------------------------------------------
def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (complex, np.complexfloating)):
        return {'re': float(value.real), 'im': float(value.imag)}
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def to_json(report: Dict[str, Any]) -> str:
    """Return the report as JSON: complex numbers as ``{"re", "im"}``, infinities as null."""
    return json.dumps(_jsonable(report), indent=2, allow_nan=False) + '\n'


def _matrix_text(m: np.ndarray) -> List[str]:
    return ['  ' + ' '.join(f'{v + 0.0:11.5g}' for v in row) for row in np.atleast_2d(m)]


def _time(value: Optional[float]) -> str:
    return 'never' if value is None else f'{value:.6g} s'


def format_report(report: Dict[str, Any]) -> str:
    """Return the report as readable text."""
    out: List[str] = []
    add = out.append
    mats = report['matrices']
    add(f'Transelevator model analysis (output map {report["output_map"]!r})')
    add('')
    add("State X = [x, x', i1, z, z', i2, y, y', i3], X' = A X + B U + F, Y = C X")
    for key in ('A', 'B'):
        add(f'{key} =')
        out.extend(_matrix_text(mats[key]))
    add('F^T =')
    out.extend(_matrix_text(mats['F']))
    add(f'C ({report["output_map"]}) =')
    out.extend(_matrix_text(mats['C']))
    other = 'printed' if report['output_map'] == 'sensor' else 'sensor'
    add(f'C ({other}) =')
    out.extend(_matrix_text(mats[f'C_{other}']))
    add('')
    eig = report['eigenvalues']
    add('Eigenvalues of A (numpy.linalg.eigvals of each 3x3 block; time constant -1/Re):')
    for name in AXES:
        items = ', '.join(
            f'{_fmt(e["value"])}' + ('' if e['time_constant'] is None
                                     else f' (tau {e["time_constant"]:.4g} s)')
            for e in eig['per_axis'][name])
        add(f'  {name}: {items}')
    add('  all 9 together agree with the blocks to '
        f'{eig["max_difference_blocks_vs_together"]:.2g}')
    add('')
    poly = report['characteristic_polynomial']
    add('Characteristic polynomial det(sI - A): ours (closed form) vs the paper (section 6)')
    add('  power          ours           paper   rel. diff')
    for p, o, q, d in zip(poly['powers'], poly['closed_form'], poly['paper'],
                          poly['relative_difference_paper_vs_ours']):
        diff = 'both 0' if d is None else f'{d:+.3g}'
        add(f'  s^{p}  {o:14.6g}  {q:14.6g}   {diff}')
    roots = report['paper_roots']
    add("Paper's printed roots vs the roots of its printed polynomial (numpy.roots):")
    for p, r, d in zip(roots['printed'], roots['recomputed_from_printed_coefficients'],
                       roots['relative_difference']):
        add(f'  {_fmt(p):>18}  {_fmt(r, 8):>26}   rel. diff {d:.2g}')
    fx = report['paper_forensics']
    add(f'The printed s^4 coefficient solved for the lift gives km2 = '
        f'{fx["implied_z_torque_constant"]:.6g} N/A (the file has '
        f'{report["parameters"]["z.torque_constant"]:g})')
    if 'polynomial_with_rounded' in fx:
        km2 = fx['implied_z_torque_constant_rounded']
        add(f'  det(sI - A) with km2 = {km2:g} beside the printed coefficients:')
        for p, o, q, d in zip(poly['powers'], fx['polynomial_with_rounded'], poly['paper'],
                              fx['relative_difference_paper_vs_rounded']):
            diff = 'both 0' if d is None else f'{d:+.3g}'
            add(f'  s^{p}  {o:14.6g}  {q:14.6g}   {diff}')
        add(f'  printed s^3 / computed s^3 = {fx["printed_s3_over_computed_s3"]:.6g}')
        add('  roots of the printed polynomial with the computed s^3: '
            + ', '.join(_fmt(r, 5) for r in fx['roots_of_printed_polynomial_with_computed_s3']))
        add(f'  eigenvalues of A with km2 = {km2:g}: '
            + ', '.join(_fmt(r, 5) for r in fx['eigenvalues_with_rounded'])
            + f' ({fx["verdict_with_rounded"]})')
    else:
        add(f'  {fx["note"]}')
    add('')
    st = report['stability']
    add(f'Stability of A: {st["verdict"].upper()}')
    add(f'  reason: {st["reason"]}')
    add(f'  tolerance: |Re| <= {st["tolerance_absolute"]:.3g} counts as on the axis '
        f'({st["tolerance_relative"]:g} x max(1, ||A||_2))')
    for line in st['explanation']:
        add(f'  {line}')
    add(f'  Paper: {st["paper_verdict"]}; that verdict of its printed roots is '
        f'{st["paper_roots_verdict"]!r}, but those roots are not eigenvalues of A.')
    add(f'  Input to position: {st["bibo_input_to_position"]}.')
    add('')
    ctrl = report['controllability']
    add(f'Controllability: rank {ctrl["rank"]} of {N_STATES} (balanced orthogonal staircase, '
        f'threshold {RANK_TOLERANCE:g} x norm, smallest kept {ctrl["staircase_margin"]:.2g}); PBH '
        f'test {"passes" if ctrl["pbh_full_rank"] else "FAILS"} at every eigenvalue; the '
        f'Kalman matrix [B AB ... A^8 B] has SVD rank {ctrl["whole_kalman"]["rank"]} at '
        "numpy's default threshold (sigma_min/sigma_max "
        f'{ctrl["whole_kalman"]["sigma_min_over_max"]:.2g}'
        + (': too badly scaled to use)' if ctrl['whole_kalman']['rank'] != ctrl['rank']
           else ')'))
    for name in AXES:
        e = ctrl['per_axis'][name]
        add(f'  {name}: rank {e["staircase"]}, Kalman rank {e["kalman"]["rank"]} (sigma_min/max '
            f'{e["kalman"]["sigma_min_over_max"]:.2g}), PBH rank {e["pbh"]["rank"]} '
            f'(worst relative sigma {e["pbh"]["min_relative_singular_value"]:.2g} at '
            f'{_fmt(e["pbh"]["at_eigenvalue"])})')
    for output_name, entry in report['observability'].items():
        add(f'Observability with C {output_name}: rank {entry["rank"]} of {N_STATES} '
            f'(staircase, smallest kept {entry["staircase_margin"]:.2g}); PBH '
            f'{"passes" if entry["pbh_full_rank"] else "FAILS"}; Kalman '
            f'SVD rank {entry["whole_kalman"]["rank"]} (sigma_min/max '
            f'{entry["whole_kalman"]["sigma_min_over_max"]:.2g})')
        for name in AXES:
            e = entry['per_axis'][name]
            add(f'  {name}: rank {e["staircase"]}, Kalman rank {e["kalman"]["rank"]}, PBH rank '
                f'{e["pbh"]["rank"]} '
                f'(worst relative sigma {e["pbh"]["min_relative_singular_value"]:.2g} at '
                f'{_fmt(e["pbh"]["at_eigenvalue"])})')
    add('')
    add('Static gains and step response at U = '
        + ' '.join(f'{v:g}' for v in report['inputs']) + ' V:')
    for name in AXES:
        g = report['static_gains'][name]
        s = report['step_response'][name]
        v = s['velocity']
        add(f'  {name}: terminal velocity {g["terminal_velocity_per_volt"]:.6g} m/s per V, '
            f'held current {g["held_current_per_volt"]:.6g} A per V '
            f'(force {g["held_force_per_volt"]:.6g} N per V)')
        add(f'     velocity rise 10-90 %: {_time(v["rise_time"])}, ramp lag {v["ramp_lag"]:.6g} s'
            f'; to the upper bound: {_time(s["time_to_upper_bound"]["time"])}'
            + (f' ({s["time_to_upper_bound"]["reason"]})'
               if s['time_to_upper_bound']['reason'] else ''))
        add(f'     to the paper\'s Y = {s["paper_output"]:g} V (q = '
            f'{s["position_of_paper_output"]:.6g} m): {_time(s["time_to_paper_output"]["time"])}'
            f'; final output {s["final_output"]:.6g} V')
        if 'weight' in g:
            add(f'     weight {g["weight"]:.6g} N; needs {g["current_to_hold"]:.6g} A = '
                f'{g["voltage_to_hold"]:.6g} V to hold; at the {g["voltage_limit"]:g} V limit '
                f'the motor gives {g["max_force_at_limit"]:.3g} N: '
                + ('CAN hold its own weight' if g['can_hold_own_weight']
                   else 'CANNOT hold its own weight')
                + ('' if g['torque_constant_to_hold_at_limit'] is None else
                   f' (holding at the limit needs km >= '
                   f'{g["torque_constant_to_hold_at_limit"]:.4g} N/A)'))
            add(f'     without the lower stop its steady velocity at {s["input"]:g} V would be '
                f'{g["free_steady_velocity_at_input"]:.4g} m/s, approached with time constant '
                f'{1.0 / g["velocity_damping_rate"]:.4g} s')
    if 'paper_experiment' in report:
        exp = report['paper_experiment']
        add('')
        add("Eq. 52 RMSE against the paper's constant final outputs "
            + ' '.join(f'{v:g}' for v in exp['reference_outputs'])
            + f' V (paper: e_u {report["paper"]["rmse"]["e_u"]}, e_y '
            f'{report["paper"]["rmse"]["e_y"]}):')
        for row in exp['windows']:
            add(f'  0..{row["T"]:g} s: e_y {row["e_y"]:.4f} (sample-and-hold '
                f'{row["e_y_zero_order_hold"]:.4f}), e_u {row["e_u"]:.4f}; Y(T) = '
                + ' '.join(f'{v:.4f}' for v in row['outputs_at_T']))
    return '\n'.join(out) + '\n'


def write_json_atomically(text: str, path: str) -> None:
    """Write ``text`` to ``path`` through a temporary file: complete or not at all."""
    atomic_write(path, lambda stream: stream.write(text))


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``analyze``."""
    parser = argparse.ArgumentParser(
        prog='transelevator analyze',
        description='Linear analysis of the transelevator model (Rubio et al. 2014) beside '
        "the paper's section 6.")
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='sim_node parameter file (default: config/transelevator.yaml)')
    parser.add_argument('--json', metavar='FILE.json', help='also write the report as JSON')
    parser.add_argument('--voltages', nargs=3, type=float, metavar=('U1', 'U2', 'U3'),
                        help="step inputs, V (default: the paper's 14 10 4)")
    parser.add_argument('--tol', type=float, default=VERDICT_TOLERANCE,
                        help=f'relative tolerance of the stability verdict '
                             f'(default {VERDICT_TOLERANCE:g})')
    parser.add_argument('--windows', nargs='*', type=float, metavar='T',
                        default=list(RMSE_WINDOWS),
                        help='windows 0..T (s) of the offline RMSE (default '
                             + ' '.join(f'{w:g}' for w in RMSE_WINDOWS) + '; none to skip)')
    parser.add_argument('--quiet', action='store_true', help='do not print the text report')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the analysis; return 0, or 2 on malformed input (one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        params, output_map, flat = load_params_file(args.params)
        limits = read_voltage_limit(flat, str(args.params or 'config/transelevator.yaml'))
        report = analyze(params, output_map, limits, args.voltages, args.tol, args.windows)
        if args.json:
            try:
                write_json_atomically(to_json(report), args.json)
            except OSError as exc:
                raise AnalysisError(f'cannot write {args.json}: {exc.strerror}') from None
        if not args.quiet:
            sys.stdout.write(format_report(report))
    except (AnalysisError, ConfigError, ModelError, InputError) as exc:
        parser.exit(2, f'analyze: error: {exc}\n')
    except BrokenPipeError:
        sys.stderr.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
