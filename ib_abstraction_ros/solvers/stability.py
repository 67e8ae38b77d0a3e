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
Stable leaves: the last abstraction, kept while it stays within a relative loss of the optimum.

A consumer that caches the leaf graph, or sends deltas, pays for every leaf that changes. With a
stability eps > 0 a new map is still solved exactly first. Then, in this order:

1. kept: the last tree, evaluated on the new map (made minimal there), if it meets the budget
   and its objective is within eps of the bound on the new optimum;
2. near: the optimum with a price on dropping a node of the last tree, set so that it stays
   within eps (:func:`_near`), less the new expansions of least gain that eps can still spare
   (rate), if it stays within eps;
3. optimum: the new optimum, whatever it changes.

The loss of a tree is ``|objective - bound| / |bound|``, against the solver's proven bound.
"""

from dataclasses import replace
import math
import time
from typing import NamedTuple

import numpy as np

from .abstraction import Abstraction, make_abstraction, StabilityReport
from .problem import informative_core, node_costs, validate_budget
from .tree_knapsack import TreeKnapsack
from ..errors import InputError
from ..quadtree import Leaves, QuadTree

__all__ = ['Budget', 'Limits', 'STABLE_METHODS', 'checked_stability', 'leaves_changed',
           'stable_choice']

# The methods that can keep the last tree under a stability.
STABLE_METHODS = ('milp', 'milp-full')


class Budget(NamedTuple):
    """A budget in its solver's form: the rate form or not, D or D_hat, and its max_leaves."""

    rate: bool
    bound: float
    max_leaves: int | None

    @classmethod
    def of(cls, D=None, D_hat=None, max_leaves=None) -> 'Budget':
        """Return the budget of exactly one of D, D_hat and max_leaves, as the MILP reads it."""
        form, bound = validate_budget(D, D_hat, max_leaves)
        return cls(form == 'rate', bound, max_leaves)

    def costs(self, tree: QuadTree, ids: np.ndarray) -> np.ndarray:
        """Return the cost of nodes in this budget's form: dIx, or the leaves each adds."""
        return node_costs(tree, self.max_leaves, ids)


def checked_stability(stability: float, previous: Abstraction | None, tree: QuadTree) -> float:
    """Return stability as a float in [0, 1), or raise InputError naming what is wrong."""
    try:
        value = float(stability)
    except (TypeError, ValueError):
        raise InputError(f'stability must be a number, got {stability!r}') from None
    if not 0.0 <= value < 1.0:
        raise InputError(f'stability must be in [0, 1), got {stability!r}')
    if previous is not None and (previous.tree.shape != tree.shape
                                 or previous.tree.depth != tree.depth):
        raise InputError(f'previous is an abstraction of a {previous.tree.shape} map, not of '
                         f'this {tree.shape} one')
    return value


class Limits(NamedTuple):
    """The limits of a solve: seconds, relative gap and worker processes."""

    time_limit: float
    mip_rel_gap: float
    workers: int


def stable_choice(optimum: Abstraction, previous: Abstraction, stability: float,
                  budget: Budget, limits: Limits) -> Abstraction:
    """
    Return the last tree, or a tree near it, if it is within stability of optimum; else optimum.

    Parameters
    ----------
    optimum : Abstraction
        The new map's solution, with its bound.
    previous : Abstraction
        The last abstraction, of a map of the same shape.
    stability : float
        The relative loss allowed, > 0.
    budget : Budget
        The budget optimum was solved for.
    limits : Limits
        The limits of the whole solve: the solve of a tree near the last one has what optimum
        left of its time limit.

    Returns
    -------
    Abstraction
        The tree chosen, with its :class:`StabilityReport` in ``stability``; its seconds are
        optimum's and the choice's.

    """
    started = time.perf_counter()
    bound = optimum.objective if optimum.dual_bound is None else optimum.dual_bound
    last = _evaluated(optimum, previous.expanded, budget)
    last_loss = _loss(last, bound) if _meets(last, budget) else None
    chosen, outcome = optimum, 'optimum'
    if last_loss is not None and last_loss <= stability:
        chosen, outcome = last, 'kept'
    else:
        near = _near(optimum, last, stability, budget, limits)
        if near is not None and _meets(near, budget) and _loss(near, bound) <= stability:
            chosen, outcome = near, 'near'
    report = StabilityReport(outcome, _loss(chosen, bound),
                             leaves_changed(previous.leaves, chosen.leaves), last_loss)
    return replace(chosen, stability=report,
                   seconds=optimum.seconds + time.perf_counter() - started)


def _evaluated(optimum: Abstraction, expanded: np.ndarray, budget: Budget) -> Abstraction:
    """Return a tree on optimum's map, made minimal there, with optimum's bound."""
    return make_abstraction(optimum.tree, expanded, method=optimum.method, status='feasible',
                            form='rate' if budget.rate else 'relevance',
                            dual_bound=optimum.dual_bound, seconds=optimum.seconds)


def _meets(abstraction: Abstraction, budget: Budget) -> bool:
    """Whether a tree meets the budget by its exactly rounded sums."""
    if budget.rate:
        ids = np.flatnonzero(abstraction.expanded)
        return math.fsum(budget.costs(abstraction.tree, ids)) <= budget.bound
    return abstraction.I_Y >= budget.bound


def _loss(abstraction: Abstraction, bound: float) -> float:
    """Return the relative loss of a tree's objective against the bound on the optimum."""
    return 0.0 if abstraction.objective == bound else \
        abs(abstraction.objective - bound) / max(abs(bound), 1e-300)


def _near(optimum: Abstraction, last: Abstraction, stability: float, budget: Budget,
          limits: Limits) -> Abstraction | None:
    """
    Return the optimum of the budget with a price mu on dropping a node of the last tree.

    Rate: each node of the last tree gains mu more; relevance: costs mu less (down to 0). A
    swap of a node of the last tree for another is then made only if it is worth more than
    mu. The tree found, best by the priced objective, loses at most mu (k - k*) against
    optimum, k and k* the last tree's nodes each keeps: at most mu m, m the last tree's nodes
    that optimum drops. So mu = (stability - optimum's loss) |bound| / 2m keeps it within
    stability of the bound, with room for the solver's own gap. It has what optimum left of
    the time limit. None if optimum drops no node of the last tree (it changes the fewest
    leaves), if no time is left or if the solve runs out of it.
    """
    tree = optimum.tree
    bound = optimum.objective if optimum.dual_bound is None else optimum.dual_bound
    core = informative_core(tree)
    kept = last.expanded[core.ids]
    dropped = int(np.count_nonzero(kept & ~optimum.expanded[core.ids]))
    slack = stability - _loss(optimum, bound)
    remaining = limits.time_limit - optimum.seconds     # the solve's time limit holds for both
    if dropped == 0 or slack <= 0 or remaining <= 0:
        return None
    mu = slack * abs(bound) / (2 * dropped)
    cost, gain = budget.costs(tree, core.ids), tree.dIy[core.ids]
    if budget.rate:
        gain = gain + mu * kept
    else:
        cost = cost - np.minimum(mu, cost) * kept
    result = TreeKnapsack(cost, gain, core.parent).solve(
        'rate' if budget.rate else 'relevance', budget.bound,
        deadline=time.monotonic() + remaining, rel_gap=limits.mip_rel_gap,
        start=kept, workers=limits.workers)
    if not result.optimal:
        return None
    expanded = np.zeros(tree.num_nodes, bool)
    expanded[core.ids[result.chosen]] = True
    near = _evaluated(optimum, expanded, budget)
    if not budget.rate:
        return near
    spare = stability * abs(bound) - (bound - near.objective)
    return _evaluated(optimum, _without_new_ends(tree, near.expanded, last.expanded, spare),
                      budget)


def _without_new_ends(tree: QuadTree, expanded: np.ndarray, last: np.ndarray,
                      spare: float) -> np.ndarray:
    """
    Return expanded less its new ends that gain least, as long as they gain spare in all.

    A new end is an expanded node of no expanded child that the last tree does not expand:
    each adds three leaves that the last tree lacks. Rounds drop the ends of least dIy first.
    """
    expanded = expanded.copy()
    while True:
        parent = tree.parents(np.flatnonzero(expanded))
        inner = np.zeros(tree.num_nodes, bool)
        inner[parent[parent >= 0]] = True
        ends = np.flatnonzero(expanded & ~inner & ~last)
        ends = ends[np.argsort(tree.dIy[ends], kind='stable')]
        count = int(np.searchsorted(np.cumsum(tree.dIy[ends]), spare, side='right'))
        if count == 0:
            return expanded
        expanded[ends[:count]] = False
        spare -= math.fsum(tree.dIy[ends[:count]])


def leaves_changed(before: Leaves, after: Leaves) -> int:
    """Return the leaves of after that are not leaves of before (of one map)."""
    return int(np.setdiff1d(_leaf_keys(after), _leaf_keys(before), assume_unique=True).size)


def _leaf_keys(leaves: Leaves) -> np.ndarray:
    """Return one integer per leaf: its level and low corner."""
    side = np.int64(1) << leaves.depth
    return (leaves.level.astype(np.int64) * side + leaves.row) * side + leaves.col
