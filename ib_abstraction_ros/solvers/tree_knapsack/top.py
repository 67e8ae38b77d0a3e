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


"""Top assignments: the chosen nodes of the top tree, and their enumeration by DFS."""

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
    """A top assignment listed by the enumeration, with its bound and its totals."""

    bound: float
    mask: np.ndarray
    cost: float
    gain: float


def enumerate_top_assignments(objective: Objective, top_level: int, threshold: float | None,
                              limit: int = _ASSIGNMENT_LIMIT, best_only: bool = False
                              ) -> list[RankedTop] | tuple[float | None, np.ndarray | None]:
    """
    Enumerate the top assignments whose bound can reach threshold, by DFS over the top tree.

    The top assignments are the ancestor-closed subsets of {level <= top_level}. Returns the
    list of RankedTop, best first, or with best_only the pair (bound, mask) of the best one,
    (None, None) if none. Raises OverflowError if the DFS grows beyond limit.
    """
    tree = objective.tree
    top = np.flatnonzero(tree.level <= top_level)
    top_size = top.size
    index_of = {int(node): index for index, node in enumerate(top)}
    children = [[] for _ in range(top_size)]
    for depth in range(1, min(top_level + 2, tree.level_count)):
        nodes = tree.levels[depth]
        for child, parent in zip(nodes.tolist(), tree.parent[nodes].tolist()):
            children[index_of[parent]].append(child)
    parent_index = np.array([index_of[int(tree.parent[node])] if node != 0 else -1
                             for node in top])
    q_plus = objective.q_plus
    rate = objective.form == 'rate'
    tolerance = objective.tolerance
    found = []
    chosen = np.zeros(top_size, bool)
    visits = 0

    def reaches(bound: float) -> bool:
        if threshold is None:
            return bound > -math.inf if rate else bound < math.inf
        return bound >= threshold - tolerance if rate else bound <= threshold + tolerance

    def descend(index: int, cost: float, gain: float, roots_value: np.ndarray) -> None:
        nonlocal threshold, visits
        visits += 1
        if len(found) > limit or visits > 2 * limit:
            raise OverflowError
        check_deadline(objective.deadline)
        while index < top_size and not (index == 0 or chosen[parent_index[index]]):
            index += 1
        if index == top_size:
            # Bounds as proofs: a relevance bound less the rounding it may carry.
            bound = top_bound(objective, cost, gain, roots_value) - objective.rounding
            found.append(RankedTop(bound, chosen.copy(), cost, gain))
            if best_only and (threshold is None
                              or (bound > threshold if rate else bound < threshold)):
                threshold = bound
            return
        node = int(top[index])
        with_value = (roots_value - q_plus[node]
                      + sum(q_plus[child] for child in children[index])
                      if children[index] else roots_value - q_plus[node])
        with_cost, with_gain = cost + tree.cost[node], gain + tree.gain[node]
        if reaches(top_bound(objective, with_cost, with_gain, with_value)):
            chosen[index] = True
            descend(index + 1, with_cost, with_gain, with_value)
            chosen[index] = False
        without_value = roots_value - q_plus[node]
        if reaches(top_bound(objective, cost, gain, without_value)):
            descend(index + 1, cost, gain, without_value)

    descend(0, 0.0, 0.0, q_plus[0].copy())
    found.sort(key=lambda ranked: -ranked.bound if rate else ranked.bound)
    if best_only:
        return (found[0].bound, found[0].mask) if found else (None, None)
    return found
