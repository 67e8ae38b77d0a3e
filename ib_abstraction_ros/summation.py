# Copyright 2026 The ib_abstraction_ros Authors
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
Exactly rounded sums of nested sets, all at once.

A float64 ``x = m 2^(e - 53)`` with an integer mantissa ``m < 2^53`` (:func:`numpy.frexp`).
Split ``m = hi 2^26 + lo``; per group and exponent the halves are summed as float64, which is
exact while a sum stays below 2^53, so for at most 2^26 values at a time. The groups' exact
sums, running over the groups as Python integers, are rounded once each: the value
:func:`math.fsum` gives for the union of the groups so far, for every group at the cost of
one pass over the values.
"""

import numpy as np

__all__ = ['cumulative_fsums']

# Values summed per bincount: each half is below 2^27, so their sum stays below 2^53.
_CHUNK = 1 << 26


def _exponent_sums(values: np.ndarray, groups: np.ndarray, count: int
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """Return the exact sums of hi and lo per (group, exponent), and the least exponent."""
    mantissa, exponent = np.frexp(values)
    mantissa = np.ldexp(mantissa, 53).astype(np.int64)
    least = int(exponent.min())
    spread = int(exponent.max()) - least + 1
    keys = groups.astype(np.int64) * spread + (exponent - least)
    halves = []
    for part in (mantissa >> 26, mantissa & ((1 << 26) - 1)):
        total = np.zeros(count * spread, dtype=object)
        for begin in range(0, values.size, _CHUNK):
            chunk = slice(begin, begin + _CHUNK)
            sums = np.bincount(keys[chunk], weights=part[chunk].astype(np.float64),
                               minlength=count * spread)
            total += sums.astype(np.int64).astype(object)
        halves.append(total.reshape(count, spread))
    return halves[0], halves[1], least


def cumulative_fsums(values: np.ndarray, groups: np.ndarray, count: int) -> list[float]:
    """
    Return ``math.fsum`` of the values of groups 0..k, for every k < count.

    Parameters
    ----------
    values : numpy.ndarray
        Finite, non-negative float64 values.
    groups : numpy.ndarray
        The group of each value, an integer; values of group ``count`` or more are left out.
    count : int
        The number of groups.

    Returns
    -------
    list of float
        The exactly rounded sum of the values of groups up to each, round half to even.

    """
    values = np.asarray(values, np.float64)
    groups = np.asarray(groups)
    kept = (groups < count) & (values > 0)
    values, groups = values[kept], groups[kept]
    if values.size == 0:
        return [0.0] * count
    high, low, least = _exponent_sums(values, groups, count)
    # The running sum is total 2^scale; exponent least + shift sits shift bits above it.
    scale, total, sums = least - 53, 0, []
    for group in range(count):
        for shift in np.flatnonzero(high[group] | low[group]).tolist():
            total += ((high[group, shift] << 26) + low[group, shift]) << shift
        # int to float and int / int both round correctly, half to even.
        sums.append(float(total << scale) if scale >= 0 else total / (1 << -scale))
    return sums
