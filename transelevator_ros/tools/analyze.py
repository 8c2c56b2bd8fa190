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
``transelevator analyze``: the linear analysis of the model as a text report and as JSON.

Usage: ``transelevator analyze [--params FILE.yaml] [--json FILE.json] [--move AXIS Q0 Q1
...]`` analyses the model built from the same parameter file as the nodes (default: Table 1
of the paper); :mod:`transelevator_ros.core.analysis` computes, this module reads the
options, formats and writes.  Malformed input exits with status 2 and one line.  Reference:
docs/analyze.md.  Never imports rclpy.
"""

import argparse
import json
import math
import sys
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from .analyze_text import format_report
from ..core.analysis import analyze, Move
from ..core.files import atomic_write
from ..core.model import ModelError, N_INPUTS
from ..core.outdir import check_new_files, OutputDirError, OVERWRITE_FLAG
from ..core.paper_comparison import RMSE_WINDOWS
from ..core.params import AXES
from ..core.settings import ConfigError, DEFAULT_PARAMS_FILE, load_params_file, SIM_SETTINGS
from ..core.stability import AnalysisError, VERDICT_TOLERANCE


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


def write_json_atomically(text: str, path: str) -> None:
    """Write ``text`` to ``path`` through a temporary file: complete or not at all."""
    atomic_write(path, lambda stream: stream.write(text))


def parse_moves(raw: Optional[Sequence[Sequence[str]]], limit: Optional[float]) -> List[Move]:
    """Turn ``--move AXIS Q0 Q1`` triples into moves; raise AnalysisError on a bad one."""
    moves = []
    for axis, *positions in raw or ():
        if axis not in AXES:
            raise AnalysisError(f'--move: axis must be one of {", ".join(AXES)}, got {axis!r}')
        try:
            q0, q1 = (float(q) for q in positions)
        except ValueError:
            raise AnalysisError(f'--move {axis}: positions must be numbers (m), got '
                                f'{" ".join(positions)}') from None
        moves.append((axis, q0, q1, limit))
    return moves


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``transelevator analyze``."""
    parser = argparse.ArgumentParser(
        prog='transelevator analyze',
        description='Linear analysis of the transelevator model (Rubio et al. 2014) beside '
        "the paper's section 6, and the minimum time of given moves.")
    parser.add_argument('--params', metavar='FILE.yaml',
                        help=f'sim_node parameter file (default: {DEFAULT_PARAMS_FILE})')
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
    parser.add_argument('--move', nargs=3, action='append', metavar=('AXIS', 'Q0', 'Q1'),
                        help='minimum time of the move of AXIS (x, z or y) from rest at Q0 to '
                             'rest at Q1 (m); repeatable')
    parser.add_argument('--voltage-limit', type=float, metavar='V',
                        help="|U| limit of the --move bounds, V (default: the file's "
                             'voltage_limit of each axis)')
    parser.add_argument('--quiet', action='store_true', help='do not print the text report')
    parser.add_argument(OVERWRITE_FLAG, action='store_true',
                        help='replace an existing --json file (default: refuse)')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the analysis; return 0, or 2 on malformed input (one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.json:
            check_new_files([args.json], args.overwrite)
        params, output_map, flat = load_params_file(args.params)
        limits = read_voltage_limit(flat, str(args.params or DEFAULT_PARAMS_FILE))
        moves = parse_moves(args.move, args.voltage_limit)
        report = analyze(params, output_map, limits, args.voltages, args.tol, args.windows,
                         moves)
        if args.json:
            try:
                write_json_atomically(to_json(report), args.json)
            except OSError as exc:
                raise AnalysisError(f'cannot write {args.json}: {exc.strerror}') from None
        if not args.quiet:
            sys.stdout.write(format_report(report))
    except (AnalysisError, ConfigError, ModelError, OutputDirError) as exc:
        parser.exit(2, f'analyze: error: {exc}\n')
    except BrokenPipeError:
        sys.stderr.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())
