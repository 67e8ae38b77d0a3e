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


"""Candidate sets of a solve: their exact sums and tie rule, the best so far and the proof."""

from dataclasses import dataclass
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


class Proof(NamedTuple):
    """The end of a solve: the chosen set, its value and the bound proven on the optimum."""

    chosen: np.ndarray
    value: float
    bound: float


@dataclass
class SolveStats:
    """
    What a solve did, for the benchmarks and the tests.

    Attributes
    ----------
    k0 : int
        The deepest level of the top tree whose assignments were enumerated.
    dp_runs : int
        The level DPs run, one per top assignment and threshold.
    ub : float or None
        The tightest bound the top assignments proved on the fine multiplier grid, before the
        verification's last start; None if it was not computed.
    off_lattice_runs : int
        The DPs run again block by block, as the best root point merged by key missed the budget.
    restarts : int
        The times the verification's ladder started again from a deeper top tree.
    tries_run_out : int
        The tries at the incumbent that ran out of their time.
    forked_steps : int
        The steps of the ladder run in worker processes.

    """

    k0: int = 0
    dp_runs: int = 0
    ub: float | None = None
    off_lattice_runs: int = 0
    restarts: int = 0
    tries_run_out: int = 0
    forked_steps: int = 0


class Progress:
    """
    The best incumbent and the tightest bound a solve has found so far, and its counts.

    Parameters
    ----------
    rate : bool
        The form: True for the rate form (bounds above), False for the relevance form.
    top_level : int
        The top level the solve starts from.

    """

    def __init__(self, rate: bool, top_level: int) -> None:
        self.rate = rate
        self.best: Solution | None = None
        self.proven: float | None = None
        self.stats = SolveStats(k0=top_level)

    def note(self, solution: Solution) -> None:
        """Keep solution as the incumbent if it beats the current one."""
        if self.best is None or solution.beats(self.best, self.rate):
            self.best = solution

    def note_bound(self, bound: float | None) -> None:
        """Keep the tightest proven bound on the optimum."""
        if bound is not None and (self.proven is None
                                  or (bound < self.proven if self.rate else bound > self.proven)):
            self.proven = bound
