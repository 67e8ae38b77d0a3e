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
The information-bottleneck tree problem: its three forms, their budgets and its informative core.

Rate form, eqs. (intLinProg1)-(intLinProg1_Cons3)::

    max z.dIy  s.t.  z.dIx <= D,  z_child <= z_parent,  z binary

Relevance form, eqs. (intLinProg2)-(intLinProg2_Cons3)::

    min z.dIx  s.t.  z.dIy >= D_hat,  z_child <= z_parent,  z binary

Leaf form: the rate form with the cost of a node the leaves its expansion adds, c(t) = (its
children that overlap the map) - 1, so that 1 + z.c is the number of leaves over the map::

    max z.dIy  s.t.  z.c <= max_leaves - 1,  z_child <= z_parent,  z binary

The costs are integers and non-negative, so the informative core stays exact: a subtree
with dIy = 0 adds no information at a cost >= 0, and a minimal optimal tree never expands it.
"""

from dataclasses import dataclass
import math

import numpy as np

from ..errors import InputError, SolverError
from ..quadtree import level_offset, QuadTree

__all__ = [
    'Core',
    'informative_core',
    'leaf_costs',
    'node_costs',
    'reachable_budget',
    'reachable_floor',
    'validate_budget',
]

# D_hat = I(X;Y) may come out of another summation order a few ulps above the tree's gain, and
# D = H(X) a few below the whole tree's cost.
_SUM_TOLERANCE = 1e-12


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


def leaf_costs(tree: QuadTree, ids: np.ndarray | None = None) -> np.ndarray:
    """
    Return c(t), the leaves each node's expansion adds: its children over the map, minus 1.

    Parameters
    ----------
    tree : QuadTree
        The full tree.
    ids : ndarray of int, optional
        The interior nodes wanted; all of them, by id, by default.

    Returns
    -------
    ndarray of float
        Integer costs, 0 to 3.

    """
    ids = np.arange(tree.num_nodes) if ids is None else np.asarray(ids, dtype=np.int64)
    level, row, col = tree.coordinates(ids)
    below = np.array([tree.level_shape(k + 1) for k in range(tree.depth)],
                     dtype=np.int64).reshape(-1, 2)
    across = np.minimum(below[level, 0] - 2 * row, 2) * np.minimum(below[level, 1] - 2 * col, 2)
    return (across - 1).astype(np.float64)


def node_costs(tree: QuadTree, max_leaves, ids: np.ndarray) -> np.ndarray:
    """Return the cost of nodes in the budget's form: dIx, or the leaves each adds."""
    return tree.dIx[ids] if max_leaves is None else leaf_costs(tree, ids)


def validate_budget(D, D_hat, max_leaves=None) -> tuple[str, float]:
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


def reachable_budget(bound: float, total_cost: float) -> float:
    """Return D, raised to the cost of the whole tree when it is rounding below it."""
    return total_cost if total_cost * (1 - _SUM_TOLERANCE) <= bound < total_cost else bound


def reachable_floor(tree: QuadTree, bound: float, total_gain: float) -> float:
    """Return D_hat, capped at the gain of the whole tree when it is rounding above it."""
    if bound > total_gain * (1 + _SUM_TOLERANCE):
        digits = 6          # or as many as it takes to tell the two apart
        while digits < 17 and f'{bound:.{digits}g}' == f'{tree.I_XY:.{digits}g}':
            digits += 1
        raise SolverError(f'the relevance floor D_hat = {bound:.{digits}g} nats exceeds the '
                          f'information of the map, I(X;Y) = {tree.I_XY:.{digits}g} nats')
    return min(bound, total_gain)
