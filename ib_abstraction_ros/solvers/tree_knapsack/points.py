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


"""The frontier points of many nodes at once: ragged arrays, one segment a node."""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True)
class Points:
    """
    Ragged frontier points: segment s holds the points ``offset[s]:offset[s] + length[s]``.

    Attributes
    ----------
    offset, length : numpy.ndarray
        Per segment (int64), its first point and how many it has.
    cost, gain : numpy.ndarray
        Per point (float64), its cost and gain.
    key, shift : numpy.ndarray
        Per point, its cost in lattice units, rounded (float64, NaN if it has none), and its
        offset from it (int64): the sums of its nodes' ``Tree.cost_key`` and
        ``Tree.cost_shift``.

    """

    offset: np.ndarray
    length: np.ndarray
    cost: np.ndarray
    gain: np.ndarray
    key: np.ndarray
    shift: np.ndarray

    def segments(self, rows: np.ndarray) -> 'Points':
        """Return the segments rows, in that order; the point arrays are shared, not copied."""
        return Points(self.offset[rows], self.length[rows], self.cost, self.gain, self.key,
                      self.shift)
