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
Solvers of the information-bottleneck tree problem.

Rate form, eqs. (intLinProg1)-(intLinProg1_Cons3)::

    max z.dIy  s.t.  z.dIx <= D,  z_child <= z_parent,  z binary

Relevance form, eqs. (intLinProg2)-(intLinProg2_Cons3)::

    min z.dIx  s.t.  z.dIy >= D_hat,  z_child <= z_parent,  z binary

Leaf form: the rate form with the cost of a node the leaves its expansion adds, c(t) = (its
children that overlap the map) - 1, so that 1 + z.c is the number of leaves over the map::

    max z.dIy  s.t.  z.c <= max_leaves - 1,  z_child <= z_parent,  z binary

The costs are integers and non-negative, so the informative core stays exact: a subtree
with dIy = 0 adds no information at a cost >= 0, and a minimal optimal tree never expands it.

Every solver returns an :class:`Abstraction`. Before a tree is returned it is checked
exactly: closed under ancestors, and within its budget by an exactly rounded sum. It is also
made minimal: no expanded node's expanded subtree adds zero relevant information.
"""

import dataclasses
from dataclasses import dataclass
import math
import time

import highspy
import numpy as np

from .errors import InputError, SolverError
from .quadtree import Leaves, level_offset, QuadTree
from .tree_knapsack import TreeKnapsack
from .tree_knapsack.greedy import fractional_bound, ratio_greedy
from .tree_knapsack.levels import Tree

__all__ = [
    'Abstraction',
    'Core',
    'METHODS',
    'convex_relaxation',
    'greedy_tree',
    'informative_core',
    'leaf_costs',
    'qtree_search',
    'solve',
    'solve_milp',
]

METHODS = ('milp', 'milp-full', 'qtree', 'relaxation', 'greedy')

# Q-tree search for a budget bisects log(1 / beta) over this range.
_LOG_PRICE_RANGE = 40.0
# The share of the time limit the exact combinatorial solver gets before HiGHS takes over.
_EXACT_SHARE = 0.5
# HiGHS keeps to its time limit on cores up to about this many nodes.
_HIGHS_FALLBACK_NODES = 5000
_MIN_HIGHS_SECONDS = 0.05
# D_hat = I(X;Y) may come out of another summation order a few ulps above the tree's gain.
_SUM_TOLERANCE = 1e-12
_BISECTIONS = 60


@dataclass(frozen=True, eq=False)
class Abstraction:
    """
    A pruned tree and how it was found.

    Attributes
    ----------
    tree : QuadTree
        The full tree it was pruned from.
    expanded : ndarray of bool
        z, the expanded interior nodes.
    leaves : Leaves
        Its leaves that overlap the map.
    I_X, I_Y : float
        z.dIx and z.dIy in nats.
    method : str
        One of :data:`METHODS`.
    status : str
        ``optimal``, ``time_limit``, ``interrupted`` or ``infeasible``; ``feasible`` for
        ``greedy``, a tree within the budget that nothing proves optimal.
    objective : float
        The solved form's objective in nats: I_Y (rate form, Q-tree search) or I_X (relevance).
    dual_bound : float or None
        The solver's bound on the objective, in nats, where it has one.
    gap : float or None
        ``|dual_bound - objective| / max(|objective|, tiny)``, where there is a bound.
    seconds : float
        Wall time of the solve, without building the tree.

    """

    tree: QuadTree
    expanded: np.ndarray
    leaves: Leaves
    I_X: float
    I_Y: float
    method: str
    status: str
    objective: float
    dual_bound: float | None
    gap: float | None
    seconds: float


@dataclass(frozen=True, eq=False)
class Core:
    """
    The informative core of a tree: its informative nodes, in preorder.

    Nodes outside the core have dIy = 0 in their whole subtree, so a minimal optimal tree never
    expands them; the core is closed under ancestors.

    Attributes
    ----------
    ids : ndarray of int64
        Node ids in preorder.
    parent : ndarray of int64
        Index into ``ids`` of each node's parent, -1 for the root.
    cost, gain : ndarray of float
        dIx and dIy of each node.

    """

    ids: np.ndarray
    parent: np.ndarray
    cost: np.ndarray
    gain: np.ndarray


def informative_core(tree: QuadTree) -> Core:
    """
    Return the informative core of a tree in preorder.

    Parameters
    ----------
    tree : QuadTree
        The full tree.

    Returns
    -------
    Core
        Node ids, parents, costs and gains.

    """
    ids = np.flatnonzero(tree.informative)
    level, row, col = tree.coordinates(ids)
    subtree = np.array([level_offset(tree.depth - j) for j in range(tree.depth + 1)],
                       dtype=np.int64)
    position = np.zeros(ids.size, dtype=np.int64)
    for j in range(1, tree.depth):
        shift = np.maximum(level - j, 0)
        digit = ((row >> shift) & 1) * 2 + ((col >> shift) & 1)
        position += np.where(level >= j, digit * subtree[j] + 1, 0)
    order = np.argsort(position, kind='stable')
    ids = ids[order]
    parent_ids = tree.parents(ids)
    by_id = np.argsort(ids)
    parent = np.where(parent_ids >= 0,
                      by_id[np.searchsorted(ids, parent_ids, sorter=by_id).clip(0, ids.size - 1)],
                      -1)
    return Core(ids=ids, parent=parent, cost=tree.dIx[ids], gain=tree.dIy[ids])


def leaf_costs(tree: QuadTree) -> np.ndarray:
    """
    Return c(t), the leaves each node's expansion adds: its children over the map, minus 1.

    Parameters
    ----------
    tree : QuadTree
        The full tree.

    Returns
    -------
    ndarray of float
        Integer costs by node id; 0 for nodes wholly outside the map.

    """
    cost = np.zeros(tree.num_nodes)
    for level in range(tree.depth):
        count = 1 << level
        rows, cols = tree.mass[level + 1].shape
        across = np.clip(rows - 2 * np.arange(count), 0, 2)[:, None] * \
            np.clip(cols - 2 * np.arange(count), 0, 2)[None, :]
        tree.level_of(cost, level)[...] = np.maximum(across - 1, 0)
    return cost


def _node_costs(tree: QuadTree, max_leaves) -> np.ndarray:
    """Return the cost of each node in the budget's form: dIx, or the leaves it adds."""
    return tree.dIx if max_leaves is None else leaf_costs(tree)


def _validate_budget(D, D_hat, max_leaves=None) -> tuple[str, float]:
    """Return the form and its bound, or raise InputError; the leaf form is a rate form."""
    if (D is not None) + (D_hat is not None) + (max_leaves is not None) != 1:
        raise InputError('give exactly one of D (rate form), D_hat (relevance form) and '
                         'max_leaves (leaf form)')
    if max_leaves is not None:
        if isinstance(max_leaves, bool) or not isinstance(max_leaves, (int, np.integer)) \
                or max_leaves < 1:
            raise InputError(f'max_leaves must be an integer >= 1, got {max_leaves!r}')
        return 'rate', float(max_leaves - 1)
    form, bound = ('rate', D) if D is not None else ('relevance', D_hat)
    name = 'D' if form == 'rate' else 'D_hat'
    try:
        bound = float(bound)
    except (TypeError, ValueError):
        raise InputError(f'{name} must be a number of nats, got {bound!r}') from None
    if not math.isfinite(bound) or bound < 0:
        raise InputError(f'{name} must be finite and >= 0 nats, got {bound!r}')
    return form, bound


def _minimal(tree: QuadTree, expanded: np.ndarray) -> np.ndarray:
    """Drop every expanded node whose expanded subtree adds zero relevant information."""
    useful = np.zeros(tree.num_nodes, dtype=bool)
    below = False
    for level in range(tree.depth - 1, -1, -1):
        count = 1 << level
        here = tree.level_of(expanded, level) & ((tree.level_of(tree.dIy, level) > 0) | below)
        tree.level_of(useful, level)[...] = here
        if level:
            below = here.reshape(count // 2, 2, count // 2, 2).any(axis=(1, 3))
    return useful


def _finish(tree: QuadTree, expanded: np.ndarray, *, method: str, status: str, form: str,
            dual_bound, seconds: float) -> Abstraction:
    """Make a tree minimal, check it and wrap it as an Abstraction."""
    expanded = _minimal(tree, expanded)
    if not tree.is_tree(expanded):
        raise SolverError(f'{method} returned a set of nodes that is not a tree')
    i_x, i_y = tree.information(expanded)
    objective = i_y if form == 'rate' else i_x
    gap = None
    if dual_bound is not None:
        gap = abs(dual_bound - objective) / max(abs(objective), 1e-300)
        gap = 0.0 if dual_bound == objective else gap
    return Abstraction(tree=tree, expanded=expanded, leaves=tree.leaves(expanded), I_X=i_x,
                       I_Y=i_y, method=method, status=status, objective=objective,
                       dual_bound=dual_bound, gap=gap, seconds=seconds)


def _reachable_floor(tree: QuadTree, bound: float, total_gain: float) -> float:
    """Return D_hat, capped at the gain of the whole tree when it is rounding above it."""
    if bound > total_gain * (1 + _SUM_TOLERANCE):
        raise SolverError(f'the relevance floor D_hat = {bound:.6g} nats exceeds the '
                          f'information of the map, I(X;Y) = {tree.I_XY:.6g} nats')
    return min(bound, total_gain)


_STATUS = {
    highspy.HighsModelStatus.kOptimal: 'optimal',
    highspy.HighsModelStatus.kTimeLimit: 'time_limit',
    highspy.HighsModelStatus.kInterrupt: 'interrupted',
    highspy.HighsModelStatus.kInfeasible: 'infeasible',
}


def _precedence_model(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray, form: str,
                      bound: float, integral: bool) -> tuple[tuple, float]:
    """
    Return the arguments of ``Highs.passModel`` for the scaled tree model, and its scale.

    Row 0 is the budget row divided by its bound; rows 1.. are z_child - z_parent <= 0. The
    objective is divided by its total, the returned scale, which turns it back into nats.
    """
    if form == 'rate':
        scale = math.fsum(gain)
        budget, objective = cost / bound, gain / scale
    else:
        scale = math.fsum(cost)
        budget, objective = gain / bound, cost / scale
    n = parent.size
    children = np.flatnonzero(parent >= 0)
    num_rows = 1 + children.size
    starts = np.concatenate([[0, n], n + 2 * np.arange(1, children.size + 1)])
    index = np.empty(n + 2 * children.size, dtype=np.int32)
    value = np.empty(n + 2 * children.size)
    index[:n] = np.arange(n)
    value[:n] = budget
    index[n::2] = children
    index[n + 1::2] = parent[children]
    value[n::2] = 1.0
    value[n + 1::2] = -1.0
    inf = highspy.kHighsInf
    if form == 'rate':
        row_lower = np.concatenate([[-inf], np.full(children.size, -inf)])
        row_upper = np.concatenate([[1.0], np.zeros(children.size)])
        sense = highspy.ObjSense.kMaximize
    else:
        row_lower = np.concatenate([[1.0], np.full(children.size, -inf)])
        row_upper = np.concatenate([[inf], np.zeros(children.size)])
        sense = highspy.ObjSense.kMinimize
    integrality = np.full(n, 1 if integral else 0, dtype=np.int32)
    return (n, num_rows, index.size, highspy.MatrixFormat.kRowwise, sense, 0.0,
            objective, np.zeros(n), np.ones(n), row_lower, row_upper,
            starts.astype(np.int32), index, value, integrality), scale


def _run_highs(model: tuple, *, time_limit: float, mip_rel_gap: float,
               warm_start: np.ndarray | None = None) -> tuple:
    """Solve a model with tight tolerances; return (status, x, objective, bound)."""
    # The bare binding: highspy.Highs() prints a banner to stdout when it is constructed.
    highs = highspy._core._Highs()
    highs.setOptionValue('output_flag', False)
    highs.setOptionValue('time_limit', float(time_limit))
    highs.setOptionValue('mip_rel_gap', float(mip_rel_gap))
    highs.setOptionValue('mip_abs_gap', 0.0)
    # HiGHS's smallest tolerances: deep nodes' scaled gains are far below the defaults.
    for tolerance in ('mip_feasibility_tolerance', 'primal_feasibility_tolerance',
                      'dual_feasibility_tolerance'):
        highs.setOptionValue(tolerance, 1e-10)
    highs.setOptionValue('small_matrix_value', 1e-12)
    status = highs.passModel(*model)
    if status == highspy.HighsStatus.kError:
        raise SolverError('HiGHS rejected the model')
    if warm_start is not None:
        solution = highspy.HighsSolution()
        solution.col_value = warm_start.astype(np.float64).tolist()
        highs.setSolution(solution)
    highs.run()
    model_status = highs.getModelStatus()
    info = highs.getInfo()
    has_solution = info.primal_solution_status == 2
    x = np.asarray(highs.getSolution().col_value) if has_solution else None
    integral = model[-1].any()
    bound = info.mip_dual_bound if integral else info.objective_function_value
    objective = info.objective_function_value if has_solution else None
    return _STATUS.get(model_status, model_status.name), x, objective, bound


def _repair(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray, chosen: np.ndarray,
            form: str, bound: float) -> np.ndarray:
    """Make a rounded solution a tree, and within its budget when tolerances let it slip."""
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


def solve_milp(tree: QuadTree, *, D=None, D_hat=None, max_leaves=None,
               time_limit: float = 60.0,
               mip_rel_gap: float = 1e-6, full: bool = False,
               start: np.ndarray | None = None) -> Abstraction:
    """
    Solve the rate or the relevance form of the MILP exactly.

    ``milp`` works on the informative core. An exact combinatorial solver
    (:class:`~ib_abstraction_ros.tree_knapsack.TreeKnapsack`: Lagrangian bounds, enumeration of the
    top levels and a bounded Pareto DP) proves the optimum within ``mip_rel_gap``, and its
    bound is the dual bound reported. On a core of up to 5,000 nodes it has half the time
    limit, and HiGHS solves the core MILP from its incumbent if that runs out; on a larger
    core, where HiGHS's set-up alone overruns the limit, it has all of it and returns its
    incumbent and bound on expiry.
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
    form, bound = _validate_budget(D, D_hat, max_leaves)
    node_cost = _node_costs(tree, max_leaves)
    if start is not None and (np.asarray(start).dtype != bool
                              or np.shape(start) != (tree.num_nodes,)):
        raise InputError(f'start must be a boolean mask of the {tree.num_nodes} interior nodes')
    if not time_limit > 0:
        raise InputError(f'time_limit must be > 0 seconds, got {time_limit!r}')
    if not mip_rel_gap >= 0:
        raise InputError(f'mip_rel_gap must be >= 0, got {mip_rel_gap!r}')
    method = 'milp-full' if full else 'milp'
    started = time.perf_counter()
    if full:
        ids = np.arange(tree.num_nodes)
        parent = tree.parents(ids)
    else:
        core = informative_core(tree)
        ids, parent = core.ids, core.parent
    cost, gain = node_cost[ids], tree.dIy[ids]
    total_gain = math.fsum(gain)
    if form == 'relevance':
        bound = _reachable_floor(tree, bound, total_gain)
    chosen = np.zeros(ids.size, dtype=bool)
    status, dual_bound = 'optimal', None
    if ids.size and total_gain > 0 and bound > 0:
        warm_start, fast_bound = None, None
        if not full:
            # The exact combinatorial solver first. On a small core it gets a share of the
            # time and HiGHS goes on from its incumbent if that runs out; on a large one HiGHS
            # would overrun the time limit in its set-up, so the solver gets all of it.
            share = _EXACT_SHARE if ids.size <= _HIGHS_FALLBACK_NODES else 1.0
            exact = TreeKnapsack(cost, gain, parent).solve(
                form, bound, deadline=time.monotonic() + share * time_limit,
                rel_gap=mip_rel_gap, start=None if start is None else np.asarray(start)[ids])
            if exact.optimal:
                chosen, dual_bound = exact.chosen, exact.bound
            elif share < 1.0:
                warm_start, fast_bound = exact.chosen, exact.bound
            else:
                status, chosen, dual_bound = 'time_limit', exact.chosen, exact.bound
        if dual_bound is None:
            remaining = max(time_limit - (time.perf_counter() - started), _MIN_HIGHS_SECONDS)
            status, chosen, dual_bound = _solve_highs(cost, gain, parent, form, bound,
                                                      remaining, mip_rel_gap, warm_start)
            if fast_bound is not None:
                dual_bound = min(dual_bound, fast_bound) if form == 'rate' else \
                    max(dual_bound, fast_bound)
    elif form == 'relevance' and bound > 0:
        chosen[:] = True
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    expanded[ids[chosen]] = True
    if dual_bound is None:
        dual_bound = math.fsum(gain[chosen]) if form == 'rate' else math.fsum(cost[chosen])
    return _finish(tree, expanded, method=method, status=status, form=form,
                   dual_bound=dual_bound, seconds=time.perf_counter() - started)


def _solve_highs(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray, form: str,
                 bound: float, time_limit: float, mip_rel_gap: float,
                 warm_start: np.ndarray | None) -> tuple[str, np.ndarray, float]:
    """Solve the scaled tree MILP with HiGHS; return status, a checked tree and the bound."""
    model, scale = _precedence_model(cost, gain, parent, form, bound, True)
    status, x, _, scaled_bound = _run_highs(model, time_limit=time_limit,
                                            mip_rel_gap=mip_rel_gap, warm_start=warm_start)
    if status == 'infeasible':
        raise SolverError('HiGHS found the model infeasible')
    if x is not None:
        chosen = x > 0.5
    elif warm_start is not None:
        chosen = warm_start
    else:
        chosen = np.full(parent.size, form == 'relevance')
    chosen = _repair(cost, gain, parent, chosen, form, bound)
    if warm_start is not None:
        # Keep the better of HiGHS's tree and the one it was started from.
        value, start_value = (math.fsum(gain[chosen]), math.fsum(gain[warm_start])) \
            if form == 'rate' else (-math.fsum(cost[chosen]), -math.fsum(cost[warm_start]))
        if start_value > value:
            chosen = warm_start
    return status, chosen, scaled_bound * scale


def _lagrangian_tree(tree: QuadTree, price: float) -> np.ndarray:
    """Return the tree maximising z.dIy - price z.dIx, expanding only where Q > 0."""
    q_value = np.empty(tree.num_nodes)
    below = 0.0
    for level in range(tree.depth - 1, -1, -1):
        count = 1 << level
        q = tree.level_of(tree.dIy, level) - price * tree.level_of(tree.dIx, level) + below
        tree.level_of(q_value, level)[...] = q
        if level:
            below = np.maximum(q, 0.0).reshape(count // 2, 2, count // 2, 2).sum(axis=(1, 3))
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    parent_open = np.ones((1, 1), dtype=bool)
    for level in range(tree.depth):
        z = parent_open & (tree.level_of(q_value, level) > 0)
        tree.level_of(expanded, level)[...] = z
        parent_open = np.repeat(np.repeat(z, 2, axis=0), 2, axis=1)
    return expanded


def _lagrangian_tree_within(tree: QuadTree, form: str, bound: float) -> np.ndarray:
    """Return the best Q-tree search tree that meets a budget, by bisection on the price."""
    def meets(expanded):
        if form == 'rate':
            return math.fsum(tree.dIx[expanded]) <= bound
        return math.fsum(tree.dIy[expanded]) >= bound

    low, high = -_LOG_PRICE_RANGE, _LOG_PRICE_RANGE
    largest, smallest = _lagrangian_tree(tree, 0.0), _lagrangian_tree(tree, math.exp(high))
    if form == 'rate':
        if meets(largest):
            return largest
        best = smallest
    else:
        if meets(smallest):
            return smallest
        best = largest
    for _ in range(_BISECTIONS):
        middle = 0.5 * (low + high)
        expanded = _lagrangian_tree(tree, math.exp(middle))
        # A higher price gives a smaller tree: for the rate form search down towards the
        # cheapest price that still fits, for the relevance form up to the highest that does.
        if meets(expanded):
            best = expanded
            low, high = (low, middle) if form == 'rate' else (middle, high)
        else:
            low, high = (middle, high) if form == 'rate' else (low, middle)
    return best


def greedy_tree(tree: QuadTree, *, D=None, D_hat=None, max_leaves=None) -> Abstraction:
    """
    Return the greedy ratio tree: expand, best dIy / dIx first, what the budget allows.

    Of the core nodes whose parent is expanded, the one of the highest dIy / dIx on its path
    from the root is expanded next; a node that does not fit in D is skipped with its subtree
    (rate), and expansion stops once I_Y reaches D_hat (relevance). See
    :func:`~ib_abstraction_ros.tree_knapsack.greedy.ratio_greedy`. Every ``milp`` solve
    starts from this tree, so no ``milp`` result is worse.

    Parameters
    ----------
    tree : QuadTree
        The full tree with its gains.
    D, D_hat : float, optional
        The rate budget or the relevance floor, in nats.
    max_leaves : int, optional
        Or the leaf budget: at most so many leaves over the map.

    Returns
    -------
    Abstraction
        The tree, status ``feasible``. Its ``dual_bound`` is the fractional knapsack bound
        without the tree constraints, a relaxation.

    Raises
    ------
    InputError
        If the budget is out of range.
    SolverError
        If D_hat exceeds I(X;Y).

    """
    form, bound = _validate_budget(D, D_hat, max_leaves)
    started = time.perf_counter()
    core = informative_core(tree)
    cost = _node_costs(tree, max_leaves)[core.ids]
    if form == 'relevance':
        bound = _reachable_floor(tree, bound, math.fsum(core.gain))
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    expanded[core.ids[ratio_greedy(Tree(cost, core.gain, core.parent), form, bound)]] = True
    return _finish(tree, expanded, method='greedy', status='feasible', form=form,
                   dual_bound=fractional_bound(cost, core.gain, form, bound),
                   seconds=time.perf_counter() - started)


def qtree_search(tree: QuadTree, beta=None, *, D=None, D_hat=None) -> Abstraction:
    """
    Maximise I_Y - I_X / beta over pruned trees by the bottom-up Q recursion.

    Q(t) = dIy(t) - dIx(t) / beta + sum over children of max(0, Q(t')), and a node is expanded
    when Q > 0 and its parent is expanded (Larsson et al. 2020). Given a budget instead of
    beta, it returns the Q-tree search tree, over all beta, that is best within the budget.

    Parameters
    ----------
    tree : QuadTree
        The full tree with its gains.
    beta : float, optional
        The trade-off parameter, > 0; ``inf`` keeps all of I(X;Y).
    D, D_hat : float, optional
        Without beta: the rate budget or the relevance floor the tree must meet.

    Returns
    -------
    Abstraction
        The Lagrangian-optimal tree. Its objective is ``I_Y - I_X / beta`` for a beta, and
        the solved form's objective for a budget.

    Raises
    ------
    InputError
        If beta is not > 0, or neither beta nor exactly one budget is given.
    SolverError
        If D_hat exceeds I(X;Y).

    """
    start = time.perf_counter()
    if beta is None:
        form, bound = _validate_budget(D, D_hat)
        if form == 'relevance':
            bound = _reachable_floor(tree, bound, math.fsum(tree.dIy[tree.informative]))
        expanded = _lagrangian_tree_within(tree, form, bound)
        return _finish(tree, expanded, method='qtree', status='optimal', form=form,
                       dual_bound=None, seconds=time.perf_counter() - start)
    try:
        beta = float(beta)
    except (TypeError, ValueError):
        raise InputError(f'beta must be a number > 0, got {beta!r}') from None
    if not beta > 0:
        raise InputError(f'beta must be > 0, got {beta!r}')
    result = _finish(tree, _lagrangian_tree(tree, 1.0 / beta), method='qtree',
                     status='optimal', form='rate', dual_bound=None,
                     seconds=time.perf_counter() - start)
    return dataclasses.replace(result, objective=result.I_Y - result.I_X / beta)


def convex_relaxation(tree: QuadTree, *, D=None, D_hat=None,
                      time_limit: float = 60.0) -> Abstraction:
    """
    Solve the LP relaxation z in [0, 1] with HiGHS and keep the nodes with z >= 0.5.

    The truncation follows the paper: because z_child <= z_parent holds in the LP, the nodes
    with z >= 0.5 form a tree. That tree may break the budget; its I_X and I_Y are reported.

    Parameters
    ----------
    tree : QuadTree
        The full tree with its gains.
    D, D_hat : float, optional
        Exactly one: the rate budget or the relevance floor, in nats.
    time_limit : float
        Seconds HiGHS may take.

    Returns
    -------
    Abstraction
        The truncated tree; ``dual_bound`` is the LP optimum in nats.

    Raises
    ------
    InputError
        If the budget is out of range.
    SolverError
        If D_hat exceeds I(X;Y) or HiGHS fails.

    """
    form, bound = _validate_budget(D, D_hat)
    start = time.perf_counter()
    core = informative_core(tree)
    total_gain = math.fsum(core.gain)
    if form == 'relevance':
        bound = _reachable_floor(tree, bound, total_gain)
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    status, lp_bound = 'optimal', 0.0
    if core.ids.size and total_gain > 0 and bound > 0:
        model, scale = _precedence_model(core.cost, core.gain, core.parent, form, bound, False)
        status, x, objective, _ = _run_highs(model, time_limit=time_limit, mip_rel_gap=0.0)
        if x is None:
            raise SolverError(f'HiGHS did not solve the relaxation: {status}')
        expanded[core.ids[x >= 0.5 - 1e-9]] = True
        lp_bound = objective * scale
    elif form == 'relevance' and bound > 0:
        expanded[core.ids] = True
    return _finish(tree, expanded, method='relaxation', status=status, form=form,
                   dual_bound=lp_bound, seconds=time.perf_counter() - start)


def solve(tree: QuadTree, *, D=None, D_hat=None, max_leaves=None, method: str = 'milp',
          beta=None,
          time_limit: float = 60.0, mip_rel_gap: float = 1e-6,
          start: np.ndarray | None = None) -> Abstraction:
    """
    Solve with any of :data:`METHODS`.

    Parameters
    ----------
    tree : QuadTree
        The full tree with its gains.
    D, D_hat : float, optional
        Exactly one of them and ``max_leaves``, except for ``qtree`` given ``beta``, which then
        ignores them.
    max_leaves : int, optional
        The leaf form's budget, for ``milp``, ``milp-full`` and ``greedy``.
    method : str
        ``milp``, ``milp-full``, ``qtree``, ``relaxation`` or ``greedy``.
    beta : float, optional
        Q-tree search's trade-off parameter.
    time_limit : float
        Seconds the solver may take.
    mip_rel_gap : float
        Relative gap tolerance of the MILP.
    start : numpy.ndarray, optional
        For ``milp``: the expanded mask of a tree to start from, as in :func:`solve_milp`.

    Returns
    -------
    Abstraction
        The solved tree.

    Raises
    ------
    InputError
        If the method or its arguments are invalid.

    """
    if method not in METHODS:
        raise InputError(f'unknown method {method!r}; choose one of {", ".join(METHODS)}')
    if max_leaves is not None and method not in ('milp', 'milp-full', 'greedy'):
        raise InputError(f'max_leaves is solved by milp, milp-full and greedy, not {method!r}')
    if method == 'qtree':
        if beta is None and D is None and D_hat is None:
            raise InputError('qtree needs beta, or a budget D or D_hat')
        return qtree_search(tree, beta, D=None if beta else D, D_hat=None if beta else D_hat)
    if method == 'relaxation':
        return convex_relaxation(tree, D=D, D_hat=D_hat, time_limit=time_limit)
    if method == 'greedy':
        return greedy_tree(tree, D=D, D_hat=D_hat, max_leaves=max_leaves)
    return solve_milp(tree, D=D, D_hat=D_hat, max_leaves=max_leaves, time_limit=time_limit,
                      mip_rel_gap=mip_rel_gap, full=method == 'milp-full', start=start)
