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

:class:`Verification` works with the solve's threshold runs (:class:`.runs.ThresholdRuns`) and
notes what it finds and proves in the solve's :class:`.solutions.Progress`.
"""

from dataclasses import replace
import math
import time
from typing import NamedTuple

import numpy as np

from .bounds import bound_gap, Objective, settled, Timeout
from .ladder import at_incumbent, Ladder, Step
from .levels import Tree
from .runs import ThresholdRuns
from .solutions import Progress, Proof, Solution
from .top import enumerate_top_assignments, TopTrees
from .workers import Workers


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


class StepResult(NamedTuple):
    """
    The result of a step of the ladder, as a worker sends it back.

    Attributes
    ----------
    solution : Solution or None
        The set found; None if none reaches the step's threshold (or the try ran out).
    ran_out : bool
        Whether the step was a try that ran out of its time: it proved nothing.
    dp_runs, off_lattice_runs : int
        The DPs it ran, and of those the runs again off the lattice.

    """

    solution: Solution | None
    ran_out: bool
    dp_runs: int
    off_lattice_runs: int


class Verification:
    """
    The deepenings of the top tree and the verification ladder of a solve.

    Parameters
    ----------
    tree : Tree
        The tree.
    runs : ThresholdRuns
        The solve's threshold runs and greedy walks.
    progress : Progress
        The solve's incumbent, bound and counts.
    workers : int
        The most processes the ladder's steps may run in at once.

    """

    def __init__(self, tree: Tree, runs: ThresholdRuns, progress: Progress,
                 workers: int) -> None:
        self._tree = tree
        self._tuning = tree.tuning
        self._runs = runs
        self._progress = progress
        self._workers = workers

    @property
    def small_tree(self) -> bool:
        """Whether the tree is small: a coarse run and rungs would cost more than they save."""
        return self._tree.n <= self._tuning.small_tree

    def deepen_first(self, objective: Objective, deepening: Deepening, rel_gap: float,
                     limit: int) -> Deepening:
        """Deepen the top tree before the ladder: at the incumbent, on a large tree inside it."""
        shares = (1.0,) if self.small_tree else self._tuning.deepen_shares
        return self._deepen(objective, deepening, rel_gap, shares, limit)

    def _deepen(self, objective: Objective, deepening: Deepening, rel_gap: float,
                shares: tuple[float, ...], limit: int,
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
        tree, rate = self._tree, objective.rate
        levels = list(deepening.levels)
        level_bound, proven, best = deepening.level_bound, deepening.proven, deepening.best
        deepest = min(self._tuning.top_nodes_deepest, tree.n // self._tuning.core_per_deep_top)
        while (levels[-1] + 2 < tree.level_count
               and tree.levels_up_to(levels[-1] + 1) <= deepest
               and not settled(objective, proven, best.value(rate), rel_gap)):
            level, value = levels[-1] + 1, best.value(rate)
            gap = bound_gap(proven, value, rate)
            before = proven
            for share in shares:
                threshold = (value if share == 1.0 else proven - share * gap if rate
                             else proven + share * gap)
                listing = enumerate_top_assignments(objective, level, threshold, limit=limit,
                                                    best_only=True, branch_limit=branch_limit)
                if listing.overflowed or listing.best is not None:
                    break
                proven = _tighter(proven, threshold, rate)
                self._progress.note_bound(proven)
            if listing.overflowed:
                if proven != before:
                    levels.append(level)
                break
            deeper = listing.best
            if deeper is None:           # no deeper top assignment reaches the incumbent
                return deepening._replace(levels=levels, level_bound=level_bound, proven=value,
                                          best=best, optimal=True)
            if not (deeper.bound < level_bound - objective.tolerance if rate
                    else deeper.bound > level_bound + objective.tolerance):
                break
            levels.append(level)
            level_bound = deeper.bound
            proven = _tighter(proven, deeper.bound, rate)
            self._progress.note_bound(proven)
            if not np.array_equal(best.chosen[tree.level <= level], deeper.mask):
                best, _ = self._runs.top_lagrangian(objective, level, deeper, best)
        return deepening._replace(levels=levels, level_bound=level_bound, proven=proven,
                                  best=best)

    def top_trees(self, objective: Objective, deepening: Deepening, rel_gap: float) -> TopTrees:
        """
        Return the top trees of the runs, from the deepest level listable at the incumbent.

        The try at the incumbent lists that level, as the deeper ones overflowed there.
        """
        levels, tuning = deepening.levels, self._tuning
        value = deepening.best.value(objective.rate)
        listed_at = at_incumbent(value, objective.rate, rel_gap)
        for index in range(len(levels) - 1, -1, -1):
            listing = enumerate_top_assignments(objective, levels[index], value)
            if not listing.overflowed:
                return TopTrees(levels[index:], listing.ranked, listed_at,
                                tuning.run_assignments, tuning.run_branches)
        return TopTrees(levels, None, listed_at, tuning.run_assignments, tuning.run_branches)

    def verify(self, objective: Objective, top_trees: TopTrees, deepening: Deepening,
               rel_gap: float) -> Proof:
        """
        Prove the incumbent optimal within rel_gap, or find the optimum, up the ladder.

        The ladder starts from the bound proven. On a tree that is not small, a rung that fails
        deepens the top tree again from there, at thresholds inside the incumbent, with as many
        branches as ``tuning.branches_per_second`` of the rung's seconds, once they are at
        least twice the last deepening's; if that tightens the bound, improves the incumbent
        or gives the runs a deeper level, the ladder starts again from the new bound.
        """
        branches = None if self.small_tree else 0
        stats = self._progress.stats
        while True:
            stats.k0 = deepening.levels[-1]
            stats.ub = float(deepening.proven)
            outcome = self._climb(objective, top_trees, deepening, rel_gap, branches)
            if isinstance(outcome, Proof):
                return outcome
            if outcome.optimal:
                value = outcome.best.value(objective.rate)
                return Proof(outcome.best.chosen, value, value)
            stats.restarts += 1
            deepening, branches = outcome, outcome.branches
            top_trees = self.top_trees(objective, deepening, rel_gap)

    def _climb(self, objective: Objective, top_trees: TopTrees, deepening: Deepening,
               rel_gap: float, branches: int | None) -> Proof | Deepening:
        """
        Climb the ladder from deepening's proven bound: return the proof, or a new deepening.

        On a small tree, whose runs cost about their fixed work per level whatever the window,
        the ladder is a try at the incumbent alone, and on a larger tree too when the incumbent
        is within ``tuning.near_gap`` of the bound. With workers, the steps run in as many
        worker processes at once once a rung that ran a DP has taken ``tuning.fork_seconds``
        (a rung whose enumeration lists no top assignment is a proof at once, and says nothing
        of the DPs' time): the first to find a set has found the optimum, and a rung that finds
        nothing stops those inside it. top_trees gives each run its top level and assignments.
        branches are those of the last deepening (None: none is made); a deepening that
        changes anything is returned, to start again.
        """
        tuning, rate = self._tuning, objective.rate
        best, best_bound = deepening.best, deepening.proven
        value = best.value(rate)
        near = bound_gap(best_bound, value, rate) <= tuning.near_gap * abs(value)
        try_only = top_trees.pool is not None and (self.small_tree or near)
        ladder = Ladder(best_bound, value, rate, rel_gap, try_only, tuning)
        width = self._workers if self._tree.n <= tuning.fork_nodes else 1
        slowest_run = 0.0        # the slowest rung that ran a DP and found nothing
        with Workers(lambda step: self._step(objective, top_trees, step)) as workers:
            while True:
                if workers.running or (width > 1 and slowest_run >= tuning.fork_seconds):
                    finished = self._in_workers(objective, ladder, workers, width)
                else:
                    step, started = ladder.next_step(), time.monotonic()
                    result = self._step(objective, top_trees, step)
                    finished = [(step, result, time.monotonic() - started)]
                for step, result, seconds in finished:
                    if step.at_incumbent:
                        ladder.tried(seconds, ran_out=result.ran_out)
                    if result.ran_out:
                        self._progress.stats.tries_run_out += 1
                        continue
                    if result.solution is not None:
                        if result.solution.beats(best, rate):
                            best = result.solution
                        self._progress.note(best)
                        return Proof(best.chosen, best.value(rate), best.value(rate))
                    self._progress.note_bound(step.threshold)
                    if ladder.ends(step):
                        return Proof(best.chosen, value, step.threshold)
                    ladder.failed(step, seconds)
                    if result.dp_runs:
                        slowest_run = max(slowest_run, seconds)
                    for other in workers.running:
                        # A rung inside would find nothing either; one far out is too slow.
                        if ((not other.at_incumbent and other.window < step.window)
                                or ladder.beyond_reach(other)):
                            workers.stop(other)
                    allowed = min(int(seconds * tuning.branches_per_second), tuning.run_branches)
                    if branches is not None and allowed >= max(2 * branches,
                                                               tuning.least_branches):
                        branches = allowed
                        start = deepening._replace(proven=self._progress.proven, best=best,
                                                   branches=branches)
                        deeper = self._deepen(objective, start, rel_gap, tuning.deepen_shares,
                                              branches, branches)
                        if (deeper.optimal or deeper.levels != start.levels
                                or deeper.proven != start.proven or deeper.best is not best):
                            return deeper

    def _in_workers(self, objective: Objective, ladder: Ladder, workers: Workers,
                    width: int) -> list[tuple[Step, StepResult, float]]:
        """
        Start the ladder's next steps in workers, up to width, and return those that finish.

        Each is returned with its result and its seconds. A worker's error, Timeout at the
        solve's deadline included, is raised here.
        """
        stats = self._progress.stats
        while len(workers.running) < width:
            step = ladder.next_step(workers.running)
            if step is None:
                break
            workers.start(step)
            stats.forked_steps += 1
        done = workers.wait(objective.deadline)
        if not done:
            raise Timeout
        finished = []
        for step, result, seconds in done:
            if isinstance(result, BaseException):
                raise result
            stats.dp_runs += result.dp_runs
            stats.off_lattice_runs += result.off_lattice_runs
            finished.append((step, result, seconds))
        return finished

    def _step(self, objective: Objective, top_trees: TopTrees, step: Step) -> StepResult:
        """
        Run a step of the ladder, as a worker runs it: a rung, or a try given step.seconds.

        A try that runs out of its time, before the solve's deadline, has ``ran_out``.
        """
        stats = self._progress.stats
        dp_runs, off_lattice_runs = stats.dp_runs, stats.off_lattice_runs
        deadline = objective.deadline
        if step.at_incumbent:
            objective = replace(objective, deadline=min(
                math.inf if deadline is None else deadline, time.monotonic() + step.seconds))
        try:
            solution = self._runs.run(objective, *top_trees.at(objective, step.threshold),
                                      step.threshold)
        except Timeout:
            if not step.at_incumbent or (deadline is not None and time.monotonic() > deadline):
                raise
            return StepResult(None, True, stats.dp_runs - dp_runs,
                              stats.off_lattice_runs - off_lattice_runs)
        return StepResult(solution, False, stats.dp_runs - dp_runs,
                          stats.off_lattice_runs - off_lattice_runs)
