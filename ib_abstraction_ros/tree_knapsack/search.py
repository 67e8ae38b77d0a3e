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

"""The solve schedule: incumbents, the beam, verification and the input checks."""

from dataclasses import dataclass
import math
import time

import numpy as np

from .bounds import _bound, _check_deadline, _coarse_grid, _Ctx, _fine_grid
from .bounds import _refine_lambda, _Timeout
from .dp import _dp, _reconstruct
from .levels import _closed, _lagrangian_sets, _Tree
from .top import _enum_scenarios, _Scenario
from ..errors import InputError

# Negative costs or gains of at most this relative size are rounding noise, read as 0.
_NOISE = 1e-9
# The least and most nodes of the enumerated top tree, and the tree nodes per top node.
_TOP_NODES = (40, 100)
_CORE_PER_TOP = 100


# The scenario limit of the enumerations that try one more level of the top tree (one per so
# many nodes of the tree, as the DFS can cost more than a small tree's DP, but at least the
# least), and the most nodes the top tree may then have (the DFS recurses once per node).
_DEEPEN_LIMIT = 1000
_NODES_PER_SCENARIO = 8
_DEEPEN_LEAST = 500
_TOP_NODES_DEEPEST = 400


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
