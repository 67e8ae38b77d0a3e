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
Threshold runs: the level DPs of top assignments at a threshold, and the greedy walks.

A run at a threshold t prunes every point whose bound misses t (:class:`.bounds.Objective`
with ``threshold`` t), so it finds the optimum if the optimum reaches t and proves that it
does not otherwise. The greedy walks from the Lagrangian sets of the best top assignments
give the incumbents the runs must beat.
"""

from dataclasses import replace
from typing import NamedTuple

import numpy as np

from .bounds import check_deadline, Objective
from .dp import level_dp, LevelTrace, reconstruct
from .greedy import improve_greedily, ratio_greedy
from .levels import ancestor_closed, Tree
from .solutions import finished, Progress, Solution
from .top import enumerate_top_assignments, RankedTop, TopAssignment


class RootPick(NamedTuple):
    """
    The set a DP's root frontier gives.

    Attributes
    ----------
    solution : Solution or None
        The best root point that meets the budget, exactly summed; None if there is none.
    off_lattice : bool
        Whether the DP must run again block by block: it merged by key, and the best root
        point missed the budget by the rounding of a cost key (a cheaper pair of its slot may
        be what fits).

    """

    solution: Solution | None
    off_lattice: bool = False


def best_first(objective: Objective, costs: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """
    Return the sets within the budget's screen, best first, by their plain sums.

    Rate: cost within the cap, most gain first, then least cost; relevance: gain above the
    floor, least cost first, then most gain.
    """
    if objective.rate:
        fitting = np.flatnonzero(costs <= objective.cost_cap)
        return fitting[np.lexsort((costs[fitting], -gains[fitting]))]
    fitting = np.flatnonzero(gains >= objective.gain_floor)
    return fitting[np.lexsort((-gains[fitting], costs[fitting]))]


class ThresholdRuns:
    """
    The threshold runs and greedy walks of one solve.

    Parameters
    ----------
    tree : Tree
        The tree.
    progress : Progress
        The solve's incumbent, bound and counts: every set found is noted there.

    """

    def __init__(self, tree: Tree, progress: Progress) -> None:
        self._tree = tree
        self._progress = progress

    def run(self, objective: Objective, top_level: int, ranked: list[RankedTop],
            threshold: float) -> Solution | None:
        """
        Run the level DP of each top assignment whose bound reaches threshold; return the best.

        ranked lists the top assignments of top_level, best first, from an enumeration at a
        threshold no tighter than threshold, which rises to each set found.
        """
        rate, tolerance = objective.rate, objective.tolerance
        found = None
        for top_bound_value, mask in ranked:
            check_deadline(objective.deadline)
            if ((rate and top_bound_value < threshold - tolerance)
                    or (not rate and top_bound_value > threshold + tolerance)):
                break
            at_threshold = replace(objective, threshold=threshold)
            assignment = TopAssignment(at_threshold, top_level, mask)
            solution = self._dp(at_threshold, assignment)
            if solution is None:
                continue
            if found is None or solution.beats(found, rate):
                found = solution
            self._progress.note(found)
            value = found.value(rate)
            threshold = max(threshold, value) if rate else min(threshold, value)
        return found

    def _dp(self, objective: Objective, assignment: TopAssignment) -> Solution | None:
        """Return the set of a top assignment's DP, run again off the lattice if it must be."""
        stats = self._progress.stats
        stats.dp_runs += 1
        pick = self._root_pick(objective, level_dp(objective, assignment))
        if not pick.off_lattice:
            return pick.solution
        stats.dp_runs += 1
        stats.off_lattice_runs += 1
        blocks = replace(objective, lattice=False)
        return self._root_pick(blocks, level_dp(blocks, assignment)).solution

    def _root_pick(self, objective: Objective,
                   frontier: tuple[np.ndarray, np.ndarray, list[LevelTrace | None]] | None
                   ) -> RootPick:
        """
        Return the best set of a root frontier that meets the budget, exactly summed.

        The candidates are the root's points within the screens, best first: the first of
        ``tuning.root_candidates`` that meets the budget is the set.
        """
        if frontier is None:
            return RootPick(None)
        tree = self._tree
        root_cost, root_gain, traces = frontier
        candidates = best_first(objective, root_cost, root_gain)
        for rank, point in enumerate(candidates[:objective.tuning.root_candidates]):
            solution = finished(tree, reconstruct(tree, traces, point))
            if solution.meets(objective.budget, objective.rate):
                return RootPick(solution)
            if rank == 0 and objective.merges_by_key:
                return RootPick(None, off_lattice=True)
        return RootPick(None)

    def top_lagrangian(self, objective: Objective, top_level: int, best_top: RankedTop,
                       best: Solution) -> tuple[Solution, list[RankedTop]]:
        """
        Return the best of best and the greedy walks, and the best top assignments.

        A top assignment fixes the top tree; below it, each multiplier's Lagrangian set is the
        closure of Q > 0 under the chosen top nodes. Those sets lie far closer to the budget
        than the Lagrangian sets of the whole tree, whose big, low-ratio top nodes make them
        jump over it. The sets within the budget that gain most (rate), or below the floor
        that gain most (relevance), are walked on by the greedy ratio tree; in the relevance
        form the cheapest sets above the floor are also trimmed greedily. The top assignments
        are those the incumbent's enumeration lists first, or best_top alone (the best) if it
        lists too many.
        """
        tree, tuning, rate = self._tree, objective.tuning, objective.rate
        listing = enumerate_top_assignments(objective, top_level, best.value(rate),
                                            limit=tuning.lagrangian_limit)
        tops = [best_top] if listing.overflowed else (
            listing.ranked[:max(tuning.lagrangian_assignments, tuning.coarse_assignments)]
            or [best_top])
        top = np.flatnonzero(tree.level <= top_level)
        below = (objective.q_plus > 0) & (tree.level > top_level)[:, None]
        for ranked in tops[:tuning.lagrangian_assignments]:
            candidates = below.copy()
            candidates[top[ranked.mask]] = True
            for chosen in self._walks(objective, ancestor_closed(tree, candidates)):
                solution = finished(tree, improve_greedily(tree, chosen, objective.budget, rate))
                if solution.meets(objective.budget, rate) and solution.beats(best, rate):
                    best = solution
        self._progress.note(best)
        return best, tops

    def _walks(self, objective: Objective, sets: np.ndarray) -> list[np.ndarray]:
        """Return the greedy walks from the best sets below the budget, and trimmed ones above."""
        tree, budget, starts = self._tree, objective.budget, objective.tuning.lagrangian_starts
        set_costs, set_gains = tree.cost @ sets, tree.gain @ sets
        if objective.rate:
            walked = np.flatnonzero(set_costs <= budget)
            walked = walked[np.argsort(-set_gains[walked])][:starts]
            trimmed = walked[:0]
        else:
            walked = np.flatnonzero(set_gains < budget)
            walked = walked[np.argsort(-set_gains[walked])][:starts]
            trimmed = np.flatnonzero(set_gains >= budget)
            trimmed = trimmed[np.argsort(set_costs[trimmed])][:starts]
        form = 'rate' if objective.rate else 'relevance'
        improved = [ratio_greedy(tree, form, budget, start=sets[:, column]) for column in walked]
        return improved + [sets[:, column] for column in trimmed]

    def coarse_run(self, objective: Objective, top_level: int, best: Solution,
                   tops: list[RankedTop]) -> Solution:
        """Return the better of best and the set of a coarse run at it, on tops."""
        tuning, rate = objective.tuning, objective.rate
        value = best.value(rate)
        coarse = replace(objective, cost_bin=tuning.cost_bin * (objective.budget if rate
                                                                else value))
        solution = self.run(coarse, top_level, tops[:tuning.coarse_assignments], value)
        return solution if solution is not None and solution.beats(best, rate) else best
