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

# The most top assignments an enumeration lists (it visits at most twice as many).
_ASSIGNMENT_LIMIT = 3000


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


def enumerate_top_assignments(objective: Objective, top_level: int, threshold: float | None,
                              limit: int = _ASSIGNMENT_LIMIT, best_only: bool = False,
                              branch_limit: int | None = None
                              ) -> list[RankedTop] | tuple[float | None, np.ndarray | None]:
    """
    Enumerate the top assignments whose bound can reach threshold, a top node at a time.

    The top assignments are the ancestor-closed subsets of {level <= top_level}. The partial
    assignments are branched on the top nodes in preorder, all of them at once: a node whose
    parent is chosen is taken or left, each branch kept if its bound reaches threshold, in the
    order of a depth-first search (taken first). With best_only, threshold rises to the best
    bound of a complete assignment at hand: each partial one, its open nodes left. Returns
    the list of RankedTop, best first, or with best_only the pair (bound, mask) of the best
    one, (None, None) if none. Raises OverflowError if more than limit assignments reach
    threshold, or more than branch_limit branches are kept (twice limit if not given).
    """
    if branch_limit is None:
        branch_limit = 2 * limit
    tree = objective.tree
    top = np.flatnonzero(tree.level <= top_level)
    slot = np.full(tree.n, -1, np.int64)
    slot[top] = np.arange(top.size)
    parent_slot = np.where(top > 0, slot[tree.parent[top]], -1)
    q_plus = objective.q_plus
    # Per top node, the Q+ of its children: all of them, and those inside the top tree.
    children = np.zeros((top.size, q_plus.shape[1]))
    top_children = np.zeros((top.size, q_plus.shape[1]))
    for depth in range(1, min(top_level + 2, tree.level_count)):
        nodes = tree.levels[depth]
        np.add.at(children, slot[tree.parent[nodes]], q_plus[nodes])
        if depth <= top_level:
            np.add.at(top_children, slot[tree.parent[nodes]], q_plus[nodes])
    rate = objective.form == 'rate'
    tolerance = objective.tolerance

    def reaching(bounds: np.ndarray, threshold: float | None) -> np.ndarray:
        if threshold is None:
            return bounds > -math.inf if rate else bounds < math.inf
        return bounds >= threshold - tolerance if rate else bounds <= threshold + tolerance

    # The partial assignments: chosen top nodes, their totals, the Q+ of the open subtrees
    # and, with best_only, of those the Q+ of the open top nodes not yet branched on, and their
    # bounds as they are and completed with their open top nodes left.
    chosen = np.zeros((1, top.size), bool)
    cost, gain = np.zeros(1), np.zeros(1)
    roots_value = q_plus[0][None, :].copy()
    pending = partial = complete = None
    if best_only:
        pending = roots_value.copy()
        partial = np.array([top_bound(objective, 0.0, 0.0, roots_value[0])])
        complete = np.array([top_bound(objective, 0.0, 0.0, roots_value[0] - pending[0])])
        threshold = _raised(threshold, float(complete[0]), rate)
    branches = 1
    for index, node in enumerate(top.tolist()):
        check_deadline(objective.deadline)
        is_open = (np.ones(cost.size, bool) if index == 0
                   else chosen[:, parent_slot[index]])
        rows = np.flatnonzero(is_open)
        if rows.size == 0:
            continue
        left_value = roots_value[rows] - q_plus[node]
        # The taken branches and the left ones, bounded in one call.
        branch_bounds = top_bound(
            objective, np.concatenate((cost[rows] + tree.cost[node], cost[rows])),
            np.concatenate((gain[rows] + tree.gain[node], gain[rows])),
            np.concatenate((left_value + children[index], left_value)))
        reach = reaching(branch_bounds, threshold)
        take, leave = reach[:rows.size], reach[rows.size:]
        branches += int(take.sum() + leave.sum())
        if branches > branch_limit:
            raise OverflowError
        # Each open row becomes its taken and its left branch, in this order, if kept; the
        # others stay as they are.
        copies = (~is_open).astype(np.int64)
        copies[rows] = take.astype(np.int64) + leave
        takes = np.zeros(cost.size, bool)
        takes[rows] = take
        if (copies == 1).all():          # no row split or dropped: update in place
            source = None
            taken, branched = takes, is_open
        else:
            source = np.repeat(np.arange(cost.size), copies)
            first_copy = np.ones(source.size, bool)
            first_copy[1:] = source[1:] != source[:-1]
            taken = takes[source] & first_copy
            branched = is_open[source]
            chosen, cost, gain = chosen[source], cost[source], gain[source]
            roots_value = roots_value[source]
        chosen[taken, index] = True
        cost[taken] += tree.cost[node]
        gain[taken] += tree.gain[node]
        roots_value[branched] -= q_plus[node]
        roots_value[taken] += children[index]
        if best_only and cost.size:
            if source is not None:
                pending = pending[source]
            pending[branched] -= q_plus[node]
            pending[taken] += top_children[index]
            # The bounds of the new branches: as they are from the branching, completed with
            # their open top nodes left anew; the threshold rises to the best completed one.
            old_row = np.arange(is_open.size) if source is None else source
            rank = (np.cumsum(is_open) - 1)[old_row]
            partial = np.where(taken, branch_bounds[rank],
                               np.where(branched, branch_bounds[rows.size + rank],
                                        partial[old_row]))
            complete = complete[old_row]
            changed = np.flatnonzero(branched)
            if changed.size:
                complete[changed] = top_bound(objective, cost[changed], gain[changed],
                                              roots_value[changed] - pending[changed])
                threshold = _raised(threshold, float(complete[changed].max() if rate
                                                     else complete[changed].min()), rate)
            alive = reaching(partial, threshold)
            if not alive.all():
                chosen, cost, gain = chosen[alive], cost[alive], gain[alive]
                roots_value, pending = roots_value[alive], pending[alive]
                partial, complete = partial[alive], complete[alive]
    if cost.size > limit:
        raise OverflowError
    # Bounds as proofs: a relevance bound less the rounding it may carry.
    bounds = top_bound(objective, cost, gain, roots_value) - objective.rounding
    order = np.argsort(-bounds if rate else bounds, kind='stable')
    if best_only:
        return (float(bounds[order[0]]), chosen[order[0]]) if order.size else (None, None)
    return [RankedTop(float(bounds[row]), chosen[row]) for row in order]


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
    objective : Objective
        The objective of the runs.
    levels : list of int
        The top levels, ascending.
    pool : list of RankedTop or None
        The assignments of the shallowest level that reach the loosest threshold of the runs.
    listed_at : float
        The threshold from which on the deeper levels are not tried.
    assignment_limit, branch_limit : int
        The most assignments a deeper level may list, and the most branches it may keep.

    """

    def __init__(self, objective: Objective, levels: list[int], pool: list[RankedTop] | None,
                 listed_at: float, assignment_limit: int, branch_limit: int) -> None:
        self._objective = objective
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

    def at(self, threshold: float) -> tuple[int, list[RankedTop]]:
        """Return the top level of a run at threshold and the assignments that reach it."""
        objective = self._objective
        rate = objective.form == 'rate'
        for level in reversed(self._levels[1:]):
            overflowed = self._overflowed[level]
            if threshold <= overflowed if rate else threshold >= overflowed:
                continue
            try:
                return level, enumerate_top_assignments(objective, level, threshold,
                                                        limit=self._assignment_limit,
                                                        branch_limit=self._branch_limit)
            except OverflowError:
                self._overflowed[level] = threshold
        level = self._levels[0]
        if self._pool is not None:
            return level, self._pool
        return level, enumerate_top_assignments(objective, level, threshold)
