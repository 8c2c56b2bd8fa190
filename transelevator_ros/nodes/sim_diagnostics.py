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

from .sim_guards import health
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
    oversized: int = 0
    """Messages on voltage_cmd or voltage_cmd_stamped too large to be a command (not read)."""
    wrong_length: int = 0
    """voltage_cmd messages without exactly 3 values."""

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


def report_timeouts(logger, timeouts, physics_rate: float) -> None:
    """Log (throttled) the watchdog cut-offs of non-zero commands among ``timeouts``."""
    cut = [t for t in timeouts if t.voltage != 0.0]
    if cut:
        logger.warning('no command for command_timeout: ' + ', '.join(
            f'{AXES[t.axis]} axis {t.voltage:g} V cut to 0 V at simulated time '
            f'{t.step / physics_rate:.3f} s' for t in cut), throttle_duration_sec=WARN_THROTTLE)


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


def simulation_values(sim, wall: float) -> Dict[str, str]:
    """Return the key/values of a simulator's simulation status (its timing and counters)."""
    rate = sim.core.physics_rate
    return {
        'simulated time [s]': f'{sim.core.time:.6f}',
        'wall time since start [s]': f'{wall - sim._start_wall:.3f}',
        'paused': str(sim._paused).lower(),
        'lockstep': str(sim._lockstep).lower(),
        'lockstep horizon [s]': f'{sim._horizon / rate:.6f}',
        'real_time_factor': f'{sim._factor:g}',
        'samples published': str(sim.outputs.samples),
        'slips (backlog dropped)': str(sim._slips),
        'simulated time dropped [s]': f'{sim._slipped_steps / rate:.6f}',
        'late ticks (caught up)': str(sim._late_ticks),
        'backlog [s]': f'{(sim._due_step() - sim.core.step) / rate:.6f}',
        'waits for readers (window full)': str(sim.outputs.waits),
        'waiting for commands for [s]': f'{sim.core_wait.waited(wall):.3f}',
        **sim.faults.diagnostics(),
    }


def crane_status(sim, wall: float) -> DiagnosticArray:
    """Return the DiagnosticArray a simulator publishes now (its health, timing and faults)."""
    problems, errors = health(sim, wall)
    if sim._slips:
        problems.append(f'fell behind {sim._slips} times '
                        f'({sim._slipped_steps / sim.core.physics_rate:.3f} s dropped)')
    state = 'paused' if sim._paused else 'lockstep' if sim._lockstep else 'running'
    return diagnostics(sim.get_fully_qualified_name(), sim.outputs.stamp(sim.core.step),
                       sim.core, sim.counters, simulation_values(sim, wall), problems, state,
                       errors)


def diagnostics(name: str, stamp, core: Simulation, counters: CommandCounters,
                simulation: Dict[str, str], problems: List[str], state: str,
                errors: Sequence[str] = ()) -> DiagnosticArray:
    """
    Return the DiagnosticArray of one crane.

    :param name: the node's fully qualified name (status names and hardware_id)
    :param stamp: header stamp (simulated time of the current state)
    :param simulation: key/values of the simulation status
    :param problems: reasons for a WARN of the simulation status
    :param state: its message when there is no problem ('running', 'paused', ...)
    :param errors: reasons for an ERROR of the simulation status (another simulator)
    """
    message = DiagnosticArray()
    message.header.stamp = stamp
    message.status = [axis_status(name, k, core, counters) for k in range(3)]
    any_warn = any(s.level != DiagnosticStatus.OK for s in message.status)
    level = (DiagnosticStatus.ERROR if errors else
             DiagnosticStatus.WARN if (problems or any_warn) else DiagnosticStatus.OK)
    values = dict(simulation)
    values.update({
        'late stamped commands': str(core.late_commands),
        'refused commands (queue full)': str(core.refused_commands),
        'refused commands (beyond look-ahead)': str(core.beyond_lookahead),
        'ignored commands (oversized)': str(counters.oversized),
        'ignored commands (not 3 values)': str(counters.wrong_length),
        'queued commands': str(core.pending_count()),
    })
    reasons = list(errors) + list(problems)
    message.status.append(_status(f'{name}: simulation', name, level,
                                  '; '.join(reasons) if reasons else state, values))
    return message
