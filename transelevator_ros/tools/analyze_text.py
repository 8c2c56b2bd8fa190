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

"""The text form of the ``transelevator analyze`` report (see docs/analyze.md)."""

from typing import Any, Callable, Dict, List, Optional

import numpy as np

from ..core.model import N_STATES
from ..core.params import AXES
from ..core.stability import fmt_complex, RANK_TOLERANCE

Lines = List[str]


def _matrix_text(m) -> Lines:
    return ['  ' + ' '.join(f'{v + 0.0:11.5g}' for v in row) for row in np.atleast_2d(m)]


def _time(value: Optional[float]) -> str:
    return 'never' if value is None else f'{value:.6g} s'


def _diff(d: Optional[float]) -> str:
    return 'both 0' if d is None else f'{d:+.3g}'


def _matrices(report: Dict[str, Any]) -> Lines:
    mats = report['matrices']
    out = [f'Transelevator model analysis (output map {report["output_map"]!r}; km2 = '
           f'{report["parameters"]["z.torque_constant"]:g} N/A, payload '
           f'{report["parameters"]["payload_mass"]:g} kg)', '',
           "State X = [x, x', i1, z, z', i2, y, y', i3], X' = A X + B U + F, Y = C X"]
    for key in ('A', 'B'):
        out += [f'{key} ='] + _matrix_text(mats[key])
    out += ['F^T ='] + _matrix_text(mats['F'])
    out += [f'C ({report["output_map"]}) ='] + _matrix_text(mats['C'])
    other = 'printed' if report['output_map'] == 'sensor' else 'sensor'
    return out + [f'C ({other}) ='] + _matrix_text(mats[f'C_{other}'])


def _eigenvalues(report: Dict[str, Any]) -> Lines:
    eig = report['eigenvalues']
    out = ['Eigenvalues of A (numpy.linalg.eigvals of each 3x3 block; time constant -1/Re):']
    for name in AXES:
        items = ', '.join(
            fmt_complex(e['value']) + ('' if e['time_constant'] is None
                                       else f' (tau {e["time_constant"]:.4g} s)')
            for e in eig['per_axis'][name])
        out.append(f'  {name}: {items}')
    out.append('  all 9 together agree with the blocks to '
               f'{eig["max_difference_blocks_vs_together"]:.2g}')
    return out


def _polynomial(report: Dict[str, Any]) -> Lines:
    poly = report['characteristic_polynomial']
    out = ['Characteristic polynomial det(sI - A): ours (closed form) vs the paper (section 6)',
           '  power          ours           paper   rel. diff']
    for p, o, q, d in zip(poly['powers'], poly['closed_form'], poly['paper'],
                          poly['relative_difference_paper_vs_ours']):
        out.append(f'  s^{p}  {o:14.6g}  {q:14.6g}   {_diff(d)}')
    roots = report['paper_roots']
    out.append("Paper's printed roots vs the roots of its printed polynomial (numpy.roots):")
    for p, r, d in zip(roots['printed'], roots['recomputed_from_printed_coefficients'],
                       roots['relative_difference']):
        out.append(f'  {fmt_complex(p):>18}  {fmt_complex(r, 8):>26}   rel. diff {d:.2g}')
    fx = report['paper_forensics']
    out.append(f'The printed s^4 coefficient solved for the lift gives km2 = '
               f'{fx["implied_z_torque_constant"]:.6g} N/A (the file has '
               f'{report["parameters"]["z.torque_constant"]:g})')
    if 'polynomial_with_rounded' not in fx:
        return out + [f'  {fx["note"]}']
    km2 = fx['implied_z_torque_constant_rounded']
    out.append(f'  printed s^3 / det(sI - A) s^3 with km2 = {km2:g}: '
               f'{fx["printed_s3_over_computed_s3"]:.6g} (the s^3 misprint)')
    out.append('  roots of the printed polynomial with the computed s^3: '
               + ', '.join(fmt_complex(r, 5)
                           for r in fx['roots_of_printed_polynomial_with_computed_s3']))
    out.append(f'  eigenvalues of A with km2 = {km2:g}: '
               + ', '.join(fmt_complex(r, 5) for r in fx['eigenvalues_with_rounded'])
               + f' ({fx["verdict_with_rounded"]})')
    return out


def _stability(report: Dict[str, Any]) -> Lines:
    st = report['stability']
    out = [f'Stability of A: {st["verdict"].upper()}', f'  reason: {st["reason"]}',
           f'  tolerance: |Re| <= {st["tolerance_absolute"]:.3g} counts as on the axis '
           f'({st["tolerance_relative"]:g} x max(1, ||A||_2))']
    out += [f'  {line}' for line in st['explanation']]
    out.append(f'  Paper: {st["paper_verdict"]}; that verdict of its printed roots is '
               f'{st["paper_roots_verdict"]!r}, but those roots are not eigenvalues of A.')
    return out + [f'  Input to position: {st["bibo_input_to_position"]}.']


def _axis_ranks(entry: Dict[str, Any]) -> Lines:
    out = []
    for name in AXES:
        e = entry['per_axis'][name]
        out.append(f'  {name}: rank {e["staircase"]}, Kalman rank {e["kalman"]["rank"]} '
                   f'(sigma_min/max {e["kalman"]["sigma_min_over_max"]:.2g}), PBH rank '
                   f'{e["pbh"]["rank"]} (worst relative sigma '
                   f'{e["pbh"]["min_relative_singular_value"]:.2g} at '
                   f'{fmt_complex(e["pbh"]["at_eigenvalue"])})')
    return out


def _ranks(report: Dict[str, Any]) -> Lines:
    ctrl = report['controllability']
    kalman = ctrl['whole_kalman']
    out = [f'Controllability: rank {ctrl["rank"]} of {N_STATES} (balanced orthogonal '
           f'staircase, threshold {RANK_TOLERANCE:g} x norm, smallest kept '
           f'{ctrl["staircase_margin"]:.2g}); PBH test '
           f'{"passes" if ctrl["pbh_full_rank"] else "FAILS"} at every eigenvalue; the Kalman '
           f'matrix [B AB ... A^8 B] has SVD rank {kalman["rank"]} at numpy\'s default '
           f'threshold (sigma_min/sigma_max {kalman["sigma_min_over_max"]:.2g}'
           + (': too badly scaled to use)' if kalman['rank'] != ctrl['rank'] else ')')]
    out += _axis_ranks(ctrl)
    for output_name, entry in report['observability'].items():
        out.append(f'Observability with C {output_name}: rank {entry["rank"]} of {N_STATES} '
                   f'(staircase, smallest kept {entry["staircase_margin"]:.2g}); PBH '
                   f'{"passes" if entry["pbh_full_rank"] else "FAILS"}; Kalman SVD rank '
                   f'{entry["whole_kalman"]["rank"]} (sigma_min/max '
                   f'{entry["whole_kalman"]["sigma_min_over_max"]:.2g})')
        out += _axis_ranks(entry)
    return out


def _gravity_lines(g: Dict[str, Any], step_input: float) -> Lines:
    holds = 'CAN hold its own weight' if g['can_hold_own_weight'] else (
        'CANNOT hold its own weight')
    needs = '' if g['torque_constant_to_hold_at_limit'] is None else (
        f' (holding at the limit needs km >= {g["torque_constant_to_hold_at_limit"]:.4g} N/A)')
    payload = g['max_payload_at_limit']
    payload = f'{payload:.4g} kg' if payload >= 0.0 else 'none'
    return [f'     weight {g["weight"]:.6g} N; needs {g["current_to_hold"]:.6g} A = '
            f'{g["voltage_to_hold"]:.6g} V to hold; at the {g["voltage_limit"]:g} V limit the '
            f'motor gives {g["max_force_at_limit"]:.4g} N: {holds}{needs}; payload it holds '
            f'there: {payload}',
            f'     without the lower stop its steady velocity at {step_input:g} V would be '
            f'{g["free_steady_velocity_at_input"]:.4g} m/s, approached with time constant '
            f'{1.0 / g["velocity_damping_rate"]:.4g} s']


def _steps(report: Dict[str, Any]) -> Lines:
    out = ['Static gains and step response at U = '
           + ' '.join(f'{v:g}' for v in report['inputs']) + ' V (from rest at 0):']
    for name in AXES:
        g = report['static_gains'][name]
        s = report['step_response'][name]
        to_bound = s['time_to_upper_bound']
        out.append(f'  {name}: terminal velocity {g["terminal_velocity_per_volt"]:.6g} m/s per '
                   f'V, held current {g["held_current_per_volt"]:.6g} A per V (force '
                   f'{g["held_force_per_volt"]:.6g} N per V)')
        out.append(f'     velocity rise 10-90 %: {_time(s["velocity"]["rise_time"])}, ramp lag '
                   f'{s["velocity"]["ramp_lag"]:.6g} s; to the upper bound: '
                   f'{_time(to_bound["time"])}'
                   + (f' ({to_bound["reason"]})' if to_bound['reason'] else ''))
        if 'weight' in g:
            out += _gravity_lines(g, s['input'])
    return out


def _fig6(report: Dict[str, Any]) -> Lines:
    out = ["Fig. 6 per channel: the paper's final output, ours (constant inputs, from rest "
           "at 0), and when ours passes the paper's:"]
    for k, name in enumerate(AXES):
        row = report['fig6'][name]
        stop = row['reaches_upper_stop_at']
        stop = 'never reaches its upper stop' if stop is None else (
            f'on its upper stop from {_time(stop)}')
        passes = row['passes_paper_output_at']
        passes = 'never passes it' if passes is None else f'passes it at {_time(passes)}'
        out.append(f'  Y{k + 1} ({name}): paper {row["paper_final_output"]:g} V; ours ends at '
                   f'{row["final_output"]:.6g} V ({row["final_minus_paper"]:+.4g} V), '
                   f'{stop}; {passes}')
    return out


def _experiment(report: Dict[str, Any]) -> Lines:
    if 'paper_experiment' not in report:
        return []
    exp = report['paper_experiment']
    out = ["Eq. 52 RMSE against the paper's constant final outputs "
           + ' '.join(f'{v:g}' for v in exp['reference_outputs'])
           + f' V (paper: e_u {report["paper"]["rmse"]["e_u"]}, e_y '
           f'{report["paper"]["rmse"]["e_y"]}, against its measured series):']
    for row in exp['windows']:
        out.append(f'  0..{row["T"]:g} s: e_y {row["e_y"]:.4f} (per channel '
                   + ' '.join(f'{v:.4f}' for v in row['e_y_per_channel'])
                   + f'), e_u {row["e_u"]:.4f}; Y(T) = '
                   + ' '.join(f'{v:.4f}' for v in row['outputs_at_T']))
    return out


def _minimum_time(report: Dict[str, Any]) -> Lines:
    if 'minimum_time' not in report:
        return []
    out = ['Minimum time of each move, rest to rest (time-optimal bang-bang input):']
    for m in report['minimum_time']:
        out.append(f'  {m["axis"]} {m["q0"]:g} -> {m["q1"]:g} m, |U| <= '
                   f'{m["voltage_limit"]:g} V: T = {m["time"]:.6g} s')
        if not m['segments']:
            continue
        pieces = ', '.join(f'{s["voltage"]:+.6g} V for {s["duration"]:.6g} s'
                           for s in m['segments'])
        error = m['final_state_error']
        out.append(f'     input {pieces}; then {m["holding_voltage"]:.6g} V holds it')
        out.append(f'     switches at {m["switching_times"][0]:.9g} s and '
                   f'{m["switching_times"][1]:.9g} s; peak speed {m["peak_speed"]:.4g} m/s; '
                   f'error at T {error[0]:.2g} m, {error[1]:.2g} m/s, {error[2]:.2g} A'
                   + ('' if m['inside_travel'] else '; LEAVES THE TRAVEL (the stops would act)'))
    return out


SECTIONS: List[Callable[[Dict[str, Any]], Lines]] = [
    _matrices, _eigenvalues, _polynomial, _stability, _ranks, _steps, _fig6, _experiment,
    _minimum_time]
"""The text report's sections, in order (empty sections are left out)."""


def format_report(report: Dict[str, Any]) -> str:
    """Return the report as readable text."""
    blocks = [section(report) for section in SECTIONS]
    return '\n\n'.join('\n'.join(block) for block in blocks if block) + '\n'
