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

"""The level structure of a preorder tree and its Lagrangian tables."""

import numpy as np

# Rows of a bound or a Lagrangian table computed at once.
_CHUNK = 1 << 16


# Pairs of Lagrangian tables a tree keeps: they are n x K each.
_TABLES_KEPT = 1


class _Tree:
    """
    The level structure of a preorder tree.

    The nodes of one level, in index order, have non-decreasing parents, so the children of a
    node are contiguous in the next level's list.
    """

    def __init__(self, cost, gain, parent):
        self.cost = cost
        self.gain = gain
        self.parent = parent
        n = self.n = parent.size
        lev = np.zeros(n, np.int64)
        a = parent.copy()
        while True:
            m = a >= 0
            if not m.any():
                break
            lev[m] += 1
            a[m] = parent[a[m]]
        self.level = lev
        self.nlev = int(lev.max()) + 1
        self.levels = [np.flatnonzero(lev == L) for L in range(self.nlev)]
        pos = np.empty(n, np.int64)
        for nodes in self.levels:
            pos[nodes] = np.arange(nodes.size)
        self.pos = pos
        anc = np.zeros(n)
        for L in range(1, self.nlev):
            nd = self.levels[L]
            p = parent[nd]
            anc[nd] = anc[p] + self.cost[p]
        self.anccost = anc
        self._cache = {}
        self._tables = {}

    def levels_up_to(self, k):
        """Return the number of nodes at levels <= k."""
        return int(sum(nodes.size for nodes in self.levels[:k + 1]))

    def subtree_root_at(self, k):
        """Return r with r[t] the ancestor of t at level k (level(t) >= k), else -1."""
        key = ('r', k)
        if key in self._cache:
            return self._cache[key]
        r = np.full(self.n, -1, np.int64)
        if k < self.nlev:
            r[self.levels[k]] = self.levels[k]
            for L in range(k + 1, self.nlev):
                nd = self.levels[L]
                r[nd] = r[self.parent[nd]]
        self._cache[key] = r
        return r

    def lagrangian(self, lams):
        """
        Return the max(Q, 0) and Out tables, shape (n, K), for the multipliers lams.

        The last :data:`_TABLES_KEPT` pairs of tables are kept: they are n x K each.
        """
        lams = np.asarray(lams, np.float64)
        key = lams.tobytes()
        if key not in self._tables:
            if len(self._tables) >= _TABLES_KEPT:
                del self._tables[next(iter(self._tables))]
            self._tables[key] = self._lagrangian(lams)
        return self._tables[key]

    def subtree_values(self, lams):
        """Return Q, shape (n, K): the best gain - lam cost of a rooted part of each subtree."""
        lams = np.asarray(lams, np.float64)
        Q = np.multiply(self.cost[:, None], -lams[None, :])
        Q += self.gain[:, None]
        # A level is done in chunks of whole sibling groups, so temporaries stay small.
        for L in range(self.nlev - 1, 0, -1):
            for nd, starts in self._level_chunks(L):
                p = self.parent[nd]
                Q[p[starts]] += np.add.reduceat(np.maximum(Q[nd], 0.0), starts, axis=0)
        return Q

    def q_plus(self, lams):
        """Return max(Q, 0), shape (n, K), for the multipliers lams, not kept."""
        Q = self.subtree_values(lams)
        return np.maximum(Q, 0.0, out=Q)

    def _lagrangian(self, lams):
        n, K = self.n, lams.size
        Q = self.subtree_values(lams)
        Out = np.zeros((n, K))
        for L in range(1, self.nlev):
            for nd, _ in self._level_chunks(L):
                p = self.parent[nd]
                part = Out[p]
                part += Q[p]
                part -= np.maximum(Q[nd], 0.0)
                Out[nd] = part
        return np.maximum(Q, 0.0, out=Q), Out

    def _level_chunks(self, L):
        """
        Return the nodes of level L in chunks of about _CHUNK that split no sibling group.

        Each chunk comes with where its sibling groups start.
        """
        key = ('chunks', L, _CHUNK)
        if key not in self._cache:
            nd = self.levels[L]
            p = self.parent[nd]
            starts = np.flatnonzero(np.r_[True, p[1:] != p[:-1]])
            cuts = starts[np.minimum(np.searchsorted(starts, np.arange(_CHUNK, nd.size, _CHUNK)),
                                     starts.size - 1)]
            bounds = np.unique(np.r_[0, cuts, nd.size])
            self._cache[key] = [
                (nd[lo:hi], np.flatnonzero(np.r_[True, p[lo + 1:hi] != p[lo:hi - 1]]))
                for lo, hi in zip(bounds[:-1], bounds[1:])]
        return self._cache[key]


def _closed(T, chosen):
    """Return the nodes of chosen (rows: one column per set) whose ancestors are all chosen."""
    chosen = chosen.copy()
    for L in range(1, T.nlev):
        nodes = T.levels[L]
        chosen[nodes] &= chosen[T.parent[nodes]]
    return chosen


def _lagrangian_sets(T, Qp):
    """Return take[t, k], the Lagrangian optimum of each multiplier (top-down, Q > 0)."""
    return _closed(T, Qp > 0)
