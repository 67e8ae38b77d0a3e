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
The greedy ratio tree of a tree knapsack, and the fractional bound that goes with it.

Greedy: of the nodes whose parent is chosen, choose the one of the highest gain per cost,
and skip (with its subtree) a node that does not fit (rate form), or stop once the gain
reaches the floor (relevance form). A best-first walk of that kind takes the nodes in the
order of their bottleneck ratio ``b_t = min(g_t / c_t, b_parent)``, highest first: once a
node is taken, its children of higher ratio are the best nodes left. Ties go by index, so
that every node comes after its parent and, in a preorder tree, a subtree of equal
bottlenecks (zero-gain nodes above informative ones) is walked whole before the next. The
walk is that order, taken in whole prefixes.
"""

import math

import numpy as np

from .levels import Tree

__all__ = ['fractional_bound', 'greedy_order', 'improve_greedily', 'ratio_greedy']


def _ratios(cost: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Return gain per cost; a node of cost 0 is free to take, its ratio infinite."""
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(cost > 0, gain / np.where(cost > 0, cost, 1.0), np.inf)


def greedy_order(tree: Tree, start: np.ndarray | None = None) -> np.ndarray:
    """
    Return the nodes in the greedy's order: bottleneck ratio down, then index.

    Parameters
    ----------
    tree : Tree
        The tree with its non-negative costs and gains.
    start : numpy.ndarray, optional
        An ancestor-closed set already chosen: its nodes count as free, of infinite ratio.

    Returns
    -------
    numpy.ndarray
        A permutation of the nodes in which every node comes after its parent.

    """
    bottleneck = _ratios(tree.cost, tree.gain)
    if start is not None:
        bottleneck[start] = np.inf
    for nodes in tree.levels[1:]:
        bottleneck[nodes] = np.minimum(bottleneck[nodes], bottleneck[tree.parent[nodes]])
    return np.lexsort((np.arange(tree.n), -bottleneck))


def _with_subtrees(tree: Tree, dropped: np.ndarray) -> np.ndarray:
    """Return dropped with every descendant of a dropped node."""
    dropped = dropped.copy()
    for nodes in tree.levels[1:]:
        dropped[nodes] |= dropped[tree.parent[nodes]]
    return dropped


def ratio_greedy(tree: Tree, form: str, bound: float,
                 start: np.ndarray | None = None) -> np.ndarray:
    """
    Return the greedy ratio tree of a budget: an ancestor-closed set of nodes.

    Parameters
    ----------
    tree : Tree
        The tree with its non-negative costs and gains.
    form : str
        ``'rate'`` (cost at most ``bound``) or ``'relevance'`` (gain at least ``bound``).
    bound : float
        The budget D or the floor D_hat.
    start : numpy.ndarray, optional
        An ancestor-closed set to walk on from (within the budget, for the rate form): the
        walk starts with it chosen, the children of its nodes open. Empty by default.

    Returns
    -------
    numpy.ndarray
        Boolean mask of the chosen nodes. Rate: within the budget by an exactly rounded sum.
        Relevance: the start and the shortest prefix of the order after it that reaches the
        floor, every node if none does.

    """
    cost, gain = tree.cost, tree.gain
    order = greedy_order(tree, start)
    chosen = np.zeros(tree.n, bool) if start is None else start.copy()
    if form != 'rate':
        missing = bound - math.fsum(gain[chosen])
        if missing <= 0:
            return chosen
        left = order[~chosen[order]]
        reached = np.cumsum(gain[left]) >= missing * (1.0 + 1e-12)
        last = int(np.argmax(reached)) if reached.any() else left.size - 1
        chosen[left[:last + 1]] = True
        if math.fsum(gain[chosen]) < bound:
            chosen[:] = True
        return chosen
    if math.fsum(cost.tolist()) <= bound:        # the whole tree fits
        return np.ones(tree.n, bool)
    dropped = np.zeros(tree.n, bool)
    # Each round takes the longest prefix of the nodes left that fits, then drops the node
    # that did not fit and whatever can no longer fit, with their subtrees.
    while True:
        spare = bound - math.fsum(cost[chosen])
        left = order[~(chosen | dropped)[order]]
        too_big = left[cost[left] > spare * (1.0 - 1e-12)]
        if too_big.size:
            dropped[too_big] = True
            dropped = _with_subtrees(tree, dropped)
            left = order[~(chosen | dropped)[order]]
        fits = int(np.searchsorted(np.cumsum(cost[left]), spare * (1.0 - 1e-12), 'right'))
        chosen[left[:fits]] = True
        if fits == left.size:
            break
        dropped[left[fits]] = True
        dropped = _with_subtrees(tree, dropped)
    # A running sum of many costs may round below the exact one: drop the last nodes taken
    # (children come after their parents) until the exactly rounded sum fits.
    taken = order[chosen[order]]
    while taken.size and math.fsum(cost[taken]) > bound:
        taken = taken[:-max(1, taken.size // 1000)]
    chosen[:] = False
    chosen[taken] = True
    return chosen


def fractional_bound(cost: np.ndarray, gain: np.ndarray, form: str, bound: float) -> float:
    """
    Return the fractional knapsack bound without the tree constraints, a relaxation.

    Rate: an upper bound on the gain of any set of cost at most ``bound``. Relevance: a lower
    bound on the cost of any set of gain at least ``bound``.
    """
    order = np.argsort(-_ratios(cost, gain), kind='stable')
    rate = form == 'rate'
    weight, value = (cost[order], gain[order]) if rate else (gain[order], cost[order])
    filled = np.cumsum(weight)
    whole = int(np.searchsorted(filled, bound, side='right' if rate else 'left'))
    total = math.fsum(value[:whole])
    if whole < weight.size and weight[whole] > 0:
        room = bound - (filled[whole - 1] if whole else 0.0)
        total += value[whole] * min(max(room / weight[whole], 0.0), 1.0)
    return total


def improve_greedily(tree: Tree, chosen: np.ndarray, budget: float, rate: bool) -> np.ndarray:
    """
    Improve a feasible closed set greedily, a round of nodes at a time.

    Rate: add, best gain per cost first, the unchosen children of chosen nodes that still fit
    in the budget. Relevance: drop, most cost per gain first, the chosen nodes without chosen
    children that the gain floor can spare.

    Parameters
    ----------
    tree : Tree
        The tree knapsack.
    chosen : numpy.ndarray
        A feasible closed set, bool per node; not changed.
    budget : float
        The rate budget or the gain floor.
    rate : bool
        The rate form (else the relevance form).

    Returns
    -------
    numpy.ndarray
        The improved set: closed, feasible, and no worse than ``chosen``.

    """
    chosen = chosen.copy()
    has_parent = tree.parent >= 0
    parent = np.maximum(tree.parent, 0)
    for _ in range(2 * tree.level_count):
        if rate:
            spare = budget - math.fsum(tree.cost[chosen])
            open_ = np.flatnonzero(~chosen & (~has_parent | chosen[parent]) & (tree.gain > 0)
                                   & (tree.cost <= spare))
            order = open_[np.argsort(-tree.gain[open_] / np.maximum(tree.cost[open_], 1e-300))]
            pick = order[np.cumsum(tree.cost[order]) <= spare]
        else:
            spare = math.fsum(tree.gain[chosen]) - budget
            inner = np.zeros(tree.n, bool)
            inner[tree.parent[chosen & has_parent]] = True
            ends = np.flatnonzero(chosen & ~inner & (tree.gain <= spare))
            order = ends[np.argsort(-tree.cost[ends] / np.maximum(tree.gain[ends], 1e-300))]
            pick = order[np.cumsum(tree.gain[order]) <= spare]
        if pick.size == 0:
            break
        chosen[pick] = rate
    return chosen
