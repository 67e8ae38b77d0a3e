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
An exact solver for the tree knapsack of the informative core.

The tree is given in preorder (``parent[i] < i``, ``parent[0] = -1``) with a cost c >= 0 and
a gain g >= 0 per node. A solution is an ancestor-closed set z of nodes:

- rate form: maximise g.z subject to c.z <= D, ties broken by the lower cost;
- relevance form: minimise c.z subject to g.z >= D_hat, ties broken by the higher gain;

and no chosen node has a chosen subtree of total gain exactly 0.

The algorithm:

1. Lagrangian tables. For a grid of multipliers lam_k, bottom-up
   ``Q_t = g_t - lam c_t + sum_ch max(0, Q_ch)`` and top-down
   ``Out_t = Out_p + Q_p - max(0, Q_t)``. For any set containing t, the (gain - lam cost) of
   its part outside subtree(t) is at most ``Out_t``.
2. Top scenarios. Much of the Lagrangian gap comes from a few big, low-ratio nodes at the
   top of the quadtree. A DFS with bound pruning enumerates the ancestor-closed subsets sigma
   of the top tree ``T0 = {level <= k0}``; each sigma fixes those nodes, and the forest below
   has a tighter Lagrangian bound. Once an incumbent is known, the top tree grows a level at a
   time while the enumeration against the incumbent stays small and tightens the bound.
3. Per scenario, an exact bottom-up Pareto DP over subtree frontiers, level by level and
   vectorised over all nodes of a level (ragged numpy arrays). Every frontier point, partial
   sums included, is pruned with ``g + min_k [lam_k (D - c) + Out_k] < LB`` (rate) or the
   analogous cost bound (relevance), plus the cost cap from forced ancestors. Two frontiers
   are merged by refining their grid of pairs in blocks: a block goes whole when a pair
   already made dominates its cheapest corner or its best corner misses the bound of one
   multiplier, linear in the pair; pairs are made only in the small blocks left.
4. Incumbent and verification. The best feasible Lagrangian set, greedily filled (rate) or
   trimmed (relevance), a given start, and a beam run on the best scenarios give a feasible
   incumbent. An exact run at a threshold t prunes every point whose bound misses t, so it
   finds the optimum if the optimum reaches t and proves that it does not otherwise. Runs at
   thresholds from just inside the bound out towards the incumbent (a threshold near the bound
   prunes far more) end with the first that finds a set; runs at the incumbent itself, less
   the relative gap allowed, are tried between them where the runs cost alike.

Back-pointers are kept per level and round, so the chosen set is rebuilt top-down, vectorised.
"""

from dataclasses import dataclass
import math
import time

import numpy as np

from .errors import InputError
from .tree_knapsack.greedy import ratio_greedy

__all__ = ['KnapsackResult', 'TreeKnapsack']

# Rows of a bound or a Lagrangian table computed at once.
_CHUNK = 1 << 16
# Pairs of a merge's grid taken at once, and the most pairs a block has when they are made.
_PAIR_CHUNK = 1 << 20
_LEAF_PAIRS = 16
# Grids of at most this many pairs are made whole: refining them costs more than it saves.
_DIRECT_PAIRS = 1 << 16
# The staircase keys: bits of a double dropped, and where the segment starts (a group of
# rows spans fewer than 2^(63 - _SEG_SHIFT) segments).
_KEY_BITS = 23
_KEY_ROUND = (1 << _KEY_BITS) - 1
_SEG_SHIFT = 64 - 1 - _KEY_BITS
_LOW_MASK = (1 << _SEG_SHIFT) - 1
# Pairs of Lagrangian tables a tree keeps: they are n x K each.
_TABLES_KEPT = 1
# Trees larger than this get fewer far multipliers.
_WIDE_NODES = 250_000
_SUM_SLACK = 1e-12
# Negative costs or gains of at most this relative size are rounding noise, read as 0.
_NOISE = 1e-9
# The least and most nodes of the enumerated top tree, and the tree nodes per top node.
_TOP_NODES = (40, 100)
_CORE_PER_TOP = 100
_SCENARIO_LIMIT = 3000
# The scenario limit of the enumerations that try one more level of the top tree (one per so
# many nodes of the tree, as the DFS can cost more than a small tree's DP, but at least the
# least), and the most nodes the top tree may then have (the DFS recurses once per node).
_DEEPEN_LIMIT = 1000
_NODES_PER_SCENARIO = 8
_DEEPEN_LEAST = 500
_TOP_NODES_DEEPEST = 400
# Relevance bounds divide by the multipliers: rounding of about this relative size in the
# Lagrangian values is magnified by 1 / lam.
_ROUNDING = 1e-14
_BEAM = 4
_BEAM_SCENARIOS = 2
# Where, as shares of the gap from the bound to the incumbent, the first verification
# thresholds lie.
_THRESHOLD_SHARES = tuple(2.0 ** (-k / 2) for k in range(12, 0, -1))
# A run inside the bound that takes at most this multiple of the one before costs about the
# same.
_FLAT_RUNS = 1.3
# Runs at the incumbent may take at most this share of the time of the runs inside.
_INCUMBENT_SHARE = 0.5


class _Timeout(Exception):
    """The deadline of a solve has passed."""


def _check_deadline(deadline):
    """Raise _Timeout if the monotonic clock is past the deadline."""
    if deadline is not None and time.monotonic() > deadline:
        raise _Timeout


@dataclass(frozen=True)
class KnapsackResult:
    """
    The result of a tree-knapsack solve.

    Attributes
    ----------
    chosen : numpy.ndarray
        Boolean mask over the nodes: the chosen ancestor-closed set.
    value : float
        The objective of ``chosen``: its gain (rate form) or its cost (relevance form),
        exactly rounded with ``math.fsum``.
    bound : float
        A proven bound on the optimum: an upper bound on the gain (rate form) or a lower
        bound on the cost (relevance form), up to a rounding tolerance of about 1e-11 of the
        total gain or cost, never on the wrong side of ``value``. When ``optimal``, within
        ``rel_gap * |value|`` of ``value`` (equal to it at ``rel_gap = 0``); otherwise the
        best scenario (Lagrangian) bound found before the deadline.
    optimal : bool
        Whether ``chosen`` is proven optimal within the solve's ``rel_gap``; False when the
        deadline stopped the solve.

    """

    chosen: np.ndarray
    value: float
    bound: float
    optimal: bool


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


def _ragged_range(starts, lens):
    """Return the concatenation of arange(s, s + n) over the pairs (s, n)."""
    lens = np.asarray(lens, np.int64)
    tot = int(lens.sum())
    if tot == 0:
        return np.zeros(0, np.int64)
    cl = np.cumsum(lens)
    seg = np.repeat(np.arange(lens.size), lens)
    return np.arange(tot, dtype=np.int64) - (cl - lens)[seg] + np.asarray(starts, np.int64)[seg]


def _dense_ranks(values):
    """Return the dense ranks of values (equal values share a rank) and how many there are."""
    order = np.argsort(values)
    ordered = values[order]
    step = np.empty(values.size, bool)
    step[0] = True
    step[1:] = ordered[1:] != ordered[:-1]
    ranks = np.empty(values.size, np.int64)
    ranks[order] = np.cumsum(step) - 1
    return ranks, int(ranks[order[-1]]) + 1


def _seg_pareto(seg, c, g):
    """
    Return the indices of the strict Pareto staircase of each segment.

    The indices are sorted by (segment, cost); cost and gain strictly increase within a
    segment, and among equal (c, g) the first in input order wins. Costs and gains are
    replaced by their dense ranks, so one integer sort orders the points exactly.
    """
    if seg.size == 0:
        return np.zeros(0, np.int64)
    c_rank, nc = _dense_ranks(c)
    g_rank, ng = _dense_ranks(g)
    nseg = int(seg.max()) + 1
    if nseg * nc * ng < 2 ** 62:
        o = np.argsort((seg * nc + c_rank) * ng + (ng - 1 - g_rank), kind='stable')
    else:
        o = np.lexsort((-g_rank, c_rank, seg))
    # A point is on the staircase if its gain beats every earlier point of its segment.
    key = seg[o] * ng + g_rank[o]
    best = np.maximum.accumulate(key)
    keep = np.empty(o.size, bool)
    keep[0] = True
    keep[1:] = key[1:] > best[:-1]
    return o[keep]


class _Ctx:
    """The objective, its Lagrangian tables and the bound tests."""

    def __init__(self, tree, form, budget, lams, Qp, Out, deadline):
        self.t = tree
        self.form = form
        self.B = float(budget)
        self.lams = lams
        self.Qp, self.Out = Qp, Out
        self.deadline = deadline
        self.thr = None           # lower bound on gain (rate) / upper bound on cost (rel)
        self.beam = 0             # > 0: heuristic mode, also keep the best `beam` points per node
        self.gscale = max(float(tree.gain.sum()), 1e-300)
        self.cscale = max(float(tree.cost.sum()), 1e-300)
        # Screens on plainly summed points allow for rounding; the chosen set is then checked
        # with exactly rounded sums.
        self.cap = self.B + _SUM_SLACK * self.cscale
        self.floor = self.B - _SUM_SLACK * self.gscale
        pos = lams > 1.0 / np.finfo(np.float64).max     # 1 / lam is finite
        self.ipos = np.flatnonzero(pos)
        self.invl = 1.0 / lams[pos]
        self.izero = np.flatnonzero(~pos)
        self.kscreen = int(np.argmax(lams)) if pos.any() else 0
        # The rounding a bound may carry, and the slack of the pruning tests.
        rate = form == 'rate'
        self.rounding = 0.0 if rate or not pos.any() else \
            _ROUNDING * self.gscale * float(self.invl.max())
        self.tol = 1e-11 * (self.gscale if rate else self.cscale) + self.rounding

    def score(self, c, g, On, fcn, seg):
        """
        Bound the objective of any completion of the points.

        Rate: an upper bound on the total gain, -inf if the cost is infeasible. Relevance: a
        lower bound on the total cost, inf if the gain is infeasible. On and fcn are the
        per-node outside Lagrangian values and forced outside cost; seg is the node row of
        each point.
        """
        B = self.B
        out = np.empty(c.size)
        for s in range(0, c.size, _CHUNK):
            _check_deadline(self.deadline)
            e = min(s + _CHUNK, c.size)
            cs, gs, Os, fs = c[s:e], g[s:e], On[seg[s:e]], fcn[seg[s:e]]
            if self.form == 'rate':
                v = gs + (self.lams[None, :] * (B - cs[:, None]) + Os).min(1)
                v[cs + fs > self.cap] = -np.inf
            else:
                need = ((B - gs[:, None] - Os[:, self.ipos]) * self.invl[None, :]).max(1)
                v = cs + np.maximum(need, fs)
                if self.izero.size:
                    v[gs + Os[:, self.izero[0]] < B - 1e-11 * self.gscale] = np.inf
            out[s:e] = v
        return out

    def keep(self, c, g, On, fcn, seg):
        """
        Return the mask of the candidate points to keep.

        c and g are the subtree-part totals of the points; On is the (m, K) outside Lagrangian
        value per node, not-yet-merged children included; fcn is the forced outside cost per
        node; seg is the node row of each point.
        """
        if self.form == 'rate' and self.thr is None:
            return c + fcn[seg] <= self.cap
        sc = self.score(c, g, On, fcn, seg)
        rate = self.form == 'rate'
        if self.thr is None:
            k = sc < np.inf
        elif rate:
            k = sc >= self.thr - self.tol
        else:
            k = sc <= self.thr + self.tol
        if self.beam and c.size:
            el = np.flatnonzero(np.isfinite(sc) & ~k)
            if el.size:
                o = el[np.lexsort((-sc[el] if rate else sc[el], seg[el]))]
                so = seg[o]
                st = np.r_[0, np.flatnonzero(so[1:] != so[:-1]) + 1]
                ln = np.diff(np.r_[st, so.size])
                rank = np.arange(so.size) - np.repeat(st, ln)
                k[o[rank < self.beam]] = True
            if not rate:
                # Relevance: also keep each node's max-gain point so a feasible root point
                # survives.
                el = np.flatnonzero(np.isfinite(sc))
                if el.size:
                    o = el[np.lexsort((-g[el], seg[el]))]
                    so = seg[o]
                    first = np.r_[True, so[1:] != so[:-1]]
                    k[o[first]] = True
        return k


class _Staircase:
    """
    The best gain found so far at each cost, per segment, over pairs already made.

    Non-negative doubles order as their bit patterns, so a pair is keyed by an int64: the
    segment in the high bits and the cost's bits less the _KEY_BITS lowest. Costs are rounded
    up and gains down where they are stored, and queried costs rounded down, so every answer is
    an existing pair's (within about 2e-9 of its cost), never a better one. The keys are kept
    sorted with the running maximum of the gain in each segment; dominated pairs are dropped
    as they come.
    """

    def __init__(self):
        self.key = np.zeros(0, np.int64)
        self.best = np.zeros(0, np.int64)
        self.base = 0

    def rebase(self, base):
        """Forget the segments below base and key the others from it, so keys stay small."""
        shift = base - self.base
        keep = self.key >= shift << _SEG_SHIFT
        self.key = self.key[keep] - (shift << _SEG_SHIFT)
        self.best = self.best[keep] - (shift << _SEG_SHIFT)
        self.base = base

    def _bits(self, seg, x, up):
        bits = (x + 0.0).view(np.int64)          # + 0.0 turns -0.0 into 0.0
        bits = (bits + _KEY_ROUND) >> _KEY_BITS if up else bits >> _KEY_BITS
        return ((seg - self.base).astype(np.int64) << _SEG_SHIFT) | bits

    def add(self, seg, c, g):
        """Add the pairs (seg, c, g)."""
        key = np.concatenate([self.key, self._bits(seg, c, True)])
        best = np.concatenate([self.best, self._bits(seg, g, False)])
        o = np.argsort(key)
        key, best = key[o], np.maximum.accumulate(best[o])
        new = np.empty(key.size, bool)
        new[:1] = True
        new[1:] = best[1:] != best[:-1]
        self.key, self.best = key[new], best[new]

    def beats(self, seg, c, g):
        """Return where a pair already made has cost <= c and gain > g in the same segment."""
        if self.key.size == 0:
            return np.zeros(np.shape(seg), bool)
        pos = np.searchsorted(self.key, self._bits(seg, c, False), side='right') - 1
        best = self.best[np.maximum(pos, 0)]
        gain = ((best & _LOW_MASK) << _KEY_BITS).view(np.float64)
        return (pos >= 0) & ((best >> _SEG_SHIFT) == seg - self.base) & (gain > g)


def _merge(ctx, P, a_off, a_len, accC, accG, b_off, b_len, Cc, Gc, ct, gt, On, fc):
    """
    Merge one child into the accumulated frontiers of the nodes P: the kept pairs.

    Returns seg, ia, ib, c, g: the segment (index into P), the acc point and the child point of
    every kept pair, and its cost and gain without the node itself, sorted by (segment, cost).
    A pair is kept if it is on its segment's Pareto staircase and passes the bounds.

    Both frontiers of a segment are sorted by cost, with gains non-decreasing, so a block of
    rows i0:i1 by columns j0:j1 of the pair grid costs at least ``c_a[i0] + c_b[j0]`` and gains
    at most ``g_a[i1 - 1] + g_b[j1 - 1]``. Blocks are split in four, and a block is dropped when
    a pair already made beats that corner (its corners are the pairs made), or when, with a
    threshold, the corner misses the bound of one multiplier, linear in the pair. Pairs are
    made only in the blocks of at most _LEAF_PAIRS that remain, so the work follows the
    staircase rather than the grid. Rows are taken in groups of at most about _PAIR_CHUNK
    pairs, so memory stays bounded and the deadline is checked between them.
    """
    made = _Staircase()
    screen = ctx.thr is not None and not ctx.beam
    if screen:
        k = ctx.kscreen
        lam = ctx.lams[k]
        own = gt[P] - lam * ct[P] + On[P, k]
        slack = 1e-10 * (ctx.gscale + lam * ctx.cscale)
        if ctx.form == 'rate':
            floor = ctx.thr - lam * ctx.B - own - slack
        else:
            floor = ctx.B - lam * ctx.thr - own - slack

    def passes(seg, c, g):
        return ~made.beats(seg, c, g) & ((g - lam * c >= floor[seg]) if screen else True)

    rows = np.cumsum(a_len) - a_len
    a_seg = np.repeat(np.arange(P.size), a_len)
    ends = np.cumsum(b_len[a_seg])
    cuts = np.searchsorted(ends, np.arange(_PAIR_CHUNK, int(ends[-1]) if ends.size else 0,
                                           _PAIR_CHUNK), side='right')
    parts = []
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, a_seg.size]):
        _check_deadline(ctx.deadline)
        if hi <= lo:
            continue
        seg = np.unique(a_seg[lo:hi])
        seg = seg[b_len[seg] > 0]
        made.rebase(int(a_seg[lo]))
        blocks = (seg, np.maximum(lo - rows[seg], 0), np.minimum(hi - rows[seg], a_len[seg]),
                  np.zeros(seg.size, np.int64), b_len[seg].astype(np.int64))
        leaves = []
        if int(np.sum((blocks[2] - blocks[1]) * blocks[4])) <= _DIRECT_PAIRS:
            leaves, blocks = [blocks], ()
        while blocks and blocks[0].size:
            _check_deadline(ctx.deadline)
            s, i0, i1, j0, j1 = blocks
            leaf = (i1 - i0) * (j1 - j0) <= _LEAF_PAIRS
            leaves.append(tuple(x[leaf] for x in blocks))
            s, i0, i1, j0, j1 = (x[~leaf] for x in blocks)
            blocks = _split(s, i0, i1, j0, j1)
            s, i0, i1, j0, j1 = blocks
            ia0, ia1 = a_off[s] + i0, a_off[s] + i1 - 1
            ib0, ib1 = b_off[s] + j0, b_off[s] + j1 - 1
            made.add(np.r_[s, s], np.r_[accC[ia0] + Cc[ib1], accC[ia1] + Cc[ib0]],
                     np.r_[accG[ia0] + Gc[ib1], accG[ia1] + Gc[ib0]])
            alive = passes(s, accC[ia0] + Cc[ib0], accG[ia1] + Gc[ib1])
            blocks = tuple(x[alive] for x in blocks)
        if not leaves:
            continue
        s, i0, i1, j0, j1 = (np.concatenate(x) for x in zip(*leaves))
        width = j1 - j0
        size = (i1 - i0) * width
        blk = np.repeat(np.arange(s.size), size)
        at = np.arange(blk.size) - np.repeat(np.cumsum(size) - size, size)
        seg = s[blk]
        ia = a_off[seg] + i0[blk] + at // width[blk]
        jb = j0[blk] + at % width[blk]
        ib = b_off[seg] + jb
        c = accC[ia] + Cc[ib]
        g = accG[ia] + Gc[ib]
        # Row-major order, as if every pair were made: equal pairs resolve the same way.
        sel = np.flatnonzero(passes(seg, c, g))
        sel = sel[np.argsort(ia[sel] * (int(b_len.max()) + 1) + jb[sel], kind='stable')]
        sel = sel[_seg_pareto(seg[sel], c[sel], g[sel])]
        par = P[seg[sel]]
        sel = sel[ctx.keep(c[sel] + ct[par], g[sel] + gt[par], On, fc, par)]
        parts.append((seg[sel], ia[sel], ib[sel], c[sel], g[sel]))
    if not parts:
        empty = np.zeros(0, np.int64)
        return empty, empty, empty, np.zeros(0), np.zeros(0)
    seg, ia, ib, c, g = (np.concatenate(column) for column in zip(*parts))
    if len(parts) > 1:
        sel = _seg_pareto(seg, c, g)
        seg, ia, ib, c, g = seg[sel], ia[sel], ib[sel], c[sel], g[sel]
    return seg, ia, ib, c, g


def _split(s, i0, i1, j0, j1):
    """Split each block of the pair grid in two along each side longer than 1."""
    im, jm = (i0 + i1) // 2, (j0 + j1) // 2
    cut_i, cut_j = i1 - i0 > 1, j1 - j0 > 1
    lower = (s, i0, np.where(cut_i, im, i1), j0, np.where(cut_j, jm, j1))
    right = tuple(x[cut_j] for x in (s, i0, np.where(cut_i, im, i1), jm, j1))
    upper = tuple(x[cut_i] for x in (s, im, i1, j0, np.where(cut_j, jm, j1)))
    corner = cut_i & cut_j
    far = tuple(x[corner] for x in (s, im, i1, jm, j1))
    return tuple(np.concatenate(x) for x in zip(lower, right, upper, far))


def _seg_sum(vals, seg, m):
    """Return the sums of the rows of vals per sorted segment id, shape (m, ...)."""
    out = np.zeros((m,) + vals.shape[1:])
    if seg.size:
        st = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
        out[seg[st]] = np.add.reduceat(vals, st, axis=0)
    return out


class _Scenario:
    """The decisions a scenario fixes: which nodes of the top tree {level <= k0} are chosen."""

    def __init__(self, ctx, k0, chosen_top):
        T = ctx.t
        self.k0 = k0
        n = T.n
        top = np.flatnonzero(T.level <= k0)
        ch = np.zeros(n, bool)
        ch[top[chosen_top]] = True
        self.forced = ch
        CS = float(T.cost[ch].sum())
        r = T.subtree_root_at(k0 + 1)
        act = ch.copy()
        if k0 + 1 < T.nlev:
            deep = T.level > k0
            act[deep] = ch[T.parent[r[deep]]]
        self.active = act
        K = ctx.lams.size
        lam = ctx.lams
        # Q^sigma and the subtree cost on the chosen top nodes, bottom-up.
        Qsig = {}
        Csub = {}
        for t in top[::-1]:
            if ch[t]:
                Qsig[t] = T.gain[t] - lam * T.cost[t]
                Csub[t] = T.cost[t]
        roots = T.levels[k0 + 1] if k0 + 1 < T.nlev else np.zeros(0, np.int64)
        froots = roots[ch[T.parent[roots]]] if roots.size else roots
        for a in froots:
            p = T.parent[a]
            Qsig[p] = Qsig[p] + ctx.Qp[a]
        for t in top[::-1]:      # reverse preorder: children complete before their parent
            if ch[t] and t != 0:
                p = T.parent[t]
                Qsig[p] = Qsig[p] + Qsig[t]
                Csub[p] += Csub[t]
        Osig = {0: np.zeros(K)} if ch[0] else {}
        for t in top:
            if ch[t] and t != 0:
                p = T.parent[t]
                Osig[t] = Osig[p] + Qsig[p] - Qsig[t]
        self.topout = Osig
        self.topval = Qsig
        self.topfc = {t: CS - Csub[t] for t in Csub}
        # The outside correction of each forest root, a row per root.
        slot = np.full(n, -1, np.int64)
        slot[froots] = np.arange(froots.size)
        delta = np.zeros((froots.size, K))
        eps = np.zeros(n)
        for i, a in enumerate(froots):
            p = T.parent[a]
            delta[i] = Osig[p] + Qsig[p] - ctx.Qp[a] - ctx.Out[a]
            eps[a] = CS - T.anccost[a]
        self._r = r
        self._slot = slot
        self._delta = delta
        self._eps = eps
        self._ctx = ctx

    def outside(self, nodes):
        """Return the outside Lagrangian values of nodes of one level."""
        ctx = self._ctx
        if ctx.t.level[nodes[0]] <= self.k0:
            return np.array([self.topout[t] for t in nodes])
        return ctx.Out[nodes] + self._delta[self._slot[self._r[nodes]]]

    def val(self, nodes):
        """Return the Lagrangian subtree values of nodes of one level."""
        ctx = self._ctx
        if ctx.t.level[nodes[0]] <= self.k0:
            return np.array([self.topval[t] for t in nodes])
        return ctx.Qp[nodes]

    def fc(self, nodes):
        """Return the forced outside cost of nodes of one level."""
        ctx = self._ctx
        if ctx.t.level[nodes[0]] <= self.k0:
            return np.array([self.topfc[t] for t in nodes])
        return ctx.t.anccost[nodes] + self._eps[self._r[nodes]]


def _dp(ctx, sc):
    """
    Run the exact pruned Pareto DP of a scenario.

    Returns (C, G, store), the root frontier and the back-pointers, or None if nothing
    survives.
    """
    T = ctx.t
    cost, gain = T.cost, T.gain
    active, forced = sc.active, sc.forced
    store = [None] * T.nlev
    below = None
    for L in range(T.nlev - 1, -1, -1):
        _check_deadline(ctx.deadline)
        nodes = T.levels[L]
        nodes = nodes[active[nodes]]
        m = nodes.size
        if m == 0:
            if L == 0:
                return None
            below = None
            store[L] = None
            continue
        ct, gt = cost[nodes], gain[nodes]
        out_n = sc.outside(nodes)
        fc = sc.fc(nodes)
        fr = forced[nodes]
        if below is not None:
            cn = below['nodes']
            amap = np.full(T.levels[L].size, -1, np.int64)
            amap[T.pos[nodes]] = np.arange(m)
            cpar = amap[T.pos[T.parent[cn]]]
            nch = np.bincount(cpar, minlength=m)
            cstart = np.cumsum(nch) - nch
            cval = sc.val(cn)
            Cc, Gc, coff, clen = below['C'], below['G'], below['off'], below['len']
        else:
            nch = np.zeros(m, np.int64)
            cstart = np.zeros(m, np.int64)
        maxr = int(nch.max())
        rounds = []
        acc_off = np.arange(m, dtype=np.int64)
        acc_len = np.ones(m, np.int64)
        accC = np.zeros(m)
        accG = np.zeros(m)
        if maxr:
            # The outside of a partial point: the node's outside and its unmerged children.
            outside = _seg_sum(cval, cpar, m)
            outside += out_n
            for r in range(maxr):
                _check_deadline(ctx.deadline)
                P = np.flatnonzero(nch > r)
                cidx = cstart[P] + r
                outside[P] -= cval[cidx]
                seg, ia, ib, c, g = _merge(ctx, P, acc_off[P], acc_len[P], accC, accG,
                                           coff[cidx], clen[cidx], Cc, Gc, ct, gt,
                                           outside, fc)
                newlen = np.bincount(seg, minlength=P.size)
                acc_off = np.zeros(m, np.int64)
                acc_off[P] = np.cumsum(newlen) - newlen
                acc_len = np.zeros(m, np.int64)
                acc_len[P] = newlen
                accC, accG = c, g
                rounds.append({'prev': ia, 'chi': ib, 'off': acc_off,
                               'len': acc_len, 'C': accC, 'G': accG})
        # Candidate points: a node with j children uses round j - 1, a leaf (0, 0); the empty
        # points of the free nodes come first.
        pn = [np.flatnonzero(~fr)]
        pc = [np.zeros(pn[0].size)]
        pg = [np.zeros(pn[0].size)]
        ps = [np.full(pn[0].size, -1, np.int64)]
        ne = pn[0].size
        leaf = np.flatnonzero(nch == 0)
        pn.append(leaf)
        pc.append(np.zeros(leaf.size))
        pg.append(np.zeros(leaf.size))
        ps.append(np.full(leaf.size, -1, np.int64))
        for j in range(1, maxr + 1):
            tj = np.flatnonzero(nch == j)
            if tj.size == 0:
                continue
            rd = rounds[j - 1]
            idx = _ragged_range(rd['off'][tj], rd['len'][tj])
            pn.append(np.repeat(tj, rd['len'][tj]))
            pc.append(rd['C'][idx])
            pg.append(rd['G'][idx])
            ps.append(idx)
        pn = np.concatenate(pn)
        pc = np.concatenate(pc)
        pg = np.concatenate(pg)
        ps = np.concatenate(ps)
        emp = np.zeros(pn.size, bool)
        emp[:ne] = True
        it = ~emp
        pc[it] += ct[pn[it]]
        pg[it] += gt[pn[it]]
        k = np.ones(pn.size, bool)
        k[it] = ctx.keep(pc[it], pg[it], out_n, fc, pn[it]) & ((pg[it] > 0) | fr[pn[it]])
        pn, pc, pg, ps, emp = pn[k], pc[k], pg[k], ps[k], emp[k]
        o = np.argsort(pn, kind='stable')
        pn, pc, pg, ps, emp = pn[o], pc[o], pg[o], ps[o], emp[o]
        ln = np.bincount(pn, minlength=m).astype(np.int64)
        if (ln == 0).any():
            return None     # a forced node lost all its points: the scenario is dead
        off = np.cumsum(ln) - ln
        store[L] = {'nodes': nodes, 'rounds': [(rd['prev'], rd['chi']) for rd in rounds],
                    'src': ps, 'empty': emp, 'nch': nch, 'cstart': cstart}
        below = {'nodes': nodes, 'off': off, 'len': ln, 'C': pc, 'G': pg}
    return below['C'], below['G'], store


def _reconstruct(T, store, root_point):
    """Return the chosen mask of a flat point index of the root frontier."""
    chosen = np.zeros(T.n, bool)
    sel_nodes = np.array([0], np.int64)
    sel_pts = np.array([int(root_point)], np.int64)
    for L in range(T.nlev):
        st = store[L]
        ne = ~st['empty'][sel_pts]
        sel_nodes, sel_pts = sel_nodes[ne], sel_pts[ne]
        if sel_nodes.size == 0:
            break
        chosen[st['nodes'][sel_nodes]] = True
        nch = st['nch'][sel_nodes]
        if L + 1 >= T.nlev or nch.max() == 0:
            break
        j = st['src'][sel_pts].copy()
        cn, cp = [], []
        for r in range(int(nch.max()), 0, -1):
            mk = np.flatnonzero(nch >= r)
            prev, chi = st['rounds'][r - 1]
            jj = j[mk]
            cn.append(st['cstart'][sel_nodes[mk]] + r - 1)
            cp.append(chi[jj])
            j[mk] = prev[jj]
        sel_nodes = np.concatenate(cn)
        sel_pts = np.concatenate(cp)
    return chosen


def _bound(ctx, C, G, V):
    """Bound a partial scenario: upper bound on gain (rate), lower bound on cost (relevance)."""
    lam = ctx.lams
    if ctx.form == 'rate':
        if C > ctx.B:
            return -math.inf
        return G + float(np.min(lam * (ctx.B - C) + V))
    if ctx.izero.size and G + V[ctx.izero[0]] < ctx.B - 1e-11 * ctx.gscale:
        return math.inf
    need = float(np.max((ctx.B - G - V[ctx.ipos]) * ctx.invl))
    return C + max(need, 0.0)


def _enum_scenarios(ctx, k0, thr, limit=_SCENARIO_LIMIT, best_only=False):
    """
    Enumerate the scenarios whose bound can reach thr, by DFS over the top tree.

    The scenarios are the ancestor-closed subsets of {level <= k0}. Returns the list of
    (bound, mask, C, G), best first, or with best_only the pair (bound, mask) of the best
    one, (None, None) if none. Raises OverflowError if the DFS grows beyond limit.
    """
    T = ctx.t
    top = np.flatnonzero(T.level <= k0)
    nt = top.size
    idx = {int(t): i for i, t in enumerate(top)}
    chl = [[] for _ in range(nt)]
    for L in range(1, min(k0 + 2, T.nlev)):
        nd = T.levels[L]
        for s, p in zip(nd.tolist(), T.parent[nd].tolist()):
            chl[idx[p]].append(s)
    par_i = np.array([idx[int(T.parent[t])] if t != 0 else -1 for t in top])
    Qp = ctx.Qp
    rate = ctx.form == 'rate'
    tol = ctx.tol
    out = []
    chosen = np.zeros(nt, bool)
    state = {'thr': thr, 'visits': 0}

    def ok(b):
        t_ = state['thr']
        if t_ is None:
            return b > -math.inf if rate else b < math.inf
        return b >= t_ - tol if rate else b <= t_ + tol

    def rec(j, C, G, V):
        state['visits'] += 1
        if len(out) > limit or state['visits'] > 2 * limit:
            raise OverflowError
        _check_deadline(ctx.deadline)
        while j < nt and not (j == 0 or chosen[par_i[j]]):
            j += 1
        if j == nt:
            # Bounds as proofs: a relevance bound less the rounding it may carry.
            b = _bound(ctx, C, G, V) - ctx.rounding
            out.append((b, chosen.copy(), C, G))
            if best_only and (state['thr'] is None
                              or (b > state['thr'] if rate else b < state['thr'])):
                state['thr'] = b
            return
        t = int(top[j])
        V1 = V - Qp[t] + sum(Qp[s] for s in chl[j]) if chl[j] else V - Qp[t]
        C1, G1 = C + T.cost[t], G + T.gain[t]
        b1 = _bound(ctx, C1, G1, V1)
        if ok(b1):
            chosen[j] = True
            rec(j + 1, C1, G1, V1)
            chosen[j] = False
        V0 = V - Qp[t]
        b0 = _bound(ctx, C, G, V0)
        if ok(b0):
            rec(j + 1, C, G, V0)

    rec(0, 0.0, 0.0, Qp[0].copy())
    out.sort(key=lambda x: -x[0] if rate else x[0])
    if best_only:
        return (out[0][0], out[0][1]) if out else (None, None)
    return out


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


def _coarse_grid(T):
    """Return the coarse multiplier grid of a tree."""
    base = max(T.gain.sum(), 1e-300) / max(T.cost.sum(), 1e-300)
    return np.concatenate([[0.0], base * 2.0 ** np.linspace(-24, 12, 37)])


def _scen_value(T, Qp, k0, mask):
    """Return (C, G, V) of a scenario, V the sum of Qp over its forest roots per multiplier."""
    top = np.flatnonzero(T.level <= k0)
    ch = np.zeros(T.n, bool)
    ch[top[mask]] = True
    V = np.zeros(Qp.shape[1])
    if k0 + 1 < T.nlev:
        roots = T.levels[k0 + 1]
        fr = roots[ch[T.parent[roots]]]
        V = Qp[fr].sum(0)
    return float(T.cost[ch].sum()), float(T.gain[ch].sum()), V


def _dual_vals(form, B, lams, C, G, V):
    """Return the dual bound of a scenario per multiplier."""
    if form == 'rate':
        return G + lams * (B - C) + V          # minimised over lambda
    with np.errstate(divide='ignore', invalid='ignore'):
        r = C + (B - G - V) / lams             # maximised over lambda > 0
    r[lams <= 0] = -np.inf
    return r


def _refine_lambda(T, form, B, k0, mask, lams, Qp, rounds=3, npts=17):
    """Zoom on the optimal multiplier of the scenario's dual, convex in lambda (Qp at lams)."""
    lams = np.asarray(lams)
    for r in range(rounds):
        if r:
            Qp = T.q_plus(lams)
        C, G, V = _scen_value(T, Qp, k0, mask)
        d = _dual_vals(form, B, lams, C, G, V)
        i = int(np.argmin(d) if form == 'rate' else np.argmax(d))
        lo = lams[max(i - 1, 0)]
        hi = lams[min(i + 1, lams.size - 1)]
        if lo <= 0:
            lo = hi * 1e-3
        lams = np.geomspace(lo, hi, npts)
    return float(lams[npts // 2])


def _fine_grid(T, lstar, span=0.25, nf=21):
    """
    Return the multipliers: dense around lstar, every half octave within 4, and every 2.

    On a tree of over _WIDE_NODES nodes the far ones are every 4 octaves, to keep the
    tables' memory down.
    """
    stride = 2 if T.n <= _WIDE_NODES else 4
    return np.unique(np.concatenate([_coarse_grid(T)[::stride],
                                     lstar * 2.0 ** np.linspace(-4, 4, 17),
                                     lstar * 2.0 ** np.linspace(-span, span, nf)]))


def _greedy(T, chosen, B, rate):
    """
    Improve a feasible set greedily, a round of nodes at a time.

    Rate: add, best gain per cost first, the unchosen children of chosen nodes that still fit
    in the budget. Relevance: drop, most cost per gain first, the chosen nodes without chosen
    children that the gain floor can spare.
    """
    chosen = chosen.copy()
    has_parent = T.parent >= 0
    parent = np.maximum(T.parent, 0)
    for _ in range(2 * T.nlev):
        if rate:
            spare = B - math.fsum(T.cost[chosen])
            open_ = np.flatnonzero(~chosen & (~has_parent | chosen[parent]) & (T.gain > 0)
                                   & (T.cost <= spare))
            order = open_[np.argsort(-T.gain[open_] / np.maximum(T.cost[open_], 1e-300))]
            pick = order[np.cumsum(T.cost[order]) <= spare]
        else:
            spare = math.fsum(T.gain[chosen]) - B
            inner = np.zeros(T.n, bool)
            inner[T.parent[chosen & has_parent]] = True
            ends = np.flatnonzero(chosen & ~inner & (T.gain <= spare))
            order = ends[np.argsort(-T.cost[ends] / np.maximum(T.gain[ends], 1e-300))]
            pick = order[np.cumsum(T.gain[order]) <= spare]
        if pick.size == 0:
            break
        chosen[pick] = rate
    return chosen


def _prune_zero(T, chosen):
    """Remove the chosen nodes whose chosen subtree has total gain exactly 0."""
    has = chosen & (T.gain > 0)
    for L in range(T.nlev - 1, 0, -1):
        nd = T.levels[L]
        h = nd[has[nd]]
        has[T.parent[h]] = True
    return chosen & has


def _value(sol, rate):
    """Return the objective of a (chosen, cost, gain) solution: its gain (rate) or cost."""
    return sol[2] if rate else sol[1]


def _feasible(sol, B, rate):
    """Whether a (chosen, cost, gain) solution meets the budget, by its exactly rounded sums."""
    return sol[1] <= B if rate else sol[2] >= B


def _better(a, b, rate):
    """Compare two (chosen, cost, gain) solutions with the tie rule of the form."""
    if rate:
        return a[2] > b[2] or (a[2] == b[2] and a[1] < b[1])
    return a[1] < b[1] or (a[1] == b[1] and a[2] > b[2])


def _as_mask(values, n):
    """Return values as a boolean vector of length n, or raise InputError."""
    mask = np.asarray(values)
    if mask.dtype != bool or mask.shape != (n,):
        raise InputError(f'start must be a boolean vector with one entry per node ({n})')
    return mask


def _inside(rel_gap):
    """Return rel_gap less a margin, so that rounding keeps the gap reported within it."""
    return float(rel_gap) * (1.0 - 1e-9)


def _as_vector(values, name, n):
    """Return values as a float64 vector of length n, or raise InputError."""
    try:
        v = np.array(values, dtype=np.float64).reshape(-1) + 0.0
    except (TypeError, ValueError) as error:
        raise InputError(f'{name} must be an array of numbers: {error}') from None
    if np.ndim(values) != 1 or v.size != n:
        raise InputError(f'{name} must be a vector with one entry per node ({n})')
    if not np.all(np.isfinite(v)):
        raise InputError(f'{name} must be finite')
    if np.any(v < -_NOISE * max(1.0, float(np.abs(v).max()))):
        raise InputError(f'{name} must be non-negative')
    return np.maximum(v, 0.0) + 0.0


def _as_parent(parent):
    """Return parent as an int64 preorder parent vector, or raise InputError."""
    try:
        raw = np.asarray(parent)
        p = raw.astype(np.int64)
    except (TypeError, ValueError) as error:
        raise InputError(f'parent must be an array of integers: {error}') from None
    if raw.ndim != 1 or p.size == 0:
        raise InputError('parent must be a non-empty vector')
    if not np.array_equal(p, raw):
        raise InputError('parent must hold integers')
    if p[0] != -1 or np.any(p[1:] < 0) or np.any(p[1:] >= np.arange(1, p.size)):
        raise InputError('parent must describe a preorder tree: parent[0] = -1 and '
                         '0 <= parent[i] < i')
    return p


class TreeKnapsack:
    """
    The exact tree-knapsack solver of one tree.

    The object keeps the level structure and caches the Lagrangian tables, so solving several
    budgets on the same tree costs less. After a solve, ``stats`` holds ``'k0'`` (the deepest
    level of the enumerated top tree), ``'dp_runs'`` (the scenario DPs run) and, when it was
    computed, ``'ub'`` (the best scenario bound on the fine multiplier grid).

    Parameters
    ----------
    cost : array_like
        Cost per node, finite and non-negative; rounding noise down to -1e-9 of the largest
        magnitude is read as 0.
    gain : array_like
        Gain per node, finite and non-negative; rounding noise as for the cost.
    parent : array_like of int
        Parent per node in preorder: ``parent[0] = -1`` and ``0 <= parent[i] < i``.

    Raises
    ------
    InputError
        If the arrays are malformed.

    """

    def __init__(self, cost, gain, parent):
        p = _as_parent(parent)
        self._tree = _Tree(_as_vector(cost, 'cost', p.size), _as_vector(gain, 'gain', p.size), p)
        self.stats = {}
        self._best = None
        self._ub = None

    def solve(self, form: str, bound: float, deadline: float | None = None,
              rel_gap: float = 0.0, start=None) -> KnapsackResult:
        """
        Solve the rate or the relevance form of the tree knapsack.

        Parameters
        ----------
        form : str
            ``'rate'``: maximise the gain subject to cost <= bound; ``'relevance'``: minimise
            the cost subject to gain >= bound.
        bound : float
            The budget D (rate) or the target D_hat (relevance), finite and non-negative.
        deadline : float or None
            A ``time.monotonic()`` instant. Once it has passed the solve stops and returns its
            best feasible incumbent with ``optimal=False``.
        rel_gap : float
            The relative optimality gap at which the solve stops, as HiGHS's ``mip_rel_gap``:
            the set is returned as optimal once its value is within ``rel_gap * |value|`` of
            the proven bound. 0 (the default) proves the exact optimum.
        start : array_like of bool, optional
            A set to start from, e.g. the solution of a slightly different tree: closed under
            ancestors and filled (rate) or trimmed (relevance) greedily, it is an incumbent if
            it is feasible, and it is ignored otherwise.

        Returns
        -------
        KnapsackResult
            The chosen set, its value and a proven bound on the optimum.

        Raises
        ------
        InputError
            If the form or the bound is invalid, or D_hat exceeds the total gain.

        """
        if form not in ('rate', 'relevance'):
            raise InputError(f"form must be 'rate' or 'relevance', not {form!r}")
        try:
            B = float(bound)
        except (TypeError, ValueError):
            raise InputError(f'bound must be a number, not {bound!r}') from None
        if not math.isfinite(B) or B < 0:
            raise InputError(f'bound must be finite and non-negative, not {bound!r}')
        if not (isinstance(rel_gap, (int, float)) and 0.0 <= rel_gap < math.inf):
            raise InputError(f'rel_gap must be finite and non-negative, not {rel_gap!r}')
        if start is not None:
            start = _closed(self._tree, _as_mask(start, self._tree.n))
        rate = form == 'rate'
        if not rate and B > math.fsum(self._tree.gain):
            raise InputError(f'D_hat = {B!r} exceeds the total gain '
                             f'{math.fsum(self._tree.gain)!r}: no tree reaches it')
        self._best = None
        self._ub = None
        k = self._choose_k0()
        try:
            while True:
                try:
                    chosen, value, proven = self._solve('rate' if rate else 'rel', B, k,
                                                        deadline, _inside(rel_gap), start)
                    proven = max(proven, value) if rate else min(proven, value)
                    return KnapsackResult(chosen=chosen, value=value, bound=float(proven),
                                          optimal=True)
                except OverflowError:      # too many top scenarios: enumerate fewer levels
                    if k <= 0:
                        raise
                    k -= 1
        except _Timeout:
            chosen, cost, gain = self._best
            value = gain if rate else cost
            ub = self._ub
            if ub is None or not math.isfinite(ub):
                ub = math.inf if rate else value
            bound_value = float(max(ub, value) if rate else min(ub, value))
            return KnapsackResult(chosen=chosen, value=value, bound=bound_value, optimal=False)

    def lagrangian_sets(self, prices) -> np.ndarray:
        """
        Return the sets that maximise gain - price cost, one column per price.

        Parameters
        ----------
        prices : array_like of float
            The multipliers, >= 0.

        Returns
        -------
        numpy.ndarray
            Boolean (n, K): column k holds the nodes whose Q = g - price c + sum max(0, Q of
            the children) is positive along their whole ancestor path.

        """
        Qp = self._tree.q_plus(np.asarray(prices, np.float64).reshape(-1))
        return _lagrangian_sets(self._tree, Qp)

    def _ctx(self, form, B, lams, deadline):
        Qp, Out = self._tree.lagrangian(lams)
        return _Ctx(self._tree, form, B, lams, Qp, Out, deadline)

    def _coarse_ctx(self, form, B, deadline):
        """Return the context of the coarse multipliers: no outside tables, as it runs no DP."""
        lams = _coarse_grid(self._tree)
        return _Ctx(self._tree, form, B, lams, self._tree.q_plus(lams), None, deadline)

    def _finish(self, chosen):
        T = self._tree
        chosen = _prune_zero(T, chosen)
        return chosen, math.fsum(T.cost[chosen]), math.fsum(T.gain[chosen])

    def _note(self, sol, rate):
        """Keep sol as the timeout incumbent if it beats the current one."""
        if self._best is None or _better(sol, self._best, rate):
            self._best = sol

    def _note_bound(self, b, rate):
        """Keep the tightest proven bound on the optimum."""
        if b is not None and (self._ub is None or (b < self._ub if rate else b > self._ub)):
            self._ub = b

    def _choose_k0(self):
        """
        Return the deepest level k0 with at most so many nodes at levels <= k0.

        Enumerating a larger top tree costs more and tightens the bounds of a larger DP: the
        top may have one node per _CORE_PER_TOP nodes of the tree, within _TOP_NODES.
        """
        lo, hi = _TOP_NODES
        top = min(max(self._tree.n // _CORE_PER_TOP, lo), hi)
        cnt = np.cumsum([lv.size for lv in self._tree.levels])
        k = int(np.searchsorted(cnt, top, side='right')) - 1
        return max(0, min(k, self._tree.nlev - 2))

    def _solve(self, form, B, k0, deadline, rel_gap, start):
        T = self._tree
        rate = form == 'rate'
        st = self.stats = {'dp_runs': 0, 'k0': k0}
        ctx = self._coarse_ctx(form, B, deadline)
        # Feasible Lagrangian incumbent.
        take = _lagrangian_sets(T, ctx.Qp)
        cs = T.cost @ take
        gs = T.gain @ take
        if rate:
            f = np.flatnonzero(cs <= ctx.cap)
            f = f[np.lexsort((cs[f], -gs[f]))]
        else:
            f = np.flatnonzero(gs >= ctx.floor)
            f = f[np.lexsort((-gs[f], cs[f]))]
        inc = None
        for kb in f[:16]:                      # exact (fsum) feasibility check
            sol = self._finish(take[:, kb])
            if _feasible(sol, B, rate):
                inc = sol
                break
        if inc is None:
            inc = self._finish(np.zeros(T.n, bool) if rate else np.ones(T.n, bool))
        ratio_tree = self._finish(ratio_greedy(T.cost, T.gain, T.parent,
                                               'rate' if rate else 'relevance', B))
        if _feasible(ratio_tree, B, rate) and _better(ratio_tree, inc, rate):
            inc = ratio_tree
        started = False
        for chosen in (inc[0],) if start is None else (inc[0], start):
            filled = self._finish(_greedy(T, chosen, B, rate))
            if _feasible(filled, B, rate) and _better(filled, inc, rate):
                inc, started = filled, chosen is start
        self._note(inc, rate)
        self._note_bound(_bound(ctx, 0.0, 0.0, ctx.Qp[0]) - ctx.rounding, rate)
        inc_val = _value(inc, rate)
        tolv = 1e-11 * (ctx.gscale if rate else ctx.cscale)

        def settled(bound, value):
            """Whether the gap from the proven bound to the value is within tolerance."""
            return (bound - value if rate else value - bound) <= max(rel_gap * abs(value), tolv)

        def certified(chosen, value, bound):
            """Return the solution with its bound, the value itself if rounding is the gap."""
            return chosen, value, value if abs(bound - value) <= tolv else bound

        def best_scenario(ctx, k0):
            """Return k0, bound and mask of the best scenario, k0 lowered until it enumerates."""
            while True:
                try:
                    return (k0, *_enum_scenarios(ctx, k0, inc_val, best_only=True))
                except OverflowError:
                    if k0 == 0:
                        raise
                    k0 -= 1

        # Best scenario on the coarse grid, then refine lambda and use the fine grid.
        k0, bestb, bmask = best_scenario(ctx, k0)
        if bestb is None or settled(bestb, inc_val):
            return certified(inc[0], inc_val, inc_val if bestb is None else bestb)
        self._note_bound(bestb, rate)
        lstar = _refine_lambda(T, form, B, k0, bmask, ctx.lams, ctx.Qp)
        ctx = take = None        # the coarse tables go before the fine ones are made
        ctx = self._ctx(form, B, _fine_grid(T, lstar), deadline)
        if ctx.ipos.size:
            ctx.kscreen = int(ctx.ipos[np.argmin(np.abs(ctx.lams[ctx.ipos] - lstar))])
        k0, bestb, bmask = best_scenario(ctx, k0)
        st['k0'] = k0
        if bestb is None:
            return inc[0], inc_val, inc_val
        st['ub'] = float(bestb)
        self._note_bound(bestb, rate)
        if settled(bestb, inc_val):
            return certified(inc[0], inc_val, bestb)
        # 1) Beam heuristic on the best scenarios: a feasible incumbent, often the optimum.
        # A start that beats the Lagrangian incumbent is taken as the beam's would be.
        best = inc if started else self._beam(ctx, k0, bestb, B, rate, inc)
        # 2) Deeper top scenarios, enumerated against that incumbent (which prunes them hard),
        # as long as they tighten the bound; the beam runs again where the best scenario
        # disagrees with the incumbent.
        tops = [(k0, bestb)]
        deepen_limit = min(_DEEPEN_LIMIT, max(T.n // _NODES_PER_SCENARIO, _DEEPEN_LEAST))
        while (k0 + 2 < T.nlev and T.levels_up_to(k0 + 1) <= _TOP_NODES_DEEPEST
               and not settled(bestb, _value(best, rate))):
            v = _value(best, rate)
            try:
                deeper, mask = _enum_scenarios(ctx, k0 + 1, v, limit=deepen_limit,
                                               best_only=True)
            except OverflowError:
                break
            if deeper is None:           # no deeper scenario reaches the incumbent
                return certified(best[0], v, v)
            if not (deeper < bestb - tolv if rate else deeper > bestb + tolv):
                break
            k0, bestb = k0 + 1, deeper
            tops.append((k0, bestb))
            self._note_bound(bestb, rate)
            if not np.array_equal(best[0][T.level <= k0], mask):
                best = self._beam(ctx, k0, bestb, B, rate, best)
        v = _value(best, rate)
        if settled(bestb, v):
            return certified(best[0], v, bestb)
        # 3) Verification on the scenarios that reach the incumbent, from the deepest level
        # whose scenarios can all be listed.
        pool = None
        for k0, bestb in reversed(tops):
            try:
                pool = _enum_scenarios(ctx, k0, v)
                break
            except OverflowError:
                pass
        st['k0'], st['ub'] = k0, float(bestb)
        return certified(*self._verify(ctx, k0, B, rate, best, bestb, rel_gap, pool))

    def _beam(self, ctx, k0, bestb, B, rate, best):
        """Return the better of best and the beam's set on the best scenarios."""
        ctx.beam = _BEAM
        try:
            sol = self._run(ctx, k0, bestb, B, rate, max_scen=_BEAM_SCENARIOS)
        finally:
            ctx.beam = 0
        return sol if sol is not None and _better(sol, best, rate) else best

    def _verify(self, ctx, k0, B, rate, best, bestb, rel_gap, pool):
        """
        Prove the incumbent optimal within rel_gap, or find the optimum.

        A run at a threshold t finds the optimum if it reaches t, and proves that it does not
        otherwise. Runs at thresholds near the bound prune far more, so the thresholds go from
        just inside the bound out towards the incumbent. Where the runs cost about the same
        whatever the threshold, the incumbent is likely optimal and a run at it (less rel_gap)
        ends the solve: it is tried between them, stopped after a budget that doubles each
        time, with at most _INCUMBENT_SHARE of the time of the runs inside. pool lists the
        scenarios that reach the incumbent, or is None if there are too many: each run then
        lists its own.
        """
        v = _value(best, rate)
        gap = bestb - v if rate else v - bestb
        at_incumbent = v + rel_gap * abs(v) if rate else v - rel_gap * abs(v)
        shares = [share for share in _THRESHOLD_SHARES if share * gap < abs(at_incumbent - bestb)]
        times = []
        spent_incumbent = budget = 0.0
        while True:
            incumbent = not shares or (
                len(times) >= 2 and times[-1] <= _FLAT_RUNS * times[-2]
                and spent_incumbent <= _INCUMBENT_SHARE * sum(times))
            start = time.monotonic()
            if incumbent:
                thr = at_incumbent
                budget = max(2.0 * budget, 3.0 * times[-1]) if shares else math.inf
                sol = self._attempt(ctx, budget, k0, thr, B, rate, pool)
                spent_incumbent += time.monotonic() - start
                if sol is False:
                    continue
            else:
                share = shares.pop(0)
                thr = bestb - share * gap if rate else bestb + share * gap
                sol = self._run(ctx, k0, thr, B, rate, pool=pool)
                times.append(time.monotonic() - start)
            if sol is not None:
                if _better(sol, best, rate):
                    best = sol
                value = _value(best, rate)
                return best[0], value, value
            self._note_bound(thr, rate)
            if incumbent or abs(v - thr) <= rel_gap * abs(v):
                return best[0], v, thr

    def _attempt(self, ctx, budget, k0, thr, B, rate, pool):
        """Return the result of a run, or False if it ran out of its time budget first."""
        deadline = ctx.deadline
        ctx.deadline = min(math.inf if deadline is None else deadline,
                           time.monotonic() + budget)
        try:
            return self._run(ctx, k0, thr, B, rate, pool=pool)
        except _Timeout:
            if deadline is not None and time.monotonic() > deadline:
                raise
            return False
        finally:
            ctx.deadline = deadline

    def _run(self, ctx, k0, thr, B, rate, max_scen=None, pool=None):
        """
        Run the pruned DP over the scenarios whose bound reaches thr; return the best.

        pool, if given, is an enumeration at a threshold no tighter than thr.
        """
        T = self._tree
        tolv = ctx.tol
        scen = _enum_scenarios(ctx, k0, thr) if pool is None else pool
        found = None
        for b, mask, _, _ in scen[:max_scen]:
            _check_deadline(ctx.deadline)
            if (rate and b < thr - tolv) or (not rate and b > thr + tolv):
                break
            ctx.thr = thr
            sc = _Scenario(ctx, k0, mask)
            self.stats['dp_runs'] += 1
            res = _dp(ctx, sc)
            if res is None:
                continue
            C, G, store = res
            if rate:
                cand = np.flatnonzero(C <= ctx.cap)
                cand = cand[np.lexsort((C[cand], -G[cand]))]
            else:
                cand = np.flatnonzero(G >= ctx.floor)
                cand = cand[np.lexsort((-G[cand], C[cand]))]
            for p in cand[:8]:
                sol = self._finish(_reconstruct(T, store, p))
                if _feasible(sol, B, rate):
                    break
            else:
                continue
            if found is None or _better(sol, found, rate):
                found = sol
            self._note(found, rate)
            v = _value(found, rate)
            if not ctx.beam:
                thr = max(thr, v) if rate else min(thr, v)
        return found
