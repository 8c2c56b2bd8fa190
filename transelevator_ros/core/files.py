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

"""File helpers shared by the tools and the validator (no rclpy): atomic writes, CSV tables."""

import csv
import math
import os
from pathlib import Path
import tempfile
from typing import Callable, IO, Sequence

import numpy as np


def atomic_write(path, write: Callable[[IO], None]) -> None:
    """
    Write a text file through a temporary file beside it: complete or not at all.

    :param path: the target file (mode 0644)
    :param write: called with the open temporary file (text, UTF-8)
    """
    target = Path(path)
    directory = target.parent if str(target.parent) else Path('.')
    handle, temporary = tempfile.mkstemp(prefix=f'.{target.name}.', dir=directory)
    try:
        os.fchmod(handle, 0o644)
        with os.fdopen(handle, 'w', newline='', encoding='utf-8') as stream:
            write(stream)
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def read_time_table(path, columns: Sequence[str], error: Callable[[str], Exception]
                    ) -> np.ndarray:
    """
    Read the named numeric ``columns`` of a CSV with a header; the first is the time.

    Extra columns are ignored and blank lines skipped.  Returns an array (rows, columns).

    :raises: ``error(message)`` for an unreadable file, a missing column, a non-numeric or
        non-finite cell, times not strictly increasing, or no data rows; the message says
        what and where (file, line, column)
    """
    rows = []
    try:
        with open(path, newline='', encoding='utf-8') as stream:
            reader = csv.reader(stream)
            header = next(reader, None)
            if header is None:
                raise error(f'{path}: empty file, expected header {",".join(columns)}')
            header = [name.strip() for name in header]
            missing = [name for name in columns if name not in header]
            if missing:
                raise error(f'{path}: missing column(s) {",".join(missing)} in header '
                            f'(expected {",".join(columns)})')
            index = [header.index(name) for name in columns]
            for line, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                values = []
                for name, column in zip(columns, index):
                    cell = row[column].strip() if column < len(row) else ''
                    try:
                        value = float(cell)
                    except ValueError:
                        raise error(f'{path} line {line}, column {name}: {cell!r} is not a '
                                    'number') from None
                    if not math.isfinite(value):
                        raise error(f'{path} line {line}, column {name}: {cell!r} is not '
                                    'finite')
                    values.append(value)
                if rows and values[0] <= rows[-1][0]:
                    raise error(f'{path} line {line}: time {values[0]!r} does not increase '
                                f'(previous {rows[-1][0]!r})')
                rows.append(values)
    except OSError as exc:
        raise error(f'{path}: cannot read ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise error(f'{path}: not a UTF-8 text file') from None
    if not rows:
        raise error(f'{path}: no data rows')
    return np.array(rows)
