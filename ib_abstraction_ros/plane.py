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

The **tradeoff curve** (:func:`tradeoff_curve`) is the upper concave hull of the map's
information plane: the trees that maximise ``I(T;Y) - lambda I(T;X)`` for some multiplier
lambda > 0, found exactly by the Lagrangian recursion on the informative core. Each is
rate-optimal at its own budget: the MILP at ``D = I_X`` of a point keeps exactly its I_Y.
"""

import dataclasses
import math
import time

import numpy as np

from .errors import InputError
from .quadtree import QuadTree
from .solvers import Abstraction, convex_relaxation, informative_core, qtree_search, solve
from .solvers.tree_knapsack import TreeKnapsack
from .summation import cumulative_fsums

__all__ = [
    'COMPARISONS',
    'TRADEOFF_COLUMNS',
    'default_betas',
    'default_budgets',
    'dominance_pairs',
    'information_plane',
    'kept_share',
    'milp_curve',
    'qtree_points',
    'relaxation_points',
    'tradeoff_curve',
    'uniform_points',
    'uniform_tree',
]

COMPARISONS = ('qtree', 'relaxation', 'uniform')

# The columns of a tradeoff curve: rate and relevant information in nats, leaves on the map.
TRADEOFF_COLUMNS = ('I_X', 'I_Y', 'leaves')

# Relative margin by which a Lagrangian tree must beat a chord to be a new hull vertex.
_HULL_TOLERANCE = 1e-12
# The most entries (core nodes x prices) of the tables of a batch of Lagrangian trees.
_BATCH_ENTRIES = 1 << 22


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
    expanded[:tree.offsets[tree.depth - int(k)]] = True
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
               mip_rel_gap: float = 0.0, workers: int = 2) -> list[dict]:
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
    workers : int
        The most processes each solve may use at once, as in
        :func:`~ib_abstraction_ros.solvers.solve_milp`.

    Returns
    -------
    list of dict
        One ``milp`` point per distinct budget, by increasing D.

    """
    return [_point('milp', 'D', budget,
                   solve(tree, D=budget, time_limit=time_limit, mip_rel_gap=mip_rel_gap,
                         workers=workers))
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
                      mip_rel_gap: float = 0.0, workers: int = 2) -> list[dict]:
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
    workers : int
        The most processes each MILP solve may use at once.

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
    curve = milp_curve(tree, budgets, time_limit=time_limit, mip_rel_gap=mip_rel_gap,
                       workers=workers)
    return curve + others


@dataclasses.dataclass(frozen=True)
class _Core:
    """The informative core with its exact Lagrangian solver and each node's leaf count."""

    cost: np.ndarray
    gain: np.ndarray
    solver: TreeKnapsack
    # One less than the number of a node's children that overlap the map.
    extra_leaves: np.ndarray


def _core(tree: QuadTree) -> _Core:
    """Return the informative core of a tree, ready for the Lagrangian recursion."""
    core = informative_core(tree)
    level, row, col = tree.coordinates(core.ids)
    height, width = tree.shape
    child = np.left_shift(1, tree.depth - level - 1)
    rows = (2 * row * child < height).astype(np.int64) + ((2 * row + 1) * child < height)
    cols = (2 * col * child < width).astype(np.int64) + ((2 * col + 1) * child < width)
    solver = TreeKnapsack(core.cost, core.gain, core.parent) if core.ids.size else None
    return _Core(cost=core.cost, gain=core.gain, solver=solver, extra_leaves=rows * cols - 1)


def _past(deadline: float | None) -> bool:
    """Return whether a ``time.monotonic()`` deadline has passed."""
    return deadline is not None and time.monotonic() > deadline


def _lagrangian_batches(core: _Core, prices: np.ndarray, deadline: float | None = None):
    """
    Yield the Lagrangian sets of the prices, (first price's index, sets), a batch at a time.

    A batch's tables take at most :data:`_BATCH_ENTRIES` entries; none starts past deadline.
    """
    width = max(1, _BATCH_ENTRIES // core.cost.size)
    for begin in range(0, prices.size, width):
        if _past(deadline):
            return
        yield begin, core.solver.lagrangian_sets(prices[begin:begin + width])


def _approximate_points(core: _Core, prices: np.ndarray,
                        deadline: float | None = None) -> np.ndarray:
    """Return (I_X, I_Y, leaves) of the trees maximising z.dIy - price z.dIx, summed in float64."""
    points = np.full((prices.size, 3), np.nan)
    for begin, take in _lagrangian_batches(core, prices, deadline):
        chosen = take.T.astype(np.float64)
        points[begin:begin + take.shape[1]] = np.column_stack(
            (chosen @ core.cost, chosen @ core.gain, 1.0 + chosen @ core.extra_leaves))
    return points


def _exact_points(core: _Core, prices: np.ndarray) -> list[tuple[float, float, float]]:
    """
    Return (I_X, I_Y, leaves) of the Lagrangian trees of the prices, sums exactly rounded.

    The trees are nested, larger as the price falls (Q falls with it, rounding included):
    a node first chosen at the j-th highest price is in the trees of that price and the lower
    ones, so one exact pass sums them all (:func:`.summation.cumulative_fsums`).
    """
    prices = np.sort(prices)[::-1]
    first = np.zeros(core.cost.size, np.int64)    # the trees a node is not in: the first it is
    for _, take in _lagrangian_batches(core, prices):
        first += take.shape[1] - take.sum(axis=1)
    count = prices.size
    leaves = 1 + np.cumsum(np.bincount(first, weights=core.extra_leaves, minlength=count + 1))
    return list(zip(cumulative_fsums(core.cost, first, count),
                    cumulative_fsums(core.gain, first, count), leaves[:count].tolist()))


def _hull_prices(core: _Core, room: int, deadline: float | None) -> np.ndarray:
    """
    Return the prices of the whole core (0) and of up to room more hull vertices.

    Chord refinement, a round at a time: the longest chords, in the plane normalised by its
    extent, are refined at once, each by the Lagrangian tree at its slope, a new vertex if it
    lies above the chord.
    """
    root, whole = np.array([0.0, 0.0, 1.0]), _approximate_points(core, np.zeros(1))[0]
    scale = np.maximum(whole[:2], 1e-300)
    prices, chords = [0.0], [(root, whole)]
    while chords and room > 0 and not _past(deadline):
        chords.sort(key=lambda chord: -float(np.sum(((chord[1] - chord[0])[:2] / scale) ** 2)))
        batch, chords = chords[:room], chords[room:]
        slopes = np.array([(high[1] - low[1]) / (high[0] - low[0]) for low, high in batch])
        middles = _approximate_points(core, slopes, deadline)
        for (low, high), slope, middle in zip(batch, slopes, middles):
            margin = _HULL_TOLERANCE * (high[1] + slope * high[0])
            if not (low[0] < middle[0] < high[0]
                    and middle[1] - slope * middle[0] > low[1] - slope * low[0] + margin):
                continue      # a hull edge, or a chord the deadline left
            prices.append(float(slope))
            room -= 1
            chords += [(a, b) for a, b in ((low, middle), (middle, high))
                       if b[0] > a[0] and b[1] > a[1]]
    return np.array(prices)


def tradeoff_curve(tree: QuadTree, max_points: int = 256,
                   deadline: float | None = None) -> np.ndarray:
    """
    Return the vertices of the upper concave hull of a tree's information plane.

    The vertices are found by chord refinement: between two known vertices, the Lagrangian
    tree at the chord's slope is a new vertex if it lies above the chord, and the chord is a
    hull edge otherwise. The longest chords are refined first, as many at once as there is
    room for, in one pass over the tree. Every vertex is the tree that maximises
    ``z.dIy - lambda z.dIx`` for some lambda > 0, so no tree of rate at most its I_X keeps
    more relevant information: the MILP at ``D = I_X`` keeps exactly its I_Y. Between two
    vertices the MILP's optimum lies between the lower vertex's I_Y and the chord.

    Parameters
    ----------
    tree : QuadTree
        The full tree with its gains.
    max_points : int
        The most points returned, >= 2; the longest chords are refined first.
    deadline : float, optional
        A ``time.monotonic()`` time after which no chord is refined further.

    Returns
    -------
    numpy.ndarray
        ``float64`` (n, 3), columns :data:`TRADEOFF_COLUMNS`: I_X and I_Y in nats, exactly
        rounded sums, and the number of leaves that overlap the map, by increasing I_X and
        I_Y. The first row is the root alone, ``(0, 0, 1)``; then come the hull's vertices, the
        last of them the whole informative core, which keeps all of I(X;Y); the last row is the
        full tree, ``(H(X), I(X;Y), H W)``. Rows are distinct.

    Raises
    ------
    InputError
        If max_points < 2.

    """
    if max_points < 2:
        raise InputError(f'max_points must be at least 2, got {max_points!r}')
    height, width = tree.shape
    points, full = [(0.0, 0.0, 1.0)], (tree.H_X, tree.I_XY, float(height * width))
    informative = _core(tree)
    if informative.cost.size and tree.I_XY > 0:
        vertices = _exact_points(informative, _hull_prices(informative, max_points - 3, deadline))
        points += dict.fromkeys(vertices)      # in order, a vertex found twice once
        core = points[-1]
        # The sums of the core are exact; H(X) and I(X;Y) may differ from them by rounding.
        full = (max(tree.H_X, core[0]), core[1], full[2])
    if full != points[-1]:
        points.append(full)
    return np.array(points, dtype=np.float64).reshape(-1, len(TRADEOFF_COLUMNS))
