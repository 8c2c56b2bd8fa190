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
``transelevator excite``: an identification input schedule, written as ``t,U1,U2,U3`` CSV.

Usage: ``transelevator excite --duration 30 --seed 1 --output s.csv``, then
``transelevator simulate --inputs s.csv`` (or the validator's drive mode) runs it.  Options
take one value for all axes or three (x z y).  The schedule is checked on the nominal model
(exact ZOH with end stops): x or y reaching a stop exits 2 (``--allow-stops`` accepts it).
A summary goes to stderr.
"""

import argparse
import io
import sys
from typing import List, Optional, Sequence

import numpy as np

from ..core.excitation import (AxisExcitation, check_schedule, DEFAULT_EXCITATION,
                               design_schedule, ExcitationError, SIGNALS)
from ..core.files import atomic_write
from ..core.model import ModelError
from ..core.outdir import check_new_files, OutputDirError, OVERWRITE_FLAG
from ..core.params import AXES
from ..core.settings import ConfigError, load_params_file


def per_axis(values: Optional[List], name: str, parser) -> List:
    """One value for every axis or three (x z y); None keeps the defaults."""
    if values is None:
        return [None] * 3
    if len(values) == 1:
        return values * 3
    if len(values) == 3:
        return list(values)
    parser.error(f'{name} takes 1 or 3 values (x z y), got {len(values)}')
    return []


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``excite``."""
    parser = argparse.ArgumentParser(
        prog='transelevator excite',
        description='Write an identification input schedule (t,U1,U2,U3 CSV): PRBS, steps '
        'up and down or chirp per axis, checked on the nominal model.')
    parser.add_argument('--duration', type=float, default=60.0, help='s (default 60)')
    parser.add_argument('--dt', type=float, default=0.001, help='grid, s (default 0.001)')
    parser.add_argument('--seed', type=int, default=0, help='PRBS seed (default 0)')
    parser.add_argument('--signal', nargs='+', choices=SIGNALS, metavar='KIND',
                        help=f'{"|".join(SIGNALS)}, 1 or 3 values (default: steps prbs prbs)')
    parser.add_argument('--amplitude', nargs='+', type=float, metavar='V',
                        help='V around the offset (default 24 3 12)')
    parser.add_argument('--period', nargs='+', type=float, metavar='S',
                        help='PRBS bit time or time between steps, s (default 0.03 0.02 0.03)')
    parser.add_argument('--band', nargs=2, type=float, metavar=('F0', 'F1'),
                        help='chirp sweep, Hz (default per axis: 5-40, 0.5-20, 1-10)')
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='nominal model (default config/transelevator.yaml, Table 1)')
    parser.add_argument('--initial-position', nargs=3, type=float, default=(0.0, 0.0, 0.0),
                        metavar=('X', 'Z', 'Y'), help='m, at rest (default 0 0 0)')
    parser.add_argument('--allow-stops', action='store_true',
                        help='accept a schedule that drives x or y onto a stop')
    parser.add_argument('--output', metavar='FILE.csv', help='output CSV (default stdout)')
    parser.add_argument(OVERWRITE_FLAG, action='store_true',
                        help='replace an existing --output file (default: refuse)')
    return parser


def write_rows(rows: np.ndarray, stream) -> None:
    """Write ``t,U1,U2,U3`` rows (t to 12 digits, voltages to round-trip)."""
    stream.write('t,U1,U2,U3\n')
    buffer = io.StringIO()
    np.savetxt(buffer, rows, fmt=('%.12g', '%.17g', '%.17g', '%.17g'), delimiter=',')
    stream.write(buffer.getvalue())


def summary(schedule, checks, excitations) -> str:
    """Readable lines: per axis the signal, offset and what the nominal model does."""
    lines = []
    for k, name in enumerate(AXES):
        e, c = excitations[name], checks[name]
        lines.append(f'{name}: {e.signal} {e.amplitude:g} V around {schedule.offsets[k]:.4g} V'
                     f', nominal positions {c.lowest:.4g}..{c.highest:.4g} m, '
                     f'{c.contacts} stop contact(s)')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Build, check and write the schedule; 0, or 2 with one line on a bad request."""
    parser = build_parser()
    args = parser.parse_args(argv)
    signals = per_axis(args.signal, '--signal', parser)
    amplitudes = per_axis(args.amplitude, '--amplitude', parser)
    periods = per_axis(args.period, '--period', parser)
    excitations = {}
    for k, name in enumerate(AXES):
        base = DEFAULT_EXCITATION[name]
        excitations[name] = AxisExcitation(
            signals[k] or base.signal, base.amplitude if amplitudes[k] is None else
            amplitudes[k], base.period if periods[k] is None else periods[k],
            tuple(args.band) if args.band else base.band)
    try:
        if args.output:
            check_new_files([args.output], args.overwrite)
        params, _, _ = load_params_file(args.params)
        schedule = design_schedule(args.duration, args.dt, args.seed, excitations, params,
                                   args.initial_position)
        checks = check_schedule(schedule, params, args.initial_position)
    except (ExcitationError, ConfigError, ModelError, OutputDirError) as exc:
        parser.exit(2, f'excite: error: {exc}\n')
    for name in ('x', 'y'):
        first = checks[name].first_contact
        if first is not None and not args.allow_stops:
            parser.exit(2, f'excite: error: axis {name} reaches a stop at t = {first:.3f} s '
                        'on the nominal model; lower its --amplitude or --period (or '
                        '--allow-stops)\n')
    print(summary(schedule, checks, excitations), file=sys.stderr)
    rows = schedule.rows()
    if args.output:
        try:
            atomic_write(args.output, lambda stream: write_rows(rows, stream))
        except OSError as exc:
            parser.exit(2, f'excite: error: cannot write {args.output}: '
                        f'{exc.strerror or exc}\n')
    else:
        write_rows(rows, sys.stdout)
    return 0


if __name__ == '__main__':
    sys.exit(main())
