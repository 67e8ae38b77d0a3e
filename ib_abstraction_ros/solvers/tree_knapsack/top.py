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


"""Top assignments: the chosen nodes of the top tree, and their enumeration."""

import math
from typing import NamedTuple

import numpy as np

from .bounds import check_deadline, Objective, top_bound


class TopAssignment:
    """
    The decisions a top assignment fixes: which nodes of the top tree {level <= top_level}.

    Attributes
    ----------
    top_level : int
        The deepest level of the top tree.
    forced : numpy.ndarray
        Boolean mask over the nodes: the chosen top nodes.
    active : numpy.ndarray
        Boolean mask over the nodes: the chosen top nodes and the subtrees below them, the
        nodes the DP runs on.

    """

    def __init__(self, objective: Objective, top_level: int, chosen_top: np.ndarray) -> None:
        tree = objective.tree
        self.top_level = top_level
        n = tree.n
        top = np.flatnonzero(tree.level <= top_level)
        forced = np.zeros(n, bool)
        forced[top[chosen_top]] = True
        self.forced = forced
        chosen_cost = float(tree.cost[forced].sum())
        root_at = tree.subtree_root_at(top_level + 1)
        active = forced.copy()
        if top_level + 1 < tree.level_count:
            deep = tree.level > top_level
            active[deep] = forced[tree.parent[root_at[deep]]]
        self.active = active
        count = objective.lams.size
        lams = objective.lams
        # The Lagrangian value and the subtree cost of the chosen top nodes, bottom-up.
        top_values = {}
        subtree_cost = {}
        for node in top[::-1]:
            if forced[node]:
                top_values[node] = tree.gain[node] - lams * tree.cost[node]
                subtree_cost[node] = tree.cost[node]
        roots = (tree.levels[top_level + 1] if top_level + 1 < tree.level_count
                 else np.zeros(0, np.int64))
        forest_roots = roots[forced[tree.parent[roots]]] if roots.size else roots
        for root in forest_roots:
            parent = tree.parent[root]
            top_values[parent] = top_values[parent] + objective.q_plus[root]
        for node in top[::-1]:      # reverse preorder: children complete before their parent
            if forced[node] and node != 0:
                parent = tree.parent[node]
                top_values[parent] = top_values[parent] + top_values[node]
                subtree_cost[parent] += subtree_cost[node]
        top_outside = {0: np.zeros(count)} if forced[0] else {}
        for node in top:
            if forced[node] and node != 0:
                parent = tree.parent[node]
                top_outside[node] = top_outside[parent] + top_values[parent] - top_values[node]
        self._top_outside = top_outside
        self._top_values = top_values
        self._top_forced_cost = {node: chosen_cost - subtree_cost[node]
                                 for node in subtree_cost}
        # The outside correction of each forest root, a row per root.
        slot = np.full(n, -1, np.int64)
        slot[forest_roots] = np.arange(forest_roots.size)
        correction = np.zeros((forest_roots.size, count))
        forced_outside = np.zeros(n)
        for row, root in enumerate(forest_roots):
            parent = tree.parent[root]
            correction[row] = (top_outside[parent] + top_values[parent] - objective.q_plus[root]
                               - objective.outside[root])
            forced_outside[root] = chosen_cost - tree.ancestor_cost[root]
        self._root_at = root_at
        self._slot = slot
        self._correction = correction
        self._forced_outside = forced_outside
        self._objective = objective

    def outside(self, nodes: np.ndarray) -> np.ndarray:
        """Return the outside values of nodes of one level, shape (nodes, K)."""
        objective = self._objective
        if objective.tree.level[nodes[0]] <= self.top_level:
            return np.array([self._top_outside[node] for node in nodes])
        return objective.outside[nodes] + self._correction[self._slot[self._root_at[nodes]]]

    def values(self, nodes: np.ndarray) -> np.ndarray:
        """Return the Lagrangian subtree values Q+ of nodes of one level, shape (nodes, K)."""
        objective = self._objective
        if objective.tree.level[nodes[0]] <= self.top_level:
            return np.array([self._top_values[node] for node in nodes])
        return objective.q_plus[nodes]

    def forced_cost(self, nodes: np.ndarray) -> np.ndarray:
        """Return the forced outside cost of nodes of one level."""
        objective = self._objective
        if objective.tree.level[nodes[0]] <= self.top_level:
            return np.array([self._top_forced_cost[node] for node in nodes])
        return (objective.tree.ancestor_cost[nodes]
                + self._forced_outside[self._root_at[nodes]])


class RankedTop(NamedTuple):
    """A top assignment listed by the enumeration, with its bound."""

    bound: float
    mask: np.ndarray


class Listing(NamedTuple):
    """
    What an enumeration of top assignments lists.

    Attributes
    ----------
    ranked : list of RankedTop
        The top assignments that reach the threshold, best first (with ``best_only``, the best
        alone); empty if none does, or if the enumeration overflowed.
    overflowed : bool
        Whether more assignments reached the threshold, or more branches were kept, than the
        limits allow.

    """

    ranked: list[RankedTop]
    overflowed: bool = False

    @property
    def best(self) -> RankedTop | None:
        """Return the best assignment listed, None if there is none."""
        return self.ranked[0] if self.ranked else None


class TopTreeTooLarge(Exception):
    """The top tree has more assignments that reach a threshold than a run may list."""


class TopTree(NamedTuple):
    """
    The top tree {level <= top_level} as an enumeration branches on it.

    Attributes
    ----------
    nodes : numpy.ndarray
        The top nodes, in preorder.
    parent_slot : numpy.ndarray
        Per top node, its parent's index in nodes.
    children, top_children : numpy.ndarray
        Per top node, the sum of the Q+ of its children, and of those inside the top tree,
        shape (nodes, K).

    """

    nodes: np.ndarray
    parent_slot: np.ndarray
    children: np.ndarray
    top_children: np.ndarray


class Branches(NamedTuple):
    """
    The partial assignments of an enumeration, a row each.

    Attributes
    ----------
    chosen : numpy.ndarray
        The chosen top nodes, shape (rows, top nodes).
    cost, gain : numpy.ndarray
        The totals of the chosen top nodes.
    roots_value : numpy.ndarray
        The Q+ of the subtrees still open, shape (rows, K).
    pending, partial, complete : numpy.ndarray or None
        With ``best_only``: of roots_value, the Q+ of the open top nodes not yet branched on;
        the bounds as they are; and the bounds completed with their open top nodes left.

    """

    chosen: np.ndarray
    cost: np.ndarray
    gain: np.ndarray
    roots_value: np.ndarray
    pending: np.ndarray | None
    partial: np.ndarray | None
    complete: np.ndarray | None

    def rows(self, index: np.ndarray) -> 'Branches':
        """Return the rows index of every array."""
        return Branches(*(None if column is None else column[index] for column in self))


class Split(NamedTuple):
    """A top node's branching: the open rows, and the bounds of their taken and left branches."""

    is_open: np.ndarray
    rows: np.ndarray
    bounds: np.ndarray
    take: np.ndarray
    leave: np.ndarray


def enumerate_top_assignments(objective: Objective, top_level: int, threshold: float | None,
                              limit: int | None = None, best_only: bool = False,
                              branch_limit: int | None = None) -> Listing:
    """
    Enumerate the top assignments whose bound can reach threshold, a top node at a time.

    The top assignments are the ancestor-closed subsets of {level <= top_level}. The partial
    assignments are branched on the top nodes in preorder, all of them at once: a node whose
    parent is chosen is taken or left, each branch kept if its bound reaches threshold, in the
    order of a depth-first search (taken first). With best_only, threshold rises to the best
    bound of a complete assignment at hand: each partial one, its open nodes left, and only the
    best is listed. The listing overflows if more than limit assignments reach threshold
    (``tuning.assignment_limit`` if not given), or more than branch_limit branches are kept
    (twice limit if not given).
    """
    limit = objective.tuning.assignment_limit if limit is None else limit
    branch_limit = 2 * limit if branch_limit is None else branch_limit
    top_tree = _top_tree(objective, top_level)
    branches = _root_branches(objective, top_tree, best_only)
    if best_only:
        threshold = _raised(threshold, float(branches.complete[0]), objective.rate)
    kept = 1
    for index in range(top_tree.nodes.size):
        check_deadline(objective.deadline)
        split = _split(objective, top_tree, index, branches, threshold)
        if split is None:
            continue
        kept += int(split.take.sum() + split.leave.sum())
        if kept > branch_limit:
            return Listing([], overflowed=True)
        branches, threshold = _branched(objective, top_tree, index, branches, split, threshold)
    if branches.cost.size > limit:
        return Listing([], overflowed=True)
    # Bounds as proofs: a relevance bound less the rounding it may carry.
    bounds = (top_bound(objective, branches.cost, branches.gain, branches.roots_value)
              - objective.rounding)
    order = np.argsort(-bounds if objective.rate else bounds, kind='stable')
    return Listing([RankedTop(float(bounds[row]), branches.chosen[row])
                    for row in (order[:1] if best_only else order)])


def _top_tree(objective: Objective, top_level: int) -> TopTree:
    """Return the top tree of top_level, with the Q+ of each top node's children."""
    tree, q_plus = objective.tree, objective.q_plus
    top = np.flatnonzero(tree.level <= top_level)
    slot = np.full(tree.n, -1, np.int64)
    slot[top] = np.arange(top.size)
    children = np.zeros((top.size, q_plus.shape[1]))
    top_children = np.zeros((top.size, q_plus.shape[1]))
    for depth in range(1, min(top_level + 2, tree.level_count)):
        nodes = tree.levels[depth]
        np.add.at(children, slot[tree.parent[nodes]], q_plus[nodes])
        if depth <= top_level:
            np.add.at(top_children, slot[tree.parent[nodes]], q_plus[nodes])
    return TopTree(top, np.where(top > 0, slot[tree.parent[top]], -1), children, top_children)


def _root_branches(objective: Objective, top_tree: TopTree, best_only: bool) -> Branches:
    """Return the one partial assignment before any branching: nothing chosen, the root open."""
    roots_value = objective.q_plus[0][None, :].copy()
    pending = partial = complete = None
    if best_only:
        pending = roots_value.copy()
        partial = np.array([top_bound(objective, 0.0, 0.0, roots_value[0])])
        complete = np.array([top_bound(objective, 0.0, 0.0, roots_value[0] - pending[0])])
    return Branches(np.zeros((1, top_tree.nodes.size), bool), np.zeros(1), np.zeros(1),
                    roots_value, pending, partial, complete)


def _reaching(objective: Objective, bounds: np.ndarray, threshold: float | None) -> np.ndarray:
    """Return where the bounds reach threshold (None: where they are finite)."""
    if threshold is None:
        return bounds > -math.inf if objective.rate else bounds < math.inf
    if objective.rate:
        return bounds >= threshold - objective.tolerance
    return bounds <= threshold + objective.tolerance


def _split(objective: Objective, top_tree: TopTree, index: int, branches: Branches,
           threshold: float | None) -> Split | None:
    """Return the branching of the rows open at a top node, None if no row is open."""
    tree, node = objective.tree, int(top_tree.nodes[index])
    is_open = (np.ones(branches.cost.size, bool) if index == 0
               else branches.chosen[:, top_tree.parent_slot[index]])
    rows = np.flatnonzero(is_open)
    if rows.size == 0:
        return None
    cost, gain = branches.cost[rows], branches.gain[rows]
    left_value = branches.roots_value[rows] - objective.q_plus[node]
    # The taken branches and the left ones, bounded in one call.
    bounds = top_bound(objective, np.concatenate((cost + tree.cost[node], cost)),
                       np.concatenate((gain + tree.gain[node], gain)),
                       np.concatenate((left_value + top_tree.children[index], left_value)))
    reach = _reaching(objective, bounds, threshold)
    return Split(is_open, rows, bounds, reach[:rows.size], reach[rows.size:])


def _branched(objective: Objective, top_tree: TopTree, index: int, branches: Branches,
              split: Split, threshold: float | None) -> tuple[Branches, float | None]:
    """
    Return the partial assignments branched at a top node, and the threshold.

    Each open row becomes its taken and its left branch, in this order, if kept; the others
    stay as they are. With best_only, the threshold rises to the best completed bound, and
    the rows whose bounds fall short of it go.
    """
    tree, q_plus, node = objective.tree, objective.q_plus, int(top_tree.nodes[index])
    is_open, rows = split.is_open, split.rows
    copies = (~is_open).astype(np.int64)
    copies[rows] = split.take.astype(np.int64) + split.leave
    takes = np.zeros(is_open.size, bool)
    takes[rows] = split.take
    if (copies == 1).all():          # no row split or dropped: update in place
        source = None
        taken, branched = takes, is_open
    else:
        source = np.repeat(np.arange(is_open.size), copies)
        first_copy = np.ones(source.size, bool)
        first_copy[1:] = source[1:] != source[:-1]
        taken = takes[source] & first_copy
        branched = is_open[source]
        branches = branches._replace(chosen=branches.chosen[source], cost=branches.cost[source],
                                     gain=branches.gain[source],
                                     roots_value=branches.roots_value[source])
    branches.chosen[taken, index] = True
    branches.cost[taken] += tree.cost[node]
    branches.gain[taken] += tree.gain[node]
    branches.roots_value[branched] -= q_plus[node]
    branches.roots_value[taken] += top_tree.children[index]
    if branches.pending is None or branches.cost.size == 0:
        return branches, threshold
    pending = branches.pending if source is None else branches.pending[source]
    pending[branched] -= q_plus[node]
    pending[taken] += top_tree.top_children[index]
    # The bounds of the new branches: as they are from the branching, completed with their
    # open top nodes left anew; the threshold rises to the best completed one.
    old_row = np.arange(is_open.size) if source is None else source
    rank = (np.cumsum(is_open) - 1)[old_row]
    partial = np.where(taken, split.bounds[rank],
                       np.where(branched, split.bounds[rows.size + rank],
                                branches.partial[old_row]))
    complete = branches.complete[old_row]
    changed = np.flatnonzero(branched)
    if changed.size:
        complete[changed] = top_bound(objective, branches.cost[changed], branches.gain[changed],
                                      branches.roots_value[changed] - pending[changed])
        threshold = _raised(threshold, float(complete[changed].max() if objective.rate
                                             else complete[changed].min()), objective.rate)
    branches = branches._replace(pending=pending, partial=partial, complete=complete)
    alive = _reaching(objective, partial, threshold)
    return (branches if alive.all() else branches.rows(alive)), threshold


def _raised(threshold: float | None, bound: float, rate: bool) -> float:
    """Return the threshold raised to a complete assignment's bound (None: no threshold)."""
    if threshold is None:
        return bound
    return max(threshold, bound) if rate else min(threshold, bound)


class TopTrees:
    """
    The top trees of a verification's runs: for each threshold, the deepest that fits.

    A run at a threshold near the bound lists few assignments of a deeper top tree, and their
    tighter bounds prune its DPs far harder. So a run enumerates the deepest top tree of levels
    whose assignments reaching its threshold number at most assignment_limit, within
    branch_limit branches; a level that overflowed at a threshold is not tried at a looser one.
    The shallowest level is the fallback: pool lists its assignments at a threshold no tighter
    than the runs', or is None, and each run then lists its own (which may overflow). The
    deeper levels overflowed at about listed_at, and are not tried there or beyond.

    Parameters
    ----------
    levels : list of int
        The top levels, ascending.
    pool : list of RankedTop or None
        The assignments of the shallowest level that reach the loosest threshold of the runs.
    listed_at : float
        The threshold from which on the deeper levels are not tried.
    assignment_limit, branch_limit : int
        The most assignments a deeper level may list, and the most branches it may keep.

    """

    def __init__(self, levels: list[int], pool: list[RankedTop] | None, listed_at: float,
                 assignment_limit: int, branch_limit: int) -> None:
        self._levels = levels
        self._pool = pool
        self._assignment_limit = assignment_limit
        self._branch_limit = branch_limit
        # Per deeper level, the tightest threshold at which it overflowed.
        self._overflowed = {level: listed_at for level in levels[1:]}

    @property
    def pool(self) -> list[RankedTop] | None:
        """Return the assignments of the shallowest level, or None if each run lists its own."""
        return self._pool

    def at(self, objective: Objective, threshold: float) -> tuple[int, list[RankedTop]]:
        """
        Return the top level of a run at threshold and the assignments that reach it.

        The enumerations are those of the run's objective (and its deadline).

        Raises
        ------
        TopTreeTooLarge
            If the shallowest level, with no pool, lists too many.

        """
        rate = objective.rate
        for level in reversed(self._levels[1:]):
            overflowed = self._overflowed[level]
            if threshold <= overflowed if rate else threshold >= overflowed:
                continue
            listing = enumerate_top_assignments(objective, level, threshold,
                                                limit=self._assignment_limit,
                                                branch_limit=self._branch_limit)
            if not listing.overflowed:
                return level, listing.ranked
            self._overflowed[level] = threshold
        level = self._levels[0]
        if self._pool is not None:
            return level, self._pool
        listing = enumerate_top_assignments(objective, level, threshold)
        if listing.overflowed:
            raise TopTreeTooLarge
        return level, listing.ranked
