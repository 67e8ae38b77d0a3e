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

"""The objective context, its bound tests, the dual values and the multiplier grids."""

import math
import time

import numpy as np

from .levels import _CHUNK

# Trees larger than this get fewer far multipliers.
_WIDE_NODES = 250_000
_SUM_SLACK = 1e-12


# Relevance bounds divide by the multipliers: rounding of about this relative size in the
# Lagrangian values is magnified by 1 / lam.
_ROUNDING = 1e-14


class _Timeout(Exception):
    """The deadline of a solve has passed."""


def _check_deadline(deadline):
    """Raise _Timeout if the monotonic clock is past the deadline."""
    if deadline is not None and time.monotonic() > deadline:
        raise _Timeout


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
