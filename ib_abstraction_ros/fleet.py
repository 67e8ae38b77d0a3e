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
What a fleet needs of one map: a robot-centred focus and the map's tradeoff curve.

The **focus** is a weight over the map's cells that follows a robot,
``w(x) = exp(-|x - robot|^2 / (2 sigma^2)) + floor``, with ``|x - robot|`` the distance in
metres from a cell's centre to the robot and ``floor`` relative to the peak of 1, so that no
cell is weightless. :func:`focus_tree` builds the tree whose relevant information
I(T;Y) is measured with cells drawn from the focus, ``p(x) ~ w(x) prior(x)``, while its rate
I(T;X) stays measured with the map's own prior (uniform, or the ``ignore`` policy's weights).
The exact solvers then keep the occupancy information that matters around the robot within
a rate that still measures the size of the tree, which gives leaves that are fine near the
robot and coarse far from it. Weighting the rate by the focus as well, the information
bottleneck with that p(x) throughout, would not: a node's dIx and dIy both scale with its
mass, so far-away splits become as cheap as they become uninformative, and their ratio,
which decides the tree, does not change.

The **tradeoff curve** (:func:`tradeoff_curve`) is the upper concave hull of the map's
information plane: the trees that maximise ``I(T;Y) - lambda I(T;X)`` for some multiplier
lambda > 0, found exactly by the Lagrangian recursion on the informative core. Each is
rate-optimal at its own budget: the MILP at ``D = I_X`` of a point keeps exactly its I_Y.

All arrays follow the ``nav_msgs/OccupancyGrid`` convention: row index = y, cell (0, 0) at
the map origin. This module uses no ROS: numpy and the package's core only.
"""

import dataclasses
import heapq
import math
import time

import numpy as np

from .errors import InputError
from .quadtree import QuadTree
from .solvers import informative_core
from .solvers.tree_knapsack import TreeKnapsack

__all__ = [
    'TRADEOFF_COLUMNS',
    'focus_tree',
    'focus_weights',
    'grid_point',
    'tradeoff_curve',
]

# The columns of a tradeoff curve: rate and relevant information in nats, leaves on the map.
TRADEOFF_COLUMNS = ('I_X', 'I_Y', 'leaves')

# Relative margin by which a Lagrangian tree must beat a chord to be a new hull vertex.
_HULL_TOLERANCE = 1e-12


def grid_point(point, origin_position, origin_orientation) -> tuple[float, float]:
    """
    Return a point of the map's frame in the grid's own axes, metres from its origin.

    Parameters
    ----------
    point : sequence of float
        (x, y) or (x, y, z) in the map's frame; z is 0 when left out.
    origin_position : sequence of float
        (x, y, z) of the grid origin (the lower-left corner of cell (0, 0)).
    origin_orientation : sequence of float
        The origin's orientation as a unit quaternion (x, y, z, w).

    Returns
    -------
    tuple of float
        (u, v): metres along the grid's columns and rows; cell (row, col) spans
        ``col * resolution <= u < (col + 1) * resolution`` and likewise v.

    Raises
    ------
    InputError
        If a value is not finite, the quaternion is zero or the point, in the grid's axes,
        is beyond the range of doubles.

    """
    point = np.asarray(tuple(point) + (0.0,) * (3 - len(point)), dtype=np.float64)[:3]
    origin = np.asarray(origin_position, dtype=np.float64)
    qx, qy, qz, qw = (float(value) for value in origin_orientation)
    values = np.concatenate([point, origin, [qx, qy, qz, qw]])
    if not np.isfinite(values).all():
        raise InputError(f'the point {tuple(point)} and the grid origin must be finite')
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if norm == 0.0:
        raise InputError('the grid origin orientation is a zero quaternion')
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    # The rotation matrix of the quaternion; its transpose takes the map frame to the grid's.
    rotation = np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ])
    with np.errstate(over='ignore', invalid='ignore'):
        local = rotation.T @ (point - origin)
    if not np.isfinite(local[:2]).all():
        raise InputError(f'the point {tuple(point)} lies beyond the range of doubles in the '
                         'grid axes')
    return float(local[0]), float(local[1])


def focus_weights(shape, resolution: float, focus, sigma: float,
                  floor: float) -> np.ndarray:
    """
    Return the focus weight of every cell of a grid, the largest 1.

    Parameters
    ----------
    shape : tuple of int
        (H, W) of the grid.
    resolution : float
        Metres per cell, > 0.
    focus : sequence of float
        (u, v), the robot in the grid's own axes (see :func:`grid_point`), metres.
    sigma : float
        The focus radius in metres, > 0.
    floor : float
        The weight every cell has at least, >= 0, relative to the peak of 1.

    Returns
    -------
    numpy.ndarray
        ``float64`` (H, W): ``w = exp(-d^2 / (2 sigma^2)) + floor`` divided by its largest
        value, d the distance in metres from the cell's centre,
        ``((col + 0.5) res, (row + 0.5) res)``, to the focus. Only the ratios of the weights
        matter (:func:`focus_tree` normalises them), and they are computed from the cell
        nearest the focus, so that no focus however far and no floor however small (0
        included) makes them all vanish: with floor 0, the Gaussian as seen from that cell.

    Raises
    ------
    InputError
        If an argument is out of range.

    """
    height, width = (int(side) for side in shape)
    if height < 1 or width < 1:
        raise InputError(f'the grid must have H, W >= 1, got {shape}')
    if not (math.isfinite(resolution) and resolution > 0):
        raise InputError(f'the resolution must be a positive finite number, got {resolution!r}')
    if not (math.isfinite(sigma) and sigma > 0):
        raise InputError(f'focus_sigma must be a finite number > 0, got {sigma!r}')
    if not (math.isfinite(floor) and floor >= 0):
        raise InputError(f'focus_floor must be a finite number >= 0, got {floor!r}')
    u, v = (float(value) for value in focus)
    if not (math.isfinite(u) and math.isfinite(v)):
        raise InputError(f'the focus must be finite, got {(u, v)}')
    # The Gaussian is separable: one factor per axis, multiplied as an outer product.
    along_x, exponent_x = _relative_gaussian((np.arange(width) + 0.5) * resolution, u, sigma)
    along_y, exponent_y = _relative_gaussian((np.arange(height) + 0.5) * resolution, v, sigma)
    # w / max w = g_share * relative Gaussian + floor_share, the shares of the nearest
    # cell's Gaussian exp(-exponent) and of the floor in its weight, from their logs.
    if floor == 0.0:
        gaussian_share, floor_share = 1.0, 0.0
    else:
        log_ratio = -(exponent_x + exponent_y) - math.log(floor)
        gaussian_share, floor_share = _logistic(log_ratio), _logistic(-log_ratio)
    return gaussian_share * np.multiply.outer(along_y, along_x) + floor_share


def _relative_gaussian(centres: np.ndarray, focus: float,
                       sigma: float) -> tuple[np.ndarray, float]:
    """
    Return one axis of the focus Gaussian relative to its nearest centre, and its exponent.

    The first value is ``exp(-(d^2 - d_min^2) / (2 sigma^2))``, d = |centre - focus|: 1 at
    the nearest centre, 0 where it underflows, even for a focus at 1e308. The second is
    ``d_min^2 / (2 sigma^2)``, inf where it overflows.
    """
    distance = np.abs(centres - focus)
    nearest = float(distance.min())
    with np.errstate(over='ignore', invalid='ignore'):
        exponent = (distance - nearest) / sigma * ((distance + nearest) / (2.0 * sigma))
        relative = np.where(distance == nearest, 1.0, np.exp(-exponent))
        nearest_exponent = float(np.float64(nearest / sigma) ** 2 / 2.0)
    return relative, nearest_exponent


def _logistic(value: float) -> float:
    """Return 1 / (1 + exp(-value)), 0 or 1 where exp overflows."""
    if value < -700.0:
        return math.exp(value)
    return 1.0 / (1.0 + math.exp(-value))


def focus_tree(p_occupied, prior, weights) -> QuadTree:
    """
    Return the full quadtree whose relevance is measured under the focus.

    Parameters
    ----------
    p_occupied : array_like
        p(y=1|x), (H, W), values in [0, 1].
    prior : array_like or None
        The map's prior p(x) (None for uniform), as from
        :func:`~ib_abstraction_ros.maps.occupancy_to_probability`; it measures the rate.
    weights : array_like
        The focus weight of every cell, (H, W), from :func:`focus_weights`; the relevance is
        measured with cells drawn from ``weights * prior``, normalised.

    Returns
    -------
    QuadTree
        The tree of ``p_occupied`` under ``prior`` (its masses, dIx and H_X), with dIy,
        ``informative`` and I_XY of the tree under ``weights * prior``. Its leaves, and so
        the values painted on the grid, keep the map's own mean occupancy.

    Raises
    ------
    InputError
        If an array has a wrong shape or values out of range, or the weighted prior is zero
        everywhere.

    """
    rate = QuadTree.from_grid(p_occupied, prior)
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != rate.shape:
        raise InputError(f'the focus weights have shape {weights.shape}, the map {rate.shape}')
    relevance = QuadTree.from_grid(p_occupied, weights * rate.mass[-1])
    return dataclasses.replace(rate, dIy=relevance.dIy, informative=relevance.informative,
                               I_XY=relevance.I_XY)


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


def _point(core: _Core, price: float) -> tuple[float, float, float]:
    """Return (I_X, I_Y, leaves) of the tree maximising z.dIy - price z.dIx."""
    chosen = core.solver.lagrangian_sets([price])[:, 0]
    return (math.fsum(core.cost[chosen]), math.fsum(core.gain[chosen]),
            float(1 + int(core.extra_leaves[chosen].sum())))


def tradeoff_curve(tree: QuadTree, max_points: int = 256,
                   deadline: float | None = None) -> np.ndarray:
    """
    Return the vertices of the upper concave hull of a tree's information plane.

    The vertices are found by chord refinement: between two known vertices, the Lagrangian
    tree at the chord's slope is a new vertex if it lies above the chord, and the chord is a
    hull edge otherwise. Every vertex is the tree that maximises ``z.dIy - lambda z.dIx`` for
    some lambda > 0, so no tree of rate at most its I_X keeps more relevant information: the
    MILP at ``D = I_X`` keeps exactly its I_Y. Between two vertices the MILP's optimum lies
    between the lower vertex's I_Y and the chord.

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
        ``float64`` (n, 3), columns :data:`TRADEOFF_COLUMNS`: I_X and I_Y in nats and the
        number of leaves that overlap the map, by increasing I_X and I_Y. The first row is
        the root alone, ``(0, 0, 1)``; then come the hull's vertices, the last of them the
        whole informative core, which keeps all of I(X;Y); the last row is the full tree,
        ``(H(X), I(X;Y), H W)``. Rows are distinct.

    Raises
    ------
    InputError
        If max_points < 2.

    """
    if max_points < 2:
        raise InputError(f'max_points must be at least 2, got {max_points!r}')
    height, width = tree.shape
    root = (0.0, 0.0, 1.0)
    informative = _core(tree)
    points, full = [root], (tree.H_X, tree.I_XY, float(height * width))
    if informative.cost.size and tree.I_XY > 0:
        core = _point(informative, 0.0)
        # The sums of the core are exact; H(X) and I(X;Y) may differ from them by rounding.
        full = (max(tree.H_X, core[0]), core[1], full[2])
        vertices = {root, core}
        # Refine the longest chord first, in the plane normalised by its extent.
        scale_x, scale_y = max(core[0], 1e-300), max(core[1], 1e-300)

        def chord(low, high):
            length = ((high[0] - low[0]) / scale_x) ** 2 + ((high[1] - low[1]) / scale_y) ** 2
            return (-length, low, high)

        chords = [chord(root, core)]
        while chords and len(vertices) + 1 < max_points:
            if deadline is not None and time.monotonic() > deadline:
                break
            _, low, high = heapq.heappop(chords)
            if not (high[0] > low[0] and high[1] > low[1]):
                continue
            slope = (high[1] - low[1]) / (high[0] - low[0])
            middle = _point(informative, slope)
            margin = _HULL_TOLERANCE * (high[1] + slope * high[0])
            if (low[0] < middle[0] < high[0]
                    and middle[1] - slope * middle[0] > low[1] - slope * low[0] + margin):
                vertices.add(middle)
                heapq.heappush(chords, chord(low, middle))
                heapq.heappush(chords, chord(middle, high))
        points = sorted(vertices)
    if full != points[-1]:
        points.append(full)
    return np.array(points, dtype=np.float64).reshape(-1, len(TRADEOFF_COLUMNS))
