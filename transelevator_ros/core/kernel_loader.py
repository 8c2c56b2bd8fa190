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
Loading the compiled machine (numba, optional): once a process, in the background if asked.

:func:`compiled_kernel` imports :mod:`.axis_kernel` (numba) and loads its machine code from
numba's cache, or compiles it (the first process after an install); it records why not
where numba is missing or fails (:func:`compiled_failure`), and what the load cost where it
is worth saying (:func:`kernel_note`: a compile, or no writable cache).  :func:`preload`
starts the load in a thread so that a node's start does not wait for it; a run waits for
it (the lock), so the path never depends on timing.
"""

import importlib.util
import threading
import time
from typing import Callable, Dict, List, Optional

import numpy as np

_KERNEL_LOCK = threading.Lock()
_KERNEL: Dict[str, object] = {}
_LISTENERS: List[Callable[[str], None]] = []
_PRELOAD: List[threading.Thread] = []


def kernel_expected() -> bool:
    """Whether runs take the kernel: loaded, or numba importable and no load failed yet."""
    if 'run_axis' in _KERNEL or 'failure' in _KERNEL:
        return 'run_axis' in _KERNEL
    try:
        if importlib.util.find_spec('numba') is not None:
            return True
        reason = 'no module named numba'
    except Exception as error:   # noqa: B902 - a broken or hidden numba: not expected
        reason = str(error)
    _KERNEL.setdefault('failure', f'numba is not installed ({reason})')
    return False


def preload() -> None:
    """
    Start loading the kernel in a background thread (once a process; no-op once loaded).

    A run waits for the load (:func:`compiled_kernel` holds its lock), so the path does not
    depend on timing; a node's start (its first sample) does not wait for numba.
    """
    with _KERNEL_LOCK:
        if _KERNEL or _PRELOAD:
            return
        thread = threading.Thread(target=compiled_kernel, name='axis kernel load', daemon=True)
        _PRELOAD.append(thread)
    thread.start()


def on_kernel_note(callback: Callable[[str], None]) -> None:
    """Call ``callback(note)`` once the kernel is loaded, if :func:`kernel_note` has one."""
    with _KERNEL_LOCK:
        if not _KERNEL:
            _LISTENERS.append(callback)
            return
    note = kernel_note()
    if note:
        callback(note)


def compiled_kernel(load: bool = True):
    """
    Return the compiled :func:`~transelevator_ros.core.stop_events.run_axis`, or None.

    :param load: import numba and load (or compile) the kernel if not yet done (else only
        report)
    :returns: None where numba is not installed or failed (:func:`compiled_failure` says
        why), or when not loaded and ``load`` is false
    """
    if 'run_axis' in _KERNEL or 'failure' in _KERNEL or not load:
        return _KERNEL.get('run_axis')
    with _KERNEL_LOCK:
        if not _KERNEL:
            began = time.monotonic()
            try:
                from . import axis_kernel
            except ImportError as error:   # optional dependency: pip install numba
                _KERNEL['failure'] = f'numba is not installed ({error})'
                return None
            except Exception as error:   # noqa: B902 - any numba failure: the numpy path
                _KERNEL['failure'] = f'numba could not load the axis kernel ({error})'
                return None
            try:   # compile, or load from numba's cache, now rather than in a run
                _warm_up(axis_kernel)
            except Exception as error:   # noqa: B902 - any numba failure: the numpy path
                _KERNEL['failure'] = f'numba could not compile the axis kernel ({error})'
                return None
            _KERNEL['seconds'] = time.monotonic() - began
            _KERNEL['compiled'] = bool(sum(axis_kernel.run_axis.stats.cache_misses.values()))
            _KERNEL['cache_failure'] = axis_kernel.CACHE_FAILURE
            _KERNEL['run_axis'] = axis_kernel.run_axis
            listeners = list(_LISTENERS)
            _LISTENERS.clear()
        else:
            return _KERNEL.get('run_axis')
    note = kernel_note()
    for callback in listeners if note else ():
        callback(note)
    return _KERNEL.get('run_axis')


def wait_for_kernel() -> None:
    """
    Wait until the kernel a run would take is loaded (at once if loaded, failed or unused).

    A paced clock is anchored after it: the first run of a process would otherwise wait for
    the load (about a second, or a compile of 10-15 s after an install) on simulated time
    already due, and drop it as a slip.
    """
    if kernel_expected():
        compiled_kernel()


def _warm_up(axis_kernel) -> None:
    """Call the kernel once with the argument types of a run (compiles or loads it)."""
    from .stop_events import N_PARAMETERS
    p = np.zeros(N_PARAMETERS)
    p[2 * 5 + 2] = 1.0   # a step map that keeps the current: no division by zero
    axis_kernel.run_axis(p, 0.0, 0.0, 0.0, 0.0, np.zeros(1), np.zeros((1, 3)), 0, 1, 0)


def compiled_failure() -> Optional[str]:
    """Return why the compiled kernel is not available (after a load was tried), or None."""
    return _KERNEL.get('failure')


def kernel_note() -> Optional[str]:
    """
    Return one line on what loading the kernel cost, where it is worth saying, else None.

    Said when the load compiled (the first process after an install, about 4 s) or when the
    compiled code cannot be cached (every process then compiles); None when the kernel came
    from numba's cache, or was not loaded.
    """
    if 'run_axis' not in _KERNEL:
        return None
    seconds = _KERNEL['seconds']
    if _KERNEL['cache_failure']:
        return (f'numba cannot cache the axis kernel ({_KERNEL["cache_failure"]}): compiled '
                f'in memory in {seconds:.1f} s, again in every process (set NUMBA_CACHE_DIR '
                f'to a writable directory)')
    if _KERNEL['compiled']:
        return (f'numba compiled the axis kernel in {seconds:.1f} s (once after an install; '
                f'later processes load it from the cache)')
    return None
