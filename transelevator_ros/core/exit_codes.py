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
Every executable's exit codes, and how the launch files turn a process's end into theirs.

:data:`EXIT_CODES` is the one table (docs/exit-codes.md shows it; a test keeps them equal).
The launch files (``launch/*.launch.py``) call :func:`result_failure` and
:func:`service_failure` from their ``OnProcessExit`` handlers: launch (Jazzy) returns a
non-zero status only when an action or an event handler raises, never for a ``Shutdown``
event whatever its reason, so a handler raises :class:`LaunchFailure` with the returned
message to make ``ros2 launch`` exit 1.
"""

from typing import Dict, Optional, Tuple

EXIT_OK, EXIT_THRESHOLD, EXIT_INCOMPLETE, EXIT_INTERRUPTED = 0, 1, 2, 3
"""The validator's codes (:mod:`transelevator_ros.core.report`), storage_cycle's 0 and 3."""

_NODE = ((0, 'stopped by SIGINT/SIGTERM (its normal end)'),
         (1, 'cannot start: a bad or unknown parameter, an unreadable --params-file, '
             'bad ROS arguments (one line says which)'),
         (2, 'bad command-line usage (unknown arguments)'))
_TOOL = ((0, 'done (or --help)'),
         (2, 'bad input or usage, before any long computation: an unreadable, malformed or '
             'refused file, an output that exists (without --overwrite) or cannot be '
             'written, a bad option; one line says which'))

EXIT_CODES: Dict[str, Tuple[Tuple[int, str], ...]] = {
    'sim_node': _NODE,
    'controller_node': _NODE,
    'observer_node': _NODE,
    'fleet_node': ((0, _NODE[0][1]), (1, 'cannot start (as sim_node; also cranes not an '
                   'integer in 1..1000), or the stepping thread failed'), _NODE[2]),
    'validator_node': (
        (EXIT_OK, 'scored: every expected channel recorded over the whole duration'),
        (EXIT_THRESHOLD, 'scored, but rmse_y is above the set max_rmse_y'),
        (EXIT_INCOMPLETE, 'incomplete: a setup error (parameter, reference, output '
         'directory, missing Python package), no simulator, missing messages, a restart, a '
         'bag/figure/report.json not written; report.json lists what is missing'),
        (EXIT_INTERRUPTED, 'interrupted: SIGINT/SIGTERM before a set duration ended (with '
         'duration 0, until stopped, a signal is the normal end); what was recorded is '
         'scored and written (status interrupted)')),
    'storage_cycle': (
        (0, 'every leg arrived'),
        (1, 'a leg failed: refused, timed out (what it waited for is named), no controller'),
        (2, 'bad command-line usage'),
        (EXIT_INTERRUPTED, 'interrupted by SIGINT/SIGTERM')),
    'transelevator': ((0, 'done (or --help)'),
                      (2, "no or an unknown subcommand; otherwise the subcommand's code")),
    'transelevator simulate': _TOOL,
    'transelevator analyze': _TOOL,
    'transelevator excite': _TOOL,
    'transelevator identify': _TOOL,
    'ros2 launch ... validate.launch.py': (
        (0, 'the validator exited 0 (scored within any threshold)'),
        (1, 'the validator exited non-zero (its code and status are in its last log lines '
            'and report.json), or sim_node ended before the validator did')),
    'ros2 launch ... sim.launch.py': (
        (0, 'shut down (Ctrl-C) or sim_node ended with 0'),
        (1, 'sim_node exited non-zero before the launch was shut down')),
}
"""Executable: ((code, meaning), ...)."""


class LaunchFailure(RuntimeError):
    """Raised by a launch file's exit handler: launch then shuts down and returns 1."""


def meaning(executable: str, code: int) -> str:
    """Return what ``code`` means for ``executable`` ('' for a code it does not document)."""
    for known, text in EXIT_CODES.get(executable, ()):
        if known == code:
            return text.split(':')[0]
    return ''


def _said(name: str, code: Optional[int]) -> str:
    if code is None:
        return f'{name} ended with an unknown status'
    if code < 0:
        return f'{name} was killed by signal {-code}'
    why = meaning(name, code)
    return f'{name} exited with status {code}' + (f' ({why})' if why else '')


def result_failure(name: str, code: Optional[int]) -> Optional[str]:
    """
    Return why the launch fails when ``name``, whose result the launch reports, ends.

    None for status 0 (the launch then shuts down normally); any other end, during a
    shutdown too (an interrupted validator exits 3), fails the launch.
    """
    return None if code == 0 else _said(name, code)


def service_failure(name: str, code: Optional[int], shutting_down: bool,
                    needed: bool = False) -> Optional[str]:
    """
    Return why the launch fails when ``name``, a process others rely on, ends.

    :param shutting_down: the launch is already shutting down (its end is then expected)
    :param needed: another process still needs it (the simulator before the validator's end):
        any end, status 0 too, fails the launch
    """
    if shutting_down or (code == 0 and not needed):
        return None
    return _said(name, code) + (' before the validator finished' if needed else '')
