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

"""The fine-grid geometry of planning: blocked cells, clear segments, grid search, smoothing."""

import math
from typing import Callable

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix

from ..errors import InputError

__all__ = ['blocked_cells', 'funnel', 'grid_graph', 'route_of', 'segments_clear',
           'string_pull']

# String pulling looks this many poses ahead.
_PULL_WINDOW = 32
# Slack of the cell tests: a segment within it of a cell's side touches the cell.
_TOUCH = 1e-9


def blocked_cells(occupancy: np.ndarray, lethal: int = 65,
                  allow_unknown: bool = False) -> np.ndarray:
    """
    Return the cells a path may not touch.

    Parameters
    ----------
    occupancy : numpy.ndarray
        (H, W) values in -1..100, -1 unknown.
    lethal : int
        Occupancy from which a cell is blocked, 1..100.
    allow_unknown : bool
        Whether unknown cells may be crossed.

    Returns
    -------
    numpy.ndarray of bool
        (H, W), True where blocked.

    Raises
    ------
    InputError
        If the grid or the threshold is out of range.

    """
    occupancy = np.asarray(occupancy)
    if occupancy.ndim != 2 or min(occupancy.shape) < 1:
        raise InputError(f'the occupancy grid must be 2-D and non-empty, got shape '
                         f'{occupancy.shape}')
    if not np.issubdtype(occupancy.dtype, np.integer):
        raise InputError(f'the occupancy grid must hold integers -1..100, got {occupancy.dtype}')
    bad = (occupancy < -1) | (occupancy > 100)
    if bad.any():
        raise InputError(f'occupancy values must lie in -1..100; {int(bad.sum())} do not, '
                         f'e.g. {int(occupancy[bad][0])}')
    if isinstance(lethal, bool) or not isinstance(lethal, (int, np.integer)) \
            or not 1 <= lethal <= 100:
        raise InputError(f'plan_lethal must be an integer in 1..100, got {lethal!r}')
    blocked = occupancy >= lethal
    return blocked if allow_unknown else blocked | (occupancy < 0)


def segments_clear(blocked: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """
    Return, for each straight segment, whether it touches no blocked cell.

    Cell (i, j) is the closed square [j, j + 1] x [i, i + 1]. A segment meets the columns
    ceil(x_min) - 1 .. floor(x_max); over column j it spans y in [y_a, y_b], so it meets rows
    ceil(y_a) - 1 .. floor(y_b) there. Cells outside the map are blocked.

    Parameters
    ----------
    blocked : numpy.ndarray of bool
        (H, W) blocked cells.
    start, end : numpy.ndarray
        (m, 2) end points (x, y) in cell units: x along columns, y along rows.

    Returns
    -------
    numpy.ndarray of bool
        (m,), True where the segment is clear.

    """
    segment, row, col = _touched_cells(start, end)
    height, width = blocked.shape
    inside = (row >= 0) & (row < height) & (col >= 0) & (col < width)
    hit = ~inside
    hit[inside] = blocked[row[inside], col[inside]]
    return np.bincount(segment[hit], minlength=np.atleast_2d(start).shape[0]) == 0


def _touched_cells(start: np.ndarray, end: np.ndarray) -> tuple[np.ndarray, ...]:
    """Return (segment, row, col) of every closed cell each segment meets."""
    start, end = np.atleast_2d(start).astype(float), np.atleast_2d(end).astype(float)
    swap = start[:, 0] > end[:, 0]
    left = np.where(swap[:, None], end, start)
    right = np.where(swap[:, None], start, end)
    count = left.shape[0]
    first = np.ceil(left[:, 0] - _TOUCH).astype(np.int64) - 1
    last = np.floor(right[:, 0] + _TOUCH).astype(np.int64)
    segment = np.repeat(np.arange(count), last - first + 1)
    column = first[segment] + _ragged_arange(last - first + 1)
    x_low, x_high = left[segment, 0], right[segment, 0]
    y_low, y_high = left[segment, 1], right[segment, 1]
    run = x_high - x_low
    slope = np.divide(y_high - y_low, run, out=np.zeros_like(run), where=run > 0)
    x_a, x_b = np.maximum(column, x_low), np.minimum(column + 1, x_high)
    y_a = np.where(run > 0, y_low + (x_a - x_low) * slope, y_low)
    y_b = np.where(run > 0, y_low + (x_b - x_low) * slope, y_high)
    row_first = np.ceil(np.minimum(y_a, y_b) - _TOUCH).astype(np.int64) - 1
    row_last = np.floor(np.maximum(y_a, y_b) + _TOUCH).astype(np.int64)
    rows_per = np.maximum(row_last - row_first + 1, 0)
    cell_segment = np.repeat(segment, rows_per)
    cell_column = np.repeat(column, rows_per)
    cell_row = np.repeat(row_first, rows_per) + _ragged_arange(rows_per)
    return cell_segment, cell_row, cell_column


def _ragged_arange(counts: np.ndarray) -> np.ndarray:
    """Return 0..n_i - 1 for every count n_i, concatenated."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    return np.arange(total, dtype=np.int64) - starts


def grid_graph(free: np.ndarray, scale: float = 1.0) -> tuple[csr_matrix, np.ndarray]:
    """
    Return the 8-connected graph of free cells without corner cutting.

    A diagonal step is an edge only when both cells beside it are free too, so that the
    segment between the cell centres touches free cells only.

    Parameters
    ----------
    free : numpy.ndarray of bool
        (H, W) free cells.
    scale : float
        Length of a side step; a diagonal one costs sqrt(2) times as much.

    Returns
    -------
    tuple
        The (n, n) symmetric cost matrix over the free cells in row-major order, and the
        (H, W) vertex of every cell, -1 where it is not free.

    """
    height, width = free.shape
    ids = np.full(free.shape, -1, dtype=np.int64)
    count = int(free.sum())
    ids[free] = np.arange(count)
    tails, heads, costs = [], [], []
    for step_row, step_col in ((0, 1), (1, 0), (1, 1), (1, -1)):
        rows, cols = slice(0, height - step_row), slice(max(-step_col, 0),
                                                        width - max(step_col, 0))
        near_rows = slice(step_row, height)
        near_cols = slice(max(step_col, 0), width - max(-step_col, 0))
        both = free[rows, cols] & free[near_rows, near_cols]
        if step_row and step_col:
            both &= free[near_rows, cols] & free[rows, near_cols]
        tails.append(ids[rows, cols][both])
        heads.append(ids[near_rows, near_cols][both])
        costs.append(np.full(int(both.sum()), scale * math.hypot(step_row, step_col)))
    tail, head, cost = (np.concatenate(part) for part in (tails, heads, costs))
    ends = (np.concatenate([tail, head]), np.concatenate([head, tail]))
    return coo_matrix((np.concatenate([cost, cost]), ends), shape=(count, count)).tocsr(), ids


def route_of(predecessor: np.ndarray, source: int, target: int) -> np.ndarray:
    """
    Return the vertices from source to target along Dijkstra's predecessors.

    Parameters
    ----------
    predecessor : numpy.ndarray
        Dijkstra's predecessors from the source; the target must be reachable.
    source, target : int
        The ends.

    Returns
    -------
    numpy.ndarray of int64
        The vertices, source first.

    """
    path = [target]
    while path[-1] != source:
        path.append(int(predecessor[path[-1]]))
    return np.array(path[::-1], dtype=np.int64)


def string_pull(clear: Callable[[np.ndarray, np.ndarray], np.ndarray], points: np.ndarray,
                window: int = _PULL_WINDOW) -> np.ndarray:
    """
    Shorten a clear polyline: join each pose to the farthest of the next ones it sees.

    Parameters
    ----------
    clear : callable
        ``clear(start, end)``: whether each segment of (m, 2) end points is clear, as
        :func:`segments_clear` with its blocked cells bound.
    points : numpy.ndarray
        (n, 2) poses in cell units whose consecutive segments are clear.
    window : int
        How many poses ahead are tried from each pose.

    Returns
    -------
    numpy.ndarray
        The kept poses, first and last included; every segment is clear.

    """
    kept, current = [0], 0
    while current < len(points) - 1:
        ahead = np.arange(current + 1, min(current + window, len(points) - 1) + 1)
        seen = clear(np.repeat(points[current:current + 1], ahead.size, 0), points[ahead])
        # The next pose is always clear; the farthest clear one is taken.
        current = int(ahead[np.flatnonzero(seen)[-1]]) if seen.any() else current + 1
        kept.append(current)
    return points[kept]


def funnel(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the shortest polyline through a sequence of gates, eq. (funnel).

    Gate i is the segment from left[i] to right[i], its ends named as seen going through
    it; the first and last gates are points. The polyline is pulled taut like a string: from
    its last corner, the apex, the gates ahead are seen inside a funnel between a left and a
    right ray, each narrowed to a gate's end while that end lies inside. A gate end beyond
    the other ray makes that ray's end the next corner (the simple stupid funnel algorithm).
    Where the gates bound a convex corridor, no shorter polyline goes through them all.

    Parameters
    ----------
    left, right : numpy.ndarray
        (n, 2) ends (x, y) of the gates, n >= 2.

    Returns
    -------
    tuple of numpy.ndarray
        The (k,) gate of each corner, increasing, and the (k, 2) corners, each a gate end:
        the first gate's point first, the last one's last.

    """
    left_x, left_y = left[:, 0].tolist(), left[:, 1].tolist()
    right_x, right_y = right[:, 0].tolist(), right[:, 1].tolist()

    def turn(apex: int, end: tuple, x: float, y: float) -> float:
        """Return > 0 where (x, y) lies left of the ray from the apex through an end."""
        return (end[0] - corners[apex][0]) * (y - corners[apex][1]) - \
            (end[1] - corners[apex][1]) * (x - corners[apex][0])

    last = len(left_x) - 1
    corners, gates = [(left_x[0], left_y[0])], [0]
    left_end = right_end = corners[0]
    left_gate = right_gate = 0
    gate = 1
    while gate <= last:
        apex = len(corners) - 1
        new_right = (right_x[gate], right_y[gate])
        new_left = (left_x[gate], left_y[gate])
        corner = None
        if turn(apex, right_end, *new_right) >= 0:
            if right_end == corners[apex] or turn(apex, left_end, *new_right) < 0:
                right_end, right_gate = new_right, gate
            else:
                corner = left_end, left_gate
        if corner is None and turn(apex, left_end, *new_left) <= 0:
            if left_end == corners[apex] or turn(apex, right_end, *new_left) > 0:
                left_end, left_gate = new_left, gate
            else:
                corner = right_end, right_gate
        if corner is None:
            gate += 1
            continue
        corners.append(corner[0])
        gates.append(corner[1])
        left_end = right_end = corner[0]
        left_gate = right_gate = corner[1]
        gate = corner[1] + 1
    if gates[-1] != last:
        corners.append((left_x[last], left_y[last]))
        gates.append(last)
    return np.array(gates, dtype=np.int64), np.array(corners, dtype=float)
