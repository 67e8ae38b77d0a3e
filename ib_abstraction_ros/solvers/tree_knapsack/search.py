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


"""The solve schedule of TreeKnapsack: incumbents, the coarse run, deeper top trees, the proof."""

from dataclasses import dataclass
import math
import time
from typing import NamedTuple

import numpy as np

from .bounds import bound_gap, check_deadline, coarse_grid, fine_grid, Objective
from .bounds import refine_multiplier, Timeout, top_bound
from .dp import level_dp, reconstruct
from .greedy import improve_greedily
from .greedy import ratio_greedy
from .inputs import as_mask, checked_tree, checked_workers
from .ladder import at_incumbent, Ladder, Step
from .levels import ancestor_closed, lagrangian_sets
from .solutions import finished, Solution
from .top import enumerate_top_assignments, RankedTop, TopAssignment, TopTrees
from .workers import available_cores, Workers
from ...errors import InputError

# The least and most nodes of the enumerated top tree, and the tree nodes per top node.
_TOP_NODES = (40, 100)
_CORE_PER_TOP = 100
# A tiny tree has at most one top node per _TINY_PER_TOP of its nodes: with the least top tree
# most of it is top, and its many top assignments are as many DPs (141 on a 57-node tree).
_TINY_PER_TOP = 16
# The limit of the enumerations that try one more level of the top tree (one per so many
# nodes of the tree, as the enumeration can cost more than a small tree's DP, but at least
# the least), and the most nodes the top tree may then have (one branching step per node),
# at most one per _CORE_PER_DEEP_TOP nodes of the tree.
_DEEPEN_LIMIT = 1000
_NODES_PER_ASSIGNMENT = 8
_DEEPEN_LEAST = 500
_TOP_NODES_DEEPEST = 400
_CORE_PER_DEEP_TOP = 50
# On a tree of more than _SMALL_TREE nodes each deeper level is enumerated at thresholds these
# shares of the way from the bound to the incumbent, first within the limit above, then again
# after a rung of the ladder fails, from the bound it proved, keeping as many branches as
# _BRANCHES_PER_SECOND of the rung's seconds (about what they cost), within _LEAST_BRANCHES
# and _RUN_BRANCHES, once that is twice the last deepening's (those that fit kept up to
# 72,000 on the nav2 maps and the large generated ones, those that did not over 870,000). A
# run enumerates a deeper level if at most _RUN_ASSIGNMENTS of its assignments reach its
# threshold, within _RUN_BRANCHES branches.
_DEEPEN_SHARES = (2.0 ** -4, 2.0 ** -2, 1.0)
_BRANCHES_PER_SECOND = 400_000
_LEAST_BRANCHES = 10_000
_RUN_BRANCHES = 100_000
_RUN_ASSIGNMENTS = 16
# The best top assignments whose Lagrangian sets are walked on greedily, the most the
# enumeration lists for them, and the sets walked on per assignment and side of the budget.
_LAGRANGIAN_ASSIGNMENTS = 2
_LAGRANGIAN_LIMIT = 300
_LAGRANGIAN_STARTS = 1
# On a tree of more than _SMALL_TREE nodes whose incumbent is more than _COARSE_GAP from the
# bound (relative; the gap the anytime tree should be within), a coarse run at the incumbent
# on the best _COARSE_ASSIGNMENTS top assignments keeps, per node, the best point of each cost
# bin of _COST_BIN times the budget (rate) or the incumbent's cost (relevance): on quantised
# noise it takes a gap of 1.1% at D = 0.45 H(X) to 0.7% in about 0.1 s.
_COARSE_GAP = 1e-2
_COARSE_ASSIGNMENTS = 2
_COST_BIN = 1e-4
# The verification is a try at the incumbent alone, with no rung, on a tree of at most
# _SMALL_TREE nodes (the rungs' fixed work per level would cost more than they save), and on
# a larger tree when the incumbent is within _NEAR_GAP of the bound (relative): most
# incumbents within 3e-4 of the bound were optimal, most from there to 1e-3 not.
_SMALL_TREE = 5000
_NEAR_GAP = 3e-4
# With more than one worker, the ladder's steps run in worker processes, as many at once,
# once a rung has taken _FORK_SECONDS (forking and reaping one takes about 5 ms, and two runs
# at once each run about 20% slower), on trees of at most _FORK_NODES nodes (each worker's
# tables are its own, so the memory grows with the workers).
_FORK_SECONDS = 0.05
_FORK_NODES = 250_000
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


class Deepening(NamedTuple):
    """
    The top trees of a solve as far as they were deepened, and the incumbent.

    Attributes
    ----------
    levels : list of int
        The top levels the runs may enumerate, ascending.
    level_bound : float
        The best bound of the deepest level whose best assignment was found.
    proven : float
        The tightest bound proven (deeper levels' enumerations prove thresholds too).
    best : Solution
        The incumbent.
    optimal : bool
        Whether the incumbent is proven optimal: no deeper assignment reaches it.
    branches : int
        The most branches its enumerations kept (0 before the ladder).

    """

    levels: list[int]
    level_bound: float
    proven: float
    best: Solution
    optimal: bool = False
    branches: int = 0


def _tighter(bound: float, other: float, rate: bool) -> float:
    """Return the tighter of two proven bounds: the lower gain (rate), the higher cost."""
    return min(bound, other) if rate else max(bound, other)


def _inside(rel_gap: float) -> float:
    """Return rel_gap less a margin, so that rounding keeps the gap reported within it."""
    return float(rel_gap) * (1.0 - 1e-9)


class TreeKnapsack:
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
        set_costs = tree.cost @ take
        set_gains = tree.gain @ take
        if rate:
            fitting = np.flatnonzero(set_costs <= objective.cost_cap)
            fitting = fitting[np.lexsort((set_costs[fitting], -set_gains[fitting]))]
        else:
            fitting = np.flatnonzero(set_gains >= objective.gain_floor)
            fitting = fitting[np.lexsort((-set_gains[fitting], set_costs[fitting]))]
        incumbent = None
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
        if tree.n > _SMALL_TREE and far:
            best = self._coarse_run(objective, top_level, budget, rate, best, best_tops)
        # 2) Deeper top trees, as long as they tighten the bound, their assignments enumerated
        # against that incumbent (which prunes them hard), on a large tree from inside it.
        deepening = self._deepen(objective, Deepening([top_level], best_bound, best_bound, best),
                                 budget, rate, rel_gap,
                                 _DEEPEN_SHARES if tree.n > _SMALL_TREE else (1.0,),
                                 min(_DEEPEN_LIMIT, max(tree.n // _NODES_PER_ASSIGNMENT,
                                                        _DEEPEN_LEAST)))
        best, value = deepening.best, deepening.best.value(rate)
        if deepening.optimal or self._settled(objective, deepening.proven, value, rel_gap):
            return certified(best.chosen, value, value if deepening.optimal
                             else deepening.proven)
        # 3) Verification, each run on the deepest top tree whose assignments reaching its
        # threshold are few; the fallback is the deepest level whose assignments reaching the
        # incumbent can all be listed.
        top_trees = self._top_trees(objective, deepening, rel_gap)
        return certified(*self._verify(objective, top_trees, deepening, budget, rate, rel_gap))

    @staticmethod
    def _settled(objective: Objective, bound: float, value: float, rel_gap: float) -> bool:
        """Whether the gap from a proven bound to the value is within rel_gap or rounding."""
        rate = objective.form == 'rate'
        tolerance = 1e-11 * (objective.gain_scale if rate else objective.cost_scale)
        return bound_gap(bound, value, rate) <= max(rel_gap * abs(value), tolerance)

    def _deepen(self, objective: Objective, deepening: Deepening, budget: float, rate: bool,
                rel_gap: float, shares: tuple[float, ...], limit: int,
                branch_limit: int | None = None) -> Deepening:
        """
        Deepen the top tree a level at a time while that tightens the bound.

        The best assignment of the next level is enumerated at thresholds a share of the way
        from the bound to the incumbent, the last at the incumbent (share 1): one that lists
        none proves its threshold, and the next share is tried. The greedy walks are made
        again where the best assignment disagrees with the incumbent. It stops when the
        enumeration overflows its limits (the level then joins the levels if a threshold was
        proven on it: runs nearer the bound may list it), when the bound does not tighten, at
        the most top nodes, and when the incumbent is settled.
        """
        tree = self._tree
        levels = list(deepening.levels)
        level_bound, proven, best = deepening.level_bound, deepening.proven, deepening.best
        tolerance = objective.tolerance
        deepest = min(_TOP_NODES_DEEPEST, tree.n // _CORE_PER_DEEP_TOP)
        while (levels[-1] + 2 < tree.level_count
               and tree.levels_up_to(levels[-1] + 1) <= deepest
               and not self._settled(objective, proven, best.value(rate), rel_gap)):
            level, value = levels[-1] + 1, best.value(rate)
            gap = bound_gap(proven, value, rate)
            before = proven
            deeper = mask = None
            try:
                for share in shares:
                    threshold = (value if share == 1.0 else proven - share * gap if rate
                                 else proven + share * gap)
                    deeper, mask = enumerate_top_assignments(objective, level, threshold,
                                                             limit=limit, best_only=True,
                                                             branch_limit=branch_limit)
                    if deeper is not None:
                        break
                    proven = _tighter(proven, threshold, rate)
                    self._note_bound(proven, rate)
            except OverflowError:
                if proven != before:
                    levels.append(level)
                break
            if deeper is None:           # no deeper top assignment reaches the incumbent
                return deepening._replace(levels=levels, level_bound=level_bound, proven=value,
                                          best=best, optimal=True)
            if not (deeper < level_bound - tolerance if rate
                    else deeper > level_bound + tolerance):
                break
            levels.append(level)
            level_bound = deeper
            proven = _tighter(proven, deeper, rate)
            self._note_bound(proven, rate)
            if not np.array_equal(best.chosen[tree.level <= level], mask):
                best, _ = self._top_lagrangian(objective, level, RankedTop(deeper, mask),
                                               budget, rate, best)
        return deepening._replace(levels=levels, level_bound=level_bound, proven=proven,
                                  best=best)

    def _top_trees(self, objective: Objective, deepening: Deepening,
                   rel_gap: float) -> TopTrees:
        """
        Return the top trees of the runs, from the deepest level listable at the incumbent.

        The try at the incumbent lists that level, as the deeper ones overflowed there.
        """
        levels = deepening.levels
        rate = objective.form == 'rate'
        value = deepening.best.value(rate)
        listed_at = at_incumbent(value, rate, rel_gap)
        for index in range(len(levels) - 1, -1, -1):
            try:
                pool = enumerate_top_assignments(objective, levels[index], value)
                return TopTrees(objective, levels[index:], pool, listed_at, _RUN_ASSIGNMENTS,
                                _RUN_BRANCHES)
            except OverflowError:
                pass
        return TopTrees(objective, levels, None, listed_at, _RUN_ASSIGNMENTS, _RUN_BRANCHES)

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

    def _verify(self, objective: Objective, top_trees: TopTrees, deepening: Deepening,
                budget: float, rate: bool, rel_gap: float) -> tuple[np.ndarray, float, float]:
        """
        Prove the incumbent optimal within rel_gap, or find the optimum, up the ladder.

        The ladder starts from the bound proven. On a tree of over _SMALL_TREE nodes, a rung
        that fails deepens the top tree again from there, at thresholds inside the incumbent,
        with as many branches as _BRANCHES_PER_SECOND of the rung's seconds, once they are at
        least twice the last deepening's; if that tightens the bound, improves the incumbent
        or gives the runs a deeper level, the ladder starts again from the new bound.
        """
        branches = 0 if self._tree.n > _SMALL_TREE else None
        while True:
            self.stats['k0'] = deepening.levels[-1]
            self.stats['ub'] = float(deepening.proven)
            outcome = self._climb(objective, top_trees, deepening, budget, rate, rel_gap,
                                  branches)
            if not isinstance(outcome, Deepening):
                return outcome
            if outcome.optimal:
                value = outcome.best.value(rate)
                return outcome.best.chosen, value, value
            deepening, branches = outcome, outcome.branches
            top_trees = self._top_trees(objective, deepening, rel_gap)

    def _climb(self, objective: Objective, top_trees: TopTrees, deepening: Deepening,
               budget: float, rate: bool, rel_gap: float,
               branches: int | None) -> tuple[np.ndarray, float, float] | Deepening:
        """
        Climb the ladder from deepening's proven bound: return the result, or a new deepening.

        On a tree of at most _SMALL_TREE nodes, whose runs cost about their fixed work per
        level whatever the window, the ladder is a try at the incumbent alone, and on a larger
        tree too when the incumbent is within _NEAR_GAP of the bound. With workers, the steps
        run in as many worker processes at once once a rung is slow (_FORK_SECONDS): the first
        to find a set has found the optimum, and a rung that finds nothing stops those inside
        it. top_trees gives each run its top level and assignments. branches are those of the
        last deepening (None: none is made); a deepening that changes anything is returned, to
        start again.
        """
        best, best_bound = deepening.best, deepening.proven
        value = best.value(rate)
        near = bound_gap(best_bound, value, rate) <= _NEAR_GAP * abs(value)
        try_only = top_trees.pool is not None and (self._tree.n <= _SMALL_TREE or near)
        ladder = Ladder(best_bound, value, rate, rel_gap, try_only)
        width = self._workers if self._tree.n <= _FORK_NODES else 1
        with Workers(lambda step: self._counted_step(objective, top_trees, budget, rate,
                                                     step)) as workers:
            while True:
                if workers.running or (width > 1 and ladder.slowest_rung >= _FORK_SECONDS):
                    finished = self._in_workers(objective, ladder, workers, width)
                else:
                    step, started = ladder.next_step(), time.monotonic()
                    solution = self._step(objective, top_trees, budget, rate, step)
                    finished = [(step, solution, time.monotonic() - started)]
                for step, solution, seconds in finished:
                    if step.at_incumbent:
                        ladder.tried(seconds, ran_out=solution is False)
                    if solution is False:
                        continue
                    if solution is not None:
                        if solution.beats(best, rate):
                            best = solution
                        self._note(best, rate)
                        found = best.value(rate)
                        return best.chosen, found, found
                    self._note_bound(step.threshold, rate)
                    if ladder.ends(step):
                        return best.chosen, value, step.threshold
                    ladder.failed(step, seconds)
                    for other in workers.running:
                        # A rung inside would find nothing either; one far out is too slow.
                        if ((not other.at_incumbent and other.window < step.window)
                                or ladder.beyond_reach(other)):
                            workers.stop(other)
                    allowed = min(int(seconds * _BRANCHES_PER_SECOND), _RUN_BRANCHES)
                    if branches is not None and allowed >= max(2 * branches, _LEAST_BRANCHES):
                        branches = allowed
                        start = deepening._replace(proven=self._proven, best=best,
                                                   branches=branches)
                        deeper = self._deepen(objective, start, budget, rate, rel_gap,
                                              _DEEPEN_SHARES, branches, branches)
                        if (deeper.optimal or deeper.levels != start.levels
                                or deeper.proven != start.proven or deeper.best is not best):
                            return deeper

    def _in_workers(self, objective: Objective, ladder: Ladder, workers: Workers,
                    width: int) -> list[tuple[Step, Solution | None | bool, float]]:
        """
        Start the ladder's next steps in workers, up to width, and return those that finish.

        A worker's error, Timeout at the solve's deadline included, is raised here.
        """
        while len(workers.running) < width:
            step = ladder.next_step(workers.running)
            if step is None:
                break
            workers.start(step)
        done = workers.wait(objective.deadline)
        if not done:
            raise Timeout
        finished = []
        for step, result, seconds in done:
            if isinstance(result, BaseException):
                raise result
            solution, dp_runs = result
            self.stats['dp_runs'] += dp_runs
            finished.append((step, solution, seconds))
        return finished

    def _counted_step(self, objective: Objective, top_trees: TopTrees, budget: float,
                      rate: bool, step: Step) -> tuple[Solution | None | bool, int]:
        """Return the result of a step, as a worker runs it, and the DPs it ran."""
        before = self.stats['dp_runs']
        solution = self._step(objective, top_trees, budget, rate, step)
        return solution, self.stats['dp_runs'] - before

    def _step(self, objective: Objective, top_trees: TopTrees, budget: float, rate: bool,
              step: Step) -> Solution | None | bool:
        """Return the result of a step of the ladder: False if a try ran out of its time."""
        if step.at_incumbent:
            return self._attempt(objective, step.seconds, top_trees, step.threshold, budget,
                                 rate)
        return self._run(objective, *top_trees.at(step.threshold), step.threshold, budget,
                         rate)

    def _attempt(self, objective: Objective, time_budget: float, top_trees: TopTrees,
                 threshold: float, budget: float, rate: bool) -> Solution | None | bool:
        """Return the result of a run, or False if it ran out of its time budget first."""
        deadline = objective.deadline
        objective.deadline = min(math.inf if deadline is None else deadline,
                                 time.monotonic() + time_budget)
        try:
            return self._run(objective, *top_trees.at(threshold), threshold, budget, rate)
        except Timeout:
            if deadline is not None and time.monotonic() > deadline:
                raise
            return False
        finally:
            objective.deadline = deadline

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
        if rate:
            candidates = np.flatnonzero(root_cost <= objective.cost_cap)
            candidates = candidates[np.lexsort((root_cost[candidates], -root_gain[candidates]))]
        else:
            candidates = np.flatnonzero(root_gain >= objective.gain_floor)
            candidates = candidates[np.lexsort((-root_gain[candidates], root_cost[candidates]))]
        for rank, point in enumerate(candidates[:_ROOT_CANDIDATES]):
            solution = finished(tree, reconstruct(tree, traces, point))
            if solution.meets(budget, rate):
                return solution
            if rank == 0 and objective.lattice:
                return False
        return None
