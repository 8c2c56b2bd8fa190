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

"""Load for determinism tests: busy-loop processes, one per core, always stopped."""

import contextlib
import os
import subprocess
import sys
from typing import Iterator, List

from .process import death_signal_hook

BUSY_LOOP = 'while True:\n    pass\n'


@contextlib.contextmanager
def busy_loops(count: int = None) -> Iterator[List[int]]:
    """
    Run ``count`` busy loops (default: one per core) for the block; yield their PIDs.

    Each is a ``python -S -c 'while True: pass'`` process in its own session; all are killed and
    reaped when the block ends, also on an error.
    """
    count = (os.cpu_count() or 1) if count is None else int(count)
    processes: List[subprocess.Popen] = []
    try:
        for _ in range(count):
            processes.append(subprocess.Popen(
                [sys.executable, '-S', '-c', BUSY_LOOP], stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                preexec_fn=death_signal_hook()))
        yield [p.pid for p in processes]
    finally:
        for process in processes:
            process.kill()
        for process in processes:
            process.wait()
