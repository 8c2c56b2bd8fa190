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
Writers of ``transelevator simulate``'s trajectory: CSV, NumPy .npz, MCAP file, rosbag2 bag.

The format follows the output path: ``*.csv`` (text that reads back exactly; for
spreadsheets and ``analyze``), ``*.npz`` (binary arrays t, U, X, Y; for numpy), ``*.parquet``
(a columnar table; for pandas, polars, DuckDB, Spark), ``*.mcap`` (one MCAP file with the
sim_node's topics, for Foxglove and PlotJuggler) or a path without a suffix (a rosbag2 bag
directory, MCAP storage, for ``ros2 bag play``).  Every writer is atomic: it writes beside the
target and renames, so the target is complete or untouched.

CSV text: with polars installed (a dependency of the package) polars writes it, each number
as the shortest text that reads back to the same double; without it, a vectorised numpy
writer prints ``%.17g`` (the same values, a few times slower).  Parquet needs polars.
"""

import os
from pathlib import Path
import shutil
import tempfile
from typing import BinaryIO, Callable, Dict, Union

import numpy as np

from .float_text import format_table

OUTPUT_COLUMNS = ('t', 'U1', 'U2', 'U3', 'X1', 'X2', 'X3', 'X4', 'X5', 'X6', 'X7', 'X8', 'X9',
                  'Y1', 'Y2', 'Y3')
JOINT_NAMES = ('x_travel', 'z_lift', 'y_fork')
CSV_BLOCK = 65536
"""Rows formatted per call (bounds the memory of the CSV text)."""


class OutputError(ValueError):
    """An output path that cannot be written (one line: what and where)."""


def table_of(result) -> np.ndarray:
    """Return the (n, 16) table t, U1..U3, X1..X9, Y1..Y3 of a simulate ``Run``."""
    return np.column_stack((result.times, result.inputs, result.states, result.outputs))


def _polars():
    try:
        import polars
    except ImportError:
        return None
    return polars


def _columns_frame(polars, result):
    """Return the table of ``result`` as a polars frame, column by column (no stacked copy)."""
    columns = [result.times, *result.inputs.T, *result.states.T, *result.outputs.T]
    return polars.DataFrame(dict(zip(OUTPUT_COLUMNS, columns)))


def write_csv(result, stream: Union[BinaryIO, str, Path], engine: str = 'auto') -> None:
    """
    Write ``result`` as CSV with :data:`OUTPUT_COLUMNS`; every number reads back exactly.

    :param stream: a binary stream (written in blocks of :data:`CSV_BLOCK` rows), or a file
        path (polars writes the whole table there itself: 1.4-1.6x faster in process)
    :param engine: ``'polars'``, ``'numpy'`` (``%.17g``) or ``'auto'`` (polars if installed)
    """
    polars = _polars() if engine in ('auto', 'polars') else None
    if engine == 'polars' and polars is None:
        raise OutputError('CSV with engine polars needs the polars package (pip install polars)')
    if isinstance(stream, (str, Path)):
        if polars is not None:
            _columns_frame(polars, result).write_csv(stream)
            return
        with open(stream, 'wb') as file:
            write_csv(result, file, 'numpy')
        return
    table = table_of(result)
    if polars is not None:
        for start in range(0, table.shape[0], CSV_BLOCK):
            block = polars.DataFrame(table[start:start + CSV_BLOCK], schema=list(OUTPUT_COLUMNS))
            block.write_csv(stream, include_header=start == 0)
        return
    stream.write((','.join(OUTPUT_COLUMNS) + '\n').encode())
    for start in range(0, table.shape[0], CSV_BLOCK):
        stream.write(format_table(table[start:start + CSV_BLOCK]))


def write_parquet(result, stream: BinaryIO) -> None:
    """Write ``result`` as a Parquet table with :data:`OUTPUT_COLUMNS` (needs polars)."""
    polars = _polars()
    if polars is None:
        raise OutputError('Parquet output needs the polars package (pip install polars)')
    _columns_frame(polars, result).write_parquet(stream)


def write_npz(result, stream: BinaryIO) -> None:
    """Write ``result`` as an uncompressed .npz: t (n,), U (n, 3), X (n, 9), Y (n, 3)."""
    np.savez(stream, t=result.times, U=result.inputs, X=result.states, Y=result.outputs,
             columns=np.array(OUTPUT_COLUMNS))


def _atomic_file(path: Path, write: Callable[[BinaryIO], None]) -> None:
    _atomic_path(path, lambda temporary: _write_stream(temporary, write))


def _write_stream(path: str, write: Callable[[BinaryIO], None]) -> None:
    with open(path, 'wb') as stream:
        write(stream)


def _atomic_path(path: Path, write: Callable[[str], None]) -> None:
    """Call ``write`` with a new temporary file beside ``path``, then move it onto ``path``."""
    directory = path.parent if str(path.parent) else Path('.')
    handle, temporary = tempfile.mkstemp(prefix=f'.{path.name}.', dir=directory)
    try:
        os.fchmod(handle, 0o644)
        os.close(handle)
        write(temporary)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def _bag_into(directory: Path, result, model) -> Path:
    """Write the bag into the new ``directory``; return its .mcap file."""
    from .bag_messages import write_bag
    write_bag(directory, result, model)
    files = sorted(directory.glob('*.mcap'))
    return files[0]


def write_mcap_file(path: Path, result, model) -> None:
    """Write one MCAP file (the storage of a rosbag2 bag) at ``path``, atomically."""
    scratch = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', dir=path.parent or Path('.')))
    try:
        mcap = _bag_into(scratch / 'bag', result, model)
        os.chmod(mcap, 0o644)
        os.replace(mcap, path)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def write_bag_directory(path: Path, result, model) -> None:
    """Write a rosbag2 bag directory (MCAP storage) at ``path``, atomically."""
    if path.exists():
        raise OutputError(f'{path}: exists; a bag directory must be a new path')
    scratch = Path(tempfile.mkdtemp(prefix=f'.{path.name}.', dir=path.parent or Path('.')))
    try:
        bag = scratch / path.name
        _bag_into(bag, result, model)
        for mcap in bag.glob('*.mcap'):   # the bag names its storage after its directory
            os.chmod(mcap, 0o644)
        os.replace(bag, path)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


FORMATS: Dict[str, str] = {
    '.csv': 'CSV text, %.17g, reads back exactly: spreadsheets, analyze, the validator',
    '.npz': 'NumPy arrays t U X Y, the fastest: numpy (numpy.load)',
    '.parquet': 'a columnar table, fast and compact: pandas, polars, DuckDB, Spark',
    '.mcap': "one MCAP file of the sim_node's topics: Foxglove, PlotJuggler",
    '': 'a new directory, a rosbag2 bag (MCAP) of those topics: ros2 bag play',
}
"""Output suffix -> what it writes and when to use it."""


def output_format(path) -> str:
    """
    Return the format (a key of :data:`FORMATS`) of an output path.

    :raises OutputError: a suffix that is not one of them, or a missing parent directory
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == '.parquet' and _polars() is None:
        raise OutputError(f'--output {path}: Parquet output needs the polars package '
                          '(pip install polars)')
    if suffix not in FORMATS:
        known = ', '.join(key for key in FORMATS if key)
        raise OutputError(f'--output {path}: unknown suffix {suffix!r} (use {known}, or no '
                          'suffix for a rosbag2 bag directory)')
    parent = path.parent if str(path.parent) else Path('.')
    if not parent.is_dir():
        raise OutputError(f'--output {path}: directory {parent} does not exist')
    if suffix == '' and path.exists():
        raise OutputError(f'--output {path}: exists; a bag directory must be a new path')
    return suffix


def write_output(path, result, model) -> None:
    """Write ``result`` to ``path`` in the format of its suffix, atomically."""
    path = Path(path)
    suffix = output_format(path)
    try:
        if suffix == '.csv':
            _atomic_path(path, lambda temporary: write_csv(result, temporary))
        elif suffix == '.npz':
            _atomic_file(path, lambda stream: write_npz(result, stream))
        elif suffix == '.parquet':
            _atomic_file(path, lambda stream: write_parquet(result, stream))
        elif suffix == '.mcap':
            write_mcap_file(path, result, model)
        else:
            write_bag_directory(path, result, model)
    except OSError as exc:
        raise OutputError(f'--output {path}: cannot write ({exc.strerror or exc})') from None
