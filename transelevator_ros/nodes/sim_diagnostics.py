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
The simulator's /diagnostics: one status per axis and one for the simulation.

Per axis: OK with the axis mode ("free", "held at lower bound", ...), or "idle" once a
command timed out and the axis has settled with 0 V (at rest for good: see
:meth:`Simulation.settled`); WARN while a non-zero command was cut off by the watchdog and the
axis has not settled, after a clamped command, or after a non-finite
(ignored) command.  Key/values carry current, input, position, mode and the command counters.
"""

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ..core.model import FREE, HELD_LOWER, HELD_UPPER
from ..core.params import AXES
from ..core.simulation import CommandOutcome, Simulation

WARN_THROTTLE = 1.0
"""s between repeats of the same kind of warning."""

MODE_NAMES = {FREE: 'free', HELD_LOWER: 'held at lower bound', HELD_UPPER: 'held at upper bound'}


@dataclass
class CommandCounters:
    """Per-axis counts of commands received, clamped, ignored and late."""

    received: List[int] = field(default_factory=lambda: [0, 0, 0])
    clamped: List[int] = field(default_factory=lambda: [0, 0, 0])
    invalid: List[int] = field(default_factory=lambda: [0, 0, 0])
    last_clamped: List[bool] = field(default_factory=lambda: [False, False, False])
    last_invalid: List[bool] = field(default_factory=lambda: [False, False, False])

    def clear_flags(self) -> None:
        """Forget the state of the last command (at a reset)."""
        self.last_clamped = [False, False, False]
        self.last_invalid = [False, False, False]

    def account(self, outcome: CommandOutcome, given: Sequence[Optional[float]], logger,
                limits: Sequence[float]) -> None:
        """Count one command's per-axis values (None: axis not given); warn, throttled."""
        for k, value in enumerate(given):
            if value is None:
                continue
            self.received[k] += 1
            self.last_invalid[k] = outcome.ignored[k]
            self.last_clamped[k] = outcome.clamped[k]
            if outcome.ignored[k]:
                self.invalid[k] += 1
                logger.warning(f'{AXES[k]} axis: ignored a non-finite command ({value!r}); the '
                               f'last valid one stays ({self.invalid[k]} ignored)',
                               throttle_duration_sec=WARN_THROTTLE)
            elif outcome.clamped[k]:
                self.clamped[k] += 1
                logger.warning(f'{AXES[k]} axis: {value!r} V clamped to +-{limits[k]!r} V '
                               f'({self.clamped[k]} clamped)', throttle_duration_sec=WARN_THROTTLE)
        if outcome.refused:
            logger.warning('command queue full: command refused',
                           throttle_duration_sec=WARN_THROTTLE)


def _status(name: str, hardware_id: str, level, message: str,
            values: Dict[str, str]) -> DiagnosticStatus:
    status = DiagnosticStatus(name=name, hardware_id=hardware_id, level=level, message=message)
    status.values = [KeyValue(key=key, value=value) for key, value in values.items()]
    return status


def axis_status(name: str, k: int, core: Simulation, counters: CommandCounters
                ) -> DiagnosticStatus:
    """Return the status of axis ``k``."""
    mode = core.modes()[k]
    problems = []
    idle = False
    if core.timed_out[k]:
        if core.cut_voltage[k] != 0.0 and not core.settled(k):
            problems.append(f'command timed out: {core.cut_voltage[k]:g} V cut to 0 V')
        else:
            idle = True
    if counters.last_clamped[k]:
        problems.append('command clamped')
    if counters.last_invalid[k]:
        problems.append('last command not finite (ignored)')
    level = DiagnosticStatus.WARN if problems else DiagnosticStatus.OK
    message = ', '.join(problems) if problems else ('idle' if idle else MODE_NAMES[mode])
    values = {
        'current [A]': f'{float(core.x[3 * k + 2]):.6g}',
        'input voltage [V]': f'{float(core.u[k]):.6g}',
        'position [m]': f'{float(core.x[3 * k]):.9g}',
        'velocity [m/s]': f'{float(core.x[3 * k + 1]):.6g}',
        'mode': MODE_NAMES[mode],
        'held at bound': str(mode != FREE).lower(),
        'clamped': str(counters.last_clamped[k]).lower(),
        'timed out': str(core.timed_out[k]).lower(),
        'commands received': str(counters.received[k]),
        'commands clamped': str(counters.clamped[k]),
        'commands ignored (non-finite)': str(counters.invalid[k]),
    }
    return _status(f'{name}: axis {AXES[k]}', name, level, message, values)


def diagnostics(name: str, stamp, core: Simulation, counters: CommandCounters,
                simulation: Dict[str, str], problems: List[str], state: str) -> DiagnosticArray:
    """
    Return the DiagnosticArray of one crane.

    :param name: the node's fully qualified name (status names and hardware_id)
    :param stamp: header stamp (simulated time of the current state)
    :param simulation: key/values of the simulation status
    :param problems: reasons for a WARN of the simulation status
    :param state: its message when there is no problem ('running', 'paused', ...)
    """
    message = DiagnosticArray()
    message.header.stamp = stamp
    message.status = [axis_status(name, k, core, counters) for k in range(3)]
    any_warn = any(s.level != DiagnosticStatus.OK for s in message.status)
    level = DiagnosticStatus.WARN if (problems or any_warn) else DiagnosticStatus.OK
    values = dict(simulation)
    values.update({
        'late stamped commands': str(core.late_commands),
        'refused commands (queue full)': str(core.refused_commands),
        'queued commands': str(core.pending_count()),
    })
    message.status.append(_status(f'{name}: simulation', name, level,
                                  '; '.join(problems) if problems else state, values))
    return message
