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
Recordings for identification: applied voltages and pot voltages on one step grid (no rclpy).

Sources: arrays, a CSV ``t,U1,U2,U3,Y1,Y2,Y3`` (what ``transelevator simulate`` writes, extra
columns ignored; row k's U is applied from t_k to t_k+1), or a rosbag2 directory read with
rosbags (``applied_voltages`` or ``{x,z,y}/voltage_cmd`` for U, ``pot_voltages`` or
``{x,z,y}/pot_voltage`` for Y).  Every problem is a :class:`RecordingError` of one line.
"""

import math
from pathlib import Path
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .files import read_time_table

CSV_COLUMNS = ('t', 'U1', 'U2', 'U3', 'Y1', 'Y2', 'Y3')
MIN_SAMPLES = 50
"""Fewest output samples a recording may have."""
MIN_DURATION = 0.2
"""s: shortest recording accepted."""
MIN_STEP = 1e-5
"""s: a grid finer than this (jittery stamps) falls back to the output sample period."""
UNIFORM_TOLERANCE = 1e-6
"""Relative deviation of a CSV time step from the mean step that still counts as uniform."""
AXIS_KEYS = ('x', 'z', 'y')
BAG_SUFFIXES = ('.mcap', '.db3')
"""Files read as a bag (rosbags reads a bare MCAP or SQLite storage file too)."""
VECTOR_FIELD = {'x': 'x', 'z': 'z', 'y': 'y'}
"""Vector3Stamped field of each axis: x = U1/Y1, z = U2/Y2, y = U3/Y3 (CONTRACT)."""


class RecordingError(ValueError):
    """A recording that cannot be identified from (one line: what and where)."""


class Recording(NamedTuple):
    """Inputs per step and output samples at step indices, on one grid of step ``dt``."""

    dt: float
    u: np.ndarray
    """(N, 3) V: U1..U3 applied over step k (from k*dt to (k+1)*dt)."""
    obs_index: np.ndarray
    """(M,) int: the step of each output sample, 0..N, increasing."""
    y: np.ndarray
    """(M, 3) V: Y1..Y3 sampled at those steps."""
    t0: float
    """s: time of step 0 in the source's clock."""
    source: str

    @property
    def steps(self) -> int:
        """Return the number of steps N."""
        return int(self.u.shape[0])

    @property
    def times(self) -> np.ndarray:
        """Return when each output sample was taken (s, in the source's clock)."""
        return self.t0 + self.obs_index * self.dt


def _check_finite(name: str, values: np.ndarray, source: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad.any(axis=-1) if values.ndim > 1 else bad)[0])
        raise RecordingError(f'{source}: {name} is not finite (NaN or inf) at sample {row}')


def _check_length(recording: Recording) -> Recording:
    count = recording.obs_index.shape[0]
    duration = recording.steps * recording.dt
    if count < MIN_SAMPLES or duration < MIN_DURATION:
        raise RecordingError(
            f'{recording.source}: too short ({count} output samples over {duration:.3g} s; '
            f'need at least {MIN_SAMPLES} samples and {MIN_DURATION} s)')
    return recording


def from_arrays(t, u, y, source: str = 'arrays') -> Recording:
    """
    Build a recording from uniform samples: t (M,), U (M, 3) applied from t_k on, Y (M, 3).

    :raises RecordingError: shapes, NaN, time not increasing or not uniform, too short
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or u.shape != (t.shape[0], 3) or y.shape != (t.shape[0], 3):
        raise RecordingError(f'{source}: need t (M,), U (M, 3), Y (M, 3); got shapes '
                             f'{t.shape}, {u.shape}, {y.shape}')
    for name, values in (('t', t), ('U', u), ('Y', y)):
        _check_finite(name, values, source)
    if t.shape[0] < 2:
        raise RecordingError(f'{source}: too short ({t.shape[0]} samples)')
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        row = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise RecordingError(f'{source}: time is not increasing at sample {row} '
                             f'({t[row - 1]!r} -> {t[row]!r})')
    dt = (t[-1] - t[0]) / (t.shape[0] - 1)
    worst = float(np.max(np.abs(steps - dt)))
    if worst > UNIFORM_TOLERANCE * dt:
        raise RecordingError(f'{source}: sampling is not uniform (steps deviate by up to '
                             f'{worst:.3g} s from {dt:.6g} s)')
    return _check_length(Recording(float(dt), u[:-1], np.arange(t.shape[0]), y, float(t[0]),
                                   source))


def read_csv(path) -> Recording:
    """Read a ``t,U1,U2,U3,Y1,Y2,Y3`` CSV (header required; other columns ignored)."""
    table = read_time_table(path, CSV_COLUMNS, RecordingError)
    return from_arrays(table[:, 0], table[:, 1:4], table[:, 4:7], str(path))


def _grid_step(t0: int, stamps: Sequence[np.ndarray], y_stamps: np.ndarray) -> int:
    """Step (ns) of the coarsest grid holding every stamp; the output period if jittery."""
    step = 0
    for values in stamps:
        offsets = values[values > t0] - t0
        if offsets.size:
            step = math.gcd(step, int(np.gcd.reduce(offsets)))
    if step < MIN_STEP * 1e9:
        step = int(np.median(np.diff(y_stamps)))
    return step


def after_last_reset(y_stamps: np.ndarray, y_values: np.ndarray):
    """
    Return the output samples from the last reset on (stamps not decreasing, ns).

    sim_node publishes a sample of the reset state at the reset's step, so a reset at the step
    of a sample already published repeats its stamp (the validator's drive resets twice at one
    step): the recording that starts at rest with zero current begins at the last repeat.
    """
    repeats = np.flatnonzero(np.diff(y_stamps) == 0)
    if repeats.size == 0:
        return y_stamps, y_values
    start = int(repeats[-1]) + 1
    return y_stamps[start:], y_values[start:]


def from_events(u_stamps, u_values, y_stamps, y_values, source: str = 'events',
                dt: Optional[float] = None) -> Recording:
    """
    Build a recording from input changes (stamp ns, U (3,)) and output samples (stamp ns, Y (3,)).

    The grid starts at the first output sample at or after the first input, and after the last
    repeated output stamp (a reset, :func:`after_last_reset`); its step is the coarsest one
    holding every stamp (``dt`` overrides), stamps off the grid are rounded.  An input applies
    from its (rounded) step on; of inputs stamped at one step the last wins.
    """
    u_stamps = np.asarray(u_stamps, dtype=np.int64)
    y_stamps = np.asarray(y_stamps, dtype=np.int64)
    u_values = np.asarray(u_values, dtype=float).reshape(-1, 3)
    y_values = np.asarray(y_values, dtype=float).reshape(-1, 3)
    for name, values in (('U', u_values), ('Y', y_values)):
        _check_finite(name, values, source)
    if u_stamps.size == 0 or y_stamps.size == 0:
        raise RecordingError(f'{source}: no {"input" if u_stamps.size == 0 else "output"} '
                             'messages')
    if np.any(np.diff(y_stamps) < 0):
        row = int(np.flatnonzero(np.diff(y_stamps) < 0)[0]) + 1
        raise RecordingError(f'{source}: output stamps are not increasing at sample {row} '
                             f'({y_stamps[row - 1]} -> {y_stamps[row]} ns)')
    y_stamps, y_values = after_last_reset(y_stamps, y_values)
    if np.any(np.diff(u_stamps) < 0):
        row = int(np.flatnonzero(np.diff(u_stamps) < 0)[0]) + 1
        raise RecordingError(f'{source}: input stamps go back at message {row}')
    keep = y_stamps >= u_stamps[0]
    if keep.sum() < 2:
        raise RecordingError(f'{source}: too short (no output samples after the first input)')
    y_stamps, y_values = y_stamps[keep], y_values[keep]
    t0 = int(y_stamps[0])
    step = int(round(dt * 1e9)) if dt else _grid_step(t0, (u_stamps, y_stamps), y_stamps)
    obs = np.round((y_stamps - t0) / step).astype(np.int64)
    if np.any(np.diff(obs) <= 0):
        raise RecordingError(f'{source}: two output samples fall on one step of the '
                             f'{step * 1e-9:.6g} s grid')
    changes = np.maximum(np.round((u_stamps - t0) / step).astype(np.int64), 0)
    rows = np.searchsorted(changes, np.arange(int(obs[-1])), side='right') - 1
    recording = Recording(step * 1e-9, u_values[np.maximum(rows, 0)], obs, y_values,
                          t0 * 1e-9, source)
    return _check_length(recording)


# --- rosbag2 ------------------------------------------------------------------------------
def _match(topics: Dict[str, str], suffix: str, msgtype: str, namespace: str) -> List[str]:
    wanted = [name for name, kind in topics.items()
              if kind == msgtype and name.startswith(namespace)
              and (name == suffix or name.endswith('/' + suffix))]
    return sorted(wanted)


def _one(topics, suffix, msgtype, namespace, path) -> Optional[str]:
    found = _match(topics, suffix, msgtype, namespace)
    if len(found) > 1:
        raise RecordingError(f'{path}: several topics match {suffix} ({", ".join(found)}); '
                             'choose one crane with --namespace')
    return found[0] if found else None


def _find_topics(topics: Dict[str, str], namespace: str, path) -> Tuple[object, object]:
    """(input source, output source): a Vector3Stamped topic name or three Float64 names."""
    vector, scalar = 'geometry_msgs/msg/Vector3Stamped', 'std_msgs/msg/Float64'
    picked = []
    for stamped, per_axis, what in (('applied_voltages', 'voltage_cmd', 'input'),
                                    ('pot_voltages', 'pot_voltage', 'output')):
        name = _one(topics, stamped, vector, namespace, path)
        if name is None:
            names = [_one(topics, f'{axis}/{per_axis}', scalar, namespace, path)
                     for axis in AXIS_KEYS]
            missing = [f'{axis}/{per_axis}' for axis, n in zip(AXIS_KEYS, names) if n is None]
            if missing:
                raise RecordingError(f'{path}: missing {what} topic(s): {stamped} '
                                     f'(Vector3Stamped) or {", ".join(missing)} (Float64)')
            name = tuple(names)
        picked.append(name)
    return picked[0], picked[1]


def _read_messages(reader, typestore, names) -> Dict[str, Tuple[List[int], List[tuple]]]:
    wanted = set(names if isinstance(names, tuple) else (names,))
    out = {n: ([], []) for n in wanted}
    connections = [c for c in reader.connections if c.topic in wanted]
    for connection, timestamp, raw in reader.messages(connections=connections):
        msg = typestore.deserialize_cdr(raw, connection.msgtype)
        stamps, values = out[connection.topic]
        if hasattr(msg, 'header'):
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            values.append(tuple(getattr(msg.vector, VECTOR_FIELD[a]) for a in AXIS_KEYS))
        else:
            stamps.append(int(timestamp))
            values.append((msg.data,))
    return out


def _combine(source, messages, what: str, path) -> Tuple[np.ndarray, np.ndarray]:
    """Stamps and (n, 3) values of one Vector3Stamped topic or three Float64 topics."""
    if not isinstance(source, tuple):
        stamps, values = messages[source]
        if not stamps:
            raise RecordingError(f'{path}: no messages on {source}')
        return np.array(stamps, dtype=np.int64), np.array(values, dtype=float)
    if what == 'input':   # per-axis commands: each axis holds its last value
        events = sorted((s, k, v[0]) for k, n in enumerate(source)
                        for s, v in zip(*messages[n]))
        if not events or {k for _, k, _ in events} != {0, 1, 2}:
            raise RecordingError(f'{path}: no messages on some of {", ".join(source)}')
        current = np.zeros(3)
        stamps, values = [], []
        for stamp, k, value in events:
            current[k] = value
            stamps.append(stamp)
            values.append(current.copy())
        return np.array(stamps, dtype=np.int64), np.array(values)
    counts = [len(messages[n][0]) for n in source]
    if min(counts) == 0:
        raise RecordingError(f'{path}: no messages on some of {", ".join(source)}')
    count = min(counts)   # the simulator publishes the three outputs of a sample together
    stamps = np.array(messages[source[0]][0][:count], dtype=np.int64)
    values = np.column_stack([np.array(messages[n][1][:count])[:, 0] for n in source])
    return stamps, values


def read_bag(path, namespace: str = '', dt: Optional[float] = None) -> Recording:
    """Read a rosbag2 directory (any storage rosbags reads) into a :class:`Recording`."""
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    path = Path(path)
    try:
        with Reader(path) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
            inputs, outputs = _find_topics(topics, namespace, path)
            wanted = (inputs if isinstance(inputs, tuple) else (inputs,)) + (
                outputs if isinstance(outputs, tuple) else (outputs,))
            messages = _read_messages(reader, typestore, wanted)
    except ReaderError as exc:
        raise RecordingError(f'{path}: not a readable rosbag2 bag ({exc})') from None
    u_stamps, u_values = _combine(inputs, messages, 'input', path)
    y_stamps, y_values = _combine(outputs, messages, 'output', path)
    return from_events(u_stamps, u_values, y_stamps, y_values, str(path), dt)


def read_recording(path, namespace: str = '', dt: Optional[float] = None) -> Recording:
    """Read a CSV file, a rosbag2 directory or a bag file (.mcap, .db3), by what ``path`` is."""
    path = Path(path)
    if path.is_dir() or (path.suffix in BAG_SUFFIXES and path.is_file()):
        return read_bag(path, namespace, dt)
    if not path.exists():
        raise RecordingError(f'{path}: no such file or bag directory')
    return read_csv(path)
