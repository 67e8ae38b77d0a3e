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


"""The solve schedule of TreeKnapsack: incumbents, the coarse run and the threshold runs."""

from dataclasses import dataclass
import math

import numpy as np

from .bounds import bound_gap, check_deadline, coarse_grid, fine_grid, Objective
from .bounds import refine_multiplier, Timeout, top_bound
from .dp import level_dp, reconstruct
from .greedy import improve_greedily
from .greedy import ratio_greedy
from .inputs import as_mask, checked_tree, checked_workers
from .levels import ancestor_closed, lagrangian_sets
from .solutions import finished, Solution
from .top import enumerate_top_assignments, RankedTop, TopAssignment
from .verification import Deepening, Verification
from .workers import available_cores
from ...errors import InputError

# The least and most nodes of the enumerated top tree, and the tree nodes per top node.
_TOP_NODES = (40, 100)
_CORE_PER_TOP = 100
# A tiny tree has at most one top node per _TINY_PER_TOP of its nodes: with the least top tree
# most of it is top, and its many top assignments are as many DPs (141 on a 57-node tree).
_TINY_PER_TOP = 16
# The limit of the enumerations before the ladder that try one more level of the top tree
# (one per so many nodes of the tree, as the enumeration can cost more than a small tree's DP,
# but at least the least).
_DEEPEN_LIMIT = 1000
_NODES_PER_ASSIGNMENT = 8
_DEEPEN_LEAST = 500
# The best top assignments whose Lagrangian sets are walked on greedily, the most the
# enumeration lists for them, and the sets walked on per assignment and side of the budget.
_LAGRANGIAN_ASSIGNMENTS = 2
_LAGRANGIAN_LIMIT = 300
_LAGRANGIAN_STARTS = 1
# On a tree that is not small (verification._SMALL_TREE) whose incumbent is more than
# _COARSE_GAP from the bound (relative; the gap the anytime tree should be within), a coarse
# run at the incumbent on the best _COARSE_ASSIGNMENTS top assignments keeps, per node, the
# best point of each cost bin of _COST_BIN times the budget (rate) or the incumbent's cost
# (relevance): on quantised noise it takes a gap of 1.1% at D = 0.45 H(X) to 0.7% in 0.1 s.
_COARSE_GAP = 1e-2
_COARSE_ASSIGNMENTS = 2
_COST_BIN = 1e-4
# The root points, best first, of which the first that meets the budget exactly is the set.
_ROOT_CANDIDATES = 8


@dataclass(frozen=True)
class KnapsackResult:
    """
    The result of a tree-knapsack solve.

    Attributes
    ----------
    chosen : numpy.ndarray
        Boolean mask over the nodes: the chosen ancestor-closed set.
    value : float
        The objective of ``chosen``: its gain (rate form) or its cost (relevance form),
        exactly rounded with ``math.fsum``.
    bound : float
        A proven bound on the optimum: an upper bound on the gain (rate form) or a lower
        bound on the cost (relevance form), up to a rounding tolerance of about 1e-11 of the
        total gain or cost, never on the wrong side of ``value``. When ``optimal``, within
        ``rel_gap * |value|`` of ``value`` (equal to it at ``rel_gap = 0``); otherwise the
        tightest bound proven before the deadline (if none is finite, inf in the rate form
        and ``value`` in the relevance form).
    optimal : bool
        Whether ``chosen`` is proven optimal within the solve's ``rel_gap``; False when the
        deadline stopped the solve.

    """

    chosen: np.ndarray
    value: float
    bound: float
    optimal: bool


def _best_first(objective: Objective, costs: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """
    Return the sets within the budget's screen, best first, by their plain sums.

    Rate: cost within the cap, most gain first, then least cost; relevance: gain above the
    floor, least cost first, then most gain.
    """
    if objective.form == 'rate':
        fitting = np.flatnonzero(costs <= objective.cost_cap)
        return fitting[np.lexsort((costs[fitting], -gains[fitting]))]
    fitting = np.flatnonzero(gains >= objective.gain_floor)
    return fitting[np.lexsort((-gains[fitting], costs[fitting]))]


def _inside(rel_gap: float) -> float:
    """Return rel_gap less a margin, so that rounding keeps the gap reported within it."""
    return float(rel_gap) * (1.0 - 1e-9)


class TreeKnapsack(Verification):
    """
    The exact tree-knapsack solver of one tree.

    The object keeps the level structure and caches the Lagrangian tables, so solving several
    budgets on the same tree costs less. After a solve, ``stats`` holds ``'k0'`` (the deepest
    level of the top tree whose assignments were enumerated), ``'dp_runs'`` (the level DPs
    run, one per top assignment and threshold) and, when it was computed, ``'ub'`` (the
    tightest bound the top assignments proved on the fine multiplier grid, before the
    verification's last start).

    Parameters
    ----------
    cost : array_like
        Cost per node, finite and non-negative; rounding noise down to -1e-9 of the largest
        magnitude is read as 0.
    gain : array_like
        Gain per node, finite and non-negative; rounding noise as for the cost.
    parent : array_like of int
        Parent per node in preorder: ``parent[0] = -1``, ``0 <= parent[i] < i``, and the
        nodes of each level, in index order, have non-decreasing parents (as in depth-first
        or breadth-first order).

    Raises
    ------
    InputError
        If the arrays are malformed.

    """

    def __init__(self, cost: np.ndarray, gain: np.ndarray, parent: np.ndarray) -> None:
        self._tree = checked_tree(cost, gain, parent)
        self.stats = {}
        self._best = None
        self._proven = None
        self._workers = 1

    def solve(self, form: str, bound: float, deadline: float | None = None,
              rel_gap: float = 0.0, start: np.ndarray | None = None,
              workers: int = 1) -> KnapsackResult:
        """
        Solve the rate or the relevance form of the tree knapsack.

        Parameters
        ----------
        form : str
            ``'rate'``: maximise the gain subject to cost <= bound; ``'relevance'``: minimise
            the cost subject to gain >= bound.
        bound : float
            The budget D (rate) or the target D_hat (relevance), finite and non-negative.
        deadline : float or None
            A ``time.monotonic()`` instant. Once it has passed the solve stops and returns its
            best feasible incumbent with ``optimal=False``.
        rel_gap : float
            The relative optimality gap at which the solve stops, as HiGHS's ``mip_rel_gap``:
            the set is returned as optimal once its value is within ``rel_gap * |value|`` of
            the proven bound. 0 (the default) proves the exact optimum.
        start : array_like of bool, optional
            A set to start from, e.g. the solution of a slightly different tree: closed under
            ancestors and filled (rate) or trimmed (relevance) greedily, it is an incumbent if
            it is feasible, and it is ignored otherwise.
        workers : int
            The most processes the verification runs on at once (at most the cores this
            process may use): with more than one, its slow threshold runs go to forked worker
            processes, on Linux, on trees of up to 250,000 nodes. The result is the same.

        Returns
        -------
        KnapsackResult
            The chosen set, its value and a proven bound on the optimum.

        Raises
        ------
        InputError
            If the form, the bound, rel_gap, start or workers is invalid, or D_hat exceeds the
            total gain.

        """
        if form not in ('rate', 'relevance'):
            raise InputError(f"form must be 'rate' or 'relevance', not {form!r}")
        try:
            budget = float(bound)
        except (TypeError, ValueError):
            raise InputError(f'bound must be a number, not {bound!r}') from None
        if not math.isfinite(budget) or budget < 0:
            raise InputError(f'bound must be finite and non-negative, not {bound!r}')
        if not (isinstance(rel_gap, (int, float)) and 0.0 <= rel_gap < math.inf):
            raise InputError(f'rel_gap must be finite and non-negative, not {rel_gap!r}')
        workers = checked_workers(workers)
        if start is not None:
            start = ancestor_closed(self._tree, as_mask(start, self._tree.n))
        rate = form == 'rate'
        # The total cost (rate) or gain (relevance) of the whole tree.
        total = math.fsum((self._tree.cost if rate else self._tree.gain).tolist())
        if not rate and budget > total:
            raise InputError(f'D_hat = {budget!r} exceeds the total gain {total!r}: no tree '
                             'reaches it')
        ends = self._at_an_end(budget, rate, total)
        if ends is not None:
            return ends
        self._best = None
        self._proven = None
        self._workers = min(workers, available_cores())
        top_level = self._choose_top_level()
        try:
            while True:
                try:
                    chosen, value, proven = self._solve('rate' if rate else 'rel', budget,
                                                        top_level, deadline, _inside(rel_gap),
                                                        start)
                    proven = max(proven, value) if rate else min(proven, value)
                    return KnapsackResult(chosen=chosen, value=value, bound=float(proven),
                                          optimal=True)
                except OverflowError:      # too many top assignments: enumerate fewer levels
                    if top_level <= 0:
                        raise
                    top_level -= 1
        except Timeout:
            value = self._best.value(rate)
            proven = self._proven
            if proven is None or not math.isfinite(proven):
                proven = math.inf if rate else value
            bound_value = float(max(proven, value) if rate else min(proven, value))
            return KnapsackResult(chosen=self._best.chosen, value=value, bound=bound_value,
                                  optimal=False)

    def _at_an_end(self, budget: float, rate: bool, total: float) -> KnapsackResult | None:
        """
        Return the optimum at once where it is plain, or None.

        Within a rate budget of at least the total cost it is the whole tree, under the root's
        cost the empty set; at a gain floor of the total gain, every node that gains and its
        ancestors. No tables are made, so a short deadline does not cut it off. total is the
        exactly rounded total cost (rate) or gain (relevance).
        """
        tree = self._tree
        if rate and tree.cost[0] > budget:
            solution = Solution(np.zeros(tree.n, bool), 0.0, 0.0)
        elif total <= budget:
            solution = finished(tree, np.ones(tree.n, bool))
        else:
            return None
        value = solution.value(rate)
        return KnapsackResult(chosen=solution.chosen, value=value, bound=value, optimal=True)

    def lagrangian_sets(self, prices: np.ndarray) -> np.ndarray:
        """
        Return the sets that maximise gain - price cost, one column per price.

        Parameters
        ----------
        prices : array_like of float
            The multipliers, >= 0.

        Returns
        -------
        numpy.ndarray
            Boolean (n, K): column k holds the nodes whose Q = g - price c + sum max(0, Q of
            the children) is positive along their whole ancestor path.

        """
        q_plus = self._tree.q_plus(np.asarray(prices, np.float64).reshape(-1))
        return lagrangian_sets(self._tree, q_plus)

    def _objective(self, form: str, budget: float, lams: np.ndarray,
                   deadline: float | None) -> Objective:
        """Return the objective of the multipliers lams, with their Q+ and Out tables."""
        q_plus, outside = self._tree.lagrangian(lams)
        return Objective(self._tree, form, budget, lams, q_plus, outside, deadline)

    def _coarse_objective(self, form: str, budget: float, deadline: float | None) -> Objective:
        """Return the objective of the coarse multipliers: no Out table, as it runs no DP."""
        lams = coarse_grid(self._tree)
        return Objective(self._tree, form, budget, lams, self._tree.q_plus(lams), None,
                         deadline)

    def _note(self, solution: Solution, rate: bool) -> None:
        """Keep solution as the timeout incumbent if it beats the current one."""
        if self._best is None or solution.beats(self._best, rate):
            self._best = solution

    def _note_bound(self, bound: float | None, rate: bool) -> None:
        """Keep the tightest proven bound on the optimum."""
        if bound is not None and (self._proven is None
                                  or (bound < self._proven if rate else bound > self._proven)):
            self._proven = bound

    def _choose_top_level(self) -> int:
        """
        Return the deepest level with at most so many nodes at levels up to it.

        Enumerating a larger top tree costs more and tightens the bounds of a larger DP: the
        top may have one node per _CORE_PER_TOP nodes of the tree, within _TOP_NODES, and at
        most one per _TINY_PER_TOP.
        """
        least, most = _TOP_NODES
        top = min(max(self._tree.n // _CORE_PER_TOP, least), most,
                  max(self._tree.n // _TINY_PER_TOP, 1))
        counts = np.cumsum([nodes.size for nodes in self._tree.levels])
        top_level = int(np.searchsorted(counts, top, side='right')) - 1
        return max(0, min(top_level, self._tree.level_count - 2))

    def _solve(self, form: str, budget: float, top_level: int, deadline: float | None,
               rel_gap: float, start: np.ndarray | None) -> tuple[np.ndarray, float, float]:
        """Return the optimal set within rel_gap, its value and the proven bound."""
        tree = self._tree
        rate = form == 'rate'
        stats = self.stats = {'dp_runs': 0, 'k0': top_level}
        objective = self._coarse_objective(form, budget, deadline)
        # Feasible Lagrangian incumbent.
        take = lagrangian_sets(tree, objective.q_plus)
        incumbent = None
        fitting = _best_first(objective, tree.cost @ take, tree.gain @ take)
        for column in fitting[:16]:              # exact (fsum) feasibility check
            solution = finished(tree, take[:, column])
            if solution.meets(budget, rate):
                incumbent = solution
                break
        if incumbent is None:
            incumbent = finished(tree, np.zeros(tree.n, bool) if rate else np.ones(tree.n, bool))
        ratio_tree = finished(tree, ratio_greedy(tree, 'rate' if rate else 'relevance', budget))
        if ratio_tree.meets(budget, rate) and ratio_tree.beats(incumbent, rate):
            incumbent = ratio_tree
        for chosen in (incumbent.chosen,) if start is None else (incumbent.chosen, start):
            filled = finished(tree, improve_greedily(tree, chosen, budget, rate))
            if filled.meets(budget, rate) and filled.beats(incumbent, rate):
                incumbent = filled
        self._note(incumbent, rate)
        self._note_bound(top_bound(objective, 0.0, 0.0, objective.q_plus[0])
                         - objective.rounding, rate)
        incumbent_value = incumbent.value(rate)
        value_tolerance = 1e-11 * (objective.gain_scale if rate else objective.cost_scale)

        def certified(chosen: np.ndarray, value: float,
                      bound: float) -> tuple[np.ndarray, float, float]:
            """Return the solution with its bound, the value itself if rounding is the gap."""
            return chosen, value, value if abs(bound - value) <= value_tolerance else bound

        def best_top(objective: Objective, top_level: int
                     ) -> tuple[int, float | None, np.ndarray | None]:
            """
            Return the top level, bound and mask of the best top assignment.

            The top level is lowered until the enumeration fits its limit.
            """
            while True:
                try:
                    return (top_level, *enumerate_top_assignments(
                        objective, top_level, incumbent_value, best_only=True))
                except OverflowError:
                    if top_level == 0:
                        raise
                    top_level -= 1

        # Best top assignment on the coarse grid, then refine lambda and use the fine grid.
        top_level, best_bound, best_mask = best_top(objective, top_level)
        if best_bound is None or self._settled(objective, best_bound, incumbent_value,
                                               rel_gap):
            return certified(incumbent.chosen, incumbent_value,
                             incumbent_value if best_bound is None else best_bound)
        self._note_bound(best_bound, rate)
        centre = refine_multiplier(tree, form, budget, top_level, best_mask, objective.lams,
                                   objective.q_plus)
        objective = take = None        # the coarse tables go before the fine ones are made
        objective = self._objective(form, budget, fine_grid(tree, centre), deadline)
        if objective.positive.size:
            objective.screen = int(objective.positive[
                np.argmin(np.abs(objective.lams[objective.positive] - centre))])
        top_level, best_bound, best_mask = best_top(objective, top_level)
        stats['k0'] = top_level
        if best_bound is None:
            return incumbent.chosen, incumbent_value, incumbent_value
        stats['ub'] = float(best_bound)
        self._note_bound(best_bound, rate)
        if self._settled(objective, best_bound, incumbent_value, rel_gap):
            return certified(incumbent.chosen, incumbent_value, best_bound)
        # 1) Greedy walks on the Lagrangian sets of the best top assignments, and a coarse run
        # on them if the incumbent is still far from the bound.
        best, best_tops = self._top_lagrangian(objective, top_level,
                                               RankedTop(best_bound, best_mask), budget, rate,
                                               incumbent)
        value = best.value(rate)
        far = bound_gap(best_bound, value, rate) > _COARSE_GAP * abs(value)
        if not self._small_tree() and far:
            best = self._coarse_run(objective, top_level, budget, rate, best, best_tops)
        # 2) Deeper top trees, as long as they tighten the bound, their assignments enumerated
        # against that incumbent (which prunes them hard), on a large tree from inside it.
        deepening = self._deepen_first(
            objective, Deepening([top_level], best_bound, best_bound, best), budget, rate,
            rel_gap, min(_DEEPEN_LIMIT, max(tree.n // _NODES_PER_ASSIGNMENT, _DEEPEN_LEAST)))
        best, value = deepening.best, deepening.best.value(rate)
        if deepening.optimal or self._settled(objective, deepening.proven, value, rel_gap):
            return certified(best.chosen, value, value if deepening.optimal
                             else deepening.proven)
        # 3) Verification, each run on the deepest top tree whose assignments reaching its
        # threshold are few; the fallback is the deepest level whose assignments reaching the
        # incumbent can all be listed.
        top_trees = self._top_trees(objective, deepening, rel_gap)
        return certified(*self._verify(objective, top_trees, deepening, budget, rate, rel_gap))

    def _top_lagrangian(self, objective: Objective, top_level: int, best_top: RankedTop,
                        budget: float, rate: bool,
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
        tree = self._tree
        value = best.value(rate)
        try:
            tops = enumerate_top_assignments(objective, top_level, value,
                                             limit=_LAGRANGIAN_LIMIT)
            tops = tops[:max(_LAGRANGIAN_ASSIGNMENTS, _COARSE_ASSIGNMENTS)] or [best_top]
        except OverflowError:
            tops = [best_top]
        masks = [ranked.mask for ranked in tops[:_LAGRANGIAN_ASSIGNMENTS]]
        top = np.flatnonzero(tree.level <= top_level)
        below = (objective.q_plus > 0) & (tree.level > top_level)[:, None]
        form_name = 'rate' if rate else 'relevance'
        for mask in masks:
            candidates = below.copy()
            candidates[top[mask]] = True
            sets = ancestor_closed(tree, candidates)
            set_costs, set_gains = tree.cost @ sets, tree.gain @ sets
            if rate:
                walked = np.flatnonzero(set_costs <= budget)
                walked = walked[np.argsort(-set_gains[walked])][:_LAGRANGIAN_STARTS]
                trimmed = walked[:0]
            else:
                walked = np.flatnonzero(set_gains < budget)
                walked = walked[np.argsort(-set_gains[walked])][:_LAGRANGIAN_STARTS]
                trimmed = np.flatnonzero(set_gains >= budget)
                trimmed = trimmed[np.argsort(set_costs[trimmed])][:_LAGRANGIAN_STARTS]
            improved = [ratio_greedy(tree, form_name, budget, start=sets[:, column])
                        for column in walked]
            improved += [sets[:, column] for column in trimmed]
            for chosen in improved:
                solution = finished(tree, improve_greedily(tree, chosen, budget, rate))
                if solution.meets(budget, rate) and solution.beats(best, rate):
                    best = solution
        self._note(best, rate)
        return best, tops

    def _coarse_run(self, objective: Objective, top_level: int, budget: float, rate: bool,
                    best: Solution, tops: list[RankedTop]) -> Solution:
        """Return the better of best and the set of a coarse run at it, on tops."""
        value = best.value(rate)
        objective.cost_bin = _COST_BIN * (budget if rate else value)
        try:
            solution = self._run(objective, top_level, tops[:_COARSE_ASSIGNMENTS], value,
                                 budget, rate)
        finally:
            objective.cost_bin = 0.0
        return solution if solution is not None and solution.beats(best, rate) else best

    def _run(self, objective: Objective, top_level: int, ranked: list[RankedTop],
             threshold: float, budget: float, rate: bool) -> Solution | None:
        """
        Run the level DP of each top assignment whose bound reaches threshold; return the best.

        ranked lists the top assignments of top_level, best first, from an enumeration at a
        threshold no tighter than threshold.
        """
        tolerance = objective.tolerance
        found = None
        for top_bound_value, mask in ranked:
            check_deadline(objective.deadline)
            if ((rate and top_bound_value < threshold - tolerance)
                    or (not rate and top_bound_value > threshold + tolerance)):
                break
            objective.threshold = threshold
            assignment = TopAssignment(objective, top_level, mask)
            self.stats['dp_runs'] += 1
            solution = self._root_solution(objective, level_dp(objective, assignment), budget,
                                           rate)
            if solution is False:
                # Merged by key, the pairs of a cost key keep only the one of most gain; a
                # cheaper one, by rounding, may be what fits.
                objective.lattice = False
                try:
                    self.stats['dp_runs'] += 1
                    solution = self._root_solution(objective, level_dp(objective, assignment),
                                                   budget, rate)
                finally:
                    objective.lattice = True
            if solution is None or solution is False:
                continue
            if found is None or solution.beats(found, rate):
                found = solution
            self._note(found, rate)
            value = found.value(rate)
            threshold = max(threshold, value) if rate else min(threshold, value)
        return found

    def _root_solution(self, objective: Objective,
                       frontier: tuple[np.ndarray, np.ndarray, list] | None, budget: float,
                       rate: bool) -> Solution | None | bool:
        """
        Return the best set of a root frontier that meets the budget, exactly summed.

        The candidates are the root's points within the screens, best first: the first of
        _ROOT_CANDIDATES that meets the budget is the set. None if there is none; False if the
        best of them fails while the DP merged on the cost lattice.
        """
        if frontier is None:
            return None
        tree = self._tree
        root_cost, root_gain, traces = frontier
        candidates = _best_first(objective, root_cost, root_gain)
        for rank, point in enumerate(candidates[:_ROOT_CANDIDATES]):
            solution = finished(tree, reconstruct(tree, traces, point))
            if solution.meets(budget, rate):
                return solution
            if rank == 0 and objective.merges_by_key:
                return False
        return None
