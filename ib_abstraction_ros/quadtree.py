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
The quadtree T_W of a grid over the map's cells, and the trees pruned from it.

The (H, W) grid sits at the low corner of the smallest 2^L x 2^L square; padding cells get
p(x) = 0. Level k of the tree holds the nodes (k, r, c) of that square that overlap the map,
``r < ceil(H / 2^(L - k))`` and likewise c: the nodes wholly in the padding have no mass and
no gain, and are not stored. Level L holds the cells. The children of (k, r, c) are the nodes
(k + 1, 2r + i, 2c + j), i, j in {0, 1}, that overlap the map. The interior nodes N_int(T_W)
of levels 0..L-1 are numbered level by level in row-major order: node (k, r, c) has id
``offsets[k] + r cols_k + c``. A pruned tree is the boolean vector z over these ids that marks
its expanded (interior) nodes.
"""

import dataclasses
from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from .errors import InputError
from .information import relevant_split_information, xlogx
from .leaves import leaf_occupancy, Leaves, paint_leaves

__all__ = ['Leaves', 'QuadTree', 'leaf_occupancy', 'level_offset', 'level_shape',
           'padded_depth', 'paint_leaves', 'reduce_to_parents']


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
    Return the number of nodes above a level of a full quadtree, ``(4^level - 1) / 3``.

    Parameters
    ----------
    level : int
        Tree level, 0 for the root.

    Returns
    -------
    int
        The nodes of levels 0..level-1 of a full quadtree: the interior nodes of a full
        subtree of depth ``level``.

    """
    return ((1 << (2 * level)) - 1) // 3


def level_shape(shape: tuple[int, int], depth: int, level: int) -> tuple[int, int]:
    """
    Return (rows, cols) of the nodes of a level that overlap the map.

    Parameters
    ----------
    shape : tuple of int
        (H, W) of the map.
    depth : int
        L, the depth of its tree.
    level : int
        k in 0..L.

    Returns
    -------
    tuple of int
        ``ceil(H / 2^(L - k))`` and ``ceil(W / 2^(L - k))``.

    """
    block = 1 << (depth - level)
    return -(-shape[0] // block), -(-shape[1] // block)


def _level_offsets(shape: tuple[int, int], depth: int) -> tuple[int, ...]:
    """Return the id of the first node of each level 0..L; the last is |N_int(T_W)|."""
    sizes = [math.prod(level_shape(shape, depth, level)) for level in range(depth)]
    return tuple(int(offset) for offset in np.cumsum([0] + sizes))


# The bottom level is reduced this many cell rows (an even number) at a time, so that the
# temporaries of a map's cells stay a few of its rows.
_BAND_ROWS = 512

_CHUNK = 1 << 20


def _even(level_array: np.ndarray, fill) -> np.ndarray:
    """Pad a level with one row and column of ``fill`` where its sides are odd."""
    rows, cols = level_array.shape
    if rows % 2 == 0 and cols % 2 == 0:
        return level_array
    return np.pad(level_array, ((0, rows % 2), (0, cols % 2)), constant_values=fill)


def reduce_to_parents(ufunc, level_array: np.ndarray, fill) -> np.ndarray:
    """
    Combine the children of every node of the level above with a binary ufunc.

    Parameters
    ----------
    ufunc : numpy.ufunc
        A binary ufunc, e.g. ``np.add`` or ``np.logical_or``.
    level_array : ndarray
        One value per node of a level, (rows, cols).
    fill
        The value of the children outside the map, neutral for ``ufunc``.

    Returns
    -------
    ndarray
        ``((c00 op c01) op (c10 op c11))`` per node of the level above, shape
        ``(ceil(rows / 2), ceil(cols / 2))``.

    """
    level_array = _even(level_array, fill)
    return ufunc(ufunc(level_array[0::2, 0::2], level_array[0::2, 1::2]),
                 ufunc(level_array[1::2, 0::2], level_array[1::2, 1::2]))


def _sum_children(level_array: np.ndarray) -> np.ndarray:
    """Return the sum over the children of every node of the level above."""
    return reduce_to_parents(np.add, level_array, 0.0)


def _cell_occupied(mass: np.ndarray, value: np.ndarray) -> np.ndarray:
    """Return p(x, y=1) = p(x) p(y=1|x) of cells, 0 where p(x) = 0 (and the value is NaN)."""
    return np.where(mass > 0, mass * value, 0.0)


def _relevance_step(child_mass: np.ndarray, child_occupied: np.ndarray,
                    child_value: np.ndarray, child_mixed: np.ndarray) -> tuple:
    """
    Return occupied mass, uniform value, mixedness and dIy of the parents of a block.

    A node is mixed when two cells of positive mass below it differ in p(y=1|x); its
    uniform value is that common p(y=1|x), NaN when it is mixed or has no mass.
    """
    occupied = _sum_children(child_occupied)
    low = reduce_to_parents(np.fmin, child_value, np.nan)
    high = reduce_to_parents(np.fmax, child_value, np.nan)
    mixed = (low < high) | reduce_to_parents(np.logical_or, child_mixed, False)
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


class _Level(NamedTuple):
    """One level of nodes: the sums the level above is built from, and its nodes' gains."""

    mass: np.ndarray
    occupied: np.ndarray
    value: np.ndarray
    mixed: np.ndarray
    negentropy: np.ndarray
    dIx: np.ndarray
    dIy: np.ndarray


def _parent_level(mass: np.ndarray, occupied: np.ndarray, value: np.ndarray,
                  mixed: np.ndarray, negentropy: np.ndarray) -> _Level:
    """Return the parents of a block of nodes: p(t), the relevance sums, dIx and dIy."""
    parent_mass = _sum_children(mass)
    parent_negentropy = xlogx(parent_mass)
    dix = np.maximum(parent_negentropy - _sum_children(negentropy), 0.0)
    parent_occupied, parent_value, parent_mixed, diy = _relevance_step(mass, occupied, value,
                                                                       mixed)
    return _Level(parent_mass, parent_occupied, parent_value, parent_mixed, parent_negentropy,
                  dix, diy)


def _cells_parent_level(mass: np.ndarray, value: np.ndarray, dix: np.ndarray, diy: np.ndarray,
                        mixed: np.ndarray) -> tuple[_Level, float]:
    """
    Return the parents of the cells, and H(X), reducing the cells a band of rows at a time.

    Bands of an even number of rows hold whole blocks of children, so each band gives its
    parents' rows exactly; only p(x) and p(y=1|x) of the cells are held whole. The parents'
    dIx, dIy and mixedness are written into the given arrays, of the parents' shape.
    """
    shape = dix.shape
    level = _Level(np.empty(shape), np.empty(shape), np.empty(shape), mixed, np.empty(shape),
                   dix, diy)
    negentropy = []
    for top in range(0, mass.shape[0], _BAND_ROWS):
        band_mass, band_value = mass[top:top + _BAND_ROWS], value[top:top + _BAND_ROWS]
        band_negentropy = xlogx(band_mass)
        negentropy.append(float(band_negentropy.sum()))
        band = _parent_level(band_mass, _cell_occupied(band_mass, band_value), band_value,
                             np.zeros(band_mass.shape, dtype=bool), band_negentropy)
        for whole, part in zip(level, band):
            whole[top // 2:top // 2 + part.shape[0]] = part
    return level, -math.fsum(negentropy) + 0.0


def _cell_values(p_occupied: np.ndarray, prior: np.ndarray, copy: bool) -> np.ndarray:
    """Return p(y=1|x) of the cells, NaN where p(x) = 0: p_occupied itself if not copy."""
    if copy or prior.min() == 0:
        return np.where(prior > 0, p_occupied, np.nan)
    p_occupied.flags.writeable = False
    return p_occupied


def _validate_grid(p_occupied, prior) -> tuple[np.ndarray, np.ndarray]:
    """
    Check the inputs of :meth:`QuadTree.from_grid` and return them as float64 arrays.

    The uniform prior is one value broadcast, read-only, over the grid.
    """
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
        return p_occupied, np.broadcast_to(np.float64(1.0 / p_occupied.size), p_occupied.shape)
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
class QuadTree:
    """
    The quadtree T_W of a grid over the map's cells, with the gains of every interior node.

    Build it with :meth:`from_grid`.

    Attributes
    ----------
    shape : tuple of int
        (H, W) of the grid.
    depth : int
        L; the padded square is 2^L cells wide.
    offsets : tuple of int
        The id of the first node of each level 0..L; ``offsets[L]`` is |N_int(T_W)|.
    mass : tuple of ndarray
        p(t) for levels 0..L; level k holds the nodes that overlap the map,
        :func:`level_shape`. Level L is the prior p(x), one value broadcast if uniform.
    occupied : tuple of ndarray
        p(t, y=1) for the interior levels 0..L-1; that of cells is :meth:`cell_occupied`.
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
    offsets: tuple[int, ...]
    mass: tuple[np.ndarray, ...]
    occupied: tuple[np.ndarray, ...]
    value: tuple[np.ndarray, ...]
    dIx: np.ndarray
    dIy: np.ndarray
    informative: np.ndarray
    H_X: float
    I_XY: float

    @classmethod
    def from_grid(cls, p_occupied, prior=None, *, copy: bool = True) -> 'QuadTree':
        """
        Build the quadtree of a grid and every node's gains.

        Memory follows the map's cells: p(x) (unless uniform) and p(y=1|x) of the cells, and
        about a third of that for the levels above.

        Parameters
        ----------
        p_occupied : array_like
            p(y=1|x), shape (H, W), values in [0, 1]; row index is y.
        prior : array_like, optional
            p(x) of the same shape, non-negative; normalised here. Uniform by default.
        copy : bool
            False lets the tree keep a float64 ``p_occupied`` as p(y=1|x) of its cells when
            every cell has p(x) > 0, and makes it read-only: the grid is then held once.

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
        shape = p_occupied.shape
        depth = padded_depth(shape)
        offsets = _level_offsets(shape, depth)
        dix, diy = np.zeros(offsets[-1]), np.zeros(offsets[-1])
        informative = np.zeros(offsets[-1], dtype=bool)
        cell_value = _cell_values(p_occupied, prior, copy)
        masses, occupieds, values = [prior], [], [cell_value]
        del p_occupied      # a converted copy is freed before the levels are built
        level, h_x = None, 0.0
        for k in range(depth - 1, -1, -1):
            nodes = slice(offsets[k], offsets[k + 1])
            if k == depth - 1:
                parents = level_shape(shape, depth, k)
                level, h_x = _cells_parent_level(
                    prior, cell_value, *(vector[nodes].reshape(parents)
                                         for vector in (dix, diy, informative)))
            else:
                level = _parent_level(level.mass, level.occupied, level.value, level.mixed,
                                      level.negentropy)
                dix[nodes], diy[nodes], informative[nodes] = (
                    part.ravel() for part in (level.dIx, level.dIy, level.mixed))
            masses.append(level.mass)
            occupieds.append(level.occupied)
            values.append(level.value)
        return cls(shape=shape, depth=depth, offsets=offsets,
                   mass=tuple(reversed(masses)), occupied=tuple(reversed(occupieds)),
                   value=tuple(reversed(values)), dIx=dix, dIy=diy, informative=informative,
                   H_X=h_x,                    I_XY=float(diy.sum()))

    def updated(self, p_occupied, prior=None, *, copy: bool = True) -> 'QuadTree':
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
        copy : bool
            As in :meth:`from_grid`, for a tree built anew.

        Returns
        -------
        QuadTree
            A tree equal to ``QuadTree.from_grid(p_occupied, prior)``; this one is unchanged.

        """
        given = prior
        p_occupied, prior = _validate_grid(p_occupied, prior)
        if p_occupied.shape != self.shape or not np.array_equal(prior, self.mass[-1]):
            return QuadTree.from_grid(p_occupied, given, copy=copy)
        known = prior > 0
        changed = known & (p_occupied != self.value[-1])
        rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
        if rows.size == 0:
            return self
        top, bottom, left, right = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        occupieds = [a.copy() for a in self.occupied]
        values = [a.copy() for a in self.value]
        diy, informative = self.dIy.copy(), self.informative.copy()
        box = (slice(top, bottom), slice(left, right))
        values[-1][box] = np.where(known[box], p_occupied[box], np.nan)
        for level in range(self.depth - 1, -1, -1):
            # The parents of the box, and their children's box aligned to pairs.
            top, bottom, left, right = top // 2, (bottom + 1) // 2, left // 2, (right + 1) // 2
            child = (slice(2 * top, 2 * bottom), slice(2 * left, 2 * right))
            child_mass, child_value = self.mass[level + 1][child], values[level + 1][child]
            if level == self.depth - 1:
                child_occupied = _cell_occupied(child_mass, child_value)
                child_mixed = np.zeros(child_mass.shape, dtype=bool)
            else:
                child_occupied = occupieds[level + 1][child]
                child_mixed = self.level_of(informative, level + 1)[child]
            occupied, value, parent_mixed, gain = _relevance_step(
                child_mass, child_occupied, child_value, child_mixed)
            box = (slice(top, bottom), slice(left, right))
            occupieds[level][box] = occupied
            values[level][box] = value
            self.level_of(diy, level)[box] = gain
            self.level_of(informative, level)[box] = parent_mixed
        return dataclasses.replace(self, occupied=tuple(occupieds), value=tuple(values),
                                   dIy=diy, informative=informative, I_XY=float(diy.sum()))

    def arrays(self) -> list[np.ndarray]:
        """Return the arrays the tree holds, its memory."""
        return [*self.mass, *self.occupied, *self.value, self.dIx, self.dIy, self.informative]

    @property
    def num_nodes(self) -> int:
        """Return |N_int(T_W)|, the number of interior nodes."""
        return self.offsets[-1]

    def level_shape(self, level: int) -> tuple[int, int]:
        """
        Return (rows, cols) of the nodes of a level, those that overlap the map.

        Parameters
        ----------
        level : int
            k in 0..L.

        Returns
        -------
        tuple of int
            :func:`level_shape` of this tree.

        """
        return self.mass[level].shape

    def level_of(self, per_node: np.ndarray, level: int) -> np.ndarray:
        """
        Return one level of a per-node vector as a 2-D array.

        Parameters
        ----------
        per_node : ndarray
            A vector over the interior node ids.
        level : int
            k in 0..L-1.

        Returns
        -------
        ndarray
            A view of the level, shape :meth:`level_shape`.

        """
        return per_node[self.offsets[level]:self.offsets[level + 1]].reshape(
            self.level_shape(level))

    def to_children(self, level_array: np.ndarray, level: int) -> np.ndarray:
        """
        Return each node's value at each of its children, one level down.

        Parameters
        ----------
        level_array : ndarray
            One value per node of level k, shape :meth:`level_shape`.
        level : int
            k in 0..L-1.

        Returns
        -------
        ndarray
            One value per node of level k + 1: its parent's.

        """
        rows, cols = self.level_shape(level + 1)
        return level_array.repeat(2, axis=0)[:rows].repeat(2, axis=1)[:, :cols]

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
        offsets = np.asarray(self.offsets, dtype=np.int64)
        parent = offsets[up] + (row >> 1) * self._level_cols()[up] + (col >> 1)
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
            Level k and position (r, c) in the nodes of level k.

        """
        ids = np.asarray(ids, dtype=np.int64)
        offsets = np.asarray(self.offsets, dtype=np.int64)
        level = np.searchsorted(offsets, ids, side='right') - 1
        row, col = np.divmod(ids - offsets[level], self._level_cols()[level])
        return level, row, col

    def _level_cols(self) -> np.ndarray:
        """Return the nodes in a row of each level 0..L."""
        return np.array([self.level_shape(level)[1] for level in range(self.depth + 1)],
                        dtype=np.int64)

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

    def cell_occupied(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """
        Return p(x, y=1) of cells.

        Parameters
        ----------
        rows, cols : ndarray of int
            Cell indices.

        Returns
        -------
        ndarray of float
            p(x) p(y=1|x), 0 where p(x) = 0.

        """
        return _cell_occupied(self.mass[-1][rows, cols], self.value[-1][rows, cols])

    def leaves(self, expanded: np.ndarray) -> Leaves:
        """
        Return the leaves of a pruned tree; every node overlaps the map.

        Parameters
        ----------
        expanded : ndarray of bool
            z over the interior node ids, closed under ancestors.

        Returns
        -------
        Leaves
            Position, size, p(t) and p(t, y=1) of every leaf.

        """
        parts = []
        for level in range(self.depth + 1):
            is_leaf = np.ones((1, 1), dtype=bool) if level == 0 else \
                self.to_children(self.level_of(expanded, level - 1), level - 1)
            if level < self.depth:
                is_leaf = is_leaf & ~self.level_of(expanded, level)
            row, col = np.nonzero(is_leaf)
            block = 1 << (self.depth - level)
            occupied = self.occupied[level][row, col] if level < self.depth else \
                self.cell_occupied(row, col)
            parts.append((np.full(row.size, level), row * block, col * block,
                          np.full(row.size, block), self.mass[level][row, col], occupied))
        level, row, col, size, mass, occupied = (np.concatenate(a) for a in zip(*parts))
        return Leaves(shape=self.shape, depth=self.depth, level=level, row=row, col=col,
                      size=size, mass=mass, occupied=occupied)
