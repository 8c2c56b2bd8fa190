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
Vectorised ``'%.17g'`` text of float tables, byte for byte, for fast CSV writing.

``'%.17g'`` (what ``numpy.savetxt`` writes) gives 17 significant digits, so every double
reads back exactly, but it formats one number per Python call.  :func:`format_table` does
the same with whole-array numpy operations:

- the 17 digits of ``x`` are ``round(|x| 10^(16 - e))``, ``e = floor(log10 |x|)``; the
  product is formed exactly as ``p + r`` (Dekker's two-product, with ``10^k`` as a sum of
  two doubles), so the rounding, ties to even included, is the correctly rounded one that
  ``printf`` gives;
- their characters come from a table of 4-digit groups; the layout (positional for
  exponents -4..16, else ``d.ddde+XX``, trailing zeros of the fraction dropped) is built for
  all values of one exponent in a column at once;
- non-finite values, magnitudes beyond 1e+-280 and (in theory) products within 1e-9
  of a tie that the two-double power cannot settle go through Python's ``'%.17g'``.
"""

from fractions import Fraction

import numpy as np

DIGITS = 17
RANGE = 280
"""Values with |x| in [1e-280, 1e280] are formatted by numpy, others by Python."""

_GROUPS = np.frombuffer(''.join(f'{k:04d}' for k in range(10000)).encode(),
                        dtype=np.uint32)
"""The 4 characters of 0000..9999 as one uint32 each (for a gather into a uint32 view)."""

_TRAILING = np.array([4] + [len(f'{k:04d}') - len(f'{k:04d}'.rstrip('0'))
                            for k in range(1, 10000)], dtype=np.int64)
"""Trailing zeros of each 4-digit group (4 for 0000)."""

_SPLIT = 134217729.0
"""2^27 + 1: Veltkamp's constant, splits a double into two 26-bit halves."""


_POWER_OFFSET = RANGE + DIGITS + 4
"""10^k is tabulated for |k| <= _POWER_OFFSET (margin for exponents corrected by one)."""


def _power_table():
    """Return 10^k = high + low as two arrays (|error| < 2^-106 10^k), |k| <= _POWER_OFFSET."""
    exponents = range(-_POWER_OFFSET, _POWER_OFFSET + 1)
    high, low = [], []
    for k in exponents:
        exact = Fraction(10) ** k
        first = float(exact)
        high.append(first)
        low.append(float(exact - Fraction(first)))
    return np.array(high), np.array(low)


_POWER_HIGH, _POWER_LOW = _power_table()


def _split(values):
    big = values * _SPLIT
    high = big - (big - values)
    return high, values - high


def _scaled(magnitude, exponent):
    """Return (p, r): |x| 10^(16 - e) = p + r, p an even integer-valued double >= 2^53."""
    index = DIGITS - 1 - exponent + _POWER_OFFSET
    power, power_low = _POWER_HIGH[index], _POWER_LOW[index]
    product = magnitude * power
    a_high, a_low = _split(magnitude)
    b_high, b_low = _split(power)
    error = ((a_high * b_high - product) + a_high * b_low + a_low * b_high) + a_low * b_low
    return product, error + magnitude * power_low


def _digits(magnitude: np.ndarray):
    """Return (digit chars (n, 17), significant digits, exponent, unsure) of |x| > 0."""
    exponent = np.floor(np.log10(magnitude)).astype(np.int64)
    for _ in range(3):   # log10 may be one off near powers of ten; rounding may carry
        product, rest = _scaled(magnitude, exponent)
        number = product.astype(np.int64) + np.rint(rest).astype(np.int64)
        high = number >= 10 ** DIGITS
        low = number < 10 ** (DIGITS - 1)
        if not (high.any() or low.any()):
            break
        exponent += high.astype(np.int64) - low.astype(np.int64)
    fraction = rest - np.floor(rest)
    unsure = (np.abs(fraction - 0.5) < 1e-9) & (_POWER_LOW[
        DIGITS - 1 - exponent + _POWER_OFFSET] != 0.0)
    lead = number // 10 ** 16
    rest_digits = number - lead * 10 ** 16
    groups = []
    for power in (10 ** 12, 10 ** 8, 10 ** 4):
        group = rest_digits // power
        rest_digits -= group * power
        groups.append(group)
    groups.append(rest_digits)
    chars = np.empty((magnitude.shape[0], 20), dtype=np.uint8)
    words = chars.view(np.uint32)
    words[:, 0] = lead.astype(np.uint32) + ord('0')
    trailing = np.full(magnitude.shape[0], 16, dtype=np.int64)
    for k, group in enumerate(groups):
        words[:, k + 1] = _GROUPS[group]
        trailing = np.where(group != 0, 4 * (3 - k) + _TRAILING[group], trailing)
    digits = np.concatenate((chars[:, :1], chars[:, 4:]), axis=1)
    return digits, DIGITS - trailing, exponent, unsure


def _layout(exponent: int):
    """
    Characters of the text of a value with ``exponent`` (without the sign), as arrays.

    :returns: (sources, keys): ``sources[p]`` is a digit index 0..16, or a character
        (negative: ``-ord(c)``); character p is kept when ``keys[p] < significant digits``
        (-1: always; a fraction digit: its index; the '.': the first fraction digit's)
    """
    if -4 <= exponent < DIGITS:
        if exponent >= 0:
            whole = list(range(exponent + 1))
            fraction = list(range(exponent + 1, DIGITS))
            sources = whole + [-ord('.')] + fraction
            keys = [-1] * len(whole) + [exponent + 1] + fraction
        else:
            sources = [-ord('0'), -ord('.')] + [-ord('0')] * (-exponent - 1) + list(range(DIGITS))
            keys = [-1] * (len(sources) - DIGITS) + [-1] + list(range(1, DIGITS))
    else:
        power = [-ord(c) for c in f'e{"-" if exponent < 0 else "+"}{abs(exponent):02d}']
        sources = [0, -ord('.')] + list(range(1, DIGITS)) + power
        keys = [-1, 1] + list(range(1, DIGITS)) + [-1] * len(power)
    return np.array(sources), np.array(keys)


class _Column:
    """The parts of the ``'%.17g'`` text of one column of values."""

    def __init__(self, values: np.ndarray):
        self.values = values
        magnitude = np.abs(values)
        self.negative = np.flatnonzero(np.signbit(values) & ~np.isnan(values))
        self.zero = np.flatnonzero(magnitude == 0.0)
        inside = (magnitude >= 10.0 ** -RANGE) & (magnitude <= 10.0 ** RANGE)
        self.work = np.flatnonzero(inside)
        python = [np.flatnonzero(~inside & (magnitude != 0.0))]
        self.groups = []
        width = 1
        if self.work.size:
            digits, significant, exponent, unsure = _digits(magnitude[self.work])
            python.append(self.work[unsure])
            order = np.argsort(exponent.astype(np.int16), kind='stable')
            ordered = exponent[order]
            cuts = np.flatnonzero(ordered[1:] != ordered[:-1]) + 1
            for start, stop in zip(np.concatenate(([0], cuts)),
                                   np.concatenate((cuts, [order.size]))):
                layout = _layout(int(ordered[start]))
                self.groups.append((order[start:stop], layout))
                width = max(width, layout[0].size)
            self.digits, self.significant = digits, significant
        self.python = np.concatenate(python)
        self.texts = [('%.17g' % values[k]).encode() for k in self.python]
        self.width = 1 + max([width] + [len(text) for text in self.texts])
        """Characters of the longest text, with the sign."""

    def fill(self, slots: np.ndarray) -> None:
        """Write the texts into ``slots`` (n, width), NUL-padded."""
        slots[self.negative, 0] = ord('-')
        slots[self.zero, 1] = ord('0')
        for members, (sources, keys) in self.groups:
            digits = self.digits[members]
            block = digits[:, np.maximum(sources, 0)]
            constant = sources < 0
            block[:, constant] = -sources[constant]
            block = np.where(keys[None, :] < self.significant[members][:, None], block, 0)
            rows = self.work[members]
            if rows.size == slots.shape[0]:
                slots[:, 1:1 + sources.size] = block
            else:
                slots[rows, 1:1 + sources.size] = block
        for index, text in zip(self.python, self.texts):
            slots[index] = 0
            slots[index, :len(text)] = np.frombuffer(text, dtype=np.uint8)


def format_table(table: np.ndarray) -> bytes:
    """
    Return the CSV text of ``table`` (n, m): each value as ``'%.17g'``, rows ending in newline.

    Equal, byte for byte, to ``numpy.savetxt(..., fmt='%.17g', delimiter=',')``.
    """
    table = np.asarray(table, dtype=float)
    n, m = table.shape
    columns = [_Column(table[:, j]) for j in range(m)]
    edges = np.cumsum([0] + [column.width + 1 for column in columns])
    slots = np.zeros((n, int(edges[-1])), dtype=np.uint8)
    for j, column in enumerate(columns):
        column.fill(slots[:, edges[j]:edges[j + 1] - 1])
        slots[:, edges[j + 1] - 1] = ord(',') if j < m - 1 else ord('\n')
    return slots.tobytes().translate(None, b'\x00')
