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

"""The leaf graph of an abstraction and its plans: pieces, gates and routes."""

from dataclasses import dataclass
from functools import cached_property
import math
import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .geometry import blocked_cells, PULL_WINDOW
from .kernels import GraphArrays, plan_path, Query, segments_touch
from ..errors import InputError
from ..quadtree import Leaves

__all__ = ['Gates', 'LeafGraph', 'Plan', 'warm_up']

# The occupancy an allowed unknown cell counts with in the penalty.
_UNKNOWN_OCCUPANCY = 50


@dataclass(frozen=True, eq=False)
class Plan:
    """
    The answer to one query.

    Attributes
    ----------
    found : bool
        Whether a route was found.
    poses : numpy.ndarray
        (n, 2) positions (x, y) in metres in the map frame: the start, then the corners of
        the path, then the goal or the nearest reachable pose within the tolerance. Empty
        (0, 2) when no route was found.
    length : float
        Metres along the poses; 0 without a route.
    reached_goal : bool
        Whether the last pose is the goal itself rather than a pose within the tolerance.
    reason : str
        Why there is no route; empty when one was found.
    vertices : numpy.ndarray
        The graph vertices the route passes, start to goal.
    seconds : float
        Wall time of the query.

    """

    found: bool
    poses: np.ndarray
    length: float
    reached_goal: bool
    reason: str
    vertices: np.ndarray
    seconds: float


@dataclass(frozen=True, eq=False)
class Gates:
    """
    The gates of a leaf graph, eq. (gate): one per pair of vertices that share a side.

    Two vertices are rectangles of cells, so what they share is one segment, on the line
    x = ``line`` (``axis`` 0, ``tail`` on the left) or y = ``line`` (``axis`` 1, ``tail``
    below). The gate runs along it from ``low`` to ``high``: from the middle of the first
    unit piece of that segment to the middle of the last, so that a path through a gate
    keeps half a cell off the segment's ends and touches only cells of its two vertices.

    Attributes
    ----------
    tail, head : numpy.ndarray of int64
        (m,) the two vertices.
    axis : numpy.ndarray of int64
        (m,) 0 for a gate on a vertical line, 1 on a horizontal one.
    line, low, high : numpy.ndarray
        (m,) the line's coordinate and the gate's ends along it, in cell units.
    indptr, of_vertex : numpy.ndarray of int64
        The gates of vertex v are ``of_vertex[indptr[v]:indptr[v + 1]]``.

    """

    tail: np.ndarray
    head: np.ndarray
    axis: np.ndarray
    line: np.ndarray
    low: np.ndarray
    high: np.ndarray
    indptr: np.ndarray
    of_vertex: np.ndarray

    def __len__(self) -> int:
        """Return the number of gates."""
        return int(self.tail.size)

    @property
    def portal(self) -> np.ndarray:
        """Return the (m, 2) middle (x, y) of every gate."""
        middle = 0.5 * (self.low + self.high)
        return np.where((self.axis == 0)[:, None], np.stack([self.line, middle], axis=1),
                        np.stack([middle, self.line], axis=1))

    @classmethod
    def between(cls, vertex_of: np.ndarray, count: int) -> 'Gates':
        """Return the gates between the rectangles of a grid of vertex ids (-1 blocked)."""
        pieces = []
        for axis, (tail, head) in enumerate(((vertex_of[:, :-1], vertex_of[:, 1:]),
                                             (vertex_of[:-1, :], vertex_of[1:, :]))):
            shared = (tail != head) & (tail >= 0) & (head >= 0)
            rows, cols = np.nonzero(shared)
            # A unit piece on x = col + 1 (axis 0) or y = row + 1 (axis 1), centred along.
            line = (cols if axis == 0 else rows) + 1.0
            along = (rows if axis == 0 else cols) + 0.5
            pieces.append((tail[shared].astype(np.int64), head[shared].astype(np.int64),
                           np.full(rows.size, axis), line, along))
        tail, head, axis, line, along = (np.concatenate(part) for part in zip(*pieces))
        key = tail * count + head
        order = np.lexsort((along, key))
        key, along = key[order], along[order]
        first = np.flatnonzero(np.diff(key, prepend=-1))
        last = np.r_[first, key.size][1:] - 1
        tail, head, axis, line = (part[order][first] for part in (tail, head, axis, line))
        ends = np.concatenate([tail, head])
        indptr = np.r_[0, np.cumsum(np.bincount(ends, minlength=count))]
        of_vertex = np.argsort(ends, kind='stable') % tail.size
        return cls(tail=tail, head=head, axis=axis, line=line, low=along[first],
                   high=along[last], indptr=indptr, of_vertex=of_vertex)


@dataclass(frozen=True, eq=False)
class LeafGraph:
    """
    The planning graph of an abstraction, built once and queried with :meth:`plan`.

    Build it with :meth:`build`.

    Attributes
    ----------
    shape : tuple of int
        (H, W) of the map.
    resolution : float
        Side of a cell in metres.
    origin : tuple of float
        (x, y, yaw) of the low corner of cell (0, 0) in the map frame.
    blocked : numpy.ndarray of bool
        (H, W), the cells a path may not touch.
    unknown : numpy.ndarray of bool
        (H, W), the unknown cells of the map.
    vertex_of : numpy.ndarray of int32
        (H, W), the vertex of every free cell, -1 on blocked cells.
    cell_weight : numpy.ndarray of float32
        (H, W), the weight of every free cell's vertex, inf on blocked cells.
    box : numpy.ndarray of int64
        (n, 4) every vertex's rectangle: first row, first column, end row, end column.
    leaf : numpy.ndarray of int64
        (n,) the leaf of every vertex.
    weight : numpy.ndarray
        (n,) 1 + lambda o of every vertex, eq. (cost).
    cheapest : float
        The least weight, the heuristic's factor of eq. (route).
    component : numpy.ndarray of int64
        (n,) the connected part of the graph every vertex is in.
    gates : Gates
        The edges.
    seconds : float
        Wall time of the build.

    """

    shape: tuple[int, int]
    resolution: float
    origin: tuple[float, float, float]
    blocked: np.ndarray
    unknown: np.ndarray
    vertex_of: np.ndarray
    cell_weight: np.ndarray
    box: np.ndarray
    leaf: np.ndarray
    weight: np.ndarray
    cheapest: float
    component: np.ndarray
    gates: Gates
    seconds: float

    @property
    def num_vertices(self) -> int:
        """Return |V|."""
        return int(self.box.shape[0])

    @property
    def num_edges(self) -> int:
        """Return |E|, the gates."""
        return len(self.gates)

    @classmethod
    def build(cls, leaves: Leaves, occupancy: np.ndarray, *, resolution: float = 1.0,
              origin: tuple[float, ...] = (0.0, 0.0, 0.0), lethal: int = 65,
              allow_unknown: bool = False, occupancy_weight: float = 1.0) -> 'LeafGraph':
        """
        Build the graph of an abstraction's leaves, eqs. (pieces), (gate) and (cost).

        Parameters
        ----------
        leaves : Leaves
            The leaves of an abstraction of ``occupancy``.
        occupancy : numpy.ndarray
            The fine map, (H, W) values in -1..100.
        resolution : float
            Side of a cell in metres, > 0.
        origin : tuple of float
            (x, y) or (x, y, yaw) of the low corner of cell (0, 0) in the map frame.
        lethal : int
            ``plan_lethal``: occupancy from which a cell is blocked.
        allow_unknown : bool
            ``plan_allow_unknown``: whether unknown cells may be crossed.
        occupancy_weight : float
            lambda of eq. (cost), >= 0.

        Returns
        -------
        LeafGraph
            The graph.

        Raises
        ------
        InputError
            If an argument is out of range or the leaves are of another map.

        """
        started = time.perf_counter()
        blocked = blocked_cells(occupancy, lethal, allow_unknown)
        if tuple(leaves.shape) != blocked.shape:
            raise InputError(f'the abstraction is of a map of shape {tuple(leaves.shape)}, the '
                             f'occupancy grid has shape {blocked.shape}')
        resolution = float(resolution)
        if not math.isfinite(resolution) or resolution <= 0:
            raise InputError(f'the resolution must be finite and > 0 metres, got {resolution!r}')
        origin = tuple(float(value) for value in origin) + (0.0,) * (3 - len(origin))
        if len(origin) != 3 or not all(math.isfinite(value) for value in origin):
            raise InputError(f'the origin must be finite (x, y[, yaw]), got {origin!r}')
        occupancy_weight = float(occupancy_weight)
        if not math.isfinite(occupancy_weight) or occupancy_weight < 0:
            raise InputError(f'the occupancy weight must be finite and >= 0, got '
                             f'{occupancy_weight!r}')
        occupancy = np.asarray(occupancy)
        leaf_of = leaves.index_grid()
        vertex_of, box = _pieces(~blocked, leaf_of)
        count = box.shape[0]
        free = vertex_of >= 0
        vertex = vertex_of[free]
        penalty = np.where(occupancy[free] < 0, _UNKNOWN_OCCUPANCY, occupancy[free]) / 100.0
        area = (box[:, 2] - box[:, 0]) * (box[:, 3] - box[:, 1])
        weight = 1.0 + occupancy_weight * np.bincount(vertex, penalty, count) / area
        gates = Gates.between(vertex_of, count)
        links = coo_matrix((np.ones(len(gates), dtype=np.int8), (gates.tail, gates.head)),
                           shape=(count, count))
        component = connected_components(links, directed=False)[1].astype(np.int64)
        return cls(shape=blocked.shape, resolution=resolution, origin=origin, blocked=blocked,
                   unknown=occupancy < 0, vertex_of=vertex_of,
                   cell_weight=np.where(blocked, np.inf, weight[vertex_of]).astype(np.float32),
                   box=box,
                   leaf=leaf_of[box[:, 0], box[:, 1]].astype(np.int64), weight=weight,
                   cheapest=float(weight.min()) if count else 1.0, component=component,
                   gates=gates, seconds=time.perf_counter() - started)

    def to_cells(self, points: np.ndarray) -> np.ndarray:
        """Return map-frame points (x, y) in metres as (x, y) in cell units."""
        shifted = np.atleast_2d(points) - self.origin[:2]
        return shifted @ self._rotation() / self.resolution

    def to_metres(self, cells: np.ndarray) -> np.ndarray:
        """Return (x, y) in cell units as map-frame points in metres."""
        return (np.atleast_2d(cells) * self.resolution) @ self._rotation().T + self.origin[:2]

    def _rotation(self) -> np.ndarray:
        """Return R(yaw): points in metres are origin + R (x, y) in cells times resolution."""
        cos, sin = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.array([[cos, -sin], [sin, cos]])

    def plan(self, start, goal, tolerance: float = 0.0) -> Plan:
        """
        Plan from a start to a goal, or to the nearest reachable pose within a tolerance.

        Parameters
        ----------
        start, goal : array_like
            (x, y) in metres in the map frame.
        tolerance : float
            Metres, >= 0. When the goal is blocked or unreachable, the route ends at the
            centre of the free, reachable cell nearest the goal whose centre is within it.

        Returns
        -------
        Plan
            The route, or the reason there is none.

        Raises
        ------
        InputError
            If a point is not two finite numbers or the tolerance is negative.

        """
        started = time.perf_counter()
        start_cell, goal_cell = (self._checked_point(name, point)
                                 for name, point in (('start', start), ('goal', goal)))
        tolerance = float(tolerance)
        if not math.isfinite(tolerance) or tolerance < 0:
            raise InputError(f'the tolerance must be finite and >= 0 metres, got {tolerance!r}')

        def failed(reason: str) -> Plan:
            return Plan(found=False, poses=np.zeros((0, 2)), length=0.0, reached_goal=False,
                        reason=reason, vertices=np.zeros(0, dtype=np.int64),
                        seconds=time.perf_counter() - started)

        source = self._vertex_at(start_cell)
        if source < 0:
            return failed(f'the start {_text(start)} is {self._where(start_cell)}')
        ends = np.stack([start_cell, goal_cell])
        start_touches, goal_touches = segments_touch(self.blocked, 0, ends, ends)
        if start_touches:
            return failed(f'the start {_text(start)} lies on the side of a blocked cell')
        target, end = self._vertex_at(goal_cell), goal_cell
        reachable = target >= 0 and self.component[target] == self.component[source]
        reached_goal = reachable and not goal_touches
        if not reached_goal:
            end = self._nearest_reachable(goal_cell, tolerance, self.component[source])
            if end is None:
                where = 'lies on the side of a blocked cell' if reachable else \
                    f'is {self._where(goal_cell)}'
                return failed(f'no route: the goal {_text(goal)} {where} and no reachable free '
                              f'cell has its centre within {tolerance:g} m of it')
            target = self._vertex_at(end)
        corners, vertices, clear = plan_path(
            self._arrays, Query(source=source, target=target, start=start_cell, goal=end),
            PULL_WINDOW)
        if not clear:
            return failed(f'no route: the path from {_text(start)} through the gates of its '
                          f'route touches a blocked cell, which is a bug: please report it '
                          f'with the map')
        poses = self.to_metres(corners)
        length = float(np.hypot(*np.diff(poses, axis=0).T).sum())
        return Plan(found=True, poses=poses, length=length, reached_goal=reached_goal,
                    reason='', vertices=vertices, seconds=time.perf_counter() - started)

    @cached_property
    def _arrays(self) -> GraphArrays:
        """Return the arrays the query kernels read: the graph's own, gathered once."""
        gates = self.gates
        return GraphArrays(tail=gates.tail, head=gates.head, axis=gates.axis, line=gates.line,
                           low=gates.low, high=gates.high, indptr=gates.indptr,
                           of_vertex=gates.of_vertex, box=self.box, weight=self.weight,
                           cheapest=self.cheapest, blocked=self.blocked,
                           cell_weight=self.cell_weight)

    def _checked_point(self, name: str, point) -> np.ndarray:
        """Return a point given in metres in cell units, or raise InputError."""
        try:
            point = np.asarray(point, dtype=float).reshape(2)
        except (TypeError, ValueError):
            raise InputError(f'the {name} must be two numbers (x, y), got {point!r}') from None
        if not np.isfinite(point).all():
            raise InputError(f'the {name} must be finite, got {tuple(point)}')
        return self.to_cells(point)[0]

    def _cell(self, point: np.ndarray) -> tuple[int, int] | None:
        """Return (row, col) of the cell holding a point in cell units, None outside."""
        col, row = int(math.floor(point[0])), int(math.floor(point[1]))
        height, width = self.shape
        return (row, col) if 0 <= row < height and 0 <= col < width else None

    def _vertex_at(self, point: np.ndarray) -> int:
        """Return the vertex holding a point in cell units, -1 outside or on a blocked cell."""
        cell = self._cell(point)
        return -1 if cell is None else int(self.vertex_of[cell])

    def _where(self, point: np.ndarray) -> str:
        """Say where a point is that no route can end at."""
        cell = self._cell(point)
        if cell is None:
            return 'outside the map'
        if self.vertex_of[cell] >= 0:
            return 'not reachable'
        if self.unknown[cell]:
            return 'in an unknown cell (set plan_allow_unknown to plan through unknown space)'
        return 'in a blocked cell (occupancy >= plan_lethal)'

    def _nearest_reachable(self, goal: np.ndarray, tolerance: float,
                           component: int) -> np.ndarray | None:
        """Return the centre nearest the goal of a cell of a component within the tolerance."""
        reach = tolerance / self.resolution
        height, width = self.shape
        rows = np.arange(max(int(math.floor(goal[1] - reach)), 0),
                         min(int(math.floor(goal[1] + reach)) + 1, height))
        cols = np.arange(max(int(math.floor(goal[0] - reach)), 0),
                         min(int(math.floor(goal[0] + reach)) + 1, width))
        if rows.size == 0 or cols.size == 0:
            return None
        vertex = self.vertex_of[np.ix_(rows, cols)]
        centre_x, centre_y = np.meshgrid(cols + 0.5, rows + 0.5)
        gap = np.hypot(centre_x - goal[0], centre_y - goal[1])
        usable = (vertex >= 0) & (gap <= reach)
        usable[usable] = self.component[vertex[usable]] == component
        if not usable.any():
            return None
        best = np.argmin(np.where(usable, gap, np.inf))
        return np.array([centre_x.flat[best], centre_y.flat[best]])


def warm_up() -> None:
    """
    Compile the query kernels, or load them from numba's cache, with one small plan.

    A first query otherwise pays for it: seconds on a fresh install, a fraction of a second
    once cached.
    """
    occupancy = np.zeros((4, 4), dtype=np.int8)
    occupancy[:3, 2] = 100
    zero = np.zeros(1, dtype=np.int64)
    root = Leaves(shape=(4, 4), depth=2, level=zero, row=zero, col=zero, size=zero + 4,
                  mass=np.ones(1), occupied=np.full(1, 0.1875))
    LeafGraph.build(root, occupancy).plan((0.5, 0.5), (3.5, 0.5))


def _text(point) -> str:
    """Return a point as '(x, y)'."""
    x, y = np.asarray(point, dtype=float).reshape(2)
    return f'({x:.6g}, {y:.6g})'


def _pieces(free: np.ndarray, leaf_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the vertex of every cell, eq. (pieces), -1 on blocked cells, and their boxes.

    The free cells of a leaf are cut into rectangles by rows (:func:`_row_pieces`) or by
    columns, whichever cut has the least perimeter over the leaf: the fatter pieces, so that
    a wall along a leaf's rows or along its columns leaves no strips a cell thick. A free
    leaf is one rectangle, its box clipped to the map; a leaf a wall cuts is a few, each
    convex, so that a straight way between two points of one touches only its cells.
    """
    by_rows, row_boxes = _row_pieces(free, leaf_of)
    by_cols, col_boxes = _row_pieces(np.ascontiguousarray(free.T),
                                     np.ascontiguousarray(leaf_of.T))
    by_cols, col_boxes = by_cols.T, col_boxes[:, [1, 0, 3, 2]]
    count = int(leaf_of.max()) + 1
    perimeters = []
    for boxes in (row_boxes, col_boxes):
        leaf = leaf_of[boxes[:, 0], boxes[:, 1]]
        sides = boxes[:, 2] - boxes[:, 0] + boxes[:, 3] - boxes[:, 1]
        perimeters.append((leaf, np.bincount(leaf, sides, count)))
    (row_leaf, row_perimeter), (col_leaf, col_perimeter) = perimeters
    by_columns = col_perimeter < row_perimeter
    keep_rows, keep_cols = ~by_columns[row_leaf], by_columns[col_leaf]
    row_id = np.cumsum(keep_rows) - 1
    col_id = int(keep_rows.sum()) + np.cumsum(keep_cols) - 1
    vertex_of = np.full(free.shape, -1, dtype=np.int32)
    vertex_of[free] = np.where(by_columns[leaf_of[free]], col_id[by_cols[free]],
                               row_id[by_rows[free]])
    return vertex_of, np.concatenate([row_boxes[keep_rows], col_boxes[keep_cols]])


def _row_pieces(free: np.ndarray, leaf_of: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the cut by rows of eq. (pieces): the vertex of every cell and the boxes.

    Each row's runs of a leaf's free cells are pieces, and a run continues the rectangle of
    the run above it that has the same columns.
    """
    joined = np.zeros(free.shape, dtype=bool)
    joined[:, 1:] = free[:, :-1] & free[:, 1:] & (leaf_of[:, :-1] == leaf_of[:, 1:])
    begins, ends = free & ~joined, free.copy()
    ends[:, :-1] &= ~joined[:, 1:]
    row, first = np.nonzero(begins)
    end = np.nonzero(ends)[1] + 1
    leaf = leaf_of[row, first]
    order = np.lexsort((row, end, first, leaf))
    row, first, end, leaf = row[order], first[order], end[order], leaf[order]
    continues = np.r_[False, (leaf[1:] == leaf[:-1]) & (first[1:] == first[:-1])
                      & (end[1:] == end[:-1]) & (row[1:] == row[:-1] + 1)]
    piece = np.cumsum(~continues) - 1
    tops = np.flatnonzero(~continues)
    bottoms = np.r_[tops[1:], row.size] - 1
    box = np.stack([row[tops], first[tops], row[bottoms] + 1, end[tops]], axis=1)
    piece_of_run = np.empty(row.size, dtype=np.int32)
    piece_of_run[order] = piece
    vertex_of = np.full(free.shape, -1, dtype=np.int32)
    vertex_of[free] = piece_of_run[np.cumsum(begins.ravel())[free.ravel()] - 1]
    return vertex_of, box.astype(np.int64)
