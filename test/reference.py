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

"""Loop-based reference values that the tests check the vectorised code against."""

import numpy as np


def expected_values(abstraction, occupancy):
    """Return round(100 p(y=1|t)) per leaf, -1 where all its cells are unknown (a loop)."""
    leaves = abstraction.leaves
    values = []
    for row, col, size, p_occupied in zip(leaves.row, leaves.col, leaves.size,
                                          leaves.p_occupied):
        block = occupancy[row:row + size, col:col + size]
        values.append(-1 if (block == -1).all() else round(100 * p_occupied))
    return np.array(values)


def segment_touches(p, q, row, col):
    """Whether the segment pq meets the closed cell [col, col+1] x [row, row+1] (clipping)."""
    low, high = 0.0, 1.0
    delta = (q[0] - p[0], q[1] - p[1])
    for axis, (lower, upper) in enumerate(((col, col + 1), (row, row + 1))):
        if delta[axis] == 0:
            if not lower - 1e-12 <= p[axis] <= upper + 1e-12:
                return False
            continue
        t0, t1 = sorted(((lower - p[axis]) / delta[axis], (upper - p[axis]) / delta[axis]))
        low, high = max(low, t0), min(high, t1)
    return low <= high + 1e-12


def path_clear(blocked, points):
    """Whether a polyline in cell units touches no blocked cell, by a loop over cells."""
    height, width = blocked.shape
    for p, q in zip(points[:-1], points[1:]):
        for row in range(int(min(p[1], q[1])) - 1, int(max(p[1], q[1])) + 2):
            for col in range(int(min(p[0], q[0])) - 1, int(max(p[0], q[0])) + 2):
                inside = 0 <= row < height and 0 <= col < width
                if segment_touches(p, q, row, col) and (not inside or blocked[row, col]):
                    return False
    return True


def reference_index_grid(leaves):
    """Return the leaf index of every map cell, leaf by leaf: the reference of index_grid."""
    index = np.full((1 << leaves.depth, 1 << leaves.depth), -1, dtype=np.int32)
    for leaf in range(len(leaves)):
        row, col, size = int(leaves.row[leaf]), int(leaves.col[leaf]), int(leaves.size[leaf])
        index[row:row + size, col:col + size] = leaf
    return index[:leaves.shape[0], :leaves.shape[1]]
