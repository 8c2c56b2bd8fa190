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
What the validator's callbacks feed: counts, eq. 52 on the stamps, the figure's traces (no rclpy).

Memory stays flat: every sample goes into the streaming eq. 52
(:class:`transelevator_ros.core.scoring.StreamingScorer`) and into bounded, decimated traces
for the figure (:class:`Trace`); nothing grows with the recording's length.

Sources of U and Y, each scored on its own time base (:data:`BASES`), side by side while the
samples stream; :meth:`Recording.finish` keeps the best one that was recorded:

- ``stamped`` (a simulator): U from ``applied_voltages`` (the voltages applied from each stamp
  on: the honest record of U), Y from ``pot_voltages``, all on their stamps (simulated
  time).  Nothing is paired or re-stamped.
- ``mixed`` (a rig that publishes stamped outputs but no applied record): U from the command
  topics at their receive time on the validator's clock (what was sent, with its transport
  latency), Y from the ``pot_voltages`` stamps.  Only when the two clocks agree (the 5th
  percentile of ``receive time - stamp`` within :data:`CLOCK_MISMATCH_NS`).
- ``received`` (a rig with unstamped topics only, or clocks that differ): U from the command
  topics and Y from the per-axis potentiometer topics, both at their receive time.
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .metrics import NS_PER_S, Signal
from .scoring import Scores, StreamingScorer

CLOCK_MISMATCH_NS = 5 * NS_PER_S
"""|receive time - stamp| above this (least-delayed messages) means the clocks differ: a
validator on wall time while the rig stamps simulated time, say (decades apart), not a
validator that falls behind under load (a lag of a fraction of a second)."""
OFFSET_PERCENTILE = 5
"""Percentile of ``receive time - stamp`` taken as the clock offset: the least-delayed
messages, so that a backlog in the validator's queue does not count as a clock difference."""
TRACE_POINTS = 2048
"""Points kept per trace for the figure (decimated by 2 whenever full)."""
GAP_KINDS = 256
"""Distinct stamp gaps (rounded to 1 us) counted per topic, for the period and the losses."""
BASES = {'stamped': ('applied', 'pots'), 'mixed': ('commands', 'pots'),
         'received': ('commands', 'axis_pots')}
"""Time base: (source of U, source of Y)."""
CLOCK_OF = {'stamped': 'stamp', 'mixed': 'stamp', 'received': 'receive'}
"""The clock of each base's origin and end: the stamps, or the validator's receive times."""
DESCRIPTIONS = {
    'stamped': 'stamps (simulated time): U from the applied record ({applied}), Y from '
               '{pots}, states from {joints}',
    'mixed': 'no applied record: U from the command topics ({commands}) at their receive '
             'time on the validator clock (what was sent, transport latency included); Y '
             'from the {pots} stamps',
    'received': 'receive time on the validator clock: U from the command topics '
                '({commands}), Y from {axis_pots}',
}


class TopicCounter:
    """
    Message counts of one topic: received, recorded, and for a sampled topic the losses.

    A sampled topic (``grid``) publishes every period: its stamps' gaps give the period (the
    most common gap) and the samples lost (a gap of n periods lost n - 1), no sequence
    numbers needed.
    """

    def __init__(self, topic: str, label: str, grid: bool = False):
        self.topic = topic
        self.label = label
        self.grid = grid
        self.total = 0
        self.clear()

    def clear(self) -> None:
        """Forget the recording (the received total stays)."""
        self.in_recording = 0
        self.first_stamp: Optional[int] = None
        self.last_stamp: Optional[int] = None
        self._gaps: Dict[int, int] = {}

    def received(self) -> None:
        """Count a message that arrived, recording or not."""
        self.total += 1

    def recorded(self, stamp: Optional[int] = None) -> None:
        """Count a message taken into the recording (with its stamp, if it has one)."""
        self.in_recording += 1
        if stamp is None:
            return
        if self.grid and self.last_stamp is not None:
            key = round((stamp - self.last_stamp) / 1000)
            if key in self._gaps or len(self._gaps) < GAP_KINDS:
                self._gaps[key] = self._gaps.get(key, 0) + 1
        if self.first_stamp is None:
            self.first_stamp = stamp
        self.last_stamp = stamp

    @property
    def period(self) -> Optional[int]:
        """Return the most common positive gap between stamps (ns), or None."""
        positive = [(count, gap) for gap, count in self._gaps.items() if gap > 0]
        return max(positive)[1] * 1000 if positive else None

    def lost(self) -> Optional[int]:
        """Return the samples missing from the stamp grid (None: a topic that is not sampled)."""
        if not self.grid:
            return None
        period = self.period
        if not period:
            return 0
        return sum((round(gap * 1000 / period) - 1) * count
                   for gap, count in self._gaps.items() if gap * 1000 > 1.5 * period)

    def report(self) -> Dict:
        """Return the report's ``messages`` entry."""
        return {'received': self.total, 'in_recording': self.in_recording,
                'lost': self.lost(), 'first_stamp_ns': self.first_stamp,
                'last_stamp_ns': self.last_stamp}


class Trace:
    """A bounded, decimated copy of a signal for the figure: every ``stride``-th sample."""

    def __init__(self, width: int = 1, capacity: int = TRACE_POINTS):
        self.capacity = capacity
        self.stamps = np.empty(capacity, dtype=np.int64)
        self.values = np.empty((capacity, width))
        self.size = 0
        self.stride = 1
        self._skipped = 0
        self.last: Optional[Tuple[int, np.ndarray]] = None

    def add(self, stamp: int, values) -> None:
        """Offer a sample; keep it if it falls on the stride."""
        self.last = (int(stamp), values)
        self._skipped += 1
        if self._skipped < self.stride:
            return
        self._skipped = 0
        if self.size == self.capacity:
            half = self.capacity // 2
            self.stamps[:half] = self.stamps[0:self.capacity:2]
            self.values[:half] = self.values[0:self.capacity:2]
            self.size = half
            self.stride *= 2
        self.stamps[self.size] = stamp
        self.values[self.size] = values
        self.size += 1

    def arrays(self) -> Tuple[np.ndarray, np.ndarray]:
        """(stamps, values) kept, plus the latest sample: copies."""
        stamps, values = self.stamps[:self.size], self.values[:self.size]
        if self.last is not None and (not self.size or self.last[0] > stamps[-1]):
            stamps = np.append(stamps, self.last[0])
            values = np.vstack([values, np.reshape(self.last[1], (1, -1))])
        return stamps.copy(), values.copy()


class TimeBase:
    """Eq. 52 and the figure's traces on one time base (see :data:`BASES`)."""

    def __init__(self, name: str, references: Dict[str, Sequence[Signal]],
                 topics: Dict[str, Sequence[str]]):
        self.name = name
        self.topics = topics
        self.scorer = StreamingScorer(references, topics)
        self.traces = {key: [Trace() for _ in range(3)] for key in ('u', 'y')}
        self.last: Dict[str, List[Optional[int]]] = {key: [None] * 3 for key in ('u', 'y')}
        self.started = False

    def start(self, t0: int, duration_ns: int) -> None:
        """Fix the origin (the reference's t = 0 on this base's clock) and the duration."""
        self.scorer.start(t0, duration_ns)
        self.started = True

    def add(self, key: str, k: int, stamp: int, value: float) -> None:
        """Feed a sample of group ``key`` ('u' or 'y'), channel ``k``."""
        self.scorer.add(key, k, stamp, value)
        self.traces[key][k].add(stamp, value)
        self.last[key][k] = int(stamp)


class Recording:
    """
    One run's recording: counters, streaming eq. 52 on each time base, figure traces.

    :param references: {'u': 3 input signals, 'y': 3 output signals} of the reference, stamps
        from its origin (moved onto the run by :meth:`start`)
    :param topics: {'applied': name, 'pots': name, 'joints': name, 'commands': 3 per-axis
        command topics, 'command_array': the [U1, U2, U3] command topic, 'axis_pots': 3
        per-axis potentiometer topics}
    """

    def __init__(self, references: Dict[str, Sequence[Signal]], topics: Dict):
        self._references = references
        self.topics = topics
        self.counters = {
            'applied': TopicCounter(topics['applied'], 'U applied'),
            'pots': TopicCounter(topics['pots'], 'Y', grid=True),
            'joints': TopicCounter(topics['joints'], 'joint_states', grid=True),
            'commands': [TopicCounter(t, f'U{k + 1} command')
                         for k, t in enumerate(topics['commands'])],
            'command_array': TopicCounter(topics['command_array'], 'U command'),
            'axis_pots': [TopicCounter(t, f'Y{k + 1}') for k, t in enumerate(topics['axis_pots'])],
        }
        self.extra: Dict[str, TopicCounter] = {}
        self.clear()

    def add_topic(self, topic: str, label: str) -> TopicCounter:
        """Count a topic that is only recorded into the bag."""
        self.extra[topic] = TopicCounter(topic, label)
        return self.extra[topic]

    def _channel_names(self, source: str) -> List[str]:
        if source == 'applied':
            return [f'{self.topics["applied"]} U{k + 1}' for k in range(3)]
        if source == 'pots':
            return [f'{self.topics["pots"]} Y{k + 1}' for k in range(3)]
        if source == 'commands':
            return [f'{t} (or {self.topics["command_array"]})' for t in self.topics['commands']]
        return list(self.topics['axis_pots'])

    def clear(self) -> None:
        """Start the recording afresh (received totals stay)."""
        for counter in self.all_counters():
            counter.clear()
        self.bases = {name: TimeBase(name, self._references,
                                     {'u': self._channel_names(u), 'y': self._channel_names(y)})
                      for name, (u, y) in BASES.items()}
        self.offsets = Trace()
        self.offset: Optional[int] = None
        self.chosen = self.bases['stamped']
        self.states = Trace(width=9)
        self.origins: Dict[str, Optional[int]] = {'stamp': None, 'receive': None}

    def all_counters(self) -> List[TopicCounter]:
        """Every counter: the scored topics, then those only in the bag."""
        c = self.counters
        return ([c['applied'], c['pots'], c['joints']] + c['commands'] + [c['command_array']]
                + c['axis_pots'] + list(self.extra.values()))

    def start(self, clock: str, t0: int, duration_ns: int = 0) -> None:
        """Fix the origin on ``clock`` ('stamp' or 'receive') of the bases on that clock."""
        self.origins[clock] = int(t0)
        for name, base in self.bases.items():
            if CLOCK_OF[name] == clock and not base.started:
                base.start(int(t0), duration_ns)

    @property
    def t0(self) -> Optional[int]:
        """Return the origin of the stamped bases (None before it is known)."""
        return self.origins['stamp']

    @property
    def scorer(self) -> StreamingScorer:
        """Return the eq. 52 of the chosen base (the stamped one until :meth:`finish`)."""
        return self.chosen.scorer

    @property
    def traces(self) -> Dict[str, List[Trace]]:
        """Return the figure's traces on the chosen base."""
        return self.chosen.traces

    # --- samples already on their clock --------------------------------------------------
    def add_input(self, k: int, stamp: int, value: float) -> None:
        """Take an applied input U_k+1, valid from ``stamp`` (simulated time) on."""
        self.bases['stamped'].add('u', k, stamp, value)

    def add_output(self, k: int, stamp: int, value: float) -> None:
        """Take an output sample Y_k+1 stamped ``stamp``."""
        for name in ('stamped', 'mixed'):
            self.bases[name].add('y', k, stamp, value)

    def add_state(self, stamp: int, position, velocity, effort) -> None:
        """Take a true-state sample (joint_states) for the figure."""
        row = []
        for field in (position, velocity, effort):
            values = [float(v) for v in list(field)[:3]]
            row += values + [math.nan] * (3 - len(values))
        self.states.add(stamp, row)

    # --- messages ------------------------------------------------------------------------
    def _went_back(self, counter: TopicCounter, stamp: int) -> Optional[str]:
        if counter.last_stamp is not None and stamp < counter.last_stamp:
            return (f'stamp went back from {counter.last_stamp} to {stamp} ns (the simulator '
                    'restarted or its time was reset)')
        return None

    def take_applied(self, stamp: int, values: Sequence[float]) -> None:
        """Take an applied_voltages entry: (U1, U2, U3) from ``stamp`` on."""
        self.counters['applied'].recorded(stamp)
        for k, value in enumerate(values):
            self.add_input(k, stamp, value)

    def take_outputs(self, received: int, stamp: int, values: Sequence[float]) -> Optional[str]:
        """Take a pot_voltages sample; return a restart reason (taking nothing) or None."""
        counter = self.counters['pots']
        reason = self._went_back(counter, stamp)
        if reason:
            return reason
        counter.recorded(stamp)
        self.offsets.add(stamp, received - stamp)
        for k, value in enumerate(values):
            self.add_output(k, stamp, value)
        return None

    def take_state(self, stamp: int, position, velocity, effort) -> Optional[str]:
        """Take a joint_states sample; return a restart reason (taking nothing) or None."""
        counter = self.counters['joints']
        reason = self._went_back(counter, stamp)
        if reason:
            return reason
        counter.recorded(stamp)
        self.add_state(stamp, position, velocity, effort)
        return None

    def take_command(self, k: Optional[int], received: int, values: Sequence[float]) -> None:
        """Take a command: one axis ``k`` (values[0]), or all three (``k`` None)."""
        counter = self.counters['command_array'] if k is None else self.counters['commands'][k]
        counter.recorded()
        axes = range(3) if k is None else [k]
        for axis, value in zip(axes, values):
            for name in ('mixed', 'received'):
                self.bases[name].add('u', axis, received, value)

    def take_axis_output(self, k: int, received: int, value: float) -> None:
        """Take a per-axis potentiometer sample (no stamp: its receive time)."""
        self.counters['axis_pots'][k].recorded()
        self.bases['received'].add('y', k, received, value)

    # --- the end ---------------------------------------------------------------------------
    def _recorded(self, source: str) -> bool:
        c = self.counters
        if source == 'commands':
            return any(x.in_recording for x in c['commands'] + [c['command_array']])
        if source == 'axis_pots':
            return any(x.in_recording for x in c['axis_pots'])
        return c[source].in_recording > 0

    def choose(self) -> str:
        """Choose the time base (:data:`BASES`) from what was recorded; return its name."""
        _, offsets = self.offsets.arrays()
        if offsets.size:
            self.offset = int(np.percentile(offsets[:, 0], OFFSET_PERCENTILE))
        agree = self.offset is not None and abs(self.offset) <= CLOCK_MISMATCH_NS
        if self._recorded('applied') or not self._recorded('commands'):
            name = 'stamped' if self._recorded('pots') or not self._recorded('axis_pots') \
                else 'received'
        elif self._recorded('pots') and agree:
            name = 'mixed'
        else:
            name = 'received'
        if not self.bases[name].started:
            name = 'stamped' if self.bases['stamped'].started else name
        self.chosen = self.bases[name]
        return name

    def describe(self) -> str:
        """Return how the chosen base stamps U, Y and the states (for the report)."""
        topics = {key: (', '.join(v) if isinstance(v, list) else v)
                  for key, v in self.topics.items()}
        topics['commands'] += f', {self.topics["command_array"]}'
        return DESCRIPTIONS[self.chosen.name].format(**topics)

    def finish(self, ends: Dict[str, Optional[int]]) -> Tuple[Optional[Scores], Optional[int]]:
        """
        Choose the time base, then score up to its end (None: its last output sample).

        :param ends: {'stamp': end or None, 'receive': end or None}
        :return: (scores or None when no output was recorded, the end used)
        """
        self.choose()
        clock = CLOCK_OF[self.chosen.name]
        end = ends.get(clock)
        outputs = [s for s in self.chosen.last['y'] if s is not None]
        if not self.chosen.started or not outputs:
            return None, end
        if end is None:
            end = max(outputs)
        return self.scorer.finish(end), end
