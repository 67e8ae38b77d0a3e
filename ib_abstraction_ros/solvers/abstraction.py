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
What every solver returns: an :class:`Abstraction`, made by :func:`make_abstraction`.

Each solver keeps its tree within the budget by exactly rounded sums; :func:`make_abstraction`
then makes it minimal (no expanded node's expanded subtree adds zero relevant information) and
checks that it is closed under ancestors.
"""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import SolverError
from ..quadtree import Leaves, QuadTree, reduce_to_parents

__all__ = ['Abstraction', 'make_abstraction', 'StabilityReport']


class StabilityReport(NamedTuple):
    """
    What the stability rule chose for a map.

    Attributes
    ----------
    outcome : str
        ``kept``, ``near`` or ``optimum`` (see :mod:`~ib_abstraction_ros.solvers.stability`).
    loss : float
        The relative loss of the tree chosen against the bound on the new optimum.
    leaves_changed : int
        The leaves of the tree chosen that are not leaves of the last tree.
    last_loss : float or None
        The last tree's loss on the new map; None where it misses the budget.

    """

    outcome: str
    loss: float
    leaves_changed: int
    last_loss: float | None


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
        One of :data:`~ib_abstraction_ros.solvers.METHODS`.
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
    stability : StabilityReport or None
        Given a previous abstraction and a stability > 0 (:func:`.methods.solve`): whether the
        last tree was kept, repaired or replaced by the optimum (:mod:`.stability`), and what
        that lost.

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
    stability: StabilityReport | None = None


def _minimal(tree: QuadTree, expanded: np.ndarray) -> np.ndarray:
    """Drop every expanded node whose expanded subtree adds zero relevant information."""
    useful = np.zeros(tree.num_nodes, dtype=bool)
    below = False
    for level in range(tree.depth - 1, -1, -1):
        here = tree.level_of(expanded, level) & ((tree.level_of(tree.dIy, level) > 0) | below)
        tree.level_of(useful, level)[...] = here
        below = reduce_to_parents(np.logical_or, here, False)
    return useful


def make_abstraction(tree: QuadTree, expanded: np.ndarray, *, method: str, status: str, form: str,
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
