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
Stability verdict and rank tests of a linear system ``x' = A x + B u, y = C x`` (numpy only).

No rclpy and nothing specific to the transelevator: :func:`stability_verdict` classifies any
square matrix (asymptotically stable, marginally stable, unstable, with its reason); the rank
tests (balanced orthogonal staircase, PBH, Kalman matrix) decide controllability and
observability.  :mod:`transelevator_ros.core.analysis` applies them to the model.
"""

import math
from typing import Any, Dict, List, NamedTuple, Optional, Tuple

import numpy as np
from scipy.linalg import matrix_balance

VERDICT_TOLERANCE = 1e-10
"""Relative tolerance of the stability verdict (times max(1, ||A||_2), see stability_verdict)."""

RANK_TOLERANCE = 1e-10
"""Relative threshold of the staircase rank (times ||[A, B]||_2 after balancing)."""

ASYMPTOTICALLY_STABLE = 'asymptotically stable'
MARGINALLY_STABLE = 'marginally stable'
UNSTABLE = 'unstable'


class AnalysisError(ValueError):
    """An input to the analysis is malformed (a matrix shape, a voltage, a window, a move)."""


def fmt_complex(value: complex, digits: int = 6) -> str:
    """Return ``value`` as ``a`` or ``a+bi`` with ``digits`` significant digits."""
    value = complex(value)
    if value.imag == 0.0:
        return f'{value.real:.{digits}g}'
    return f'{value.real:.{digits}g}{value.imag:+.{digits}g}i'


def _square(a) -> np.ndarray:
    a = np.array(a, dtype=complex if np.iscomplexobj(a) else float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] == 0:
        raise AnalysisError(f'state matrix must be square and non-empty, got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise AnalysisError('state matrix must be finite')
    return a


class Verdict(NamedTuple):
    """Stability of ``x' = A x``: verdict, reason, and the on-axis eigenvalue clusters."""

    verdict: str
    reason: str
    tolerance: float
    clusters: Tuple[Tuple[complex, int, int], ...]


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
        return Verdict(UNSTABLE, f'eigenvalue {fmt_complex(worst)} has a positive real part '
                       f'(> {axis_tol:.3g}): its mode grows as exp({worst.real:.6g} t)',
                       axis_tol, ())
    on_axis = eig[np.abs(eig.real) <= axis_tol]
    if on_axis.size == 0:
        return Verdict(ASYMPTOTICALLY_STABLE, f'every eigenvalue has Re < -{axis_tol:.3g}; the '
                       f'slowest, {fmt_complex(worst)}, decays with time constant '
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
    listing = ', '.join(f'{fmt_complex(c)} (algebraic {alg}, geometric {geo})'
                        for c, alg, geo in clusters)
    defective = [(c, alg, geo) for c, alg, geo in clusters if geo < alg]
    if defective:
        c, alg, geo = defective[0]
        return Verdict(UNSTABLE, f'eigenvalue {fmt_complex(c)} on the imaginary axis is not '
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
