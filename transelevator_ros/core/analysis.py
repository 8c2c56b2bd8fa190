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
The linear analysis of the transelevator model as one report (a dict), without rclpy.

:func:`analyze` gathers, for a parameter set: A, B, C, F; eigenvalues from A (per axis and
together) with time constants; the stability verdict with its reason; controllability and
observability; static gains and step-response facts; the model beside section 6, Fig. 6 and
Table 2 of the paper; and, for given moves, the minimum time the model allows.  The pieces
live in :mod:`.stability`, :mod:`.axis_response`, :mod:`.paper_comparison` and
:mod:`.min_time`; ``transelevator analyze`` formats the report as text or JSON.
"""

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import paper
from .axis_response import (axis_closed_form_eigenvalues, static_gains, time_to_position,
                            velocity_rise_time)
from .min_time import minimum_time
from .model import N_INPUTS, N_STATES, TranselevatorModel
from .paper_comparison import (fig6_comparison, paper_experiment, paper_forensics,
                               paper_roots, polynomial_comparison, RMSE_WINDOWS)
from .params import AXES, TranselevatorParams
from .settings import SIM_SETTINGS
from .stability import (AnalysisError, ASYMPTOTICALLY_STABLE, controllability_matrix,
                        controllable_dimension, fmt_complex, kalman_rank, MARGINALLY_STABLE,
                        matrix_scale, observability_matrix, observable_dimension, pbh_rank,
                        RANK_TOLERANCE, stability_verdict, VERDICT_TOLERANCE)

Move = Tuple[str, float, float, Optional[float]]
"""A move for the minimum-time bound: (axis, q0 m, q1 m, voltage limit V or None)."""


def eigen_entries(values) -> List[Dict[str, Any]]:
    """Eigenvalues, slowest first, each with its time constant -1/Re and what it means."""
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


def eigenvalue_section(model: TranselevatorModel) -> Dict[str, Any]:
    """Eigenvalues of each 3x3 block and of A together, and each block's closed form."""
    params = model.params
    together = np.linalg.eigvals(model.A)
    per_axis = {}
    closed = {}
    for k, name in enumerate(AXES):
        per_axis[name] = eigen_entries(np.linalg.eigvals(model.axis_block(k)))
        closed[name] = [complex(v) for v in axis_closed_form_eigenvalues(
            params.axes[k], params.moved_mass(k))]
    union = sorted((e['value'] for name in AXES for e in per_axis[name]),
                   key=lambda v: (v.real, v.imag))
    mismatch = max(abs(u - v) for u, v in zip(
        union, sorted((complex(v) for v in together), key=lambda v: (v.real, v.imag))))
    return {'together': eigen_entries(together), 'per_axis': per_axis,
            'closed_form_per_axis': closed, 'max_difference_blocks_vs_together': mismatch}


def _explain(model: TranselevatorModel, axis_verdicts, subsystem_verdicts,
             near_integrators) -> List[str]:
    """Say in words what the eigenvalues mean for each axis."""
    lines = []
    for k, name in enumerate(AXES):
        ax = model.params.axes[k]
        if (axis_verdicts[name]['verdict'] == MARGINALLY_STABLE
                and subsystem_verdicts[name]['verdict'] == ASYMPTOTICALLY_STABLE):
            lines.append(f'{name}: the zero eigenvalue is the position integrating the '
                         'velocity (an integrator): the position is marginally stable, the '
                         '(velocity, current) pair asymptotically stable')
        else:
            lines.append(f'{name}: block {axis_verdicts[name]["verdict"]}, (velocity, current) '
                         f'{subsystem_verdicts[name]["verdict"]}')
        for item in (i for i in near_integrators if i['axis'] == name):
            rate = (ax.torque_constant * ax.back_emf_constant * ax.transmission
                    / (model.params.moved_mass(k) * ax.resistance))
            lines.append(
                f'{name}: eigenvalue {fmt_complex(item["eigenvalue"])} 1/s (tau '
                f'{item["time_constant"]:.4g} s = {item["time_constant"] / 3600.0:.3g} h, '
                f'{item["relative_to_norm"]:.2g} x ||A||) is numerically distinct from 0 but '
                'practically a second integrator: the back-emf damps the velocity only at '
                f'km kb thmax / (m R qmax) = {rate:.4g} 1/s, so over any experiment the '
                'velocity integrates the net force (km i - m g_axis) / m: without the end '
                'stops a constant net force accelerates the axis for hours (a double '
                'integrator; on the lift, a free fall), with them it ends on a stop')
    return lines


def stability_section(model: TranselevatorModel, tol: float) -> Dict[str, Any]:
    """Return the verdict of A, of each block and of each (velocity, current) pair."""
    verdict = stability_verdict(model.A, tol)
    scale = matrix_scale(model.A)
    radius = math.sqrt(tol) * scale
    axis_verdicts, subsystem_verdicts, near_integrators = {}, {}, []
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
    return {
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
        'explanation': _explain(model, axis_verdicts, subsystem_verdicts, near_integrators),
        'paper_verdict': 'not guaranteed to be stable (its printed roots '
                         + ', '.join(fmt_complex(r, 5) for r in paper.SECTION6_ROOTS
                                     if r.real > 0.0) + ' have positive real parts)',
        'paper_roots_verdict': stability_verdict(np.diag(paper.SECTION6_ROOTS), tol).verdict,
        'bibo_input_to_position': 'not BIBO stable: each position integrates its velocity, '
                                  'so a constant voltage gives a ramp (bounded only by the '
                                  'end stops)',
    }


def _rank_entry(a, m, side: str) -> Dict[str, Any]:
    """Staircase, PBH and Kalman ranks of one (A, B) or (A, C) pair."""
    if side == 'input':
        dim, margins = controllable_dimension(a, m)
        kalman = controllability_matrix(a, m)
    else:
        dim, margins = observable_dimension(a, m)
        kalman = observability_matrix(a, m)
    return {'staircase': dim, 'staircase_margin': min(margins),
            'pbh': pbh_rank(a, m, side), 'kalman': kalman_rank(kalman)}


def _ranks(model: TranselevatorModel, side: str, m: np.ndarray) -> Dict[str, Any]:
    whole = _rank_entry(model.A, m, side)
    entry = {'whole_staircase': whole['staircase'], 'staircase_margin': whole['staircase_margin'],
             'staircase_tolerance': RANK_TOLERANCE, 'whole_pbh': whole['pbh'],
             'whole_kalman': whole['kalman'], 'per_axis': {}}
    for k, name in enumerate(AXES):
        rows = slice(3 * k, 3 * k + 3)
        part = m[rows, k:k + 1] if side == 'input' else m[k:k + 1, rows]
        axis_entry = _rank_entry(model.axis_block(k), part, side)
        del axis_entry['staircase_margin']
        entry['per_axis'][name] = axis_entry
    entry['rank'] = entry['whole_staircase']
    entry['pbh_full_rank'] = entry['whole_pbh']['rank'] == N_STATES
    return entry


def rank_sections(model: TranselevatorModel) -> Tuple[Dict[str, Any], Dict[str, Any]]:
    """Return the controllability from B and the observability from each output map."""
    observability = {name: _ranks(model, 'output', model.output_matrix(name))
                     for name in ('sensor', 'printed')}
    return _ranks(model, 'input', model.B), observability


def step_section(model: TranselevatorModel, voltages: Sequence[float]) -> Dict[str, Any]:
    """Per axis, the step response to ``voltages`` from rest at the lower stop."""
    steps = {}
    for k, name in enumerate(AXES):
        ax = model.params.axes[k]
        to_bound = time_to_position(model, k, voltages[k], ax.travel)
        target = paper.FIG6_FINAL_OUTPUTS[k] / model.C[k, 3 * k]
        if target > ax.travel:
            to_paper = {'time': None, 'release_time': None,
                        'reason': 'above the full-travel output '
                                  f'{model.C[k, 3 * k] * ax.travel:.6g} V'}
        else:
            to_paper = time_to_position(model, k, voltages[k], target)
        final_q = ax.travel if to_bound['time'] is not None else 0.0
        steps[name] = {
            'input': voltages[k],
            'velocity': velocity_rise_time(ax, model.params.moved_mass(k)),
            'time_to_upper_bound': to_bound,
            'paper_output': paper.FIG6_FINAL_OUTPUTS[k],
            'position_of_paper_output': target,
            'time_to_paper_output': to_paper,
            'final_output': model.C[k, 3 * k] * final_q,
            'full_travel_output': model.C[k, 3 * k] * ax.travel,
        }
    return steps


def minimum_time_section(params: TranselevatorParams, moves: Sequence[Move],
                         limits: Sequence[float]) -> List[Dict[str, Any]]:
    """Return the minimum time of each move (limit None: the axis' voltage limit)."""
    entries = []
    for axis, q0, q1, limit in moves:
        if axis not in AXES:
            raise AnalysisError(f'move axis must be one of {", ".join(AXES)}, got {axis!r}')
        if limit is None:
            limit = limits[AXES.index(axis)]
        result = minimum_time(params, axis, q0, q1, limit)
        entry = result._asdict()
        entry['segments'] = [{'duration': d, 'voltage': u} for d, u in result.segments]
        entries.append(entry)
    return entries


def _checked(name: str, values, default, minimum: float = -math.inf) -> List[float]:
    values = [float(v) for v in (default if values is None else values)]
    if len(values) != N_INPUTS or not all(math.isfinite(v) and v >= minimum for v in values):
        bound = '' if minimum == -math.inf else f' >= {minimum:g}'
        raise AnalysisError(f'{name} must be 3 finite numbers{bound}, got {values}')
    return values


def analyze(params: TranselevatorParams = None, output_map: str = 'sensor',
            voltage_limit: Sequence[float] = None, voltages: Sequence[float] = None,
            tol: float = VERDICT_TOLERANCE, windows: Sequence[float] = RMSE_WINDOWS,
            moves: Sequence[Move] = ()) -> Dict[str, Any]:
    """
    Build the whole analysis as a dict (complex numbers as complex; JSON: tools.analyze).

    :param params: physical parameters (Table 1 by default)
    :param output_map: the output map the model uses ('sensor' or 'printed')
    :param voltage_limit: per-axis |U| limit, V (default: SIM_SETTINGS' 24 V)
    :param voltages: the step inputs, V (default: the paper's 14 10 4)
    :param tol: relative tolerance of the stability verdict
    :param windows: windows 0..T (s) of the offline RMSE; empty to skip the simulation
    :param moves: moves (axis, q0, q1, limit or None) whose minimum time is computed
    :raises AnalysisError: a malformed limit, voltage, tolerance, window or move
    """
    model = TranselevatorModel(params, output_map)
    params = model.params
    limits = _checked('voltage_limit', voltage_limit, SIM_SETTINGS['voltage_limit'].default,
                      0.0)
    voltages = _checked('voltages', voltages, paper.EXPERIMENT_INPUTS)
    report: Dict[str, Any] = {
        'parameters': params.to_flat(), 'output_map': output_map,
        'voltage_limit': limits, 'inputs': voltages,
        'matrices': {'A': model.A, 'B': model.B, 'F': model.F, 'C': model.C,
                     'C_sensor': model.output_matrix('sensor'),
                     'C_printed': model.output_matrix('printed')},
    }
    report['stability'] = stability_section(model, tol)
    report['eigenvalues'] = eigenvalue_section(model)
    report['characteristic_polynomial'] = polynomial_comparison(model)
    report['paper_roots'] = paper_roots()
    report['paper_forensics'] = paper_forensics(params, output_map, tol)
    report['controllability'], report['observability'] = rank_sections(model)
    report['static_gains'] = {name: static_gains(model, k, limits[k], voltages[k])
                              for k, name in enumerate(AXES)}
    report['step_response'] = step_section(model, voltages)
    report['fig6'] = fig6_comparison(model, report['step_response'])
    if windows:
        report['paper_experiment'] = paper_experiment(model, voltages, windows)
    if moves:
        report['minimum_time'] = minimum_time_section(params, moves, limits)
    report['paper'] = {'final_outputs': list(paper.FIG6_FINAL_OUTPUTS),
                       'inputs': list(paper.EXPERIMENT_INPUTS),
                       'rmse': dict(paper.TABLE2_RMSE),
                       'polynomial': list(paper.SECTION6_POLYNOMIAL),
                       'roots': list(paper.SECTION6_ROOTS)}
    return report
