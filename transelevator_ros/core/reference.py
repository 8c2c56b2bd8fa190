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
Reference ("real") data for the validator, pure (no rclpy): the paper's, a CSV or a bag.

Three sources, chosen by :func:`load_reference`'s ``source``:

- ``'paper'``: the constants the paper prints (:mod:`transelevator_ros.core.paper`: the
  experiment's inputs, Fig. 6's final outputs, Table 2).  A constant reference: one sample at
  t = 0, held (compared as the paper does, the constant against the recorded signals).
- a CSV file with header ``t,U1,U2,U3,Y1,Y2,Y3`` (t in s, volts; extra columns ignored):
  a time series, zero-order hold between rows, time origin at its first row.  A single row
  is a constant reference.
- a rosbag2 directory (or ``.mcap`` / ``.db3`` file) read with ``rosbags``.  A bag with
  ``applied_voltages`` and ``pot_voltages`` (Vector3Stamped: sim_node's topics, so the
  validator's own bag) is read from those on their stamps, from its last reset on
  (:mod:`.reference_stamped`).  Otherwise three input and three output topics (names given),
  each std_msgs/msg/Float64 (any message with a numeric ``data`` field); stamps are the
  bag's log times, the origin is the earliest message on the six topics.

All stamps of a :class:`Reference` are integer nanoseconds from its origin (t = 0).
"""

from pathlib import Path
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from . import paper
from .files import read_time_table
from .metrics import make_signal, NS_PER_S, Signal, ValidationError, value_at
from .recording_io import RecordingError
from .reference_stamped import has_stamped_topics, stamped_signals

PAPER = 'paper'
CSV_COLUMNS = ('t', 'U1', 'U2', 'U3', 'Y1', 'Y2', 'Y3')
INPUT_NAMES = ('U1', 'U2', 'U3')
OUTPUT_NAMES = ('Y1', 'Y2', 'Y3')
DEFAULT_INPUT_TOPICS = ('x/voltage_cmd', 'z/voltage_cmd', 'y/voltage_cmd')
DEFAULT_OUTPUT_TOPICS = ('x/pot_voltage', 'z/pot_voltage', 'y/pot_voltage')


class ReferenceDataError(ValueError):
    """A reference that cannot be loaded (one line: which file, where, what is wrong)."""


class Reference(NamedTuple):
    """Reference inputs and outputs, stamps in ns from the reference's origin."""

    name: str
    """'paper', or the path it was read from."""
    kind: str
    """'paper', 'csv' or 'bag'."""
    inputs: Tuple[Signal, Signal, Signal]
    outputs: Tuple[Signal, Signal, Signal]
    constant: bool
    """Only final values: each signal is one sample at t = 0, held."""
    table2: Optional[Dict[str, float]]
    """The paper's RMSE (e_u, e_y) when the reference is the paper's."""
    sources: Dict[str, str]
    """Where each part of the reference comes from (paper section/table, file, topics)."""

    @property
    def end(self) -> int:
        """Last stamp of any signal (0 for a constant reference), ns."""
        return int(max(int(s.stamps[-1]) for s in self.inputs + self.outputs))

    def input_at(self, t_ns: int) -> Tuple[float, float, float]:
        """Return the input profile at ``t_ns`` after the origin (first values before it)."""
        values = []
        for signal in self.inputs:
            t = max(int(t_ns), int(signal.stamps[0]))
            values.append(float(value_at(signal, t)))
        return tuple(values)


def _error(message: str) -> ReferenceDataError:
    return ReferenceDataError(message)


def load_paper() -> Reference:
    """Return the paper's constant reference (:mod:`transelevator_ros.core.paper`)."""
    sources = {
        'paper': paper.CITATION,
        'inputs': paper.WHERE['inputs'],
        'outputs_final': paper.WHERE['outputs_final'],
        'rmse': paper.WHERE['rmse'],
    }
    return Reference(
        PAPER, 'paper',
        tuple(make_signal(n, [0], [v]) for n, v in zip(INPUT_NAMES, paper.EXPERIMENT_INPUTS)),
        tuple(make_signal(n, [0], [v]) for n, v in zip(OUTPUT_NAMES, paper.FIG6_FINAL_OUTPUTS)),
        True, dict(paper.TABLE2_RMSE), sources)


def _from_table(name: str, kind: str, times_ns: np.ndarray, table: np.ndarray,
                labels: Sequence[str], sources: Dict[str, str]) -> Reference:
    times_ns = times_ns - times_ns[0]
    signals = [make_signal(label, times_ns, table[:, k]) for k, label in enumerate(labels)]
    return Reference(name, kind, tuple(signals[:3]), tuple(signals[3:]),
                     times_ns.shape[0] == 1, None, sources)


def load_csv(path) -> Reference:
    """
    Read a ``t,U1,U2,U3,Y1,Y2,Y3`` CSV (header required, extra columns ignored).

    :raises ReferenceDataError: unreadable, missing column, non-numeric or non-finite
        cell, times not strictly increasing, no rows
    """
    path = Path(path)
    table = read_time_table(path, CSV_COLUMNS, _error)
    times_ns = np.round(table[:, 0] * NS_PER_S).astype(np.int64)
    if np.any(np.diff(times_ns) <= 0):
        raise _error(f'{path}: two rows less than 1 ns apart')
    return _from_table(str(path), 'csv', times_ns, table[:, 1:], INPUT_NAMES + OUTPUT_NAMES,
                       {'file': str(path), 'columns': ','.join(CSV_COLUMNS)})


def _decode_data(typestore, connection, raw: bytes, path, topic: str) -> float:
    try:
        message = typestore.deserialize_cdr(raw, connection.msgtype)
        return float(message.data)
    except (AttributeError, TypeError, ValueError) as exc:
        raise _error(f'{path}: topic {topic} ({connection.msgtype}): no numeric data field '
                     f'({exc})') from None


def _normalise_topic(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def load_bag(path, input_topics: Sequence[str] = DEFAULT_INPUT_TOPICS,
             output_topics: Sequence[str] = DEFAULT_OUTPUT_TOPICS) -> Reference:
    """
    Read a rosbag2 bag recorded on a machine: 3 input and 3 output Float64 topics.

    Topic names may be relative (``x/voltage_cmd`` matches ``/x/voltage_cmd``).  A bag with
    sim_node's stamped ``applied_voltages`` and ``pot_voltages`` is read from those instead
    (header stamps, from its last reset; :mod:`.reference_stamped`).
    :raises ReferenceDataError: not a readable bag, a named topic missing or empty, a topic
        without a numeric ``data`` field
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError
    from rosbags.typesys import get_typestore, Stores

    path = Path(path)
    topics = [_normalise_topic(t) for t in list(input_topics) + list(output_topics)]
    if len(topics) != 6:
        raise _error(f'{path}: need 3 input and 3 output topics, got {len(input_topics)} and '
                     f'{len(output_topics)}')
    typestore = get_typestore(Stores.ROS2_JAZZY)
    data: Dict[str, Tuple[List[int], List[float]]] = {t: ([], []) for t in topics}
    try:
        with Reader(path) as reader:
            if has_stamped_topics({c.topic: c.msgtype for c in reader.connections}):
                return _load_stamped_bag(path)
            available = sorted({c.topic for c in reader.connections})
            missing = [t for t in topics if t not in available]
            if missing:
                raise _error(f'{path}: bag has no topic(s) {", ".join(missing)} (it has: '
                             f'{", ".join(available) or "none"})')
            wanted = [c for c in reader.connections if c.topic in data]
            for connection, timestamp, raw in reader.messages(connections=wanted):
                stamps, values = data[connection.topic]
                stamps.append(int(timestamp))
                values.append(_decode_data(typestore, connection, raw, path, connection.topic))
    except FileNotFoundError:
        raise _error(f'{path}: no such bag (expected a rosbag2 directory with metadata.yaml, '
                     'or an .mcap/.db3 file)') from None
    except ReaderError as exc:
        raise _error(f'{path}: not a readable rosbag2 bag ({exc})') from None
    empty = [t for t in topics if not data[t][0]]
    if empty:
        raise _error(f'{path}: no messages on topic(s) {", ".join(empty)}')
    origin = min(data[t][0][0] for t in topics)
    signals = []
    for label, topic in zip(INPUT_NAMES + OUTPUT_NAMES, topics):
        stamps, values = data[topic]
        order = np.argsort(np.asarray(stamps, dtype=np.int64), kind='stable')
        try:
            signals.append(make_signal(topic, np.asarray(stamps, dtype=np.int64)[order] - origin,
                                       np.asarray(values)[order]))
        except ValidationError as exc:
            raise _error(f'{path}: {exc}') from None
    constant = all(s.stamps.shape[0] == 1 for s in signals)
    return Reference(str(path), 'bag', tuple(signals[:3]), tuple(signals[3:]), constant, None,
                     {'file': str(path), 'input_topics': ','.join(topics[:3]),
                      'output_topics': ','.join(topics[3:]), 'stamps': 'bag log time'})


def _load_stamped_bag(path: Path) -> Reference:
    try:
        inputs, outputs = stamped_signals(path, INPUT_NAMES, OUTPUT_NAMES)
    except (RecordingError, ValidationError) as exc:
        raise _error(str(exc)) from None
    return Reference(str(path), 'bag', inputs, outputs, False, None,
                     {'file': str(path), 'input_topics': 'applied_voltages',
                      'output_topics': 'pot_voltages',
                      'stamps': 'header stamps (simulated time) from the last reset'})


def load_reference(source: str, input_topics: Sequence[str] = DEFAULT_INPUT_TOPICS,
                   output_topics: Sequence[str] = DEFAULT_OUTPUT_TOPICS) -> Reference:
    """
    Load ``'paper'``, a CSV file (``*.csv``) or a rosbag2 bag (a directory or .mcap/.db3).

    :raises ReferenceDataError: with one line naming the file and the problem
    """
    if not isinstance(source, str) or not source.strip():
        raise _error("reference must be 'paper', a CSV path or a bag directory, got "
                     f'{source!r}')
    if source == PAPER:
        return load_paper()
    path = Path(source).expanduser()
    if path.is_dir() or path.suffix in ('.mcap', '.db3'):
        return load_bag(path, input_topics, output_topics)
    if path.suffix.lower() == '.csv' or path.is_file():
        return load_csv(path)
    raise _error(f'{path}: no such file or directory')
