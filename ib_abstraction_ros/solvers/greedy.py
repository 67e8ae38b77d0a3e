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

"""The greedy ratio tree, the incumbent every ``milp`` solve starts from."""

import math
import time

import numpy as np

from .abstraction import Abstraction, make_abstraction
from .problem import informative_core, node_costs, reachable_budget, reachable_floor
from .problem import validate_budget
from .tree_knapsack.greedy import fractional_bound, ratio_greedy
from .tree_knapsack.levels import Tree
from ..quadtree import QuadTree

__all__ = ['greedy_tree']


def greedy_tree(tree: QuadTree, *, D=None, D_hat=None, max_leaves=None) -> Abstraction:
    """
    Return the greedy ratio tree: expand, best dIy / dIx first, what the budget allows.

    Of the core nodes whose parent is expanded, the one of the highest dIy / dIx on its path
    from the root is expanded next; a node that does not fit in D is skipped with its subtree
    (rate), and expansion stops once I_Y reaches D_hat (relevance). See
    :func:`~ib_abstraction_ros.solvers.tree_knapsack.greedy.ratio_greedy`. Every ``milp``
    solve starts from this tree, so no ``milp`` result is worse.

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
    form, bound = validate_budget(D, D_hat, max_leaves)
    started = time.perf_counter()
    core = informative_core(tree)
    cost = node_costs(tree, max_leaves, core.ids)
    if form == 'relevance':
        bound = reachable_floor(tree, bound, math.fsum(core.gain))
    else:
        bound = reachable_budget(bound, math.fsum(cost))
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    if core.ids.size:       # a map without information has an empty core and the root leaf
        expanded[core.ids[ratio_greedy(Tree(cost, core.gain, core.parent), form, bound)]] = True
    return make_abstraction(tree, expanded, method='greedy', status='feasible', form=form,
                            dual_bound=fractional_bound(cost, core.gain, form, bound),
                            seconds=time.perf_counter() - started)
