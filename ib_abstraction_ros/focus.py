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
A robot-centred focus: the weight over the map that makes the leaves fine near a robot.

The focus is a weight over the map's cells that follows a robot,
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

All arrays follow the ``nav_msgs/OccupancyGrid`` convention: row index = y, cell (0, 0) at
the map origin. This module uses no ROS: numpy and the package's core only.
"""

import dataclasses
import math

import numpy as np

from .errors import InputError
from .quadtree import QuadTree

__all__ = [
    'focus_tree',
    'focus_weights',
    'grid_point',
]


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
