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

"""What ``transelevator identify`` writes: the params YAML, the JSON report, text, figure."""

import math
from typing import Any, Dict

import numpy as np
import yaml

from ..core.calibration import Calibration
from ..core.params import AXES, TranselevatorParams


def params_yaml(params: TranselevatorParams, header: str) -> str:
    """Return a ``/**: ros__parameters:`` file of every physical parameter (sim_node, simulate)."""
    tree: Dict[str, Any] = {}
    for name, value in params.to_flat().items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = float(value)
    tree['output_map'] = 'sensor'
    comments = ''.join(f'# {line}\n' for line in header.splitlines())
    return comments + yaml.safe_dump({'/**': {'ros__parameters': tree}}, sort_keys=False)


def _finite(value: float):
    return float(value) if math.isfinite(value) else None


def _measure(measure) -> Dict[str, Any]:
    return {'e_y': measure.rmse, 'per_channel': dict(zip(('Y1', 'Y2', 'Y3'),
                                                         measure.per_channel))}


def report_dict(cal: Calibration, data: str, held) -> Dict[str, Any]:
    """Return the JSON report: per axis the combinations, SEs, correlations, solved fields."""
    recording = cal.recording
    axes = {}
    for name, result in cal.axes.items():
        fit = result.fit
        axes[name] = {
            'identifiable': [e.name for e in result.estimates.values()],
            'combinations': {
                e.name: {'symbol': e.symbol, 'unit': e.unit, 'estimate': e.value,
                         'start': e.start, 'standard_error': e.standard_error,
                         'relative_standard_error': _finite(e.standard_error / e.value),
                         'most_correlated_with': cal.axes[name].estimates[
                             e.correlated_with].name, 'correlation': e.correlation}
                for e in result.estimates.values()},
            'derived': {key: {'estimate': v, 'standard_error': s}
                        for key, (v, s) in result.derived.items()},
            'solved_parameters': result.solved,
            'upper_stop_reached': result.upper_stop,
            'initial_output': fit.y0,
            'noise_std': fit.sigma,
            'simulations': fit.evaluations,
        }
    not_fitted = [a for a in AXES if a not in cal.axes]
    return {
        'data': data,
        'samples': int(recording.obs_index.shape[0]),
        'step': recording.dt,
        'duration': recording.steps * recording.dt,
        'axes': axes,
        'axes_not_identified': not_fitted,
        'held_parameters': sorted(held),
        'held_note': ('every parameter not in solved_parameters keeps its given value '
                      '(--params, --fix, Table 1 otherwise); only the combinations listed '
                      'under identifiable are determined by the pot voltage'),
        'e_y_before': _measure(cal.e_y_before),
        'e_y_after': _measure(cal.e_y_after),
        'parameters': cal.params.to_flat(),
    }


def report_text(cal: Calibration) -> str:
    """Return a readable summary for stdout."""
    lines = []
    for name, result in cal.axes.items():
        lines.append(f'axis {name} (noise {1000 * result.fit.sigma:.3g} mV, '
                     f'{result.fit.evaluations} simulations):')
        for e in result.estimates.values():
            rel = 100 * e.standard_error / e.value
            lines.append(f'  {e.name:<24s} {e.value:12.6g} {e.unit:<10s} +- {rel:.3g} % '
                         f'(start {e.start:.6g}; corr {e.correlation:+.3f} with '
                         f'{cal.axes[name].estimates[e.correlated_with].name})')
        solved = ', '.join(f'{k} = {v:.6g}' for k, v in result.solved.items())
        lines.append(f'  solved: {solved}; every other parameter held')
    lines.append(f'e_y (eq. 52): {cal.e_y_before.rmse:.6g} V before, '
                 f'{cal.e_y_after.rmse:.6g} V after')
    return '\n'.join(lines)


MEASURED_ZORDER = 3
"""The measured trace is drawn above both model traces (matplotlib's lines sit at 2)."""


def fit_figure(times, measured, before, after, e_before: float, e_after: float):
    """
    Return the fit figure (Agg; the caller closes it): per axis its output, then residuals.

    Two rows per axis: the measured pot voltage (black, drawn last and above the models, so
    a close fit does not hide it) with the model's prediction before and after the fit; and
    the residual ``measured - model`` before and after, on its own axes, with its RMS.

    :param times: (n,) s since the recording's start
    :param measured: (n, 3) the recorded Y1..Y3 (V)
    :param before: (n, 3) the model's Y before the fit (V)
    :param after: (n, 3) the model's Y after the fit (V)
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot
    figure, panels = pyplot.subplots(6, 1, figsize=(10, 13), sharex=True,
                                     gridspec_kw={'height_ratios': [3, 2] * 3})
    for k in range(3):
        signal, residual = panels[2 * k], panels[2 * k + 1]
        signal.plot(times, before[:, k], 'C1--', lw=1.0, label='model before')
        signal.plot(times, after[:, k], 'C0', lw=1.8, alpha=0.8, label='model after')
        signal.plot(times, measured[:, k], 'k', lw=0.6, label='measured',
                    zorder=MEASURED_ZORDER)
        signal.set_ylabel(f'Y{k + 1} ({AXES[k]}), V')
        for model, style, name in ((before, 'C1', 'before'), (after, 'C0', 'after')):
            error = measured[:, k] - model[:, k]
            rms = float(np.sqrt(np.mean(error ** 2))) if error.size else float('nan')
            residual.plot(times, error, color=style, lw=0.7,
                          label=f'measured - model {name} (RMS {rms:.3g} V)')
        residual.axhline(0.0, color='0.6', lw=0.6)
        residual.set_ylabel(f'residual Y{k + 1}, V')
        residual.legend(loc='upper right', fontsize='x-small')
    panels[0].legend(loc='upper right', fontsize='small')
    panels[0].set_title(f'e_y (eq. 52): {e_before:.4g} V before, {e_after:.4g} V after')
    panels[-1].set_xlabel('t, s')
    figure.tight_layout()
    return figure


def write_figure(cal: Calibration, path) -> None:
    """Write :func:`fit_figure` of a calibration as PNG at ``path``."""
    from matplotlib import pyplot
    figure = fit_figure(cal.recording.times - cal.recording.t0, cal.recording.y,
                        cal.predicted_before, cal.predicted_after, cal.e_y_before.rmse,
                        cal.e_y_after.rmse)
    try:
        figure.savefig(path, dpi=90)
    finally:
        pyplot.close(figure)
