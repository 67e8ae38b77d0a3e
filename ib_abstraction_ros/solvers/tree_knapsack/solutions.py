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


"""Candidate sets of a solve: their exact sums, the budget and the tie rule of each form."""

import math
from typing import NamedTuple

import numpy as np

from .levels import Tree


class Solution(NamedTuple):
    """A candidate set with its exactly rounded (``math.fsum``) cost and gain."""

    chosen: np.ndarray
    cost: float
    gain: float

    def value(self, rate: bool) -> float:
        """Return the objective: the gain (rate form) or the cost (relevance form)."""
        return self.gain if rate else self.cost

    def meets(self, budget: float, rate: bool) -> bool:
        """Whether the set meets the budget (rate) or the floor (relevance) by its sums."""
        return self.cost <= budget if rate else self.gain >= budget

    def beats(self, other: 'Solution', rate: bool) -> bool:
        """Whether the set is better than other: by its objective, then the other sum."""
        if rate:
            return self.gain > other.gain or (self.gain == other.gain and self.cost < other.cost)
        return self.cost < other.cost or (self.cost == other.cost and self.gain > other.gain)


def finished(tree: Tree, chosen: np.ndarray) -> Solution:
    """Return chosen without the nodes whose chosen subtree gains exactly 0, with its sums."""
    has_gain = chosen & (tree.gain > 0)
    for depth in range(tree.level_count - 1, 0, -1):
        nodes = tree.levels[depth]
        has_gain[tree.parent[nodes[has_gain[nodes]]]] = True
    chosen = chosen & has_gain
    # fsum of a list is about 1.6x faster than of an array, whose items it boxes one by one.
    return Solution(chosen, math.fsum(tree.cost[chosen].tolist()),
                    math.fsum(tree.gain[chosen].tolist()))
