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

"""Tests of the exactly rounded sums of nested sets, against math.fsum."""

import math

from ib_abstraction_ros import summation
from ib_abstraction_ros.summation import cumulative_fsums
import numpy as np
import pytest


def fsums(values, groups, count):
    return [math.fsum(values[groups <= group]) for group in range(count)]


@pytest.mark.parametrize('seed', range(40))
def test_cumulative_fsums_are_math_fsum(seed):
    rng = np.random.default_rng(seed)
    size = int(rng.integers(1, 2000))
    values = rng.random(size) * 10.0 ** rng.integers(-40, 6, size)
    values[rng.random(size) < 0.2] = 0.0
    count = int(rng.integers(1, 20))
    groups = rng.integers(0, count + 3, size)      # some in no group
    assert cumulative_fsums(values, groups, count) == fsums(values, groups, count)


def test_cancelling_magnitudes_and_ties_round_as_fsum():
    # 1 + 2^-53 + 2^-53: each partial sum a tie that a running float64 sum loses.
    values = np.array([1.0, 2.0 ** -53, 2.0 ** -53, 1e-300, 1e300, 3.0])
    groups = np.arange(values.size)
    assert cumulative_fsums(values, groups, values.size) == fsums(values, groups, values.size)


def test_chunks_of_bincount_keep_the_sums_exact(monkeypatch):
    monkeypatch.setattr(summation, '_CHUNK', 7)
    values = np.nextafter(1.0, 2.0) * np.arange(1, 101)
    groups = np.arange(100) % 5
    assert cumulative_fsums(values, groups, 5) == fsums(values, groups, 5)


def test_no_values():
    assert cumulative_fsums(np.zeros(3), np.zeros(3, int), 2) == [0.0, 0.0]
    assert cumulative_fsums(np.array([]), np.array([], int), 1) == [0.0]
