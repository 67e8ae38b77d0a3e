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
                              limit: int = _ASSIGNMENT_LIMIT, best_only: bool = False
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
    threshold, or more than twice limit branches are kept.
    """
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
    # and, of those, the Q+ of the open top nodes not yet branched on.
    chosen = np.zeros((1, top.size), bool)
    cost, gain = np.zeros(1), np.zeros(1)
    roots_value = q_plus[0][None, :].copy()
    pending = roots_value.copy()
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
        reach = reaching(top_bound(
            objective, np.concatenate((cost[rows] + tree.cost[node], cost[rows])),
            np.concatenate((gain[rows] + tree.gain[node], gain[rows])),
            np.concatenate((left_value + children[index], left_value))), threshold)
        take, leave = reach[:rows.size], reach[rows.size:]
        branches += int(take.sum() + leave.sum())
        if branches > 2 * limit:
            raise OverflowError
        # Each open row becomes its taken and its left branch, in this order, if kept; the
        # others stay as they are.
        copies = (~is_open).astype(np.int64)
        copies[rows] = take.astype(np.int64) + leave
        source = np.repeat(np.arange(cost.size), copies)
        takes = np.zeros(cost.size, bool)
        takes[rows] = take
        first_copy = np.ones(source.size, bool)
        first_copy[1:] = source[1:] != source[:-1]
        taken = takes[source] & first_copy
        branched = is_open[source]
        chosen, cost, gain = chosen[source], cost[source], gain[source]
        roots_value, pending = roots_value[source], pending[source]
        chosen[taken, index] = True
        cost[taken] += tree.cost[node]
        gain[taken] += tree.gain[node]
        roots_value[branched] -= q_plus[node]
        roots_value[taken] += children[index]
        pending[branched] -= q_plus[node]
        pending[taken] += top_children[index]
        if best_only and cost.size:
            # Each partial assignment's bound, completed with its open top nodes left, and
            # as it is.
            bounds = top_bound(objective, np.concatenate((cost, cost)),
                               np.concatenate((gain, gain)),
                               np.concatenate((roots_value - pending, roots_value)))
            complete = bounds[:cost.size]
            best = float(complete.max() if rate else complete.min())
            if threshold is None or (best > threshold if rate else best < threshold):
                threshold = best
            alive = reaching(bounds[cost.size:], threshold)
            chosen, cost, gain = chosen[alive], cost[alive], gain[alive]
            roots_value, pending = roots_value[alive], pending[alive]
    if cost.size > limit:
        raise OverflowError
    # Bounds as proofs: a relevance bound less the rounding it may carry.
    bounds = top_bound(objective, cost, gain, roots_value) - objective.rounding
    order = np.argsort(-bounds if rate else bounds, kind='stable')
    if best_only:
        return (float(bounds[order[0]]), chosen[order[0]]) if order.size else (None, None)
    return [RankedTop(float(bounds[row]), chosen[row]) for row in order]
