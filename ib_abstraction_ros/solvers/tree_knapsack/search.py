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


"""The solve schedule of TreeKnapsack: the incumbents, the bounds of the top trees, the proof."""

from dataclasses import dataclass
import math

import numpy as np

from .bounds import bound_gap, coarse_grid, fine_grid, Objective, refine_multiplier, settled
from .bounds import Timeout, top_bound
from .greedy import improve_greedily, ratio_greedy
from .inputs import as_mask, checked_tree, checked_workers
from .levels import ancestor_closed, lagrangian_sets, Tree
from .runs import best_first, ThresholdRuns
from .solutions import finished, Progress, Proof, Solution, SolveStats
from .top import enumerate_top_assignments, RankedTop, TopTreeTooLarge
from .tuning import Tuning
from .verification import Deepening, Verification
from .workers import available_cores
from ...errors import InputError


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


def _inside(rel_gap: float) -> float:
    """Return rel_gap less a margin, so that rounding keeps the gap reported within it."""
    return float(rel_gap) * (1.0 - 1e-9)


class TreeKnapsack:
    """
    The exact tree-knapsack solver of one tree.

    The object keeps the level structure and caches the Lagrangian tables, so solving several
    budgets on the same tree costs less. After a solve, ``stats`` (:class:`.SolveStats`) says
    what it did: the deepest top level enumerated, the DPs run, the bound of the top trees.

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
    tuning : Tuning, optional
        The solver's knobs (:class:`.Tuning`): they trade time and memory, never the result.

    Raises
    ------
    InputError
        If the arrays are malformed.

    """

    def __init__(self, cost: np.ndarray, gain: np.ndarray, parent: np.ndarray,
                 tuning: Tuning = Tuning()) -> None:
        self._tree = checked_tree(cost, gain, parent, tuning)
        self.stats = SolveStats()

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
        rate, budget = _checked_form(form, bound, rel_gap)
        workers = min(checked_workers(workers), available_cores())
        if start is not None:
            start = ancestor_closed(self._tree, as_mask(start, self._tree.n))
        # The total cost (rate) or gain (relevance) of the whole tree.
        total = math.fsum((self._tree.cost if rate else self._tree.gain).tolist())
        if not rate and budget > total:
            raise InputError(f'D_hat = {budget!r} exceeds the total gain {total!r}: no tree '
                             'reaches it')
        ends = self._at_an_end(budget, rate, total)
        if ends is not None:
            return ends
        top_level = self._choose_top_level()
        progress = Progress(rate, top_level)
        try:
            while True:
                progress.stats = self.stats = SolveStats(k0=top_level)
                try:
                    proof = _Solve(self._tree, progress, workers, deadline).run(
                        rate, budget, top_level, _inside(rel_gap), start)
                    proven = max(proof.bound, proof.value) if rate else min(proof.bound,
                                                                            proof.value)
                    return KnapsackResult(chosen=proof.chosen, value=proof.value,
                                          bound=float(proven), optimal=True)
                except TopTreeTooLarge:      # enumerate fewer levels
                    if top_level <= 0:
                        raise
                    top_level -= 1
        except Timeout:
            return _timed_out(progress)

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

    def _choose_top_level(self) -> int:
        """
        Return the deepest level with at most so many nodes at levels up to it.

        Enumerating a larger top tree costs more and tightens the bounds of a larger DP: the
        top may have one node per ``tuning.core_per_top`` nodes of the tree, within
        ``tuning.top_nodes``, and at most one per ``tuning.tiny_per_top``.
        """
        tree, tuning = self._tree, self._tree.tuning
        least, most = tuning.top_nodes
        top = min(max(tree.n // tuning.core_per_top, least), most,
                  max(tree.n // tuning.tiny_per_top, 1))
        counts = np.cumsum([nodes.size for nodes in tree.levels])
        top_level = int(np.searchsorted(counts, top, side='right')) - 1
        return max(0, min(top_level, tree.level_count - 2))


def _checked_form(form: str, bound: float, rel_gap: float) -> tuple[bool, float]:
    """Return whether the form is the rate form and the budget, or raise InputError."""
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
    return form == 'rate', budget


def _timed_out(progress: Progress) -> KnapsackResult:
    """Return the incumbent of a solve stopped by its deadline, with the bound proven."""
    rate = progress.rate
    value = progress.best.value(rate)
    proven = progress.proven
    if proven is None or not math.isfinite(proven):
        proven = math.inf if rate else value
    return KnapsackResult(chosen=progress.best.chosen, value=value,
                          bound=float(max(proven, value) if rate else min(proven, value)),
                          optimal=False)


def _certified(objective: Objective, chosen: np.ndarray, value: float, bound: float) -> Proof:
    """Return the proof of a set, its bound the value itself if rounding is the gap."""
    return Proof(chosen, value, value if abs(bound - value) <= objective.value_tolerance
                 else bound)


class _Solve:
    """
    The schedule of one solve: the incumbents, the bounds of the top trees, then the proof.

    The coarse multiplier grid gives a first incumbent, the best top assignment and the
    multiplier its dual refines to; the fine grid around it gives the tables of the DPs, the
    greedy walks and a coarse run that improve the incumbent, the deeper top trees and the
    verification (:class:`.verification.Verification`).
    """

    def __init__(self, tree: Tree, progress: Progress, workers: int,
                 deadline: float | None) -> None:
        self._tree = tree
        self._progress = progress
        self._deadline = deadline
        self._runs = ThresholdRuns(tree, progress)
        self._verification = Verification(tree, self._runs, progress, workers)

    def run(self, rate: bool, budget: float, top_level: int, rel_gap: float,
            start: np.ndarray | None) -> Proof:
        """Return the optimal set within rel_gap, its value and the proven bound."""
        tree, progress = self._tree, self._progress
        lams = coarse_grid(tree)
        coarse = Objective(tree, rate, budget, lams, tree.q_plus(lams), None, self._deadline)
        incumbent = self._first_incumbent(coarse, start)
        progress.note(incumbent)
        progress.note_bound(top_bound(coarse, 0.0, 0.0, coarse.q_plus[0]) - coarse.rounding)
        value = incumbent.value(rate)
        top_level, best = self._best_top(coarse, top_level, value)
        if best is None or settled(coarse, best.bound, value, rel_gap):
            return _certified(coarse, incumbent.chosen, value,
                              value if best is None else best.bound)
        progress.note_bound(best.bound)
        centre = refine_multiplier(coarse, top_level, best.mask)
        coarse = None        # the coarse tables go before the fine ones are made
        lams = fine_grid(tree, centre)
        fine = Objective(tree, rate, budget, lams, *tree.lagrangian(lams), self._deadline,
                         centre=centre)
        return self._prove(fine, top_level, incumbent, rel_gap)

    def _first_incumbent(self, objective: Objective, start: np.ndarray | None) -> Solution:
        """
        Return the first incumbent: the best of the feasible Lagrangian sets and greedy trees.

        The Lagrangian sets of the coarse multipliers, best first, the first of
        ``tuning.lagrangian_candidates`` that meets the budget exactly; the greedy ratio tree;
        and either filled (rate) or trimmed (relevance) greedily, as is start.
        """
        tree, rate, budget = self._tree, objective.rate, objective.budget
        take = lagrangian_sets(tree, objective.q_plus)
        fitting = best_first(objective, tree.cost @ take, tree.gain @ take)
        incumbent = None
        for column in fitting[:tree.tuning.lagrangian_candidates]:   # exactly summed
            solution = finished(tree, take[:, column])
            if solution.meets(budget, rate):
                incumbent = solution
                break
        if incumbent is None:
            incumbent = finished(tree, np.zeros(tree.n, bool) if rate
                                 else np.ones(tree.n, bool))
        ratio_tree = finished(tree, ratio_greedy(tree, 'rate' if rate else 'relevance', budget))
        if ratio_tree.meets(budget, rate) and ratio_tree.beats(incumbent, rate):
            incumbent = ratio_tree
        for chosen in (incumbent.chosen,) if start is None else (incumbent.chosen, start):
            filled = finished(tree, improve_greedily(tree, chosen, budget, rate))
            if filled.meets(budget, rate) and filled.beats(incumbent, rate):
                incumbent = filled
        return incumbent

    @staticmethod
    def _best_top(objective: Objective, top_level: int,
                  threshold: float) -> tuple[int, RankedTop | None]:
        """Return the top level and the best top assignment, the level lowered until it fits."""
        while True:
            listing = enumerate_top_assignments(objective, top_level, threshold, best_only=True)
            if not listing.overflowed:
                return top_level, listing.best
            if top_level == 0:
                raise TopTreeTooLarge
            top_level -= 1

    def _prove(self, objective: Objective, top_level: int, incumbent: Solution,
               rel_gap: float) -> Proof:
        """
        Prove on the fine grid: the best top assignment, better incumbents, then the ladder.

        Deeper top trees are enumerated against the improved incumbent (which prunes them
        hard), on a large tree from inside it, as long as they tighten the bound; the
        verification then runs each threshold on the deepest top tree whose assignments that
        reach it are few.
        """
        rate, stats, tuning = objective.rate, self._progress.stats, objective.tuning
        value = incumbent.value(rate)
        top_level, best_top = self._best_top(objective, top_level, value)
        stats.k0 = top_level
        if best_top is None:
            return Proof(incumbent.chosen, value, value)
        stats.ub = float(best_top.bound)
        self._progress.note_bound(best_top.bound)
        if settled(objective, best_top.bound, value, rel_gap):
            return _certified(objective, incumbent.chosen, value, best_top.bound)
        best = self._improved(objective, top_level, best_top, incumbent)
        limit = min(tuning.deepen_limit, max(self._tree.n // tuning.nodes_per_assignment,
                                             tuning.deepen_least))
        deepening = self._verification.deepen_first(
            objective, Deepening([top_level], best_top.bound, best_top.bound, best), rel_gap,
            limit)
        value = deepening.best.value(rate)
        if deepening.optimal or settled(objective, deepening.proven, value, rel_gap):
            return _certified(objective, deepening.best.chosen, value,
                              value if deepening.optimal else deepening.proven)
        top_trees = self._verification.top_trees(objective, deepening, rel_gap)
        return _certified(objective,
                          *self._verification.verify(objective, top_trees, deepening, rel_gap))

    def _improved(self, objective: Objective, top_level: int, best_top: RankedTop,
                  incumbent: Solution) -> Solution:
        """
        Return the incumbent improved from the best top assignments.

        Greedy walks from their Lagrangian sets, and on a tree that is not small whose
        incumbent is still more than the tuning's coarse gap of its form from the bound, a coarse
        run on them.
        """
        best, tops = self._runs.top_lagrangian(objective, top_level, best_top, incumbent)
        value = best.value(objective.rate)
        tuning = objective.tuning
        coarse_gap = tuning.coarse_gap_rate if objective.rate else tuning.coarse_gap_relevance
        far = bound_gap(best_top.bound, value, objective.rate) > coarse_gap * abs(value)
        if not self._verification.small_tree and far:
            best = self._runs.coarse_run(objective, top_level, best, tops)
        return best
