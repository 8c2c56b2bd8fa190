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
Fault schedules: the faults a crane can have, parsed and checked, and when each is active.

A schedule is a list of mappings (the ``faults`` parameter of sim_node, a YAML string, or the
file of ``transelevator simulate --faults``)::

    - {kind: torque_loss, axis: x, start: 2.0, factor: 0.7}
    - {kind: pot_offset, axis: z, start: 1.5, end: 4.0, volts: 0.05}
    - {kind: payload_drop, start: 3.0}

Keys: ``kind`` (one of :data:`KINDS`), ``axis`` (x, z or y; absent for ``payload_drop``),
``start`` (simulated s, >= 0), optional ``end`` (> start; absent: for good) and the magnitude
key the kind needs (:data:`KINDS`).  Time is counted in physics steps: a fault is active from
the first step boundary at or after ``start`` up to the first at or after ``end``.  The physics
of each kind is in :mod:`transelevator_ros.core.faulted_machine` and docs/faults.md.
"""

import math
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import yaml

from .params import AXES

ACTUATOR_KINDS = ('torque_loss', 'winding_resistance', 'friction', 'driver_open', 'jam')
LOAD_KINDS = ('payload_drop',)
SENSOR_KINDS = ('pot_offset', 'pot_gain', 'pot_noise', 'pot_stuck', 'pot_open')


class Magnitude(NamedTuple):
    """The magnitude key of a kind, its unit and its accepted range (lower, upper)."""

    key: str
    unit: str
    lower: float
    upper: float
    lower_inclusive: bool = False


KINDS: Dict[str, Optional[Magnitude]] = {
    'torque_loss': Magnitude('factor', '', 0.0, 1.0),
    'winding_resistance': Magnitude('factor', '', 0.0, 100.0),
    'friction': Magnitude('damping', 'N s/m', 0.0, 1e5),
    'driver_open': None,
    'jam': None,
    'payload_drop': None,
    'pot_offset': Magnitude('volts', 'V', -100.0, 100.0, True),
    'pot_gain': Magnitude('factor', '', 0.0, 100.0),
    'pot_noise': Magnitude('std', 'V', 0.0, 10.0),
    'pot_stuck': None,
    'pot_open': None,
}
"""Every fault kind and its magnitude (None: the kind has none)."""

MAX_FAULTS = 1000
"""Longest schedule accepted (a hostile string must not grow the machine without bound)."""

MAX_TIME = 1e9
"""s: the latest start or end accepted (31 years of simulated time)."""


class FaultError(ValueError):
    """A malformed fault schedule (says which fault, which key and why)."""


class Fault(NamedTuple):
    """One fault: kind, axis index (None for payload_drop), start and end (s), magnitude."""

    kind: str
    axis: Optional[int]
    start: float
    end: float = math.inf
    magnitude: float = math.nan

    def describe(self) -> str:
        """Return the fault in one line: ``torque_loss x factor=0.7 from 2 s``."""
        spec = KINDS[self.kind]
        where = f' {AXES[self.axis]}' if self.axis is not None else ''
        size = f' {spec.key}={self.magnitude:g}' if spec is not None else ''
        until = f' to {self.end:g} s' if math.isfinite(self.end) else ''
        return f'{self.kind}{where}{size} from {self.start:g} s{until}'

    def as_mapping(self) -> Dict[str, object]:
        """Return the fault as the mapping it is written as."""
        entry: Dict[str, object] = {'kind': self.kind}
        if self.axis is not None:
            entry['axis'] = AXES[self.axis]
        entry['start'] = self.start
        if math.isfinite(self.end):
            entry['end'] = self.end
        spec = KINDS[self.kind]
        if spec is not None:
            entry[spec.key] = self.magnitude
        return entry


def _number(where: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FaultError(f'{where}: {key} must be a number, got {value!r}')
    number = float(value)
    if not math.isfinite(number):
        raise FaultError(f'{where}: {key} must be finite, got {number!r}')
    return number


def check_fault(index: int, entry) -> Fault:
    """
    Return entry ``index`` of a schedule as a :class:`Fault`, or raise :class:`FaultError`.

    :param index: its position in the list (for the message)
    :param entry: the mapping
    """
    where = f'fault {index}'
    if not isinstance(entry, dict):
        raise FaultError(f'{where}: must be a mapping with kind, axis, start, got {entry!r}')
    kind = entry.get('kind')
    if kind not in KINDS:
        raise FaultError(f'{where}: kind must be one of {", ".join(KINDS)}, got {kind!r}')
    where = f'fault {index} ({kind})'
    spec = KINDS[kind]
    allowed = {'kind', 'axis', 'start', 'end'} | ({spec.key} if spec else set())
    unknown = sorted(str(k) for k in entry if k not in allowed)
    if unknown:
        raise FaultError(f'{where}: unknown key(s) {", ".join(unknown)}; '
                         f'known: {", ".join(sorted(allowed))}')
    if kind in LOAD_KINDS:
        if 'axis' in entry:
            raise FaultError(f'{where}: takes no axis (the payload leaves every axis)')
        axis = None
    else:
        if entry.get('axis') not in AXES:
            raise FaultError(f'{where}: axis must be one of x, z, y, got {entry.get("axis")!r}')
        axis = AXES.index(entry['axis'])
    if 'start' not in entry:
        raise FaultError(f'{where}: start (simulated s) is missing')
    start = _number(where, 'start', entry['start'])
    if not 0.0 <= start <= MAX_TIME:
        raise FaultError(f'{where}: start must be in [0, {MAX_TIME:g}] s, got {start!r}')
    end = math.inf
    if entry.get('end') is not None:
        end = _number(where, 'end', entry['end'])
        if not start < end <= MAX_TIME:
            raise FaultError(f'{where}: end must be after start ({start!r} s) and at most '
                             f'{MAX_TIME:g} s, got {end!r}')
    magnitude = math.nan
    if spec is not None:
        if spec.key not in entry:
            raise FaultError(f'{where}: {spec.key} ({spec.unit or "a factor"}) is missing')
        magnitude = _number(where, spec.key, entry[spec.key])
        low = magnitude < spec.lower if spec.lower_inclusive else magnitude <= spec.lower
        if low or magnitude > spec.upper:
            bracket = '[' if spec.lower_inclusive else '('
            raise FaultError(f'{where}: {spec.key} must be in {bracket}{spec.lower:g}, '
                             f'{spec.upper:g}], got {magnitude!r}')
    return Fault(kind, axis, start, end, magnitude)


def check_faults(entries) -> Tuple[Fault, ...]:
    """
    Return a list of fault mappings as faults, checked; overlapping twins are refused.

    Two faults of the same kind on the same axis may not overlap in time (what would the
    magnitude be?).
    """
    if entries is None:
        return ()
    if not isinstance(entries, list):
        raise FaultError(f'faults must be a list of mappings, got {type(entries).__name__}')
    if len(entries) > MAX_FAULTS:
        raise FaultError(f'faults: at most {MAX_FAULTS} entries, got {len(entries)}')
    faults = tuple(check_fault(k, entry) for k, entry in enumerate(entries))
    for j, one in enumerate(faults):
        for k in range(j):
            other = faults[k]
            if (one.kind, one.axis) == (other.kind, other.axis) and (
                    one.start < other.end and other.start < one.end):
                raise FaultError(f'fault {j} ({one.kind}) overlaps fault {k} of the same kind '
                                 f'on the same axis ({other.describe()})')
    return faults


def parse_faults(text: str) -> Tuple[Fault, ...]:
    """
    Parse a YAML fault schedule (the ``faults`` parameter); '' is no fault.

    :raises FaultError: not YAML, not a list of mappings, or any entry malformed
    """
    if not isinstance(text, str):
        raise FaultError(f'faults must be a YAML string, got {type(text).__name__}')
    if not text.strip():
        return ()
    try:
        entries = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        raise FaultError(f'faults: not valid YAML{line}') from None
    return check_faults(entries)


def read_faults_file(path) -> Tuple[Fault, ...]:
    """Read a fault schedule from a YAML file (a list, or a mapping with a ``faults`` list)."""
    try:
        with open(path, encoding='utf-8') as stream:
            text = stream.read(1 << 20)
    except (OSError, UnicodeDecodeError) as exc:
        raise FaultError(f'cannot read fault file {path}: {exc}') from None
    try:
        entries = yaml.safe_load(text)
    except yaml.YAMLError:
        raise FaultError(f'fault file {path}: not valid YAML') from None
    if isinstance(entries, dict) and set(entries) == {'faults'}:
        entries = entries['faults']
    try:
        return check_faults(entries)
    except FaultError as exc:
        raise FaultError(f'{path}: {exc}') from None


def dump_faults(faults: Sequence[Fault]) -> str:
    """Return the YAML text of a schedule (what :func:`parse_faults` reads back)."""
    if not faults:
        return ''
    return yaml.safe_dump([f.as_mapping() for f in faults], default_flow_style=None,
                          sort_keys=False)


def step_at_or_after(seconds: float, physics_rate: float) -> int:
    """First physics step at or after ``seconds`` (a time within 1e-6 step counts)."""
    return int(math.ceil(seconds * physics_rate - 1e-6))


class FaultSchedule:
    """
    When each fault of a list is active, on the step grid of ``physics_rate``.

    :param faults: the checked faults
    :param physics_rate: steps per simulated second
    """

    def __init__(self, faults: Sequence[Fault], physics_rate: float):
        self.faults = tuple(faults)
        self.physics_rate = float(physics_rate)
        self.onsets = [step_at_or_after(f.start, self.physics_rate) for f in self.faults]
        self.ends = [step_at_or_after(f.end, self.physics_rate) if math.isfinite(f.end)
                     else None for f in self.faults]
        self.boundaries: List[int] = sorted(
            set(self.onsets) | {e for e in self.ends if e is not None})

    def __bool__(self) -> bool:
        """Tell whether the schedule holds any fault."""
        return bool(self.faults)

    def active(self, step: int) -> Tuple[int, ...]:
        """Return the indices of the faults active over the step starting at ``step``."""
        return tuple(k for k, (on, off) in enumerate(zip(self.onsets, self.ends))
                     if on <= step and (off is None or step < off))

    def next_boundary(self, step: int) -> Optional[int]:
        """First boundary after ``step`` (None if none is left)."""
        for boundary in self.boundaries:
            if boundary > step:
                return boundary
        return None
