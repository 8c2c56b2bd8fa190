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
``transelevator identify``: fit the model to a recording and write a params file.

Usage: ``transelevator identify --data rec.csv|bagdir --output fit.yaml [--json fit.json]
[--figure fit.png] [--params given.yaml] [--fix x.mass=3.1 ...] [--axes x z y]``.  Per axis
only the combinations the pot voltage determines are fitted (docs/identification.md); every
other parameter keeps its given value (``--fix``, ``--params``, Table 1 otherwise).  A bad
recording exits 2 with one line naming the problem; nothing is written then.
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
from typing import Dict, Optional, Sequence

from .identify_report import params_yaml, report_dict, report_text, write_figure
from ..core.calibration import identify
from ..core.files import atomic_write
from ..core.identifiability import SolveError
from ..core.outdir import check_new_files, OutputDirError, OVERWRITE_FLAG
from ..core.params import AXES, flat_parameter_names, ParameterError
from ..core.recording_io import read_recording, RecordingError
from ..core.settings import ConfigError, load_params_file


class UsageError(ValueError):
    """A malformed option value."""


def parse_fixes(items: Sequence[str]) -> Dict[str, float]:
    """``name=value`` pairs of flat parameter names (``x.mass=3.1``)."""
    known = set(flat_parameter_names())
    fixes = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or name.strip() not in known:
            raise UsageError(f'--fix {item!r}: expected NAME=VALUE with NAME one of the '
                             'parameters of config/transelevator.yaml (x.mass, ...)')
        try:
            fixes[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f'--fix {item!r}: {value!r} is not a number') from None
    return fixes


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``identify``."""
    parser = argparse.ArgumentParser(
        prog='transelevator identify',
        description='Fit the identifiable parameter combinations of each axis to a '
        'recording (least squares on the exact ZOH simulation with end stops); write a '
        'params file that sim_node, simulate and analyze accept.')
    parser.add_argument('--data', required=True, metavar='REC.csv|BAGDIR',
                        help='CSV with t,U1..U3,Y1..Y3, or a rosbag2 directory')
    parser.add_argument('--output', required=True, metavar='FIT.yaml', help='params file')
    parser.add_argument('--json', metavar='FIT.json', help='report as JSON')
    parser.add_argument('--figure', metavar='FIT.png',
                        help='measured vs predicted outputs (default: beside --output, .png; '
                        '"none" for no figure)')
    parser.add_argument(OVERWRITE_FLAG, action='store_true',
                        help='replace existing output files (default: refuse, before the fit)')
    parser.add_argument('--params', metavar='GIVEN.yaml',
                        help='given values: start and held parameters (default Table 1)')
    parser.add_argument('--fix', action='append', default=[], metavar='NAME=VALUE',
                        help='hold a parameter at this value (repeatable)')
    parser.add_argument('--axes', nargs='+', choices=AXES, default=list(AXES),
                        help='axes to identify (default x z y); the others keep their values')
    parser.add_argument('--namespace', default='', help='bag: topic prefix of one crane')
    parser.add_argument('--dt', type=float, help='bag: simulation step, s (default: from '
                        'the stamps)')
    return parser


def figure_path(args) -> Optional[str]:
    """Return the figure's path (None for ``--figure none``)."""
    figure = args.figure or str(Path(args.output).with_suffix('.png'))
    return None if figure == 'none' else figure


def output_files(args) -> list:
    """Return every file identify is to write (params file, JSON, figure)."""
    return [p for p in (args.output, args.json, figure_path(args)) if p]


def _write_figure(calibration, path: str) -> None:
    target = Path(path)
    handle, temporary = tempfile.mkstemp(prefix=f'.{target.name}.', suffix=target.suffix,
                                         dir=target.parent if str(target.parent) else '.')
    os.close(handle)
    try:
        write_figure(calibration, temporary)
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Identify and write the files; 0, or 2 with one line on a bad recording or option."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        fixes = parse_fixes(args.fix)
        given, output_map, _ = load_params_file(args.params)
        if output_map != 'sensor':
            raise UsageError(f'--params: output_map {output_map!r}: identification models '
                             "the pot as Vo = Vomax q/qmax (output_map 'sensor')")
        given = given.with_flat(fixes)
        check_new_files(output_files(args), args.overwrite)  # before the fit
        recording = read_recording(args.data, args.namespace, args.dt)
        axes = [a for a in AXES if a in args.axes]
        calibration = identify(recording, given, fixes, axes)
    except (UsageError, ConfigError, ParameterError, RecordingError, SolveError,
            OutputDirError) as exc:
        parser.exit(2, f'identify: error: {exc}\n')
    header = (f'Identified by transelevator identify from {args.data}\n'
              f'e_y (eq. 52): {calibration.e_y_before.rmse:.6g} V with the given parameters, '
              f'{calibration.e_y_after.rmse:.6g} V with these')
    try:
        atomic_write(args.output, lambda s: s.write(params_yaml(calibration.params, header)))
        if args.json:
            report = report_dict(calibration, str(args.data), fixes)
            atomic_write(args.json, lambda s: json.dump(report, s, indent=2))
        figure = figure_path(args)
        if figure is not None:
            _write_figure(calibration, figure)
    except OSError as exc:  # a disk that filled meanwhile: one line, not a traceback
        parser.exit(2, f'identify: error: cannot write {exc.filename or args.output}: '
                    f'{exc.strerror or exc}\n')
    print(report_text(calibration))
    return 0


if __name__ == '__main__':
    sys.exit(main())
