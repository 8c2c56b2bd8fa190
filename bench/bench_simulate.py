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
Rows/s of ``transelevator simulate`` end to end per output format and run length.

``python bench/bench_simulate.py [--durations 10 100 1000] [--rounds 2]`` runs the command
line (a new Python process: imports, simulation at dt = 1 ms, writing) for each format
(.csv, .npz, .parquet, .mcap, a bag directory) and duration, and prints rows/s = (steps + 1)
/ wall seconds, as a range over rounds.  As a baseline in the same run it times the CSV
writing of ``numpy.savetxt(fmt='%.17g')`` (what simulate used before) on the same table, in
process, against the vectorised numpy text and polars (what simulate uses when installed).
"""

import argparse
import io
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from transelevator_ros.core.model import TranselevatorModel
from transelevator_ros.tools import simulate
from transelevator_ros.tools.float_text import format_table
from transelevator_ros.tools.output_formats import table_of, write_csv

FORMATS = ('run.csv', 'run.npz', 'run.parquet', 'run.mcap', 'bag')


def end_to_end(duration: float, target: Path) -> float:
    """Wall seconds of one ``simulate`` process writing ``target``."""
    start = time.perf_counter()
    subprocess.run([sys.executable, '-m', 'transelevator_ros.tools.simulate', '--duration',
                    str(duration), '--output', str(target)], check=True, timeout=3600)
    return time.perf_counter() - start


def csv_baseline(duration: float):
    """Return (savetxt rows/s, vectorised rows/s) on the table of a ``duration`` s run."""
    model = TranselevatorModel()
    table = table_of(simulate.run(model, simulate.constant_schedule((14.0, 10.0, 4.0)),
                                  duration, 1e-3))
    start = time.perf_counter()
    np.savetxt(io.StringIO(), table, fmt='%.17g', delimiter=',')
    old = table.shape[0] / (time.perf_counter() - start)
    start = time.perf_counter()
    format_table(table)
    new = table.shape[0] / (time.perf_counter() - start)
    start = time.perf_counter()
    write_csv(simulate.Run(table[:, 0], table[:, 1:4], table[:, 4:13], table[:, 13:]),
              io.BytesIO(), engine='polars')
    fast = table.shape[0] / (time.perf_counter() - start)
    return old, new, fast


def main():
    """Run the benchmark and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--durations', type=float, nargs='+', default=[10.0, 100.0, 1000.0])
    parser.add_argument('--rounds', type=int, default=2)
    args = parser.parse_args()
    rates = {}
    baseline = []
    scratch = Path(tempfile.mkdtemp(prefix='bench_simulate.'))
    try:
        for _ in range(args.rounds):
            baseline.append(csv_baseline(min(args.durations[0], 100.0)))
            for duration in args.durations:
                rows = round(duration / 1e-3) + 1
                for name in FORMATS:
                    target = scratch / name
                    seconds = end_to_end(duration, target)
                    size = sum(p.stat().st_size for p in target.rglob('*')) \
                        if target.is_dir() else target.stat().st_size
                    rates.setdefault((duration, name), []).append((rows / seconds, size / rows))
                    shutil.rmtree(target) if target.is_dir() else target.unlink()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    old, new, fast = np.array(baseline).T
    print(f'CSV text in process ({args.durations[0]:g} s table): numpy.savetxt '
          f'{old.min():,.0f}-{old.max():,.0f} rows/s, vectorised {new.min():,.0f}-'
          f'{new.max():,.0f} rows/s ({(new / old).min():.1f}-{(new / old).max():.1f}x), '
          f'polars {fast.min():,.0f}-{fast.max():,.0f} rows/s '
          f'({(fast / old).min():.1f}-{(fast / old).max():.1f}x)')
    print(f'simulate end to end (new process, dt = 1 ms), {args.rounds} rounds')
    print(f'{"duration s":>10}  {"output":<10}{"rows/s":>24}{"bytes/row":>11}')
    for (duration, name), values in rates.items():
        values = np.array(values)
        print(f'{duration:>10g}  {name:<10}{values[:, 0].min():>11,.0f}-'
              f'{values[:, 0].max():<12,.0f}{values[0, 1]:>11.0f}')


if __name__ == '__main__':
    main()
