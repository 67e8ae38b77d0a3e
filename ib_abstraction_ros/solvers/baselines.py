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

"""The paper's baselines: Q-tree search (Larsson et al. 2020) and the truncated LP relaxation."""

import dataclasses
import math
import time

import numpy as np

from .abstraction import Abstraction, make_abstraction
from .highs import precedence_model, run_highs
from .problem import informative_core, reachable_budget, reachable_floor, validate_budget
from ..errors import InputError, SolverError
from ..quadtree import QuadTree, reduce_to_parents

__all__ = ['convex_relaxation', 'qtree_search']

# Q-tree search for a budget bisects log(1 / beta) over this range.
_LOG_PRICE_RANGE = 40.0
_BISECTIONS = 60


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
        form, bound = validate_budget(D, D_hat)
        if form == 'relevance':
            bound = reachable_floor(tree, bound, math.fsum(tree.dIy[tree.informative]))
        else:
            bound = reachable_budget(bound, math.fsum(tree.dIx[tree.informative]))
        expanded = _lagrangian_tree_within(tree, form, bound)
        return make_abstraction(tree, expanded, method='qtree', status='optimal', form=form,
                                dual_bound=None, seconds=time.perf_counter() - start)
    try:
        beta = float(beta)
    except (TypeError, ValueError):
        raise InputError(f'beta must be a number > 0, got {beta!r}') from None
    if not beta > 0:
        raise InputError(f'beta must be > 0, got {beta!r}')
    result = make_abstraction(tree, _lagrangian_tree(tree, 1.0 / beta), method='qtree',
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
    form, bound = validate_budget(D, D_hat)
    start = time.perf_counter()
    core = informative_core(tree)
    total_gain = math.fsum(core.gain)
    if form == 'relevance':
        bound = reachable_floor(tree, bound, total_gain)
    else:
        bound = reachable_budget(bound, math.fsum(core.cost))
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    status, lp_bound = 'optimal', 0.0
    if core.ids.size and total_gain > 0 and bound > 0:
        model, scale = precedence_model(core.cost, core.gain, core.parent, form, bound, False)
        status, x, objective, _ = run_highs(model, time_limit=time_limit, mip_rel_gap=0.0)
        if x is None:
            raise SolverError(f'HiGHS did not solve the relaxation: {status}')
        expanded[core.ids[x >= 0.5 - 1e-9]] = True
        lp_bound = objective * scale
    elif form == 'relevance' and bound > 0:
        expanded[core.ids] = True
    return make_abstraction(tree, expanded, method='relaxation', status=status, form=form,
                            dual_bound=lp_bound, seconds=time.perf_counter() - start)


def _lagrangian_tree(tree: QuadTree, price: float) -> np.ndarray:
    """Return the tree maximising z.dIy - price z.dIx, expanding only where Q > 0."""
    q_value = np.empty(tree.num_nodes)
    below = 0.0
    for level in range(tree.depth - 1, -1, -1):
        q = tree.level_of(tree.dIy, level) - price * tree.level_of(tree.dIx, level) + below
        tree.level_of(q_value, level)[...] = q
        below = reduce_to_parents(np.add, np.maximum(q, 0.0), 0.0)
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    parent_open = np.ones((1, 1), dtype=bool)
    for level in range(tree.depth):
        z = parent_open & (tree.level_of(q_value, level) > 0)
        tree.level_of(expanded, level)[...] = z
        if level < tree.depth - 1:
            parent_open = tree.to_children(z, level)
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
