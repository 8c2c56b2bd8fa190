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
The validator's output directory: nothing in it is ever replaced (no rclpy).

The choice for a rerun: a run whose ``output_dir`` already holds a result of an earlier run
(``report.json``, ``report.png`` or ``bag/``) refuses at start, before it writes anything
(exit 2, one line); choose another ``output_dir`` (the default is a new time-stamped one).
A run also refuses at start when the directory cannot be created or written.  Results are
published without replacing: each file is written beside its target under a temporary name
and linked to its name only if that name is still free (``os.link`` fails on an existing
name), so two runs racing for one directory, a full disk or a crash leave every earlier file
byte-identical; at worst a temporary ``.name.*`` file is left.

The tools (``transelevator simulate --output``, ``identify``, ``excite``, ``analyze
--json``) check their output files with :func:`check_new_files` before any long
computation: an existing file is refused unless ``--overwrite`` is given (the one flag of
every tool), and a directory that does not exist or cannot be written is said at once.
"""

import os
from pathlib import Path
import tempfile
from typing import Callable, IO, Sequence

RESULTS = ('report.json', 'report.png', 'bag')
"""Names of an earlier run's results: their presence makes a rerun refuse."""


class OutputDirError(OSError):
    """An output directory that cannot take this run's results (one line)."""


def earlier_results(path: Path, names: Sequence[str] = RESULTS) -> list:
    """Return the results of an earlier run found in ``path`` (names that exist)."""
    return [name for name in names if os.path.lexists(path / name)]


def prepare(path, names: Sequence[str] = RESULTS) -> Path:
    """
    Check and create ``path`` for a new run's results; write nothing else.

    :raises OutputDirError: it holds results of an earlier run, is not a directory, or
        cannot be created or written (nothing was changed in it)
    """
    path = Path(path).expanduser()
    if path.exists() and not path.is_dir():
        raise OutputDirError(f'output_dir {path}: exists and is not a directory')
    if path.is_dir():
        found = earlier_results(path, names)
        if found:
            listed = ', '.join(n + '/' if n == 'bag' else n for n in found)
            raise OutputDirError(
                f'output_dir {path} already holds {listed} from an earlier run: not '
                'overwriting, choose another output_dir')
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirError(f'output_dir {path}: cannot create ({exc.strerror})') from None
    try:
        handle, probe = tempfile.mkstemp(prefix='.write-test.', dir=path)
        os.close(handle)
        os.unlink(probe)
    except OSError as exc:
        raise OutputDirError(f'output_dir {path}: cannot write ({exc.strerror})') from None
    return path


def publish(target, write: Callable[[IO], None], binary: bool = False) -> None:
    """
    Write ``target`` through a temporary file beside it, never replacing an existing file.

    :param write: called with the open temporary file (text UTF-8, or bytes if ``binary``)
    :raises OSError: the write failed (disk full, ...) or ``target`` exists (EEXIST): the
        temporary file is removed and nothing else changed
    """
    target = Path(target)
    handle, temporary = tempfile.mkstemp(prefix=f'.{target.name}.', dir=target.parent)
    try:
        os.fchmod(handle, 0o644)
        if binary:
            with os.fdopen(handle, 'wb') as stream:
                write(stream)
                stream.flush()
                os.fsync(stream.fileno())
        else:
            with os.fdopen(handle, 'w', newline='', encoding='utf-8') as stream:
                write(stream)
                stream.flush()
                os.fsync(stream.fileno())
        os.link(temporary, target)
    except FileExistsError:
        raise OutputDirError(f'{target} appeared meanwhile (another run?): not replaced'
                             ) from None
    finally:
        Path(temporary).unlink(missing_ok=True)


OVERWRITE_FLAG = '--overwrite'
"""The one command-line flag with which every tool replaces existing output files."""


def check_new_files(paths: Sequence, overwrite: bool = False) -> None:
    """
    Check that each output file of ``paths`` can be written, before the work that makes it.

    :param overwrite: an existing file may be replaced
    :raises OutputDirError: a file exists (without ``overwrite``), or its directory is
        missing or not writable (one line naming the file and what to do)
    """
    for raw in paths:
        path = Path(raw).expanduser()
        if os.path.lexists(path) and not overwrite:
            raise OutputDirError(f'{path} exists: not overwriting (pass {OVERWRITE_FLAG} to '
                                 'replace it, or choose another name)')
        directory = path.parent if str(path.parent) else Path('.')
        if not directory.is_dir():
            raise OutputDirError(f'cannot write {path}: directory {directory} does not exist')
        try:
            handle, probe = tempfile.mkstemp(prefix='.write-test.', dir=directory)
            os.close(handle)
            os.unlink(probe)
        except OSError as exc:
            raise OutputDirError(f'cannot write {path}: {exc.strerror}') from None
