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
The exact solver: the tree knapsack on the informative core, then HiGHS where it runs out.

``milp-full`` instead gives the paper's whole-tree model to HiGHS, for comparison.
"""

import math
import time

import numpy as np

from .abstraction import Abstraction, make_abstraction
from .highs import precedence_model, run_highs
from .problem import informative_core, node_costs, reachable_budget, reachable_floor
from .problem import validate_budget
from .tree_knapsack import TreeKnapsack
from .tree_knapsack.inputs import checked_workers
from ..errors import InputError, SolverError
from ..quadtree import QuadTree

__all__ = ['repair_rounded', 'solve_core_highs', 'solve_milp']

# The share of the time limit the exact combinatorial solver gets before HiGHS takes over.
_EXACT_SHARE = 0.5
# HiGHS keeps to its time limit on cores up to about this many nodes.
_HIGHS_FALLBACK_NODES = 5000
_MIN_HIGHS_SECONDS = 0.05
# The rounding, relative to the total gain or cost, a proven bound may carry beyond its gap.
_GAP_ROUNDING = 1e-10


def solve_milp(tree: QuadTree, *, D=None, D_hat=None, max_leaves=None,
               time_limit: float = 60.0,
               mip_rel_gap: float = 1e-6, full: bool = False,
               start: np.ndarray | None = None, workers: int = 2) -> Abstraction:
    """
    Solve the rate or the relevance form of the MILP exactly.

    ``milp`` works on the informative core. An exact combinatorial solver
    (:class:`~ib_abstraction_ros.solvers.tree_knapsack.TreeKnapsack`: Lagrangian bounds,
    enumeration of the top levels and a bounded Pareto DP) proves the optimum within
    ``mip_rel_gap``, and its bound is the dual bound reported. On a core of up to 5,000 nodes
    it has half the time limit, and HiGHS solves the core MILP from its incumbent if that runs
    out; on a larger core, where HiGHS's set-up alone overruns the limit, it has all of it and
    returns its incumbent and bound on expiry.
    ``milp-full`` gives the paper's whole-tree model to HiGHS, for comparison.

    Parameters
    ----------
    tree : QuadTree
        The full tree with its gains.
    D : float, optional
        Rate budget in nats: maximise I_Y s.t. I_X <= D.
    D_hat : float, optional
        Relevance floor in nats: minimise I_X s.t. I_Y >= D_hat.
    max_leaves : int, optional
        Leaf budget: maximise I_Y s.t. the tree has at most ``max_leaves`` leaves over the
        map, eq. (leaf form).
    time_limit : float
        Seconds HiGHS may take; on expiry the best incumbent is returned with its gap.
    mip_rel_gap : float
        The relative gap at which the solve stops, for the exact solver as for HiGHS: the tree
        is proven within ``mip_rel_gap * |objective|`` of the optimum. 0 proves the optimum.
    full : bool
        Give HiGHS every interior node (``milp-full``) instead of the pipeline above.
    start : numpy.ndarray, optional
        The ``expanded`` mask of a tree to start from, typically the solution of the same map
        before a local change: its nodes in the core, closed under ancestors and greedily
        filled or trimmed, are an incumbent if they are feasible. Ignored by ``milp-full``.
    workers : int
        The most processes the exact solver may use at once, at most the cores available:
        with two, a slow proof runs two of its threshold runs at a time, in forked processes
        (Linux only; cores of up to 250,000 nodes). The optimum is the same. Ignored by
        ``milp-full``.

    Returns
    -------
    Abstraction
        The tree, with HiGHS's status, dual bound and gap.

    Raises
    ------
    InputError
        If the budget or the options are out of range.
    SolverError
        If D_hat exceeds I(X;Y) or HiGHS fails.

    """
    form, bound = validate_budget(D, D_hat, max_leaves)
    workers = _checked_options(tree, start, time_limit, mip_rel_gap, workers)
    method = 'milp-full' if full else 'milp'
    started = time.perf_counter()
    if full:
        ids = np.arange(tree.num_nodes)
        parent = tree.parents(ids)
    else:
        core = informative_core(tree)
        ids, parent = core.ids, core.parent
    cost, gain = node_costs(tree, max_leaves, ids), tree.dIy[ids]
    total_gain, total_cost = math.fsum(gain.tolist()), math.fsum(cost.tolist())
    if form == 'relevance':
        bound = reachable_floor(tree, bound, total_gain)
    else:
        bound = reachable_budget(bound, total_cost)
    chosen = np.zeros(ids.size, dtype=bool)
    status, dual_bound = 'optimal', None
    if ids.size and total_gain > 0 and bound > 0:
        status, chosen, dual_bound = _core_tree(
            cost, gain, parent, form, bound, time_limit=time_limit, started=started,
            mip_rel_gap=mip_rel_gap, start=None if full or start is None
            else np.asarray(start)[ids], workers=workers, full=full)
    elif form == 'relevance' and bound > 0:
        chosen[:] = True
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    expanded[ids[chosen]] = True
    value = math.fsum(gain[chosen]) if form == 'rate' else math.fsum(cost[chosen])
    if dual_bound is None:
        dual_bound = value
    allowed = mip_rel_gap * abs(value) + _GAP_ROUNDING * (
        total_gain if form == 'rate' else total_cost)
    if status == 'optimal' and abs(dual_bound - value) > allowed:
        status = 'feasible'     # HiGHS's optimum was cut back into the budget
    return make_abstraction(tree, expanded, method=method, status=status, form=form,
                            dual_bound=dual_bound, seconds=time.perf_counter() - started)


def _checked_options(tree: QuadTree, start: np.ndarray | None, time_limit: float,
                     mip_rel_gap: float, workers: int) -> int:
    """Return the worker count, or raise InputError naming the option out of range."""
    if start is not None and (np.asarray(start).dtype != bool
                              or np.shape(start) != (tree.num_nodes,)):
        raise InputError(f'start must be a boolean mask of the {tree.num_nodes} interior nodes')
    if not time_limit > 0:
        raise InputError(f'time_limit must be > 0 seconds, got {time_limit!r}')
    if not mip_rel_gap >= 0:
        raise InputError(f'mip_rel_gap must be >= 0, got {mip_rel_gap!r}')
    return checked_workers(workers)


def _core_tree(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray, form: str,
               bound: float, *, time_limit: float, started: float, mip_rel_gap: float,
               start: np.ndarray | None, workers: int,
               full: bool) -> tuple[str, np.ndarray, float]:
    """
    Return the status, the chosen nodes and the dual bound of the core's (or whole tree's) MILP.

    The exact combinatorial solver first, unless ``full``. On a small core it gets a share of
    the time and HiGHS goes on from its incumbent if that runs out; on a large one HiGHS would
    overrun the time limit in its set-up, so the solver gets all of it. HiGHS has what is
    left of time_limit from ``started``, a ``time.perf_counter()`` instant.
    """
    warm_start, fast_bound = None, None
    if not full:
        share = _EXACT_SHARE if cost.size <= _HIGHS_FALLBACK_NODES else 1.0
        # Its share of time_limit counts from the solve's start, the core's extraction included.
        exact = TreeKnapsack(cost, gain, parent).solve(
            form, bound,
            deadline=time.monotonic() + share * time_limit - (time.perf_counter() - started),
            rel_gap=mip_rel_gap, start=start, workers=workers)
        if exact.optimal:
            return 'optimal', exact.chosen, exact.bound
        if share == 1.0:
            return 'time_limit', exact.chosen, exact.bound
        warm_start, fast_bound = exact.chosen, exact.bound
    remaining = max(time_limit - (time.perf_counter() - started), _MIN_HIGHS_SECONDS)
    status, chosen, dual_bound = solve_core_highs(cost, gain, parent, form, bound, remaining,
                                                  mip_rel_gap, warm_start)
    if fast_bound is not None:
        dual_bound = min(dual_bound, fast_bound) if form == 'rate' else \
            max(dual_bound, fast_bound)
    return status, chosen, dual_bound


def solve_core_highs(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray, form: str,
                     bound: float, time_limit: float, mip_rel_gap: float,
                     warm_start: np.ndarray | None) -> tuple[str, np.ndarray, float]:
    """
    Solve the scaled tree MILP of a core with HiGHS alone.

    Parameters
    ----------
    cost, gain : numpy.ndarray
        Each node's cost in the budget's form and its dIy, as in :class:`Core`.
    parent : numpy.ndarray
        Index of each node's parent, -1 for the root, in preorder.
    form : str
        ``'rate'`` or ``'relevance'``.
    bound : float
        The budget (rate) or the floor (relevance), > 0.
    time_limit : float
        Seconds HiGHS may take.
    mip_rel_gap : float
        The relative gap at which HiGHS stops.
    warm_start : numpy.ndarray or None
        A feasible tree to start from, as a boolean mask of the nodes.

    Returns
    -------
    status : str
        HiGHS's status: ``optimal``, ``time_limit``, ``interrupted``, ...
    chosen : numpy.ndarray
        The expanded nodes, a tree within the budget, and no worse than ``warm_start``.
    dual_bound : float
        HiGHS's bound on the objective, in nats.

    Raises
    ------
    SolverError
        If HiGHS rejects the model or finds it infeasible.

    """
    model, scale = precedence_model(cost, gain, parent, form, bound, True)
    status, x, _, scaled_bound = run_highs(model, time_limit=time_limit,
                                           mip_rel_gap=mip_rel_gap, warm_start=warm_start)
    if status == 'infeasible':
        raise SolverError('HiGHS found the model infeasible')
    if x is not None:
        chosen = x > 0.5
    elif warm_start is not None:
        chosen = warm_start
    else:
        chosen = np.full(parent.size, form == 'relevance')
    chosen = repair_rounded(cost, gain, parent, chosen, form, bound)
    if warm_start is not None:
        # Keep the better of HiGHS's tree and the one it was started from.
        value, start_value = (math.fsum(gain[chosen]), math.fsum(gain[warm_start])) \
            if form == 'rate' else (-math.fsum(cost[chosen]), -math.fsum(cost[warm_start]))
        if start_value > value:
            chosen = warm_start
    return status, chosen, scaled_bound * scale


def repair_rounded(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray,
                   chosen: np.ndarray, form: str, bound: float) -> np.ndarray:
    """
    Make a rounded solution a tree, and within its budget when tolerances let it slip.

    Nodes below an unchosen parent are dropped. Then, in the rate form, the tip of the lowest
    dIy / cost is dropped while the cost exceeds ``bound``; in the relevance form the frontier
    node of the highest ratio is added while the gain falls short of it.

    Parameters
    ----------
    cost, gain : numpy.ndarray
        Each node's cost in the budget's form and its dIy.
    parent : numpy.ndarray
        Index of each node's parent, -1 for the root.
    chosen : numpy.ndarray
        The rounded solution, a boolean mask of the nodes.
    form : str
        ``'rate'`` or ``'relevance'``.
    bound : float
        The budget (rate) or the floor (relevance).

    Returns
    -------
    numpy.ndarray
        The repaired mask: closed under ancestors and within the budget.

    """
    # Drop nodes below an unchosen parent, one tree level per pass.
    is_root, up = parent < 0, np.maximum(parent, 0)
    closed = chosen & (is_root | chosen[up])
    while not np.array_equal(closed, chosen):
        chosen, closed = closed, closed & (is_root | closed[up])
    chosen = closed.copy()
    if form == 'rate':
        while math.fsum(cost[chosen]) > bound:
            has_child = np.zeros(parent.size, dtype=bool)
            has_child[parent[chosen & (parent >= 0)]] = True
            tips = np.flatnonzero(chosen & ~has_child)
            chosen[tips[np.argmin(gain[tips] / np.maximum(cost[tips], 1e-300))]] = False
    else:
        while math.fsum(gain[chosen]) < bound:
            frontier = np.flatnonzero(~chosen & ((parent < 0) | chosen[np.maximum(parent, 0)]))
            chosen[frontier[np.argmax(gain[frontier] / np.maximum(cost[frontier], 1e-300))]] = True
    return chosen
