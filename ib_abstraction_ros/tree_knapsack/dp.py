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

"""The level DP of a top assignment and the reconstruction of its chosen set."""

from dataclasses import dataclass

import numpy as np

from .bounds import _check_deadline
from .pareto import _merge, _ragged_range, _seg_sum


@dataclass(frozen=True, slots=True)
class PointLinks:
    """The back-pointers of one merge round: the accumulated point and the child point."""

    previous: np.ndarray
    child: np.ndarray


@dataclass(frozen=True, slots=True)
class MergeRound:
    """The points of one merge round of a level, ragged per node, and their back-pointers."""

    links: PointLinks
    offset: np.ndarray
    length: np.ndarray
    cost: np.ndarray
    gain: np.ndarray


@dataclass(frozen=True, slots=True)
class LevelFrontier:
    """The frontiers of the active nodes of a level, ragged per node and sorted by cost."""

    nodes: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    cost: np.ndarray
    gain: np.ndarray


@dataclass(frozen=True, slots=True)
class LevelTrace:
    """What the reconstruction needs of a level: its nodes, rounds and point sources."""

    nodes: np.ndarray
    rounds: tuple[PointLinks, ...]
    source: np.ndarray
    empty: np.ndarray
    child_count: np.ndarray
    child_start: np.ndarray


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
            cn = below.nodes
            amap = np.full(T.levels[L].size, -1, np.int64)
            amap[T.pos[nodes]] = np.arange(m)
            cpar = amap[T.pos[T.parent[cn]]]
            nch = np.bincount(cpar, minlength=m)
            cstart = np.cumsum(nch) - nch
            cval = sc.val(cn)
            Cc, Gc, coff, clen = below.cost, below.gain, below.offset, below.length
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
                rounds.append(MergeRound(PointLinks(ia, ib), acc_off, acc_len, accC, accG))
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
            idx = _ragged_range(rd.offset[tj], rd.length[tj])
            pn.append(np.repeat(tj, rd.length[tj]))
            pc.append(rd.cost[idx])
            pg.append(rd.gain[idx])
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
        store[L] = LevelTrace(nodes, tuple(rd.links for rd in rounds), ps, emp, nch, cstart)
        below = LevelFrontier(nodes, off, ln, pc, pg)
    return below.cost, below.gain, store


def _reconstruct(T, store, root_point):
    """Return the chosen mask of a flat point index of the root frontier."""
    chosen = np.zeros(T.n, bool)
    sel_nodes = np.array([0], np.int64)
    sel_pts = np.array([int(root_point)], np.int64)
    for L in range(T.nlev):
        st = store[L]
        ne = ~st.empty[sel_pts]
        sel_nodes, sel_pts = sel_nodes[ne], sel_pts[ne]
        if sel_nodes.size == 0:
            break
        chosen[st.nodes[sel_nodes]] = True
        nch = st.child_count[sel_nodes]
        if L + 1 >= T.nlev or nch.max() == 0:
            break
        j = st.source[sel_pts].copy()
        cn, cp = [], []
        for r in range(int(nch.max()), 0, -1):
            mk = np.flatnonzero(nch >= r)
            prev, chi = st.rounds[r - 1].previous, st.rounds[r - 1].child
            jj = j[mk]
            cn.append(st.child_start[sel_nodes[mk]] + r - 1)
            cp.append(chi[jj])
            j[mk] = prev[jj]
        sel_nodes = np.concatenate(cn)
        sel_pts = np.concatenate(cp)
    return chosen
