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

"""The level structure of a preorder tree and its Lagrangian tables Q+ and Out."""

import numpy as np

from .tuning import Tuning

# The lattice's keys stay below _LATTICE_KEYS in all, so that every sum of them is a 32-bit
# integer (and an exact double). A cost more than _LATTICE_SLACK units from a multiple of the
# unit is off the lattice, by an offset it keeps as a shift: an integer number of
# 2^-_SHIFT_BITS of the total cost (above the rounding of a node's cost), so that shifts sum
# exactly. Summed over at most ``Tuning.shifted_nodes`` (at most 512) nodes off the lattice, the
# shifts' rounding stays within 512 * 2^-49 < 1e-12 of the total cost, the slack of the budget
# (bounds._SUM_SLACK); with more of them, the nodes off the lattice get no key (NaN).
_LATTICE_KEYS = 2.0 ** 31
_LATTICE_SLACK = 1e-9
_SHIFT_BITS = 48


def cost_lattice(cost: np.ndarray,
                 shifted_nodes: int) -> tuple[float | None, np.ndarray, np.ndarray]:
    """
    Return the unit of the cost lattice, the most common positive cost, and each cost's key.

    Under a uniform prior a quadtree node wholly inside the map costs a multiple of the cost of
    its smallest nodes, so sums of such costs fall on few keys. A node's key is its cost in
    units, rounded to the nearest integer, and its shift its offset from the key in
    2^-_SHIFT_BITS of the total cost: 0 on the lattice. The nodes that touch the padding are
    off it, by one of a few offsets (17 on the nav2 warehouse), so their sums fall on few
    lattices shifted by the offsets; with more than shifted_nodes nodes off it, those have no
    key (NaN). Returns unit, keys and shifts; the unit is None, and keys and shifts 0, when
    there is no positive cost or the keys would not stay 32-bit.
    """
    keys, shifts = np.zeros(cost.size), np.zeros(cost.size, np.int64)
    positive = cost[cost > 0]
    if positive.size == 0:
        return None, keys, shifts
    values, counts = np.unique(positive, return_counts=True)
    unit = float(values[np.argmax(counts)])
    scaled = cost / unit
    rounded = np.rint(scaled)
    if rounded.sum() >= _LATTICE_KEYS:
        return None, keys, shifts
    off = np.abs(scaled - rounded) > _LATTICE_SLACK
    if np.count_nonzero(off) > shifted_nodes:
        rounded[off] = np.nan
        return unit, rounded, shifts
    step = 2.0 ** -_SHIFT_BITS * float(positive.sum())
    shifts[off] = np.rint((cost[off] - rounded[off] * unit) / step)
    return unit, rounded, shifts


class Tree:
    """
    The level structure of a preorder tree.

    The nodes of one level, in index order, have non-decreasing parents, so the children of a
    node are contiguous in the next level's list.

    Attributes
    ----------
    cost, gain, parent : numpy.ndarray
        The tree, in preorder.
    n : int
        The number of nodes.
    level : numpy.ndarray
        The depth of each node, 0 at the root.
    level_count : int
        The number of levels.
    levels : list of numpy.ndarray
        The nodes of each level, in index order.
    ancestor_cost : numpy.ndarray
        The total cost of each node's proper ancestors.
    cost_unit : float or None
        The unit of the cost lattice (:func:`cost_lattice`); None if there is none.
    cost_key, cost_shift : numpy.ndarray
        Each node's cost in that unit, rounded to an integer (NaN for a node off the lattice if
        there are too many of them), and its offset from it in 2^-_SHIFT_BITS of the total
        cost (int64).
    tuning : Tuning
        The solver's tuning (:class:`.tuning.Tuning`).

    """

    def __init__(self, cost: np.ndarray, gain: np.ndarray, parent: np.ndarray,
                 tuning: Tuning = Tuning()) -> None:
        self.cost = cost
        self.gain = gain
        self.parent = parent
        n = self.n = parent.size
        level = np.zeros(n, np.int64)
        ancestor = parent.copy()
        while True:
            below_root = ancestor >= 0
            if not below_root.any():
                break
            level[below_root] += 1
            ancestor[below_root] = parent[ancestor[below_root]]
        self.level = level
        self.level_count = int(level.max()) + 1
        self.levels = [np.flatnonzero(level == depth) for depth in range(self.level_count)]
        ancestor_cost = np.zeros(n)
        for depth in range(1, self.level_count):
            nodes = self.levels[depth]
            parents = parent[nodes]
            ancestor_cost[nodes] = ancestor_cost[parents] + self.cost[parents]
        self.ancestor_cost = ancestor_cost
        self.tuning = tuning
        self.cost_unit, self.cost_key, self.cost_shift = cost_lattice(self.cost,
                                                                      tuning.shifted_nodes)
        self._cache = {}
        self._tables = {}

    def levels_up_to(self, depth: int) -> int:
        """Return the number of nodes at levels <= depth."""
        return int(sum(nodes.size for nodes in self.levels[:depth + 1]))

    def subtree_root_at(self, depth: int) -> np.ndarray:
        """Return r with r[t] the ancestor of t at level depth (level(t) >= depth), else -1."""
        key = ('r', depth)
        if key in self._cache:
            return self._cache[key]
        root = np.full(self.n, -1, np.int64)
        if depth < self.level_count:
            root[self.levels[depth]] = self.levels[depth]
            for below in range(depth + 1, self.level_count):
                nodes = self.levels[below]
                root[nodes] = root[self.parent[nodes]]
        self._cache[key] = root
        return root

    def lagrangian(self, lams: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the Q+ = max(Q, 0) and Out tables, shape (n, K), for the multipliers lams.

        The last ``tuning.tables_kept`` pairs of tables are kept: they are n x K each.
        """
        lams = np.asarray(lams, np.float64)
        key = lams.tobytes()
        if key not in self._tables:
            if len(self._tables) >= self.tuning.tables_kept:
                del self._tables[next(iter(self._tables))]
            self._tables[key] = self._lagrangian(lams)
        return self._tables[key]

    def subtree_values(self, lams: np.ndarray) -> np.ndarray:
        """Return Q, shape (n, K): the best gain - lam cost of a rooted part of each subtree."""
        lams = np.asarray(lams, np.float64)
        Q = np.multiply(self.cost[:, None], -lams[None, :])
        Q += self.gain[:, None]
        # A level is done in chunks of whole sibling groups, so temporaries stay small.
        for depth in range(self.level_count - 1, 0, -1):
            for nodes, starts in self._level_chunks(depth):
                parents = self.parent[nodes]
                Q[parents[starts]] += np.add.reduceat(np.maximum(Q[nodes], 0.0), starts, axis=0)
        return Q

    def q_plus(self, lams: np.ndarray) -> np.ndarray:
        """Return Q+ = max(Q, 0), shape (n, K), for the multipliers lams, not kept."""
        Q = self.subtree_values(lams)
        return np.maximum(Q, 0.0, out=Q)

    def _lagrangian(self, lams: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the Q+ and Out tables: Out_t = Out_p + Q_p - Q+_t, top-down."""
        n, count = self.n, lams.size
        Q = self.subtree_values(lams)
        outside = np.zeros((n, count))
        for depth in range(1, self.level_count):
            for nodes, _ in self._level_chunks(depth):
                parents = self.parent[nodes]
                part = outside[parents]
                part += Q[parents]
                part -= np.maximum(Q[nodes], 0.0)
                outside[nodes] = part
        return np.maximum(Q, 0.0, out=Q), outside

    def _level_chunks(self, depth: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """
        Return the nodes of a level in chunks of whole sibling groups.

        A chunk holds about ``tuning.table_rows`` nodes.

        Each chunk comes with where its sibling groups start.
        """
        key = ('chunks', depth)
        rows = self.tuning.table_rows
        if key not in self._cache:
            nodes = self.levels[depth]
            parents = self.parent[nodes]
            starts = np.flatnonzero(np.r_[True, parents[1:] != parents[:-1]])
            cuts = starts[np.minimum(np.searchsorted(starts, np.arange(rows, nodes.size, rows)),
                                     starts.size - 1)]
            bounds = np.unique(np.r_[0, cuts, nodes.size])
            self._cache[key] = [
                (nodes[lo:hi],
                 np.flatnonzero(np.r_[True, parents[lo + 1:hi] != parents[lo:hi - 1]]))
                for lo, hi in zip(bounds[:-1], bounds[1:])]
        return self._cache[key]


def ancestor_closed(tree: Tree, chosen: np.ndarray) -> np.ndarray:
    """Return the nodes of chosen (rows: one column per set) whose ancestors are all chosen."""
    chosen = chosen.copy()
    for depth in range(1, tree.level_count):
        nodes = tree.levels[depth]
        chosen[nodes] &= chosen[tree.parent[nodes]]
    return chosen


def lagrangian_sets(tree: Tree, q_plus: np.ndarray) -> np.ndarray:
    """Return take[t, k], the Lagrangian optimum of each multiplier (top-down, Q > 0)."""
    return ancestor_closed(tree, q_plus > 0)
