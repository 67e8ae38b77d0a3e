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
