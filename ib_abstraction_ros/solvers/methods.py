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

"""The solvers by name: :data:`METHODS` and :func:`solve`."""

import numpy as np

from .abstraction import Abstraction
from .baselines import convex_relaxation, qtree_search
from .greedy import greedy_tree
from .milp import solve_milp
from .stability import Budget, checked_stability, Limits, stable_choice, STABLE_METHODS
from .tree_knapsack.inputs import checked_workers
from ..errors import InputError
from ..quadtree import QuadTree

__all__ = ['METHODS', 'solve']

METHODS = ('milp', 'milp-full', 'qtree', 'relaxation', 'greedy')


def solve(tree: QuadTree, *, D=None, D_hat=None, max_leaves=None, method: str = 'milp',
          beta=None,
          time_limit: float = 60.0, mip_rel_gap: float = 1e-6,
          start: np.ndarray | None = None, workers: int = 2,
          previous: Abstraction | None = None, stability: float = 0.0) -> Abstraction:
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
    workers : int
        For ``milp``: the most processes its exact solver may use at once, as in
        :func:`solve_milp`; an integer >= 1 whatever the method.
    previous : Abstraction, optional
        For ``milp`` and ``milp-full``: the last abstraction of a map of the same shape, kept
        if it stays within ``stability`` of the optimum (:mod:`.stability`).
    stability : float
        The relative loss of the objective, in [0, 1), that buys keeping ``previous`` or a
        tree that changes few of its leaves; 0 (the default) returns the optimum.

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
    workers = checked_workers(workers)
    stability = checked_stability(stability, previous, tree)
    if stability and method not in STABLE_METHODS:
        raise InputError(f'stability is for milp and milp-full, not {method!r}')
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
    optimum = solve_milp(tree, D=D, D_hat=D_hat, max_leaves=max_leaves, time_limit=time_limit,
                         mip_rel_gap=mip_rel_gap, full=method == 'milp-full', start=start,
                         workers=workers)
    if previous is None or not stability:
        return optimum
    return stable_choice(optimum, previous, stability,
                         Budget.of(D=D, D_hat=D_hat, max_leaves=max_leaves),
                         Limits(time_limit, mip_rel_gap, workers))
