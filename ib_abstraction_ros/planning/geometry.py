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

from .kernels import segments_touch
from ..errors import InputError

__all__ = ['blocked_cells', 'grid_graph', 'route_of', 'segments_clear', 'string_pull']

# String pulling looks this many poses ahead.
PULL_WINDOW = 32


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
    start = np.atleast_2d(np.asarray(start, dtype=float))
    end = np.atleast_2d(np.asarray(end, dtype=float))
    return ~segments_touch(np.asarray(blocked, dtype=bool), 0, start, end)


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
                window: int = PULL_WINDOW) -> np.ndarray:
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
