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

"""Pareto staircases of subtree frontiers and the block-refined merge."""

import numpy as np

from .bounds import _check_deadline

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
