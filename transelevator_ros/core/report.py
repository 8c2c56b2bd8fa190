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
The validator's report: report.json's content, the exit status and the log table (no rclpy).

Exit status: 0 scored (and within ``max_rmse_y`` if set), 1 ``rmse_y`` above a set
``max_rmse_y``, 2 nothing could be scored or the run is incomplete (a bad parameter or
reference, no simulator, no messages, a simulator restart, a bag or figure that was asked
for and not written), 3 interrupted by SIGINT/SIGTERM before a set duration ended (what was
recorded is scored, status ``interrupted``); the report says why
(docs/exit-codes.md).
"""

from dataclasses import dataclass, field
import json
from typing import Dict, List, Optional

from . import paper
from .exit_codes import EXIT_INCOMPLETE, EXIT_INTERRUPTED, EXIT_OK, EXIT_THRESHOLD  # noqa: F401
from .recording import CLOCK_MISMATCH_NS, CLOCK_OF, Recording
from .reference import Reference

CHANNELS = {'u': ('U1', 'U2', 'U3'), 'y': ('Y1', 'Y2', 'Y3')}


@dataclass
class RunFacts:
    """What the node knows about the run beyond the recording itself."""

    mode: str
    t0: Optional[int] = None
    t0_source: str = 'first message received'
    t_end: Optional[int] = None
    """End of the recording on the stamps (simulated time), when known."""
    t_end_receive: Optional[int] = None
    """End of the recording on the validator's clock, when known."""
    interrupted: bool = False
    cut_short: bool = False
    """Interrupted before a set duration ended (``duration`` 0 runs until stopped)."""
    restarts: List[Dict] = field(default_factory=list)
    missing: List[str] = field(default_factory=list)
    warnings: List[str] = field(default_factory=list)
    bag: Optional[str] = None
    bag_error: Optional[str] = None
    drive: Optional[Dict] = None
    """Drive mode: protocol, window, schedule, commands sent."""


def base_report(cfg: Dict, reference: Reference, recording: Recording, run: RunFacts) -> Dict:
    """Return the report's fields that exist whatever happened (scores None)."""
    return {
        'status': 'incomplete',
        'rmse_u': None, 'rmse_y': None,
        'rmse_u_per_channel': None, 'rmse_y_per_channel': None,
        'final_errors_u': None, 'final_errors_y': None,
        'paper': {'table2': {'rmse_u': paper.TABLE2_RMSE['e_u'],
                             'rmse_y': paper.TABLE2_RMSE['e_y'], 'where': 'Table 2'},
                  'final_y': list(paper.FIG6_FINAL_OUTPUTS),
                  'inputs': list(paper.EXPERIMENT_INPUTS)},
        'reference': {'source': reference.name, 'kind': reference.kind,
                      'constant': reference.constant, 'sources': reference.sources,
                      'table2': reference.table2},
        'parameters': {k: (list(v) if isinstance(v, (list, tuple)) else v)
                       for k, v in cfg.items()},
        'mode': run.mode,
        'drive': run.drive,
        'messages': {c.topic: c.report() for c in recording.all_counters()},
        'interrupted': run.interrupted,
        'restarts': run.restarts,
        'missing': run.missing,
        'warnings': list(run.warnings),
        'bag': run.bag,
        'bag_error': run.bag_error,
        'window': None,
    }


def _time_base(report: Dict, recording: Recording) -> None:
    report['time_base'] = recording.describe()
    report['time_base_kind'] = recording.chosen.name
    if recording.offset is not None:
        report['clock_offset_ns'] = recording.offset
        if abs(recording.offset) > CLOCK_MISMATCH_NS and recording.chosen.name == 'received':
            report['warnings'].append(
                f'{recording.topics["pots"]} stamps differ from the validator clock by '
                f'{recording.offset / 1e9:.3f} s (commands and outputs on different clocks): '
                'receive times used for all signals, states not plotted')
    if recording.chosen.name != 'stamped':
        report['warnings'].append(
            f'no applied record ({recording.topics["applied"]}) was received: '
            f'{recording.describe()}; e_u and e_y then include the transport latency of the '
            'commands')


def _scores(report: Dict, recording: Recording, scores, end: int, run: RunFacts) -> None:
    base = recording.chosen
    for key in ('u', 'y'):
        for k, last in enumerate(base.last[key]):
            if last is not None and end - last > 10 ** 9 and (
                    key == 'y' or base.name != 'stamped'):
                report['warnings'].append(
                    f'{base.topics[key][k]}: last sample {(end - last) / 1e9:.3f} s '
                    'before the end of the recording, held to the end')
    run.missing.extend(scores.problems)
    if scores.window is None:
        return
    window = scores.window
    report['window'] = {'start_ns': window.start, 'end_ns': window.end,
                        'duration_s': window.duration, 't0_ns': run.t0,
                        't0_source': run.t0_source}
    for key, measure in scores.measures.items():
        names = CHANNELS[key]
        report[f'rmse_{key}'] = measure.rmse
        report[f'rmse_{key}_per_channel'] = dict(zip(names, measure.per_channel))
        report[f'final_errors_{key}'] = dict(zip(names, measure.final_errors))
        report[f'final_values_{key}'] = {
            n: {'reference': r, 'recorded': m}
            for n, (r, m) in zip(names, scores.final_values[key])}


def analyse(cfg: Dict, reference: Reference, recording: Recording, run: RunFacts):
    """Score the recording; return (report, scores or None)."""
    report = base_report(cfg, reference, recording, run)
    if all(origin is None for origin in recording.origins.values()):
        if not run.missing:
            run.missing.append('recording never started')
        return report, None
    scores, end = recording.finish({'stamp': run.t_end, 'receive': run.t_end_receive})
    clock = CLOCK_OF[recording.chosen.name]
    if clock == 'receive' or run.t0 is None:
        run.t0 = recording.origins[clock]
        run.t0_source = ('receive time of the first message (validator clock)'
                         if clock == 'receive' else run.t0_source)
    report['messages'] = {c.topic: c.report() for c in recording.all_counters()}
    _time_base(report, recording)
    base = recording.chosen
    for key in ('u', 'y'):
        for k, last in enumerate(base.last[key]):
            if last is None:
                run.missing.append(f'no messages on {base.topics[key][k]}')
    if scores is None:
        run.missing.append('no output messages: nothing to score')
        return report, None
    _scores(report, recording, scores, end, run)
    lost = {t: m['lost'] for t, m in report['messages'].items() if m['lost']}
    if lost:
        report['warnings'].append(
            f'samples lost (gaps in the stamp grid): {lost}; the recorder fell behind a '
            'simulator that does not wait for it (drive it in lockstep, or lower '
            'publish_rate); the zero-order hold bridges the gaps')
    return report, scores


def settle(report: Dict, run: RunFacts, max_rmse_y: float) -> int:
    """Set the final status from what is missing; return the exit status."""
    incomplete = bool(run.missing) or bool(run.restarts)
    report['missing'] = run.missing
    report['status'] = 'incomplete' if incomplete else 'ok'
    status = EXIT_INCOMPLETE if incomplete else EXIT_OK
    if not incomplete and run.cut_short:
        report['status'] = 'interrupted'
        status = EXIT_INTERRUPTED
    elif not incomplete and max_rmse_y > 0 and report.get('rmse_y') is not None and \
            report['rmse_y'] > max_rmse_y:
        report['status'] = 'threshold_failed'
        status = EXIT_THRESHOLD
    report['exit_status'] = status
    return status


def to_json(report: Dict) -> str:
    """Return report.json's text."""
    return json.dumps(report, indent=2, sort_keys=True, default=str) + '\n'


def _fmt(value) -> str:
    return 'n/a' if value is None else f'{value:.4f}'


def table(report: Dict, output_dir, written: bool = True) -> str:
    """
    Return the log table: the paper's numbers beside the computed ones, then status.

    The status line says an interruption and, when report.json could not be written
    (``written`` false), says so instead of naming the directory.
    """
    table2 = paper.TABLE2_RMSE
    lines = ['', f'{"quantity":<28}{"paper (Table 2 / Fig. 6)":>26}{"computed":>12}',
             f'{"RMSE e_u (eq. 52)":<28}{table2["e_u"]:>26.4f}{_fmt(report["rmse_u"]):>12}',
             f'{"RMSE e_y (eq. 52)":<28}{table2["e_y"]:>26.4f}{_fmt(report["rmse_y"]):>12}']
    for key in ('u', 'y'):
        for name, value in (report.get(f'rmse_{key}_per_channel') or {}).items():
            lines.append(f'{"  RMSE " + name:<28}{"-":>26}{_fmt(value):>12}')
    paper_final = dict(zip(CHANNELS['y'], paper.FIG6_FINAL_OUTPUTS))
    for name, values in (report.get('final_values_y') or {}).items():
        lines.append(f'{"final " + name + " (V)":<28}{paper_final[name]:>26.4f}'
                     f'{values["recorded"]:>12.4f}')
    drive = report.get('drive') or {}
    if drive.get('t0_ns') is not None:
        lines.append(f'drive: {drive.get("protocol", "unknown")} protocol, {drive["schedule"]}, '
                     f'from the reset at simulated time {drive["t0_ns"] / 1e9:.6f} s, '
                     f'{drive.get("commands_sent", 0)} stamped commands')
    interrupted = ''
    duration = (report.get('parameters') or {}).get('duration')
    if report.get('interrupted') and (duration is None or duration > 0):
        recorded = (report.get('window') or {}).get('duration_s')
        interrupted = '; interrupted by a signal' + (
            f' after {recorded:.2f} of {duration} s' if recorded is not None
            and duration is not None else '')
    where = f'report in {output_dir}' if written else \
        f'report.json NOT written in {output_dir} (the error is above)'
    lines.append(f'status: {report["status"]} (exit {report.get("exit_status")})'
                 f'{interrupted}; {where}')
    lines += [f'missing: {item}' for item in report.get('missing') or []]
    lines += [f'warning: {item}' for item in report.get('warnings') or []]
    lines += [f'restart: {item["topic"]}: {item["reason"]}'
              for item in report.get('restarts') or []]
    return '\n'.join(lines)
