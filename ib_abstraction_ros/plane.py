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
The information plane: where the trees of each method lie in (I_X, I_Y).

A point is a dict, the schema of ``ib-abstraction plane --json``: ``method`` (``milp``,
``qtree``, ``relaxation`` or ``uniform``), ``I_X`` and ``I_Y`` in nats, the method's parameter
(``D`` in nats for ``milp`` and ``relaxation``, ``beta`` for ``qtree``, ``k`` for
``uniform``), ``num_leaves``, the number of leaves that overlap the map, and for the three
solvers their ``status``.

Uniform coarsening with block side 2^k cells, k = 0..L, is the baseline a ROS user would
otherwise reach for: the map resampled to a 2^k times coarser resolution. It is the pruned
tree that expands every interior node of levels 0..L-k-1, the full tree cut at level L - k.
k = 0 is the map itself (I_X = H(X), I_Y = I(X;Y)) and k = L the root alone (0, 0). Blocks
are aligned with the map's low corner, so where a side of the map is not a multiple of 2^k
the last blocks are cut short by the map's edge.
"""

import math

import numpy as np

from .errors import InputError
from .quadtree import level_offset, QuadTree
from .solvers import Abstraction, convex_relaxation, informative_core, qtree_search, solve

__all__ = [
    'COMPARISONS',
    'default_betas',
    'default_budgets',
    'dominance_pairs',
    'information_plane',
    'kept_share',
    'milp_curve',
    'qtree_points',
    'relaxation_points',
    'uniform_points',
    'uniform_tree',
]

COMPARISONS = ('qtree', 'relaxation', 'uniform')


def kept_share(i_y: float, i_xy: float) -> float:
    """Return I_Y / I(X;Y), the share of I(X;Y) a tree keeps; 1 on a map without any."""
    return i_y / i_xy if i_xy > 0 else 1.0


def _point(method: str, parameter: str, value, result: Abstraction) -> dict:
    """Return the plane point of a solver's result."""
    return {'method': method, parameter: value, 'I_X': result.I_X, 'I_Y': result.I_Y,
            'num_leaves': len(result.leaves), 'status': result.status}


def uniform_tree(tree: QuadTree, k: int) -> np.ndarray:
    """
    Return the tree of uniform coarsening to blocks of 2^k x 2^k cells.

    Parameters
    ----------
    tree : QuadTree
        The full tree of a map of depth L.
    k : int
        log2 of the block side, 0..L.

    Returns
    -------
    ndarray of bool
        z that expands every interior node of levels 0..L-k-1.

    Raises
    ------
    InputError
        If k is not an integer in 0..L.

    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) \
            or not 0 <= k <= tree.depth:
        raise InputError(f'k must be an integer in 0..{tree.depth}, got {k!r}')
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    expanded[:level_offset(tree.depth - int(k))] = True
    return expanded


def uniform_points(tree: QuadTree) -> list[dict]:
    """
    Return the plane points of uniform coarsening for k = 0..L.

    Parameters
    ----------
    tree : QuadTree
        The full tree.

    Returns
    -------
    list of dict
        One ``uniform`` point per block side 2^k, by increasing k.

    """
    points = []
    for k in range(tree.depth + 1):
        expanded = uniform_tree(tree, k)
        i_x, i_y = tree.information(expanded)
        points.append({'method': 'uniform', 'k': k, 'I_X': i_x, 'I_Y': i_y,
                       'num_leaves': len(tree.leaves(expanded))})
    return points


def default_budgets(tree: QuadTree, count: int) -> list[float]:
    """
    Return rate budgets for a dense sweep of the MILP.

    The budgets are evenly spaced from 0 to the cost of the whole informative core, beyond
    which every tree keeps all of I(X;Y), plus the cost of expanding the root, where the
    curve jumps.

    Parameters
    ----------
    tree : QuadTree
        The full tree.
    count : int
        Number of evenly spaced budgets, >= 0.

    Returns
    -------
    list of float
        Distinct budgets in nats, increasing.

    Raises
    ------
    InputError
        If count is negative.

    """
    if count < 0:
        raise InputError(f'the number of budgets must be >= 0, got {count}')
    total = math.fsum(informative_core(tree).cost)
    budgets = set(np.linspace(0.0, total, count).tolist())
    if tree.num_nodes and count:
        budgets.add(float(tree.dIx[0]))
    return sorted(budgets)


def default_betas(tree: QuadTree, count: int) -> list[float]:
    """
    Return trade-off parameters for a sweep of Q-tree search.

    Q-tree search expands no node when 1 / beta exceeds every node's ratio dIy / dIx, and the
    whole informative core when 1 / beta is below them all; the prices 1 / beta are spaced
    geometrically over that range, widened by a factor of two each way.

    Parameters
    ----------
    tree : QuadTree
        The full tree.
    count : int
        Number of values, >= 0.

    Returns
    -------
    list of float
        beta values, increasing; empty when no node has information.

    Raises
    ------
    InputError
        If count is negative.

    """
    if count < 0:
        raise InputError(f'the number of beta values must be >= 0, got {count}')
    core = informative_core(tree)
    useful = (core.cost > 0) & (core.gain > 0)
    if not useful.any() or count == 0:
        return []
    ratio = core.gain[useful] / core.cost[useful]
    return (1.0 / np.geomspace(2.0 * ratio.max(), 0.5 * ratio.min(), count)).tolist()


def milp_curve(tree: QuadTree, budgets, *, time_limit: float = 60.0,
               mip_rel_gap: float = 0.0) -> list[dict]:
    """
    Solve the rate-form MILP at each budget: the MILP's information-plane curve.

    Parameters
    ----------
    tree : QuadTree
        The full tree.
    budgets : iterable of float
        Rate budgets D in nats, >= 0; repeated values are solved once.
    time_limit : float
        Seconds each solve may take.
    mip_rel_gap : float
        Relative gap tolerance; 0 proves every point optimal, so that the curve is exact.

    Returns
    -------
    list of dict
        One ``milp`` point per distinct budget, by increasing D.

    """
    return [_point('milp', 'D', budget,
                   solve(tree, D=budget, time_limit=time_limit, mip_rel_gap=mip_rel_gap))
            for budget in sorted({float(budget) for budget in budgets})]


def qtree_points(tree: QuadTree, betas) -> list[dict]:
    """
    Return the distinct trees of Q-tree search over a sweep of beta.

    Parameters
    ----------
    tree : QuadTree
        The full tree.
    betas : iterable of float
        Trade-off parameters, > 0.

    Returns
    -------
    list of dict
        One ``qtree`` point per distinct (I_X, I_Y), with the smallest beta giving it.

    """
    points = {}
    for beta in sorted(float(beta) for beta in betas):
        point = _point('qtree', 'beta', beta, qtree_search(tree, beta))
        points.setdefault((point['I_X'], point['I_Y']), point)
    return list(points.values())


def relaxation_points(tree: QuadTree, budgets, *, time_limit: float = 60.0) -> list[dict]:
    """
    Return the trees of the convex relaxation, truncated at 0.5, over rate budgets.

    A truncated tree may exceed its budget: its I_X can be above D.

    Parameters
    ----------
    tree : QuadTree
        The full tree.
    budgets : iterable of float
        Rate budgets D in nats, >= 0.
    time_limit : float
        Seconds each LP may take.

    Returns
    -------
    list of dict
        One ``relaxation`` point per distinct budget, by increasing D.

    """
    return [_point('relaxation', 'D', budget,
                   convex_relaxation(tree, D=budget, time_limit=time_limit))
            for budget in sorted({float(budget) for budget in budgets})]


def dominance_pairs(points: list[dict]) -> list[tuple[dict, dict]]:
    """
    Pair every comparison point with the MILP point solved at its I_X.

    Parameters
    ----------
    points : list of dict
        Plane points, as from :func:`information_plane`.

    Returns
    -------
    list of tuple of dict
        (comparison point, ``milp`` point with D equal to its I_X), for every comparison point
        that has one, in the order of ``points``.

    """
    milp = {point['D']: point for point in points if point['method'] == 'milp'}
    return [(point, milp[point['I_X']]) for point in points
            if point['method'] != 'milp' and point['I_X'] in milp]


def information_plane(tree: QuadTree, *, methods=COMPARISONS, points: int = 41,
                      betas: int = 40, relaxations: int = 12, time_limit: float = 60.0,
                      mip_rel_gap: float = 0.0) -> list[dict]:
    """
    Return the information-plane points of the MILP and the comparison methods.

    The MILP is swept over :func:`default_budgets` and solved once more at the I_X of every
    comparison point, so that each comparison point has an MILP point at its rate: see
    :func:`dominance_pairs`.

    Parameters
    ----------
    tree : QuadTree
        The full tree.
    methods : iterable of str
        The comparison methods, a subset of :data:`COMPARISONS`.
    points : int
        Evenly spaced budgets of the dense MILP sweep.
    betas : int
        beta values of the Q-tree search sweep, see :func:`default_betas`.
    relaxations : int
        Budgets of the relaxation sweep, evenly spaced over (0, cost of the informative core].
    time_limit : float
        Seconds each solve may take.
    mip_rel_gap : float
        Relative gap tolerance of the MILP solves.

    Returns
    -------
    list of dict
        The ``milp`` points by increasing D, then the ``qtree``, ``relaxation`` and
        ``uniform`` points.

    Raises
    ------
    InputError
        If a method is unknown or a count negative.

    """
    methods = tuple(methods)
    unknown = sorted(set(methods) - set(COMPARISONS))
    if unknown:
        raise InputError(f'unknown comparison method {unknown[0]!r}; choose from '
                         f'{", ".join(COMPARISONS)}')
    if relaxations < 0:
        raise InputError(f'the number of relaxation budgets must be >= 0, got {relaxations}')
    others = []
    if 'qtree' in methods:
        others += qtree_points(tree, default_betas(tree, betas))
    if 'relaxation' in methods:
        total = math.fsum(informative_core(tree).cost)
        budgets = np.linspace(0.0, total, relaxations + 1)[1:] if total > 0 else []
        others += relaxation_points(tree, budgets, time_limit=time_limit)
    if 'uniform' in methods:
        others += uniform_points(tree)
    budgets = default_budgets(tree, points) + [point['I_X'] for point in others]
    curve = milp_curve(tree, budgets, time_limit=time_limit, mip_rel_gap=mip_rel_gap)
    return curve + others
