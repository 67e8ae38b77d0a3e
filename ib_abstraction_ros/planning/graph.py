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

"""The leaf graph of an abstraction and its plans: vertices, edges, gates and routes."""

from dataclasses import dataclass
import math
import time
from typing import Callable

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from .geometry import _ragged_arange, _TOUCH, _touched_cells, blocked_cells, funnel
from .geometry import grid_graph, route_of, segments_clear, string_pull
from ..errors import InputError
from ..quadtree import Leaves

__all__ = ['LeafGraph', 'Plan']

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
    vertex_of : numpy.ndarray of int64
        (H, W), the vertex of every free cell, -1 on blocked cells.
    box : numpy.ndarray of int64
        (n, 4) the leaf of every vertex, clipped to the map: first row, first column, end
        row, end column.
    centre : numpy.ndarray
        (n, 2) centroid (x, y) of every vertex's cells in cell units.
    weight : numpy.ndarray
        (n,) 1 + lambda o of every vertex, eq. (cost).
    costs : scipy.sparse.csr_matrix
        (n, n) edge costs w_uv in metres, eq. (cost); rows sorted by column.
    portal : numpy.ndarray
        (nnz, 2) portal (x, y) in cell units of every stored edge, in the order of
        ``costs.data``.
    gate : numpy.ndarray
        (nnz, 2, 2) the ends (x, y) of every stored edge's gate, eq. (gate), in the order
        of ``costs.data``.
    seconds : float
        Wall time of the build.

    """

    shape: tuple[int, int]
    resolution: float
    origin: tuple[float, float, float]
    blocked: np.ndarray
    vertex_of: np.ndarray
    box: np.ndarray
    centre: np.ndarray
    weight: np.ndarray
    costs: csr_matrix
    portal: np.ndarray
    gate: np.ndarray
    seconds: float

    @property
    def num_vertices(self) -> int:
        """Return |V|."""
        return int(self.box.shape[0])

    @property
    def num_edges(self) -> int:
        """Return |E|, each undirected edge once."""
        return int(self.costs.nnz // 2)

    @classmethod
    def build(cls, leaves: Leaves, occupancy: np.ndarray, *, resolution: float = 1.0,
              origin: tuple[float, ...] = (0.0, 0.0, 0.0), lethal: int = 65,
              allow_unknown: bool = False, occupancy_weight: float = 1.0) -> 'LeafGraph':
        """
        Build the graph of an abstraction's leaves, eqs. (components) and (cost).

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
        height, width = blocked.shape
        leaf_of = leaves.index_grid()
        vertex_of, count = _components(~blocked, leaf_of)
        rows, cols = np.nonzero(vertex_of >= 0)
        vertex = vertex_of[rows, cols]
        area = np.bincount(vertex, minlength=count)
        centre = np.stack([np.bincount(vertex, cols + 0.5, count),
                           np.bincount(vertex, rows + 0.5, count)], axis=1) / area[:, None]
        leaf = np.zeros(count, dtype=np.int64)
        leaf[vertex] = leaf_of[rows, cols]
        top, left = leaves.row[leaf], leaves.col[leaf]
        box = np.stack([top, left, np.minimum(top + leaves.size[leaf], height),
                        np.minimum(left + leaves.size[leaf], width)], axis=1)
        occupancy = np.asarray(occupancy)
        penalty = np.where(occupancy[rows, cols] < 0, _UNKNOWN_OCCUPANCY,
                           occupancy[rows, cols]) / 100.0
        weight = 1.0 + occupancy_weight * np.bincount(vertex, penalty, count) / area
        costs, portal, gate = _edges(vertex_of, centre, weight, resolution)
        return cls(shape=(height, width), resolution=resolution, origin=origin,
                   blocked=blocked, vertex_of=vertex_of, box=box, centre=centre, weight=weight,
                   costs=costs, portal=portal, gate=gate, seconds=time.perf_counter() - started)

    def to_cells(self, points: np.ndarray) -> np.ndarray:
        """Return map-frame points (x, y) in metres as (x, y) in cell units."""
        x0, y0, yaw = self.origin
        shifted = np.atleast_2d(points) - (x0, y0)
        cos, sin = math.cos(yaw), math.sin(yaw)
        return np.stack([cos * shifted[:, 0] + sin * shifted[:, 1],
                         -sin * shifted[:, 0] + cos * shifted[:, 1]], axis=1) / self.resolution

    def to_metres(self, cells: np.ndarray) -> np.ndarray:
        """Return (x, y) in cell units as map-frame points in metres."""
        x0, y0, yaw = self.origin
        scaled = np.atleast_2d(cells) * self.resolution
        cos, sin = math.cos(yaw), math.sin(yaw)
        return np.stack([x0 + cos * scaled[:, 0] - sin * scaled[:, 1],
                         y0 + sin * scaled[:, 0] + cos * scaled[:, 1]], axis=1)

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
        distance, predecessor = dijkstra(self.costs, indices=source, return_predecessors=True)
        target, reached_goal = self._vertex_at(goal_cell), True
        end = goal_cell
        if target < 0 or not np.isfinite(distance[target]):
            reached_goal = False
            end = self._nearest_reachable(goal_cell, tolerance, distance)
            if end is None:
                return failed(f'no route: the goal {_text(goal)} is '
                              f'{self._where(goal_cell) if target < 0 else "not reachable"}'
                              f' and no reachable free cell has its centre within '
                              f'{tolerance:g} m of it')
            target = self._vertex_at(end)
        route = route_of(predecessor, source, target)
        edge = self._edges_of(route[:-1], route[1:])
        stops = np.concatenate([start_cell[None], self.portal[edge], end[None]])
        straight = segments_clear(self.blocked, stops[:-1], stops[1:])
        # Every pose has a gate (left end, right end): a point, or its edge's gate.
        across = self.gate[edge, 1] - self.gate[edge, 0]
        onward = self.portal[edge] - self.centre[route[:-1]]
        ahead_left = onward[:, 0] * across[:, 1] - onward[:, 1] * across[:, 0] > 0
        gates = np.concatenate([np.repeat(start_cell[None, None], 2, 1),
                                np.where(ahead_left[:, None, None], self.gate[edge, ::-1],
                                         self.gate[edge]),
                                np.repeat(end[None, None], 2, 1)])
        legs, leg_gates = [stops[:1]], [gates[:1]]
        for index, vertex in enumerate(route.tolist()):
            if not straight[index]:
                detour = self._detour(vertex, stops[index], stops[index + 1])
                legs.append(detour)
                leg_gates.append(np.repeat(detour[:, None], 2, 1))
            legs.append(stops[index + 1:index + 2])
            leg_gates.append(gates[index + 1:index + 2])
        points, gates = np.concatenate(legs), np.concatenate(leg_gates)
        if not segments_clear(self.blocked, points[:-1], points[1:]).all():
            # Only a start or goal on the side of a blocked cell touches it.
            return failed('no route: the start or the goal lies on the side of a blocked cell')
        clear = self._corridor_test(route)
        points = string_pull(clear, string_pull(clear, self._taut(clear, points, gates)))
        poses = self.to_metres(points)
        length = float(np.hypot(*np.diff(poses, axis=0).T).sum())
        return Plan(found=True, poses=poses, length=length, reached_goal=reached_goal,
                    reason='', vertices=route, seconds=time.perf_counter() - started)

    def _taut(self, clear: Callable, points: np.ndarray, gates: np.ndarray) -> np.ndarray:
        """
        Return the funnel's polyline through the gates of a clear route's poses, eq. (taut).

        A funnel segment that is not clear, in a vertex that a wall makes non-convex, is
        replaced by the route's poses between its ends: a corner lies on its pose's gate,
        whose cells are all of the two vertices it joins, so the way to the pose is clear.
        The polyline is returned with a pose where it crosses each gate's line, so that
        string pulling may leave it at any gate, as it may leave the route.
        """
        index, corners = funnel(gates[:, 0], gates[:, 1])
        fine = clear(corners[:-1], corners[1:])
        if not fine.all():
            pieces, indices = [corners[:1]], [index[:1]]
            for corner, straight in enumerate(fine.tolist()):
                if not straight:
                    pieces.append(points[index[corner]:index[corner + 1] + 1])
                    indices.append(np.arange(index[corner], index[corner + 1] + 1))
                pieces.append(corners[corner + 1:corner + 2])
                indices.append(index[corner + 1:corner + 2])
            corners, index = np.concatenate(pieces), np.concatenate(indices)
        # The gates strictly between consecutive poses, and where their lines cut the segment.
        between = np.maximum(np.diff(index) - 1, 0)
        segment = np.repeat(np.arange(index.size - 1), between)
        gate = index[segment] + 1 + _ragged_arange(between)
        tail, run = corners[segment], corners[segment + 1] - corners[segment]
        left, along = gates[gate, 0], gates[gate, 1] - gates[gate, 0]
        across = along[:, 0] * run[:, 1] - along[:, 1] * run[:, 0]
        offset = along[:, 0] * (left - tail)[:, 1] - along[:, 1] * (left - tail)[:, 0]
        cut = np.divide(offset, across, out=np.full(across.shape, 0.5),
                        where=np.abs(across) > _TOUCH)
        place = np.arange(index.size) + np.r_[0, np.cumsum(between)]
        taut = np.empty((index.size + segment.size, 2))
        taut[place] = corners
        taut[place[segment] + 1 + _ragged_arange(between)] = \
            tail + np.clip(cut, 0.0, 1.0)[:, None] * run
        return taut

    def _corridor_test(self, route: np.ndarray) -> Callable:
        """
        Return the segment test of string pulling inside the corridor of a route.

        The corridor is the route's vertices and their neighbours of no higher weight than
        the route's costliest vertex: shortcuts stay off cells that the route avoids.
        """
        inside = np.zeros(self.num_vertices + 1, dtype=bool)
        inside[route] = True
        degree = np.diff(self.costs.indptr)[route]
        neighbours = self.costs.indices[np.repeat(self.costs.indptr[route], degree)
                                        + _ragged_arange(degree)]
        inside[neighbours[self.weight[neighbours] <= self.weight[route].max()]] = True
        height, width = self.shape

        def clear(start: np.ndarray, end: np.ndarray) -> np.ndarray:
            segment, row, col = _touched_cells(start, end)
            within = (row >= 0) & (row < height) & (col >= 0) & (col < width)
            hit = ~within
            # vertex_of is -1 on blocked cells, which index the last, False, entry.
            hit[within] = ~inside[self.vertex_of[row[within], col[within]]]
            return np.bincount(segment[hit], minlength=start.shape[0]) == 0

        return clear

    def _detour(self, vertex: int, entry: np.ndarray, exit_: np.ndarray) -> np.ndarray:
        """Return the cell centres of an 8-connected route through a vertex's own cells."""
        top, left, bottom, right = self.box[vertex].tolist()
        inside = self.vertex_of[top:bottom, left:right] == vertex
        graph, ids = grid_graph(inside)
        first, last = (self._cell_of(point, vertex) for point in (entry, exit_))
        source, target = ids[first[0] - top, first[1] - left], ids[last[0] - top, last[1] - left]
        predecessor = dijkstra(graph, indices=source, return_predecessors=True)[1]
        rows, cols = np.nonzero(inside)
        cells = route_of(predecessor, int(source), int(target))
        return np.stack([cols[cells] + left + 0.5, rows[cells] + top + 0.5], axis=1)

    def _cell_of(self, point: np.ndarray, vertex: int) -> tuple[int, int]:
        """Return the cell of a vertex that holds a point, or has it on its side."""
        for d_x, d_y in ((0.0, 0.0), (-0.25, 0.0), (0.0, -0.25), (-0.25, -0.25)):
            cell = self._cell(point + (d_x, d_y))
            if cell is not None and self.vertex_of[cell] == vertex:
                return cell
        raise AssertionError(f'the point {_text(point)} is not on a cell of vertex {vertex}')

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
        """Say why a point has no vertex."""
        return 'outside the map' if self._cell(point) is None else 'in a blocked cell'

    def _nearest_reachable(self, goal: np.ndarray, tolerance: float,
                           distance: np.ndarray) -> np.ndarray | None:
        """Return the centre nearest the goal of a reachable cell within the tolerance."""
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
        usable[usable] = np.isfinite(distance[vertex[usable]])
        if not usable.any():
            return None
        best = np.argmin(np.where(usable, gap, np.inf))
        return np.array([centre_x.flat[best], centre_y.flat[best]])

    def _edges_of(self, tail: np.ndarray, head: np.ndarray) -> np.ndarray:
        """Return the index in ``costs.data`` of each edge (tail, head)."""
        degree = np.diff(self.costs.indptr)[tail]
        slots = np.repeat(self.costs.indptr[tail], degree) + _ragged_arange(degree)
        return slots[self.costs.indices[slots] == np.repeat(head, degree)]


def _text(point) -> str:
    """Return a point as '(x, y)'."""
    x, y = np.asarray(point, dtype=float).reshape(2)
    return f'({x:.6g}, {y:.6g})'


def _components(free: np.ndarray, leaf_of: np.ndarray) -> tuple[np.ndarray, int]:
    """Return the vertex of every cell, eq. (components), -1 on blocked cells, and |V|."""
    ids = np.full(free.shape, -1, dtype=np.int64)
    count = int(free.sum())
    ids[free] = np.arange(count)
    across = free[:, :-1] & free[:, 1:] & (leaf_of[:, :-1] == leaf_of[:, 1:])
    up = free[:-1, :] & free[1:, :] & (leaf_of[:-1, :] == leaf_of[1:, :])
    tail = np.concatenate([ids[:, :-1][across], ids[:-1, :][up]])
    head = np.concatenate([ids[:, 1:][across], ids[1:, :][up]])
    links = coo_matrix((np.ones(tail.size, dtype=np.int8), (tail, head)), shape=(count, count))
    vertices, label = connected_components(links, directed=False)
    vertex_of = np.full(free.shape, -1, dtype=np.int64)
    vertex_of[free] = label
    return vertex_of, int(vertices)


def _edges(vertex_of: np.ndarray, centre: np.ndarray, weight: np.ndarray,
           resolution: float) -> tuple[csr_matrix, np.ndarray]:
    """
    Return the edge costs of eq. (cost), the portals and gates, in the order of the CSR data.

    Every pair of side-adjacent cells of two vertices is a unit piece of their shared
    boundary, all on one line; the portal is the midpoint of the middle piece along it, and
    the gate runs between the midpoints of the end pieces of the gapless run holding it.
    """
    left, right = vertex_of[:, :-1], vertex_of[:, 1:]
    below, above = vertex_of[:-1, :], vertex_of[1:, :]
    across = (left != right) & (left >= 0) & (right >= 0)
    up = (below != above) & (below >= 0) & (above >= 0)
    rows_x, cols_x = np.nonzero(across)
    rows_y, cols_y = np.nonzero(up)
    first = np.concatenate([left[across], below[up]]).astype(np.int64)
    second = np.concatenate([right[across], above[up]]).astype(np.int64)
    # Each unit piece from (x0, y0) to (x1, y1).
    x0 = np.concatenate([cols_x + 1, cols_y]).astype(float)
    x1 = np.concatenate([cols_x + 1, cols_y + 1]).astype(float)
    y0 = np.concatenate([rows_x, rows_y + 1]).astype(float)
    y1 = np.concatenate([rows_x + 1, rows_y + 1]).astype(float)
    count = centre.shape[0]
    keys = np.minimum(first, second) * count + np.maximum(first, second)
    order = np.argsort(keys, kind='stable')
    keys = keys[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]]) if keys.size else \
        np.zeros(0, dtype=np.int64)
    u, v = keys[starts] // count, keys[starts] % count
    # The pieces of a pair come in order along their line: rows, then columns, ascending.
    middle = starts + np.diff(np.r_[starts, keys.size]) // 2
    centre_x, centre_y = (x0[order] + x1[order]) / 2, (y0[order] + y1[order]) / 2
    portal = np.stack([centre_x[middle], centre_y[middle]], axis=1)
    # Runs of pieces that follow one another without a gap; the gate spans the middle one's.
    along = centre_x + centre_y
    run = np.cumsum(np.r_[True, (keys[1:] != keys[:-1]) | (np.diff(along) != 1)]) - 1
    run_first = np.flatnonzero(np.r_[True, run[1:] != run[:-1]])
    run_last = np.r_[run_first[1:], keys.size] - 1
    first_piece, last_piece = run_first[run[middle]], run_last[run[middle]]
    gate = np.stack([np.stack([centre_x[first_piece], centre_y[first_piece]], axis=1),
                     np.stack([centre_x[last_piece], centre_y[last_piece]], axis=1)], axis=1)
    cost = resolution * (np.hypot(*(centre[u] - portal).T) * weight[u]
                         + np.hypot(*(portal - centre[v]).T) * weight[v])
    tail, head = np.concatenate([u, v]), np.concatenate([v, u])
    order = np.lexsort((head, tail))
    tail, head = tail[order], head[order]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(tail, minlength=count))])
    costs = csr_matrix((np.concatenate([cost, cost])[order], head, indptr), shape=(count, count))
    return costs, np.concatenate([portal, portal])[order], np.concatenate([gate, gate])[order]
