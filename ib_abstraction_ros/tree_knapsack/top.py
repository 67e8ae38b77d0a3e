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

"""Top assignments: the chosen nodes of the top tree and their enumeration."""

import math

import numpy as np

from .bounds import _bound, _check_deadline

_SCENARIO_LIMIT = 3000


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
