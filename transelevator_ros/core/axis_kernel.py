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
The machine's functions compiled by numba: ``njit`` of the very functions of stop_events.

Optional: this module imports numba, and only
:func:`~transelevator_ros.core.kernel_loader.compiled_kernel` imports it.  It compiles no copy:
each function of :data:`~transelevator_ros.core.stop_events.PHYSICS` is registered with
``numba.extending.register_jitable`` (so a compiled function calling it calls it compiled)
and wrapped by ``numba.njit(cache=True)``; ``COMPILED[name].py_func`` is the function the
interpreter runs.  IEEE arithmetic as written (no fast-math), so the compiled and the
interpreted functions give the same bits.  numba keeps the machine code in its cache
(``__pycache__`` beside stop_events.py, or ``NUMBA_CACHE_DIR``): only the first process
after an install compiles (a few seconds).  Where no cache directory is writable, the
functions are compiled in memory by every process (:data:`CACHE_FAILURE` says why).
"""

from typing import Dict, Optional

import numba
from numba.extending import register_jitable

from . import stop_events


def _compile_all(cache: bool) -> Dict[str, object]:
    return {fn.__name__: numba.njit(cache=cache)(fn) for fn in stop_events.PHYSICS}


for _fn in stop_events.PHYSICS:
    register_jitable(_fn)   # returns _fn itself: calls inside compiled code compile it

CACHE_FAILURE: Optional[str] = None
"""Why the compiled code is not cached on disk (None: it is)."""

try:
    COMPILED = _compile_all(True)
except RuntimeError as error:   # numba: 'cannot cache function ...: no locator available'
    CACHE_FAILURE = str(error)
    COMPILED = _compile_all(False)

run_axis = COMPILED['run_axis']
"""Compiled :func:`~transelevator_ros.core.stop_events.run_axis`."""

event_step = COMPILED['event_step']
"""Compiled :func:`~transelevator_ros.core.stop_events.event_step`."""
