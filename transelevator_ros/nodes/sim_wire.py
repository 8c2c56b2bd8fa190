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
Output samples serialized in batches with numpy: a message's CDR bytes with fields patched in.

Why: rclpy converts a Python message to C and serializes it on every ``publish`` (measured
here: 30-40 us for a JointState, most of fast mode's time), while ``publish(bytes)`` hands
already serialized bytes to the middleware (5-8 us).  The simulator's stamped outputs have a
fixed shape (a stamp and a few float64 runs of fixed length; names and frame ids change only
with a parameter), so one message serialized by rclpy itself is a template: each sample is
that template with its stamp and values written at their byte offsets, for a whole batch at
once with a numpy structured array.  The offsets are found, not assumed: the template is
serialized with sentinel values, which are then looked up in its bytes; a batch written this
way is deserialized once at construction and must give back the values written
(:class:`WireError` otherwise, and the caller publishes messages instead).
"""

import struct
from typing import Callable, List, Sequence

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

NS_PER_S = 1_000_000_000
SENTINEL_SEC = 0x1A2B3C4D
SENTINEL_NANOSEC = 0x2C3D4E5F
SMALL_BATCH = 8
"""Rows up to which :meth:`CdrBatch.messages` packs with struct rather than numpy."""
STAMP = struct.Struct('<iI')


class WireError(RuntimeError):
    """A message type's serialized form is not the one expected (a field was not found)."""


def _sentinel(run: int, k: int) -> float:
    """Return a float64 whose 8 bytes occur nowhere else in a template."""
    return struct.unpack('<d', struct.pack('<Q', 0x5FE0_0000_0000_0000 + (run << 20) + k))[0]


def _find(data: bytes, pattern: bytes, what: str) -> int:
    offset = data.find(pattern)
    if offset < 0 or data.find(pattern, offset + 1) >= 0:
        raise WireError(f'cannot locate {what} in the serialized message')
    return offset


class CdrBatch:
    """
    Serialize batches of one message type: a stamp and float64 runs written into a template.

    :param message: a message of the type with every fixed part set (names, frame id); it is
        modified (sentinels) and must have ``header.stamp`` (``stamped``) or ``clock``
    :param runs: setters, one per float64 run: ``setter(message, values)`` writes a sequence
        of float64 values into the message, in the order of the columns given to :meth:`pack`
    :param lengths: number of values of each run
    :param stamp: ``'header'`` (``header.stamp``), ``'clock'`` (``clock``) or ``''`` (none)
    """

    def __init__(self, message, runs: Sequence[Callable], lengths: Sequence[int],
                 stamp: str = 'header'):
        self._type = type(message)
        self._runs = list(runs)
        self._stamp = stamp
        self._original = serialize_message(message)
        time = self._stamp_of(message)
        if time is not None:
            time.sec, time.nanosec = SENTINEL_SEC, SENTINEL_NANOSEC
        for r, (setter, length) in enumerate(zip(runs, lengths)):
            setter(message, [_sentinel(r, k) for k in range(length)])
        template = serialize_message(message)
        if template[:2] != b'\x00\x01':
            raise WireError('the middleware does not serialize as little-endian CDR')
        fields = {'names': [], 'formats': [], 'offsets': []}
        if time is not None:
            fields['names'] += ['sec', 'nanosec']
            fields['formats'] += ['<i4', '<u4']
            fields['offsets'] += [_find(template, struct.pack('<i', SENTINEL_SEC), 'sec'),
                                  _find(template, struct.pack('<I', SENTINEL_NANOSEC),
                                        'nanosec')]
        for r, length in enumerate(lengths):
            first = _find(template, struct.pack('<d', _sentinel(r, 0)), f'run {r}')
            expected = struct.pack(f'<{length}d', *(_sentinel(r, k) for k in range(length)))
            if template[first:first + 8 * length] != expected:
                raise WireError(f'run {r} is not contiguous in the serialized message')
            fields['names'].append(f'r{r}')
            fields['formats'].append(('<f8', (length,)))
            fields['offsets'].append(first)
        fields['itemsize'] = len(template)
        self._dtype = np.dtype(fields)
        self._template = np.frombuffer(template, np.uint8)
        self._template_bytes = template
        self._stamp_at = fields['offsets'][0] if time is not None else None
        if time is not None and fields['offsets'][1] != self._stamp_at + 4:
            raise WireError('sec and nanosec are not adjacent in the serialized message')
        first_run = 2 if time is not None else 0
        self._runs_at = [(struct.Struct(f'<{length}d'), offset) for length, offset in
                         zip(lengths, fields['offsets'][first_run:])]
        self.size = len(template)
        self._check(lengths)

    def _stamp_of(self, message):
        if self._stamp == 'header':
            return message.header.stamp
        if self._stamp == 'clock':
            return message.clock
        return None

    def messages(self, nanoseconds: Sequence[int], *columns: np.ndarray) -> List[bytes]:
        """
        Return one serialized message per row (as :meth:`pack` then :meth:`split`).

        A few rows are packed one by one with :mod:`struct` (a numpy call costs more than a
        message), many with :meth:`pack`.
        """
        count = len(nanoseconds) if self._stamp else len(columns[0])
        if count > SMALL_BATCH:
            return self.split(self.pack(nanoseconds, *columns))
        rows = [column.tolist() for column in columns]
        out = []
        for i in range(count):
            buffer = bytearray(self._template_bytes)
            if self._stamp_at is not None:
                STAMP.pack_into(buffer, self._stamp_at, *divmod(int(nanoseconds[i]), NS_PER_S))
            for (layout, offset), values in zip(self._runs_at, rows):
                layout.pack_into(buffer, offset, *values[i])
            out.append(bytes(buffer))
        return out

    def pack(self, nanoseconds: Sequence[int], *columns: np.ndarray) -> bytes:
        """
        Return ``n`` serialized messages back to back (``size`` bytes each).

        :param nanoseconds: stamp of each message (ns, >= 0), ignored without a stamp
        :param columns: one (n, length) array per run
        """
        count = len(nanoseconds) if self._stamp else len(columns[0])
        buffer = np.tile(self._template, count)
        records = buffer.view(self._dtype)
        if self._stamp:
            ns = np.asarray(nanoseconds, dtype=np.int64)
            records['sec'] = ns // NS_PER_S
            records['nanosec'] = ns % NS_PER_S
        for r, column in enumerate(columns):
            records[f'r{r}'] = column
        return buffer.tobytes()

    def split(self, blob: bytes) -> List[bytes]:
        """Cut the result of :meth:`pack` into one ``bytes`` per message."""
        size = self.size
        return [blob[i:i + size] for i in range(0, len(blob), size)]

    def _check(self, lengths: Sequence[int]) -> None:
        """Deserialize a packed sample and compare it with the message it stands for."""
        rng = np.random.default_rng(1)
        columns = [rng.standard_normal((1, length)) for length in lengths]
        ns = 1_234_567_890_123
        expected = deserialize_message(self._original, self._type)
        time = self._stamp_of(expected)
        if time is not None:
            time.sec, time.nanosec = divmod(ns, NS_PER_S)
        for setter, column in zip(self._runs, columns):
            setter(expected, column[0].tolist())
        for blob in (self.pack([ns], *columns), self.messages([ns], *columns)[0]):
            if deserialize_message(blob, self._type) != expected:
                raise WireError(f'a {self._type.__name__} did not survive serialization')
