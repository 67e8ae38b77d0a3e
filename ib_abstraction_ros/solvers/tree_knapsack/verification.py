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
Deeper top trees and the verification ladder: the proof half of TreeKnapsack's solve.

:class:`Verification` is a base of :class:`.search.TreeKnapsack`: its methods use the
solver's tree (``_tree``), worker count (``_workers``) and ``stats``, its record of the best
incumbent and bound (``_note``, ``_note_bound``), its threshold runs (``_run``) and its greedy
walks from a top assignment's Lagrangian sets (``_top_lagrangian``).
"""

import math
import time
from typing import NamedTuple

import numpy as np

from .bounds import bound_gap, Objective, Timeout
from .ladder import at_incumbent, Ladder, Step
from .solutions import Solution
from .top import enumerate_top_assignments, RankedTop, TopTrees
from .workers import Workers

# The most nodes a deepened top tree may have (one branching step per node), at most one per
# _CORE_PER_DEEP_TOP nodes of the tree.
_TOP_NODES_DEEPEST = 400
_CORE_PER_DEEP_TOP = 50
# On a tree of more than _SMALL_TREE nodes each deeper level is enumerated at thresholds these
# shares of the way from the bound to the incumbent, first before the ladder, then again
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


class Verification:
    """The deepenings of the top tree and the verification ladder of a TreeKnapsack solve."""

    def _small_tree(self) -> bool:
        """Whether the tree is small: a coarse run and rungs would cost more than they save."""
        return self._tree.n <= _SMALL_TREE

    def _deepen_first(self, objective: Objective, deepening: Deepening, budget: float,
                      rate: bool, rel_gap: float, limit: int) -> Deepening:
        """Deepen the top tree before the ladder: at the incumbent, on a large tree inside it."""
        shares = (1.0,) if self._small_tree() else _DEEPEN_SHARES
        return self._deepen(objective, deepening, budget, rate, rel_gap, shares, limit)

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
        branches = None if self._small_tree() else 0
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
        run in as many worker processes at once once a rung that ran a DP has taken
        _FORK_SECONDS (a rung whose enumeration lists no top assignment is a proof at once, and
        says nothing of the DPs' time): the first to find a set has found the optimum, and a
        rung that finds nothing stops those inside it. top_trees gives each run its top level
        and assignments. branches are those of the last deepening (None: none is made); a
        deepening that changes anything is returned, to start again.
        """
        best, best_bound = deepening.best, deepening.proven
        value = best.value(rate)
        near = bound_gap(best_bound, value, rate) <= _NEAR_GAP * abs(value)
        try_only = top_trees.pool is not None and (self._small_tree() or near)
        ladder = Ladder(best_bound, value, rate, rel_gap, try_only)
        width = self._workers if self._tree.n <= _FORK_NODES else 1
        slowest_run = 0.0        # the slowest rung that ran a DP and found nothing
        with Workers(lambda step: self._counted_step(objective, top_trees, budget, rate,
                                                     step)) as workers:
            while True:
                if workers.running or (width > 1 and slowest_run >= _FORK_SECONDS):
                    finished = self._in_workers(objective, ladder, workers, width)
                else:
                    step, started = ladder.next_step(), time.monotonic()
                    solution, dp_runs = self._counted_step(objective, top_trees, budget, rate,
                                                           step)
                    finished = [(step, solution, time.monotonic() - started, dp_runs)]
                for step, solution, seconds, dp_runs in finished:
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
                    if dp_runs:
                        slowest_run = max(slowest_run, seconds)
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
                    width: int) -> list[tuple[Step, Solution | None | bool, float, int]]:
        """
        Start the ladder's next steps in workers, up to width, and return those that finish.

        Each is returned with its result, its seconds and the DPs it ran.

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
            finished.append((step, solution, seconds, dp_runs))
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
