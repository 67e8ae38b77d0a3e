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
The full quadtree T_W of a grid and the trees pruned from it.

The (H, W) grid sits at the low corner of the smallest 2^L x 2^L square; padding cells get
p(x) = 0. Level k of the tree is a 2^k x 2^k array of nodes, level L holds the cells, and the
children of node (k, r, c) are (k + 1, 2r + i, 2c + j) for i, j in {0, 1}. The interior nodes
N_int(T_W) of levels 0..L-1 are numbered level by level in row-major order, so node
(k, r, c) has id ``(4^k - 1) / 3 + r 2^k + c``. A pruned tree is the boolean vector z over
these ids that marks its expanded (interior) nodes.
"""

import dataclasses
from dataclasses import dataclass
import math

import numpy as np

from .errors import InputError
from .information import entropy, mutual_information, relevant_split_information, xlogx

__all__ = ['Leaves', 'QuadTree', 'leaf_occupancy', 'level_offset', 'padded_depth',
           'paint_leaves']


def padded_depth(shape: tuple[int, int]) -> int:
    """
    Return L, the depth of the smallest 2^L x 2^L square holding a grid.

    Parameters
    ----------
    shape : tuple of int
        (H, W), both at least 1.

    Returns
    -------
    int
        ``ceil(log2(max(H, W)))``.

    """
    return max(int(max(shape)) - 1, 0).bit_length()


def level_offset(level: int) -> int:
    """
    Return the id of the first node of a level, ``(4^level - 1) / 3``.

    Parameters
    ----------
    level : int
        Tree level, 0 for the root.

    Returns
    -------
    int
        The number of nodes above the level.

    """
    return ((1 << (2 * level)) - 1) // 3


_CHUNK = 1 << 20


def _even(level_array: np.ndarray, fill) -> np.ndarray:
    """Pad a level with one row and column of ``fill`` where its sides are odd."""
    rows, cols = level_array.shape
    if rows % 2 == 0 and cols % 2 == 0:
        return level_array
    return np.pad(level_array, ((0, rows % 2), (0, cols % 2)), constant_values=fill)


def _children_reduce(ufunc, level_array: np.ndarray, fill) -> np.ndarray:
    """Combine the four children of every node of the level above with a binary ufunc."""
    level_array = _even(level_array, fill)
    return ufunc(ufunc(level_array[0::2, 0::2], level_array[0::2, 1::2]),
                 ufunc(level_array[1::2, 0::2], level_array[1::2, 1::2]))


def _sum_children(level_array: np.ndarray, fill) -> np.ndarray:
    """Return the sum over the four children of every node of the level above."""
    return _children_reduce(np.add, level_array, fill)


def _level_view(per_node: np.ndarray, level: int, shape: tuple[int, int]) -> np.ndarray:
    """Return the part of a per-node vector's level that overlaps the map, as 2-D."""
    count = 1 << level
    block = per_node[level_offset(level):level_offset(level + 1)].reshape(count, count)
    return block[:shape[0], :shape[1]]


def _relevance_step(child_mass: np.ndarray, child_occupied: np.ndarray,
                    child_value: np.ndarray, child_mixed: np.ndarray) -> tuple:
    """
    Return occupied mass, uniform value, mixedness and dIy of the parents of a block.

    A node is mixed when two cells of positive mass below it differ in p(y=1|x); its
    uniform value is that common p(y=1|x), NaN when it is mixed or has no mass.
    """
    occupied = _sum_children(child_occupied, 0.0)
    low = _children_reduce(np.fmin, child_value, np.nan)
    high = _children_reduce(np.fmax, child_value, np.nan)
    mixed = (low < high) | _children_reduce(np.logical_or, child_mixed, False)
    value = np.where(mixed, np.nan, low)
    gain = np.zeros(occupied.shape)
    rows, cols = np.nonzero(mixed)
    for chunk in range(0, rows.size, _CHUNK):
        r, c = rows[chunk:chunk + _CHUNK], cols[chunk:chunk + _CHUNK]
        gain[r, c] = relevant_split_information(_gather_children(child_mass, r, c),
                                                _gather_children(child_occupied, r, c))
    return occupied, value, mixed, gain


def _gather_children(level_array: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Return the children of nodes (rows, cols) of the level above as a (4, n) array."""
    level_array = _even(level_array, 0.0)
    return np.stack([level_array[2 * rows + i, 2 * cols + j] for i in (0, 1) for j in (0, 1)])


def _validate_grid(p_occupied, prior) -> tuple[np.ndarray, np.ndarray]:
    """Check the inputs of :meth:`QuadTree.from_grid` and return them as float64 arrays."""
    p_occupied = np.asarray(p_occupied, dtype=np.float64)
    if p_occupied.ndim != 2 or min(p_occupied.shape) < 1:
        raise InputError(f'p(y=1|x) must be a 2-D array with H, W >= 1, got shape '
                         f'{p_occupied.shape}')
    if not np.isfinite(p_occupied).all():
        raise InputError(f'p(y=1|x) has {int((~np.isfinite(p_occupied)).sum())} '
                         'NaN or infinite values')
    outside = (p_occupied < 0) | (p_occupied > 1)
    if outside.any():
        raise InputError(f'p(y=1|x) must lie in [0, 1]; {int(outside.sum())} values do not, '
                         f'e.g. {p_occupied[outside][0]!r}')
    if prior is None:
        return p_occupied, np.full(p_occupied.shape, 1.0 / p_occupied.size)
    prior = np.asarray(prior, dtype=np.float64)
    if prior.shape != p_occupied.shape:
        raise InputError(f'the prior has shape {prior.shape}, p(y=1|x) has {p_occupied.shape}')
    if not np.isfinite(prior).all() or (prior < 0).any():
        raise InputError('the prior p(x) must be finite and non-negative')
    total = prior.sum()
    if not total > 0:
        raise InputError('the prior p(x) is zero everywhere')
    return p_occupied, prior / total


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


@dataclass(frozen=True, eq=False)
class QuadTree:
    """
    The full quadtree T_W of a grid with the gains of every interior node.

    Build it with :meth:`from_grid`.

    Attributes
    ----------
    shape : tuple of int
        (H, W) of the grid.
    depth : int
        L; the padded square is 2^L cells wide.
    mass : tuple of ndarray
        p(t) for levels 0..L; level k covers the nodes (r, c) of the 2^k x 2^k level that
        overlap the map, ``r < ceil(H / 2^(L - k))`` and likewise c. The rest has no mass.
    occupied : tuple of ndarray
        p(t, y=1) for levels 0..L, over the same extent.
    value : tuple of ndarray
        For levels 0..L, the p(y=1|x) that all cells of positive mass below a node share; NaN
        where they differ or there are none. Level L holds p(y=1|x) of the cells.
    dIx : ndarray
        dIx(t) = p(t) H(Pi) of every interior node, by node id.
    dIy : ndarray
        dIy(t) = p(t) JS_Pi(p(y|t'_1..4)) of every interior node.
    informative : ndarray of bool
        Whether some cell of positive mass below the node differs in p(y=1|x) from another:
        exactly the nodes with dIy > 0 somewhere in their subtree.
    H_X : float
        H(X) of the grid.
    I_XY : float
        I(X;Y) of the grid, as the sum of dIy; it is zero exactly on a grid without
        information.

    """

    shape: tuple[int, int]
    depth: int
    mass: tuple[np.ndarray, ...]
    occupied: tuple[np.ndarray, ...]
    value: tuple[np.ndarray, ...]
    dIx: np.ndarray
    dIy: np.ndarray
    informative: np.ndarray
    H_X: float
    I_XY: float

    @classmethod
    def from_grid(cls, p_occupied, prior=None) -> 'QuadTree':
        """
        Build the full quadtree of a grid and every node's gains.

        Parameters
        ----------
        p_occupied : array_like
            p(y=1|x), shape (H, W), values in [0, 1]; row index is y.
        prior : array_like, optional
            p(x) of the same shape, non-negative; normalised here. Uniform by default.

        Returns
        -------
        QuadTree
            The tree; the grid sits at the low corner of the padded square.

        Raises
        ------
        InputError
            If an array has a wrong shape or values out of range.

        """
        p_occupied, prior = _validate_grid(p_occupied, prior)
        height, width = p_occupied.shape
        depth = padded_depth((height, width))
        num_nodes = level_offset(depth)
        dix, diy = np.zeros(num_nodes), np.zeros(num_nodes)
        informative = np.zeros(num_nodes, dtype=bool)
        # Levels are stored over the map's extent only; the padding beyond has no mass.
        masses, occupieds = [prior], [prior * p_occupied]
        values = [np.where(prior > 0, p_occupied, np.nan)]
        mixed = np.zeros((height, width), dtype=bool)
        negentropy = xlogx(prior)
        for level in range(depth - 1, -1, -1):
            mass = _sum_children(masses[-1], 0.0)
            parent_negentropy = xlogx(mass)
            dix_level = _level_view(dix, level, mass.shape)
            dix_level[...] = np.maximum(parent_negentropy - _sum_children(negentropy, 0.0), 0.0)
            occupied, value, mixed, gain = _relevance_step(masses[-1], occupieds[-1], values[-1],
                                                           mixed)
            _level_view(diy, level, mass.shape)[...] = gain
            _level_view(informative, level, mass.shape)[...] = mixed
            negentropy = parent_negentropy
            masses.append(mass)
            occupieds.append(occupied)
            values.append(value)
        return cls(shape=(height, width), depth=depth, mass=tuple(reversed(masses)),
                   occupied=tuple(reversed(occupieds)), value=tuple(reversed(values)),
                   dIx=dix, dIy=diy, informative=informative, H_X=entropy(prior),
                   I_XY=float(diy.sum()))

    def updated(self, p_occupied, prior=None) -> 'QuadTree':
        """
        Return the tree of a changed grid, recomputing only the nodes above changed cells.

        With the same shape and prior, dIx is unchanged and dIy changes only on the paths
        from the changed cells to the root, so only the bounding box of the changes is
        recomputed, level by level. Otherwise the tree is built anew.

        Parameters
        ----------
        p_occupied : array_like
            The new p(y=1|x), shape (H, W).
        prior : array_like, optional
            The new prior, as in :meth:`from_grid`.

        Returns
        -------
        QuadTree
            A tree equal to ``QuadTree.from_grid(p_occupied, prior)``; this one is unchanged.

        """
        given = prior
        p_occupied, prior = _validate_grid(p_occupied, prior)
        if p_occupied.shape != self.shape or not np.array_equal(prior, self.mass[-1]):
            return QuadTree.from_grid(p_occupied, given)
        known = prior > 0
        rows, cols = np.nonzero(known & (p_occupied != self.value[-1]))
        if rows.size == 0:
            return self
        top, bottom, left, right = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
        occupieds = [a.copy() for a in self.occupied]
        values = [a.copy() for a in self.value]
        diy, informative = self.dIy.copy(), self.informative.copy()
        box = (slice(top, bottom), slice(left, right))
        occupieds[-1][box] = prior[box] * p_occupied[box]
        values[-1][box] = np.where(known[box], p_occupied[box], np.nan)
        mixed = np.zeros(self.shape, dtype=bool)
        for level in range(self.depth - 1, -1, -1):
            # The parents of the box, and their children's box aligned to pairs.
            top, bottom, left, right = top // 2, (bottom + 1) // 2, left // 2, (right + 1) // 2
            child = (slice(2 * top, 2 * bottom), slice(2 * left, 2 * right))
            child_mixed = mixed[child] if level == self.depth - 1 else \
                _level_view(informative, level + 1, self.mass[level + 1].shape)[child]
            occupied, value, parent_mixed, gain = _relevance_step(
                self.mass[level + 1][child], occupieds[level + 1][child],
                values[level + 1][child], child_mixed)
            box = (slice(top, bottom), slice(left, right))
            shape = self.mass[level].shape
            occupieds[level][box] = occupied
            values[level][box] = value
            _level_view(diy, level, shape)[box] = gain
            _level_view(informative, level, shape)[box] = parent_mixed
        return dataclasses.replace(self, occupied=tuple(occupieds), value=tuple(values),
                                   dIy=diy, informative=informative, I_XY=float(diy.sum()))

    @property
    def num_nodes(self) -> int:
        """Return |N_int(T_W)|, the number of interior nodes."""
        return level_offset(self.depth)

    def level_of(self, expanded: np.ndarray, level: int) -> np.ndarray:
        """
        Return one level of a per-node vector as a (2^k, 2^k) array.

        Parameters
        ----------
        expanded : ndarray
            A vector over the interior node ids.
        level : int
            k in 0..L-1.

        Returns
        -------
        ndarray
            A view of the level.

        """
        count = 1 << level
        return expanded[level_offset(level):level_offset(level + 1)].reshape(count, count)

    def parents(self, ids: np.ndarray) -> np.ndarray:
        """
        Return the parent id of each node id, -1 for the root.

        Parameters
        ----------
        ids : ndarray of int
            Interior node ids.

        Returns
        -------
        ndarray of int64
            Parent ids.

        """
        level, row, col = self.coordinates(ids)
        up = np.maximum(level - 1, 0)
        parent = ((1 << (2 * up)) - 1) // 3 + (row >> 1) * (1 << up) + (col >> 1)
        return np.where(level > 0, parent, -1)

    def coordinates(self, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return (level, row, col) of node ids, row and col in level units.

        Parameters
        ----------
        ids : ndarray of int
            Interior node ids.

        Returns
        -------
        tuple of ndarray
            Level k and position (r, c) in the 2^k x 2^k level.

        """
        ids = np.asarray(ids, dtype=np.int64)
        offsets = np.array([level_offset(k) for k in range(self.depth + 1)], dtype=np.int64)
        level = np.searchsorted(offsets, ids, side='right') - 1
        local = ids - offsets[level]
        return level, local >> level, local & ((np.int64(1) << level) - 1)

    def is_tree(self, expanded: np.ndarray) -> bool:
        """
        Check z_child <= z_parent for every node, eq. (intLinProg1_Cons2).

        Parameters
        ----------
        expanded : ndarray of bool
            z over the interior node ids.

        Returns
        -------
        bool
            Whether the expanded set is closed under ancestors.

        """
        ids = np.flatnonzero(expanded)
        parents = self.parents(ids)
        return bool(np.all(expanded[parents[parents >= 0]]))

    def information(self, expanded: np.ndarray) -> tuple[float, float]:
        """
        Return (I_X, I_Y) = (z.dIx, z.dIy), eqs. (treeXinformationFunction, ...Y...).

        Parameters
        ----------
        expanded : ndarray of bool
            z over the interior node ids.

        Returns
        -------
        tuple of float
            Exactly rounded sums, in nats.

        """
        return math.fsum(self.dIx[expanded]), math.fsum(self.dIy[expanded])

    def leaves(self, expanded: np.ndarray) -> Leaves:
        """
        Return the leaves of a pruned tree that overlap the map.

        Parameters
        ----------
        expanded : ndarray of bool
            z over the interior node ids, closed under ancestors.

        Returns
        -------
        Leaves
            Position, size, p(t) and p(t, y=1) of every leaf.

        """
        height, width = self.shape
        side = 1 << self.depth
        parts = []
        for level in range(self.depth + 1):
            count = 1 << level
            block = side // count
            if level == 0:
                is_leaf = np.ones((1, 1), dtype=bool)
            else:
                parent = self.level_of(expanded, level - 1)
                is_leaf = np.repeat(np.repeat(parent, 2, axis=0), 2, axis=1)
            if level < self.depth:
                is_leaf = is_leaf & ~self.level_of(expanded, level)
            rows = (np.arange(count) * block < height)[:, None]
            cols = (np.arange(count) * block < width)[None, :]
            row, col = np.nonzero(is_leaf & rows & cols)
            parts.append((np.full(row.size, level), row * block, col * block,
                          np.full(row.size, block), self.mass[level][row, col],
                          self.occupied[level][row, col]))
        level, row, col, size, mass, occupied = (np.concatenate(a) for a in zip(*parts))
        return Leaves(shape=self.shape, depth=self.depth, level=level, row=row, col=col,
                      size=size, mass=mass, occupied=occupied)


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
