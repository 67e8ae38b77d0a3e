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
The ``slam`` scenario: a floor plan as the growing map of a robot that explores it.

:func:`slam_frames` yields one :class:`~ib_abstraction_ros.maps.MapData` per step of the
robot's drive; :func:`slam` is the last of them, the whole floor plan.
"""

from collections.abc import Iterator
import math

import numpy as np

from .building import draw_floorplan, floorplan, Layout, Plan
from .common import checked_count, checked_resolution, checked_seed, FREE, grid_shape
from .common import OCCUPIED, SCENARIO_RESOLUTION, UNKNOWN
from ..maps import MapData

__all__ = ['SLAM_SIZE', 'slam', 'slam_frames']

# SLAM: the robot's sensor range and path step as fractions of the map's longer side, the
# grid on which the reveal times are computed, how many frames the door stays put, and the
# final map's default side.
_SENSOR_RANGE = 0.18
_PATH_STEP = 0.005
_REVEAL_GRID = 64
_DOOR_FRAMES = 2
SLAM_SIZE = 128


def slam(size: int | tuple[int, int] = SLAM_SIZE, seed: int = 0) -> np.ndarray:
    """
    Make the final map of the ``slam`` scenario: the fully explored floor plan.

    It is :func:`floorplan` of the same size and seed, which is the last frame of
    :func:`slam_frames` for any frame count.

    Parameters
    ----------
    size : int or tuple of int
        Side length of a square map, or (height, width); each at least 1.
    seed : int
        Seed of the random layout, at least 0.

    Returns
    -------
    numpy.ndarray
        ``int8`` array of shape (height, width) with values -1, 0 and 100.

    Raises
    ------
    InputError
        If the size or seed is invalid.

    """
    return floorplan(size, seed)


def slam_frames(
    count: int = 10,
    size: int | tuple[int, int] = SLAM_SIZE,
    seed: int = 0,
    resolution: float = SCENARIO_RESOLUTION,
) -> Iterator[MapData]:
    """
    Make the growing map of a robot that explores a floor plan, one frame per step.

    The world is :func:`floorplan` of ``size`` and ``seed``. The robot starts where the
    corridors cross, at the map frame's origin (0, 0), drives to the ends of the horizontal
    corridor and then of the vertical one, and sees everything within a fixed range of its
    path, through walls. Frame k (0-based) shows what it has seen after the fraction
    (k + 1) / count of its drive; the rest is unknown (-1). A frame's grid is the bounding
    box of what has been seen, so width and height grow and, when the box grows to the left
    or down, the origin moves: a world feature keeps its place in the map frame. The last
    frame is the whole floor plan, including space the path never came near. One door seen
    early is open in the last two frames, closed in the two before them, and so on back.

    Parameters
    ----------
    count : int
        Number of frames, at least 1.
    size : int or tuple of int
        Side of the final, square map, or its (height, width); each at least 1.
    seed : int
        Seed of the floor plan, at least 0.
    resolution : float
        Side of a cell in metres.

    Returns
    -------
    collections.abc.Iterator of MapData
        The frames, made one at a time; ``source`` reads e.g. ``'slam frame 3/10'``.

    Raises
    ------
    InputError
        If the count, size, seed or resolution is invalid (raised by this call, before the
        first frame).

    """
    frame_count = checked_count(count)
    height, width = grid_shape(size)
    world_seed = checked_seed(seed)
    return _slam_frames(frame_count, height, width, world_seed, checked_resolution(resolution))


def _slam_frames(count: int, height: int, width: int, seed: int,
                 resolution: float) -> Iterator[MapData]:
    """
    Yield the frames of :func:`slam_frames`, whose arguments are checked.

    Parameters
    ----------
    count : int
        Number of frames.
    height : int
        Rows of the final map.
    width : int
        Columns of the final map.
    seed : int
        Seed of the floor plan.
    resolution : float
        Side of a cell in metres.

    Yields
    ------
    MapData
        One frame per step of the robot's drive.

    """
    plan, layout = draw_floorplan(height, width, seed)
    world = plan.grid
    reveal = _reveal_times(height, width, layout)
    rows = (np.arange(height) * reveal.shape[0]) // height
    cols = (np.arange(width) * reveal.shape[1]) // width
    start_row = min(int(layout.cross_y * height), height - 1)
    start_col = min(int(layout.cross_x * width), width - 1)
    door = _first_door(plan, reveal, rows, cols)
    # The times at which the robot sees new tiles; the frames before the last are spread
    # evenly over them, so each frame sees more than the one before while there are enough.
    events = np.unique(reveal[reveal < 1.0])
    for index in range(count):
        # Door state counts back from the last frame, which shows the floor plan as drawn.
        closed = door is not None and (count - 1 - index) // _DOOR_FRAMES % 2 == 1
        if index == count - 1 or events.size == 0:
            seen = np.ones(reveal.shape, dtype=bool)
        else:
            seen = reveal <= events[index * events.size // (count - 1)]
        seen_rows = np.flatnonzero(seen.any(axis=1)[rows])
        seen_cols = np.flatnonzero(seen.any(axis=0)[cols])
        row0, row1 = int(seen_rows[0]), int(seen_rows[-1]) + 1
        col0, col1 = int(seen_cols[0]), int(seen_cols[-1]) + 1
        drawn = world
        if closed:
            drawn = world.copy()
            drawn[door] = OCCUPIED
        frame = drawn[row0:row1, col0:col1].copy()
        frame[~seen[np.ix_(rows[row0:row1], cols[col0:col1])]] = UNKNOWN
        yield MapData(
            occupancy=frame, resolution=resolution,
            origin=((col0 - start_col) * resolution, (row0 - start_row) * resolution, 0.0),
            source=f'slam frame {index + 1}/{count}')


def _reveal_times(height: int, width: int, layout: Layout) -> np.ndarray:
    """
    Return when the robot of :func:`slam_frames` first sees each part of the map.

    Parameters
    ----------
    height : int
        Rows of the map.
    width : int
        Columns of the map.
    layout : Layout
        The floor plan's corridors, along which the robot drives.

    Returns
    -------
    numpy.ndarray
        ``float64`` array of at most ``_REVEAL_GRID`` x ``_REVEAL_GRID`` tiles covering the map:
        the fraction of the drive done when a tile's centre first lies within sensor range,
        or 1 for tiles never in range.

    """
    scale = np.array([width, height], dtype=float) / max(height, width)
    start = np.array([layout.cross_x, layout.cross_y])
    ends = [(layout.right, layout.cross_y), (layout.cross_x, layout.top),
            (layout.left, layout.cross_y), (layout.cross_x, layout.bottom)]
    corners = [(layout.right, layout.top), (layout.left, layout.top),
               (layout.left, layout.bottom), (layout.right, layout.bottom)]
    # Out along each corridor arm in turn, crossing the block between it and the next.
    waypoints = [start]
    for end, corner in zip(ends, corners):
        waypoints.extend([np.asarray(end), 0.5 * (start + corner)])
    waypoints = np.array(waypoints) * scale
    legs = np.diff(waypoints, axis=0)
    lengths = np.hypot(legs[:, 0], legs[:, 1])
    total = float(lengths.sum())
    samples = max(2, math.ceil(total / _PATH_STEP) + 1)
    distance = np.linspace(0.0, total, samples)
    leg_ends = np.cumsum(lengths)
    leg = np.minimum(np.searchsorted(leg_ends, distance, side='right'), len(legs) - 1)
    along = (distance - (leg_ends[leg] - lengths[leg])) / np.maximum(lengths[leg], 1e-12)
    path = waypoints[leg] + legs[leg] * along[:, np.newaxis]
    tile_rows, tile_cols = min(height, _REVEAL_GRID), min(width, _REVEAL_GRID)
    tile_x = (np.arange(tile_cols) + 0.5) / tile_cols * scale[0]
    tile_y = (np.arange(tile_rows) + 0.5) / tile_rows * scale[1]
    fraction = distance / max(total, 1e-12)
    reveal = np.ones((tile_rows, tile_cols))
    for (x, y), done in zip(path[::-1], fraction[::-1]):
        in_range = (tile_y[:, np.newaxis] - y) ** 2 + (tile_x - x) ** 2 <= _SENSOR_RANGE ** 2
        reveal[in_range] = done
    return reveal


def _first_door(plan: Plan, reveal: np.ndarray, rows: np.ndarray,
                cols: np.ndarray) -> tuple[slice, slice] | None:
    """
    Pick the door that the robot of :func:`slam_frames` sees whole first.

    Parameters
    ----------
    plan : Plan
        The floor plan, with the doors it opened.
    reveal : numpy.ndarray
        The reveal times of :func:`_reveal_times`.
    rows : numpy.ndarray
        The reveal tile row of each map row.
    cols : numpy.ndarray
        The reveal tile column of each map column.

    Returns
    -------
    tuple of slice or None
        The rows and columns of the door's wall, or None when no door is open and free in the
        plan (on very small maps).

    """
    best, best_time = None, math.inf
    for rect in plan.doors:
        door_rows, door_cols = plan.cells(rect)
        cells = plan.grid[door_rows, door_cols]
        if cells.size == 0 or np.any(cells != FREE):
            continue
        time = float(reveal[np.ix_(rows[door_rows], cols[door_cols])].max())
        if time < best_time:
            best, best_time = (door_rows, door_cols), time
    return best
