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
The model beside what the paper prints: section 6's polynomial and roots, Fig. 6, Table 2.

The paper's numbers come from :mod:`transelevator_ros.core.paper` only.  Section 6 prints
det(sI - A) and its roots; :func:`paper_forensics` finds which lift constant km2 the printed
coefficients imply (Table 1's 1e3) and what the misprinted s^3 coefficient does to the
roots.  :func:`paper_experiment` scores the model under the paper's constant inputs with
eq. 52 (:func:`transelevator_ros.core.metrics.rmse`) against the final outputs of Fig. 6.
"""

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import paper
from .axis_response import axis_characteristic_polynomial
from .discrete import DiscreteModel
from .metrics import make_signal, NS_PER_S, rmse, value_at
from .model import N_INPUTS, N_STATES, TranselevatorModel
from .params import AXES, ParameterError, TranselevatorParams
from .stability import AnalysisError, stability_verdict

RMSE_WINDOWS = (1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0)
"""Windows 0..T (s) of the offline eq. 52 RMSE against the paper's constant final outputs."""

RMSE_DT = 1e-3
"""Step (s) of the offline simulation behind the RMSE (exact ZOH with end stops)."""

MAX_WINDOW = 3600.0
"""Longest RMSE window (s)."""


def relative_difference(ours: float, theirs: float) -> Optional[float]:
    """(theirs - ours) / |ours|; None when both are 0; relative to |theirs| when ours is 0."""
    if ours == 0.0 and theirs == 0.0:
        return None
    return (theirs - ours) / max(abs(ours), abs(theirs)) if ours == 0.0 else (
        (theirs - ours) / abs(ours))


def match_roots(reference: Sequence[complex], values: Sequence[complex]
                ) -> List[Tuple[complex, complex]]:
    """Pair each reference root with the nearest unused value (greedy)."""
    left = list(values)
    pairs = []
    for ref in reference:
        k = int(np.argmin([abs(v - ref) for v in left]))
        pairs.append((ref, left.pop(k)))
    return pairs


def closed_form_polynomial(params: TranselevatorParams) -> np.ndarray:
    """det(sI - A), s^9 .. s^0: the product of the three axes' closed forms (moved masses)."""
    poly = np.array([1.0])
    for k, ax in enumerate(params.axes):
        poly = np.polymul(poly, axis_characteristic_polynomial(ax, params.moved_mass(k)))
    return poly


def implied_torque_constant(params: TranselevatorParams,
                            coefficient: float = paper.SECTION6_POLYNOMIAL[5],
                            axis: int = 1) -> float:
    """
    Return the km of axis ``axis`` for which det(sI - A) has the given s^4 coefficient.

    With each block ``s (s^2 + a_i s + b_i)``, the s^4 coefficient of the 9th-degree
    polynomial is ``sum_i a_i b_j b_k`` (j, k the other two axes), linear in the block's
    ``b = km kb thmax / (m L qmax)``; solved for it with the other axes as given.  Applied to
    the paper's printed s^4 coefficient with Table 1's x and y, it gives the lift's km that
    the paper's section 6 used.
    """
    polys = [axis_characteristic_polynomial(ax, params.moved_mass(k))
             for k, ax in enumerate(params.axes)]
    a = [p[1] for p in polys]
    b = [p[2] for p in polys]
    j, k = [n for n in range(N_INPUTS) if n != axis]
    stiffness = (coefficient - a[axis] * b[j] * b[k]) / (a[j] * b[k] + a[k] * b[j])
    ax = params.axes[axis]
    return float(stiffness * params.moved_mass(axis) * ax.inductance * ax.travel
                 / (ax.back_emf_constant * ax.pot_max_angle))


def polynomial_comparison(model: TranselevatorModel) -> Dict[str, Any]:
    """det(sI - A) from the eigenvalues and in closed form, beside the printed coefficients."""
    closed = closed_form_polynomial(model.params)
    return {
        'powers': list(range(N_STATES, -1, -1)),
        'from_eigenvalues': np.real_if_close(np.poly(model.A), tol=1000).real,
        'closed_form': closed,
        'paper': list(paper.SECTION6_POLYNOMIAL),
        'relative_difference_paper_vs_ours': [
            relative_difference(float(o), float(p))
            for o, p in zip(closed, paper.SECTION6_POLYNOMIAL)],
    }


def paper_roots() -> Dict[str, Any]:
    """Return the printed roots beside the roots of the printed coefficients."""
    pairs = match_roots(paper.SECTION6_ROOTS,
                        [complex(r) for r in np.roots(paper.SECTION6_POLYNOMIAL)])
    return {
        'printed': list(paper.SECTION6_ROOTS),
        'recomputed_from_printed_coefficients': [r for _, r in pairs],
        'relative_difference': [abs(r - p) / abs(p) if p != 0 else abs(r) for p, r in pairs],
    }


def paper_forensics(params: TranselevatorParams, output_map: str, tol: float
                    ) -> Dict[str, Any]:
    """Find the lift km that the printed polynomial implies, and the model it gives."""
    km_implied = implied_torque_constant(params)
    rounded = float(f'{km_implied:.1g}')
    section: Dict[str, Any] = {
        'implied_z_torque_constant': km_implied,
        'implied_z_torque_constant_rounded': rounded,
        'method': f'the printed s^4 coefficient {paper.SECTION6_POLYNOMIAL[5]:.5g} solved for '
                  'the lift block (x, y from the parameter file); then det(sI - A) with that '
                  'km2 rounded to one significant digit, beside the printed coefficients',
    }
    try:
        rounded_params = params.with_flat({'z.torque_constant': rounded})
    except ParameterError as exc:
        section['note'] = f'not a physical km for these parameters: {exc}'
        return section
    poly = closed_form_polynomial(rounded_params)
    rounded_model = TranselevatorModel(rounded_params, output_map)
    corrected = list(paper.SECTION6_POLYNOMIAL)
    corrected[6] = float(poly[6])
    section.update({
        'polynomial_with_rounded': poly,
        'relative_difference_paper_vs_rounded': [
            relative_difference(float(o), float(p))
            for o, p in zip(poly, paper.SECTION6_POLYNOMIAL)],
        'printed_s3_over_computed_s3': paper.SECTION6_POLYNOMIAL[6] / float(poly[6]),
        'eigenvalues_with_rounded': sorted(
            (complex(v) for v in np.linalg.eigvals(rounded_model.A)),
            key=lambda v: (v.real, v.imag)),
        'verdict_with_rounded': stability_verdict(rounded_model.A, tol).verdict,
        'roots_of_printed_polynomial_with_computed_s3': sorted(
            (complex(r) for r in np.roots(corrected)), key=lambda v: (v.real, v.imag)),
    })
    return section


def check_windows(windows: Sequence[float]) -> List[float]:
    """Return the RMSE windows as floats, or raise for one that is not a whole step count."""
    checked = []
    for window in windows:
        window = float(window)
        if not math.isfinite(window) or window <= 0.0 or window > MAX_WINDOW or abs(
                round(window / RMSE_DT) * RMSE_DT - window) > 1e-9:
            raise AnalysisError(f'RMSE window must be a multiple of {RMSE_DT} s in (0, '
                                f'{MAX_WINDOW:g}] s, got {window!r}')
        checked.append(window)
    return checked


def _signals(prefix: str, stamps: np.ndarray, series: np.ndarray, n: int):
    """One metrics Signal per column of ``series``, samples 0..n."""
    return [make_signal(f'{prefix}{k + 1}', stamps[:n + 1], series[:n + 1, k])
            for k in range(series.shape[1])]


def paper_experiment(model: TranselevatorModel, voltages: Sequence[float],
                     windows: Sequence[float]) -> Dict[str, Any]:
    """
    Eq. 52 of the model under the paper's constant inputs, against Fig. 6's final outputs.

    The model runs from rest at 0 (exact ZOH with end stops, :data:`RMSE_DT`); the reference
    is the paper's constant outputs (and inputs), held from t = 0.  Each window 0..T is scored
    by :func:`transelevator_ros.core.metrics.rmse` (samples held, exact integral).
    """
    windows = check_windows(windows)
    steps = int(round(max(windows) / RMSE_DT))
    u = np.tile(np.asarray(voltages, dtype=float), (steps + 1, 1))
    states = DiscreteModel(model, RMSE_DT).simulate(model.initial_state(), u[:-1])
    outputs = model.output(states)
    stamps = np.arange(steps + 1, dtype=np.int64) * int(round(RMSE_DT * NS_PER_S))
    reference_y = [make_signal(f'Y{k + 1}r', [0], [v])
                   for k, v in enumerate(paper.FIG6_FINAL_OUTPUTS)]
    reference_u = [make_signal(f'U{k + 1}r', [0], [v])
                   for k, v in enumerate(paper.EXPERIMENT_INPUTS)]
    rows = []
    for window in windows:
        n = int(round(window / RMSE_DT))
        measured_y = _signals('Y', stamps, outputs, n)
        e_y = rmse(reference_y, measured_y)
        e_u = rmse(reference_u, _signals('U', stamps, u, n))
        rows.append({
            'T': window, 'e_y': e_y.rmse, 'e_u': e_u.rmse,
            'e_y_per_channel': list(e_y.per_channel),
            'outputs_at_T': [float(value_at(s, stamps[n])) for s in measured_y],
        })
    return {
        'reference_outputs': list(paper.FIG6_FINAL_OUTPUTS),
        'reference_inputs': list(paper.EXPERIMENT_INPUTS),
        'inputs': [float(v) for v in voltages],
        'dt': RMSE_DT,
        'method': 'eq. 52 (metrics.rmse: samples held, exact integral) over 0..T; reference '
                  "= the paper's constant final outputs of Fig. 6 and its inputs, held from "
                  't = 0 (no measured time series is printed); model = exact ZOH with end '
                  'stops from rest at 0 under constant inputs',
        'windows': rows,
    }


def fig6_comparison(model: TranselevatorModel, steps: Dict[str, Any]) -> Dict[str, Any]:
    """Per channel: the paper's final output, ours, and when ours passes the paper's value."""
    table = {}
    for k, name in enumerate(AXES):
        step = steps[name]
        table[name] = {
            'paper_final_output': paper.FIG6_FINAL_OUTPUTS[k],
            'final_output': step['final_output'],
            'final_minus_paper': step['final_output'] - paper.FIG6_FINAL_OUTPUTS[k],
            'passes_paper_output_at': step['time_to_paper_output']['time'],
            'reaches_upper_stop_at': step['time_to_upper_bound']['time'],
        }
    return table
