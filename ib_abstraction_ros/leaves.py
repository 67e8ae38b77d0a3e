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
The leaves of a pruned quadtree, and the occupancy grid they paint.

:class:`Leaves` is what :meth:`~ib_abstraction_ros.quadtree.QuadTree.leaves` returns;
:func:`leaf_occupancy` and :func:`paint_leaves` give the values of the painted
``nav_msgs/OccupancyGrid``. All three are public in :mod:`ib_abstraction_ros.quadtree`.
"""

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .information import mutual_information

__all__ = ['Leaves', 'leaf_occupancy', 'paint_leaves']


@dataclass(frozen=True, eq=False)
class Leaves:
    """
    The leaves N_leaf(T) of a pruned tree that overlap the map.

    Leaves wholly in the padding are left out: they hold no cell of the map. Arrays are
    ordered by level, then row-major.

    Attributes
    ----------
    shape : tuple of int
        (H, W) of the map.
    depth : int
        L, the depth of the full tree.
    level : ndarray of int
        Tree level k of each leaf.
    row, col : ndarray of int
        Low corner of each leaf in padded-square cells.
    size : ndarray of int
        Side of each leaf in cells, ``2^(L - k)``.
    mass : ndarray of float
        p(t).
    occupied : ndarray of float
        p(t, y=1).

    """

    shape: tuple[int, int]
    depth: int
    level: np.ndarray
    row: np.ndarray
    col: np.ndarray
    size: np.ndarray
    mass: np.ndarray
    occupied: np.ndarray

    def __len__(self) -> int:
        """Return the number of leaves."""
        return int(self.level.size)

    @property
    def p_occupied(self) -> np.ndarray:
        """Return p(y=1|t), NaN for leaves of zero mass."""
        with np.errstate(invalid='ignore', divide='ignore'):
            return np.where(self.mass > 0, self.occupied / np.where(self.mass > 0, self.mass, 1),
                            np.nan)

    def information(self) -> tuple[float, float]:
        """
        Return (I_X, I_Y) computed from the leaf distribution itself.

        Returns
        -------
        tuple of float
            ``I(T;X) = H(T)`` for the deterministic encoder, and ``I(T;Y)``.

        """
        mass = self.mass[self.mass > 0]
        occupied = self.occupied[self.mass > 0]
        i_x = float(-(mass * np.log(mass)).sum())
        return i_x, mutual_information(occupied, np.maximum(mass - occupied, 0.0))

    def index_grid(self) -> np.ndarray:
        """
        Return the (H, W) array that holds, in every cell, the index of its leaf.

        It is built coarse to fine over the map's cells only: level k holds the nodes that
        overlap the map, each level the one above repeated 2 x 2 with its own leaves written
        in. A leaf's block holds no other leaf, so every cell ends with its leaf's index.

        Returns
        -------
        ndarray of int32
            Indices into the leaf arrays.

        """
        height, width = self.shape
        index = np.full((1, 1), -1, dtype=np.int32)
        for level in range(self.depth + 1):
            block = 1 << (self.depth - level)
            rows, cols = -(-height // block), -(-width // block)
            if level:
                index = index.repeat(2, axis=0)[:rows].repeat(2, axis=1)[:, :cols]
            selected = np.flatnonzero(self.level == level)
            index[self.row[selected] // block, self.col[selected] // block] = selected
        return index

    def paint(self, values: np.ndarray) -> np.ndarray:
        """
        Paint one value per leaf back onto the (H, W) grid.

        Parameters
        ----------
        values : ndarray
            One value per leaf, in the order of the leaf arrays.

        Returns
        -------
        ndarray
            (H, W) grid in which each cell holds its leaf's value.

        """
        return np.asarray(values)[self.index_grid()]


def leaf_occupancy(leaves: Leaves, occupancy: np.ndarray) -> np.ndarray:
    """
    Return the occupancy value each leaf paints.

    Parameters
    ----------
    leaves : Leaves
        The leaves of an abstraction of ``occupancy``.
    occupancy : numpy.ndarray
        The source map, (H, W) values in -1..100.

    Returns
    -------
    numpy.ndarray
        ``int8`` per leaf: ``round(100 p(y=1|t))``, or -1 when all of the leaf's map cells are
        -1 in ``occupancy`` (so also whenever p(t) = 0).

    Raises
    ------
    InputError
        If the leaves belong to a map of another shape.

    """
    occupancy = np.asarray(occupancy)
    _check_shape(leaves, occupancy)
    return _leaf_occupancy(leaves, occupancy, leaves.index_grid())


def paint_leaves(leaves: Leaves, occupancy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return each leaf's occupancy value and the grid the leaves paint.

    Parameters
    ----------
    leaves : Leaves
        The leaves of an abstraction of ``occupancy``.
    occupancy : numpy.ndarray
        The source map, (H, W) values in -1..100.

    Returns
    -------
    tuple of numpy.ndarray
        :func:`leaf_occupancy` per leaf, and the (H, W) ``int8`` grid in which each cell
        holds its leaf's value: the data of the painted ``nav_msgs/OccupancyGrid``.

    Raises
    ------
    InputError
        If the leaves belong to a map of another shape.

    """
    occupancy = np.asarray(occupancy)
    _check_shape(leaves, occupancy)
    index = leaves.index_grid()
    values = _leaf_occupancy(leaves, occupancy, index)
    return values, values[index]


def _check_shape(leaves: Leaves, occupancy: np.ndarray) -> None:
    """Raise InputError unless the leaves tile a map of the occupancy grid's shape."""
    if tuple(leaves.shape) != occupancy.shape:
        raise InputError(f'the abstraction is of a map of shape {tuple(leaves.shape)}, the '
                         f'occupancy grid has shape {occupancy.shape}')


def _leaf_occupancy(leaves: Leaves, occupancy: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Return :func:`leaf_occupancy` given the leaf index of every cell."""
    is_known = occupancy >= 0
    # Every leaf holds a map cell: on a map without unknown cells, every leaf is known.
    known = np.full(len(leaves), is_known.all())
    if not known.all():
        known[index[is_known]] = True
    values = np.full(len(leaves), -1, dtype=np.int8)
    values[known] = np.rint(100.0 * leaves.p_occupied[known])
    return values
