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
What the validator's callbacks feed: counts, stamps, eq. 52 and the figure's traces (no rclpy).

Memory stays flat: every sample goes into the streaming eq. 52
(:class:`transelevator_ros.core.scoring.StreamingScorer`) and into bounded, decimated traces
for the figure (:class:`Trace`); nothing grows with the recording's length.

Stamps (the sources of U, Y and the states are three methods, so that switching them to
stamped topics is a change in the node only):

- :meth:`Recording.add_input` / :meth:`Recording.add_output` / :meth:`Recording.add_state`
  take samples already on the run's clock;
- :meth:`Recording.on_command`, :meth:`Recording.on_pot_voltage`,
  :meth:`Recording.on_joint_states` adapt today's topics: a command gets its receive time;
  a potentiometer sample (std_msgs/Float64, no header) the stamp of the ``joint_states``
  message of the same simulator tick, matched by publication sequence number
  (:class:`TickStamper`), or its receive time when there are no sequence numbers or the
  clocks differ (both are scored as the samples come; :meth:`Recording.finish` chooses).
  A potentiometer sample whose tick never arrives is counted ``unstamped`` and left out of
  the tick time base (the zero-order hold bridges it, as it bridges a lost message).
"""

from collections import deque
import math
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .metrics import NS_PER_S, Signal
from .scoring import Scores, StreamingScorer

CLOCK_MISMATCH_NS = 5 * NS_PER_S
"""|receive time - joint_states stamp| above this (least-delayed messages) means the clocks
differ: the validator on wall time while the simulator stamps simulated time, say (decades
apart), not a validator that falls behind under load (a lag of a fraction of a second)."""
OFFSET_PERCENTILE = 5
"""Percentile of ``receive time - stamp`` taken as the clock offset: the least-delayed
messages, so that a backlog in the validator's queue does not count as a clock difference."""
KEEP_TICKS = 4096
"""Recent (sequence, stamp) pairs of joint_states kept to stamp potentiometer samples."""
TRACE_POINTS = 2048
"""Points kept per trace for the figure (decimated by 2 whenever full)."""


class TopicCounter:
    """Message counts of one topic: received, recorded, lost (publication sequence gaps)."""

    def __init__(self, topic: str, label: str):
        self.topic = topic
        self.label = label
        self.total = 0
        self.first_sequence = 0
        self.last_sequence = 0
        self.clear()

    def clear(self) -> None:
        """Forget the recording (the totals stay)."""
        self.in_recording = 0
        self.lost = 0
        self.recorded_sequence = 0
        self.last_stamp: Optional[int] = None
        self.stamped_by_tick = 0
        self.unstamped = 0

    def received(self, sequence: int) -> None:
        """Count a message that arrived, recording or not."""
        self.total += 1
        if sequence:
            if not self.first_sequence:
                self.first_sequence = sequence
            self.last_sequence = sequence

    def restart(self, sequence: int) -> Optional[str]:
        """Why ``sequence`` means a new publisher (it does not increase), or None."""
        if sequence and self.recorded_sequence and sequence <= self.recorded_sequence:
            return (f'publication sequence number fell from {self.recorded_sequence} to '
                    f'{sequence} (a new publisher)')
        return None

    def recorded(self, sequence: int) -> None:
        """Count a message taken into the recording."""
        self.in_recording += 1
        if sequence > 0:
            if self.recorded_sequence and sequence - self.recorded_sequence > 1:
                self.lost += sequence - self.recorded_sequence - 1
            self.recorded_sequence = sequence

    def report(self) -> Dict[str, int]:
        """Return the report's ``messages`` entry."""
        return {'received': self.total, 'in_recording': self.in_recording, 'lost': self.lost,
                'first_sequence': self.first_sequence, 'last_sequence': self.last_sequence}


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


class TickStamper:
    """
    Potentiometer samples stamped with the ``joint_states`` stamp of the same tick.

    The simulator publishes one message per output topic per tick, so the n-th message of
    each of its writers belongs to the same tick (as :func:`metrics.stamps_by_sequence`).
    A sample waits (bounded) until its tick arrives; one whose tick was lost is unstamped.
    """

    def __init__(self, channels: int = 3):
        self._ticks: Dict[int, int] = {}
        self._order: deque = deque()
        self._last_tick = 0
        self._pending = [deque() for _ in range(channels)]
        self.unstamped = [0] * channels
        self.by_tick = [0] * channels

    @property
    def ticks_seen(self) -> bool:
        """Whether any joint_states with a sequence number arrived."""
        return self._last_tick > 0

    def on_tick(self, sequence: int, stamp: int) -> List[Tuple[int, int, float]]:
        """Take a joint_states tick; return the (channel, stamp, value) samples it releases."""
        if sequence > 0:
            self._ticks[sequence] = stamp
            self._order.append(sequence)
            self._last_tick = sequence
            if len(self._order) > KEEP_TICKS:
                del self._ticks[self._order.popleft()]
        return self._release()

    def on_sample(self, k: int, sequence: int, value: float) -> List[Tuple[int, int, float]]:
        """Take a potentiometer sample; return the samples now stamped."""
        if len(self._pending[k]) >= KEEP_TICKS:
            self._pending[k].popleft()
            self.unstamped[k] += 1
        self._pending[k].append((sequence, value))
        return self._release()

    def _release(self) -> List[Tuple[int, int, float]]:
        out = []
        for k, queue in enumerate(self._pending):
            while queue:
                sequence, value = queue[0]
                if sequence in self._ticks:
                    out.append((k, self._ticks[sequence], value))
                    self.by_tick[k] += 1
                elif sequence > self._last_tick:
                    break  # its tick has not arrived yet
                else:
                    self.unstamped[k] += 1
                queue.popleft()
        return out

    def flush(self) -> List[Tuple[int, int, float]]:
        """At the end: release what can be; what never met its tick is unstamped."""
        out = self._release()
        for k, queue in enumerate(self._pending):
            self.unstamped[k] += len(queue)
            queue.clear()
        return out


class TimeBase:
    """Eq. 52 and the figure's traces on one time base (receive times, or simulator ticks)."""

    def __init__(self, references: Dict[str, Sequence[Signal]], topics: Dict):
        self.scorer = StreamingScorer(references, {key: topics[key] for key in ('u', 'y')})
        self.traces = {key: [Trace() for _ in range(3)] for key in ('u', 'y')}
        self.last = {key: [None] * 3 for key in ('u', 'y')}

    def add(self, key: str, k: int, stamp: int, value: float) -> None:
        """Feed a sample of group ``key`` ('u' or 'y'), channel ``k``."""
        self.scorer.add(key, k, stamp, value)
        self.traces[key][k].add(stamp, value)
        self.last[key][k] = int(stamp)


class Recording:
    """
    One run's recording: counters, stamping, streaming eq. 52, figure traces.

    Two time bases run side by side while the samples stream (the choice needs the whole
    recording, as it did when the recording was kept in memory): receive times, and, with
    publication sequence numbers, simulator ticks.  :meth:`finish` keeps the ticks when the
    clock offset, the :data:`OFFSET_PERCENTILE` th percentile of ``receive time -
    joint_states stamp`` over the recording (from a bounded, decimated sample of it), is
    within :data:`CLOCK_MISMATCH_NS`.

    :param references: {'u': 3 input signals, 'y': 3 output signals} of the reference,
        stamps from its origin (moved onto the run by :meth:`start`)
    :param topics: {'u': command topics, 'y': potentiometer topics, 'joints': topic}
    :param use_sequence: publication sequence numbers are available (stamp by tick)
    """

    def __init__(self, references: Dict[str, Sequence[Signal]], topics: Dict,
                 use_sequence: bool):
        self._references = references
        self._topics = topics
        self.counters = {'u': [TopicCounter(t, f'U{k + 1}') for k, t in enumerate(topics['u'])],
                         'y': [TopicCounter(t, f'Y{k + 1}') for k, t in enumerate(topics['y'])],
                         'joints': TopicCounter(topics['joints'], 'joint_states')}
        self.use_sequence = use_sequence
        self.clear()

    def clear(self) -> None:
        """Start the recording afresh (received totals stay)."""
        for counter in self.all_counters():
            counter.clear()
        self.receive = TimeBase(self._references, self._topics)
        self.ticks = TimeBase(self._references, self._topics) if self.use_sequence else None
        self.stamper = TickStamper()
        self.offsets = Trace()
        self.offset: Optional[int] = None
        self.use_ticks = False
        self.chosen = self.receive
        self.states = Trace(width=9)
        self.last_state_stamp: Optional[int] = None
        self.t0: Optional[int] = None

    def _bases(self) -> List[TimeBase]:
        return [self.receive] + ([self.ticks] if self.ticks is not None else [])

    def all_counters(self) -> List[TopicCounter]:
        """Counters of the commands, the outputs and joint_states."""
        return self.counters['u'] + self.counters['y'] + [self.counters['joints']]

    def start(self, t0: int, duration_ns: int = 0) -> None:
        """Fix the run's time origin (the reference's t = 0) and the recording's duration."""
        self.t0 = int(t0)
        for base in self._bases():
            base.scorer.start(self.t0, duration_ns)

    @property
    def scorer(self) -> StreamingScorer:
        """Return the eq. 52 of the chosen time base (receive times until :meth:`finish`)."""
        return self.chosen.scorer

    @property
    def traces(self) -> Dict[str, List[Trace]]:
        """Return the figure's traces on the chosen time base."""
        return self.chosen.traces

    # --- samples on the run's clock -------------------------------------------------------
    def add_input(self, k: int, stamp: int, value: float) -> None:
        """Take an applied input U_k+1, valid from ``stamp`` on."""
        for base in self._bases():
            base.add('u', k, stamp, value)

    def add_output(self, k: int, stamp: int, value: float) -> None:
        """Take an output sample Y_k+1 at ``stamp`` (already on the run's clock)."""
        for base in self._bases():
            base.add('y', k, stamp, value)

    def add_state(self, stamp: int, position, velocity, effort) -> None:
        """Take a true-state sample (joint_states) for the figure."""
        row = []
        for field in (position, velocity, effort):
            values = [float(v) for v in list(field)[:3]]
            row += values + [math.nan] * (3 - len(values))
        self.states.add(stamp, row)
        self.last_state_stamp = int(stamp)

    # --- today's topics --------------------------------------------------------------------
    def on_command(self, k: int, received: int, sequence: int, value: float) -> None:
        """Take a command message: U from its receive time on."""
        self.counters['u'][k].recorded(sequence)
        self.add_input(k, received, value)

    def on_pot_voltage(self, k: int, received: int, sequence: int, value: float
                       ) -> Optional[str]:
        """Take a potentiometer message; return a restart reason (taking nothing) or None."""
        counter = self.counters['y'][k]
        reason = counter.restart(sequence)
        if reason:
            return reason
        counter.recorded(sequence)
        self.receive.add('y', k, received, value)
        if self.ticks is not None and sequence > 0:
            self._feed_ticks(self.stamper.on_sample(k, sequence, value))
        return None

    def on_joint_states(self, received: int, sequence: int, stamp: int, position, velocity,
                        effort) -> Optional[str]:
        """Take a joint_states message; return a restart reason (taking nothing) or None."""
        counter = self.counters['joints']
        if self.last_state_stamp is not None and stamp < self.last_state_stamp:
            return (f'stamp went back from {self.last_state_stamp} to {stamp} ns (the '
                    'simulator restarted or its time was reset)')
        reason = counter.restart(sequence)
        if reason:
            return reason
        counter.recorded(sequence)
        self.add_state(stamp, position, velocity, effort)
        self.offsets.add(stamp, received - stamp)
        if self.ticks is not None:
            self._feed_ticks(self.stamper.on_tick(sequence, stamp))
        return None

    def _feed_ticks(self, samples) -> None:
        for k, stamp, value in samples:
            self.ticks.add('y', k, stamp, value)

    # --- the end ---------------------------------------------------------------------------
    def _choose(self) -> None:
        if self.ticks is not None:
            self._feed_ticks(self.stamper.flush())
        _, offsets = self.offsets.arrays()
        if offsets.size:
            self.offset = int(np.percentile(offsets[:, 0], OFFSET_PERCENTILE))
        self.use_ticks = self.ticks is not None and self.stamper.ticks_seen and \
            self.offset is not None and abs(self.offset) <= CLOCK_MISMATCH_NS
        self.chosen = self.ticks if self.use_ticks else self.receive
        for key in ('u', 'y'):
            for k, counter in enumerate(self.counters[key]):
                counter.last_stamp = self.chosen.last[key][k]
        for k, counter in enumerate(self.counters['y']):
            counter.stamped_by_tick = self.stamper.by_tick[k]
            counter.unstamped = self.stamper.unstamped[k]

    def finish(self, end: Optional[int]) -> Tuple[Optional[Scores], Optional[int]]:
        """
        Choose the time base, then score up to ``end`` (None: the last output sample).

        Return (scores or None when no output was recorded, the end used).
        """
        self._choose()
        outputs = [c.last_stamp for c in self.counters['y'] if c.last_stamp is not None]
        if self.t0 is None or not outputs:
            return None, end
        if end is None:
            end = max(outputs)
        return self.scorer.finish(end), end
