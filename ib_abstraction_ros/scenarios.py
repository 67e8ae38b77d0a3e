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
Synthetic occupancy maps for tests, examples and benchmarks.

Every scenario is deterministic: the same seed and size give the same array, built from
:func:`numpy.random.default_rng`. A scenario returns ``int8`` occupancy in -1..100 in the
``nav_msgs/OccupancyGrid`` convention (row index = y, row 0 at the bottom). Its layout is
drawn in coordinates relative to the map's sides, so one seed gives the same world at every
size, sampled more finely on a larger grid. :func:`slam_frames` plays a floor plan as the
growing map of a robot that explores it, one :class:`~ib_abstraction_ros.maps.MapData` per
step.
"""

from collections.abc import Callable
from collections.abc import Iterator
from dataclasses import dataclass
import math
from numbers import Integral
from numbers import Real

import numpy as np
from scipy import ndimage

from .errors import InputError
from .maps import MapData

__all__ = [
    'DEFAULT_FRAME_COUNTS',
    'SCENARIOS',
    'SCENARIO_RESOLUTION',
    'floorplan',
    'make_scenario',
    'scenario_frames',
    'slam',
    'slam_frames',
    'terrain',
]

_UNKNOWN = -1
_FREE = 0
_OCCUPIED = 100

# Terrain: Gaussian bumps of random sign, centre and width, in map-relative units.
_TERRAIN_BUMPS = 96
_TERRAIN_WIDTHS = (0.02, 0.25)
_SEA_FRACTION = 0.25
_PLATEAU_FRACTION = 0.12
_QUANTILE_SAMPLES = 512

# Floorplan lengths, as fractions of the map's side.
_WALL = 0.008
_DOOR = 0.035
_CORRIDOR = 0.06
_ROOM_MAX = (0.16, 0.26)
_UNEXPLORED_ROOM_CHANCE = 0.25
_FURNISHED_ROOM_CHANCE = 0.6
_SIDE_INDEX = {'left': 0, 'bottom': 1, 'right': 2, 'top': 3}

# SLAM: the robot's sensor range and path step as fractions of the map's longer side, the
# grid on which the reveal times are computed, how many frames the door stays put, and the
# final map's default side.
_SENSOR_RANGE = 0.18
_PATH_STEP = 0.005
_REVEAL_GRID = 64
_DOOR_FRAMES = 2
_SLAM_SIZE = 128

# Side of a cell of a scenario frame, in metres.
SCENARIO_RESOLUTION = 0.05

_Rect = tuple[float, float, float, float]
_Segment = tuple[str, float, float, float]


@dataclass(frozen=True)
class _Layout:
    """Where a floor plan's building and corridors lie, in map-relative units."""

    left: float
    bottom: float
    right: float
    top: float
    cross_x: float
    cross_y: float


def terrain(size: int | tuple[int, int] = 128, seed: int = 0) -> np.ndarray:
    """
    Make a smooth elevation-like occupancy field, every cell known.

    The field is a sum of Gaussian bumps of random sign, centre and width. Its lowest quarter
    is flattened to 0 (sea level) and its highest eighth to 100 (plateaus), so it has large
    uniform regions next to smooth slopes, like the paper's 128 x 128 elevation example.

    Parameters
    ----------
    size : int or tuple of int
        Side length of a square map, or (height, width); each at least 1.
    seed : int
        Seed of the random layout, at least 0.

    Returns
    -------
    numpy.ndarray
        ``int8`` array of shape (height, width) with values in 0..100.

    Raises
    ------
    InputError
        If the size or seed is invalid.

    """
    height, width = _grid_shape(size)
    rng = np.random.default_rng(_checked_seed(seed))
    centres = rng.uniform(-0.1, 1.1, size=(_TERRAIN_BUMPS, 2))
    widths = np.exp(rng.uniform(*np.log(_TERRAIN_WIDTHS), size=_TERRAIN_BUMPS))
    amplitudes = rng.normal(0.0, 1.0, size=_TERRAIN_BUMPS) * widths
    rows = (np.arange(height) + 0.5) / height
    cols = (np.arange(width) + 0.5) / width
    row_factors = np.exp(-0.5 * ((rows[:, np.newaxis] - centres[:, 1]) / widths) ** 2)
    col_factors = np.exp(-0.5 * ((cols[:, np.newaxis] - centres[:, 0]) / widths) ** 2)
    # A sum of separable bumps is one matrix product: (H, K) @ (K, W).
    field = (row_factors * amplitudes) @ col_factors.T
    row_step = -(-height // _QUANTILE_SAMPLES)
    col_step = -(-width // _QUANTILE_SAMPLES)
    sea, summit = np.quantile(
        field[::row_step, ::col_step], [_SEA_FRACTION, 1.0 - _PLATEAU_FRACTION])
    span = max(summit - sea, np.finfo(float).tiny)
    scaled = np.clip((field - sea) / span, 0.0, 1.0)
    return np.rint(scaled * _OCCUPIED).astype(np.int8)


def floorplan(size: int | tuple[int, int] = 256, seed: int = 0) -> np.ndarray:
    """
    Make a building floor plan: rooms off two crossing corridors.

    The building is a rectangle of free space walled at 100 and surrounded by unknown space
    (-1), entered through a door at the end of a corridor. A horizontal and a vertical
    corridor cross it; the four blocks between them are split into rooms, each joined to its
    neighbours and to the corridors by doors. Some rooms hold furniture (occupied
    rectangles) and about a quarter are unexplored (unknown inside their walls), as is any
    room that can be reached only through an unexplored one, so the free space is one
    connected region.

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
    height, width = _grid_shape(size)
    plan, _ = _draw_floorplan(height, width, _checked_seed(seed))
    return plan.grid


def slam(size: int | tuple[int, int] = _SLAM_SIZE, seed: int = 0) -> np.ndarray:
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
    size: int | tuple[int, int] = _SLAM_SIZE,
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
    checked_count = _checked_count(count)
    height, width = _grid_shape(size)
    checked_seed = _checked_seed(seed)
    return _slam_frames(checked_count, height, width, checked_seed,
                        _checked_resolution(resolution))


SCENARIOS: dict[str, Callable[..., np.ndarray]] = {
    'terrain': terrain,
    'floorplan': floorplan,
    'slam': slam,
}


# Frames that scenario_frames makes when not told how many.
DEFAULT_FRAME_COUNTS = {'terrain': 1, 'floorplan': 1, 'slam': 10}


def scenario_frames(
    name: str,
    count: int | None = None,
    size: int | tuple[int, int] | None = None,
    seed: int = 0,
    resolution: float = SCENARIO_RESOLUTION,
) -> Iterator[MapData]:
    """
    Make a sequence of maps of a scenario, placed in the world.

    ``slam`` gives the frames of :func:`slam_frames`. Any other scenario gives ``count``
    maps of seeds ``seed``, ``seed + 1``, ... with their origin at (0, 0).

    Parameters
    ----------
    name : str
        A key of :data:`SCENARIOS`.
    count : int or None
        Number of maps, at least 1; ``None`` takes :data:`DEFAULT_FRAME_COUNTS`.
    size : int or tuple of int or None
        Side length of a square (final) map, or (height, width); ``None`` takes the
        scenario's default size.
    seed : int
        Seed of the first map, at least 0.
    resolution : float
        Side of a cell in metres.

    Returns
    -------
    collections.abc.Iterator of MapData
        The maps, made one at a time; ``source`` reads e.g. ``'terrain seed 3'``.

    Raises
    ------
    InputError
        If an argument is invalid (raised by this call, before the first map).

    """
    _checked_name(name)
    count = DEFAULT_FRAME_COUNTS[name] if count is None else _checked_count(count)
    if name == 'slam':
        return slam_frames(count, _SLAM_SIZE if size is None else size, seed, resolution)
    if size is not None:
        _grid_shape(size)
    first_seed = _checked_seed(seed)
    resolution = _checked_resolution(resolution)
    return (MapData(make_scenario(name, size, first_seed + index), resolution, (0.0, 0.0, 0.0),
                    f'{name} seed {first_seed + index}')
            for index in range(count))


def make_scenario(
    name: str,
    size: int | tuple[int, int] | None = None,
    seed: int = 0,
) -> np.ndarray:
    """
    Make the synthetic map called ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`SCENARIOS`.
    size : int or tuple of int or None
        Side length of a square map, or (height, width); ``None`` takes the scenario's
        default size.
    seed : int
        Seed of the random layout, at least 0.

    Returns
    -------
    numpy.ndarray
        ``int8`` occupancy of the scenario, values in -1..100.

    Raises
    ------
    InputError
        If the name is not a scenario, or the size or seed is invalid.

    """
    _checked_name(name)
    if size is None:
        return SCENARIOS[name](seed=seed)
    return SCENARIOS[name](size=size, seed=seed)


def _draw_floorplan(height: int, width: int, seed: int) -> tuple['_Plan', _Layout]:
    """
    Draw the floor plan of :func:`floorplan`.

    Parameters
    ----------
    height : int
        Number of rows.
    width : int
        Number of columns.
    seed : int
        Seed of the random layout.

    Returns
    -------
    plan : _Plan
        The drawn plan: its grid and the doors it opened.
    layout : _Layout
        Where the building and the corridors lie.

    """
    rng = np.random.default_rng(seed)
    plan = _Plan(height, width)
    left, right = rng.uniform(0.03, 0.08), rng.uniform(0.92, 0.97)
    bottom, top = rng.uniform(0.03, 0.08), rng.uniform(0.92, 0.97)
    cross_x = rng.uniform(left + 0.3 * (right - left), left + 0.7 * (right - left))
    cross_y = rng.uniform(bottom + 0.3 * (top - bottom), bottom + 0.7 * (top - bottom))
    half = 0.5 * _CORRIDOR
    blocks = [
        ((left, bottom, cross_x - half, cross_y - half), ('right', 'top')),
        ((cross_x + half, bottom, right, cross_y - half), ('left', 'top')),
        ((left, cross_y + half, cross_x - half, top), ('right', 'bottom')),
        ((cross_x + half, cross_y + half, right, top), ('left', 'bottom')),
    ]
    room_max = rng.uniform(*_ROOM_MAX)
    plan.fill((left, bottom, right, top), _FREE)
    plan.outline((left, bottom, right, top))
    rooms = []
    for block, corridor_sides in blocks:
        block_rooms, splits = _split_block(block, room_max, rng)
        for room in block_rooms:
            plan.outline(room)
        for split in splits:
            plan.door(*split, rng)
        for room in block_rooms:
            facing = [side for side in corridor_sides if room[_SIDE_INDEX[side]]
                      == block[_SIDE_INDEX[side]]]
            if facing:
                plan.door(*_side_segment(room, facing[rng.integers(len(facing))]), rng)
        rooms.extend(block_rooms)
    plan.door('vertical', left, cross_y - half, cross_y + half, rng)
    for room in rooms:
        if rng.random() < _UNEXPLORED_ROOM_CHANCE:
            plan.fill(plan.inside(room), _UNKNOWN)
        elif rng.random() < _FURNISHED_ROOM_CHANCE:
            for _ in range(rng.integers(1, 3)):
                plan.fill(_furniture(plan.inside(room), rng), _OCCUPIED)
    plan.keep_reachable(rooms)
    return plan, _Layout(left, bottom, right, top, cross_x, cross_y)


class _Plan:
    """A grid drawn in map-relative coordinates: x across columns, y along rows, 0..1."""

    def __init__(self, height: int, width: int) -> None:
        """
        Start an all-unknown grid.

        Parameters
        ----------
        height : int
            Number of rows.
        width : int
            Number of columns.

        """
        self.grid = np.full((height, width), _UNKNOWN, dtype=np.int8)
        self.wall = max(1, round(_WALL * min(height, width)))
        self.doors: list[_Rect] = []

    def fill(self, rect: _Rect, value: int) -> None:
        """
        Set the cells whose centres lie in a rectangle.

        Parameters
        ----------
        rect : tuple of float
            (x0, y0, x1, y1) in map-relative units.
        value : int
            The occupancy value to write.

        """
        self.grid[self.cells(rect)] = value

    def outline(self, rect: _Rect) -> None:
        """
        Draw walls along the four sides of a rectangle, centred on its edges.

        Parameters
        ----------
        rect : tuple of float
            (x0, y0, x1, y1) in map-relative units.

        """
        for segment in ('left', 'right', 'bottom', 'top'):
            self.fill(self._band(*_side_segment(rect, segment), 0.0), _OCCUPIED)

    def door(self, orientation: str, position: float, start: float, stop: float,
             rng: np.random.Generator) -> None:
        """
        Open a door at a random place in a wall segment, and note the wall it opened.

        Parameters
        ----------
        orientation : str
            ``'vertical'`` for a wall at x = ``position``, ``'horizontal'`` for y.
        position : float
            The wall's x or y.
        start : float
            Where the segment starts along the wall.
        stop : float
            Where the segment stops along the wall.
        rng : numpy.random.Generator
            Draws the door's place.

        """
        margin = 0.5 * _DOOR + _WALL
        centre = rng.uniform(start + margin, stop - margin) if stop - start > 2 * margin \
            else 0.5 * (start + stop)
        start, stop = centre - 0.5 * _DOOR, centre + 0.5 * _DOOR
        self.fill(self._band(orientation, position, start, stop, 1.0), _FREE)
        self.doors.append(self._band(orientation, position, start, stop, 0.0))

    def keep_reachable(self, rooms: list[_Rect]) -> None:
        """
        Keep only the largest free region: rooms it does not reach become unknown inside.

        Parameters
        ----------
        rooms : list of tuple of float
            The rooms, (x0, y0, x1, y1) in map-relative units.

        """
        labels, count = ndimage.label(self.grid == _FREE)
        if count < 2:
            return
        largest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
        for room in rooms:
            inside = self.cells(self.inside(room))
            if not np.any(labels[inside] == largest):
                self.grid[inside] = _UNKNOWN
        self.grid[(labels != 0) & (labels != largest)] = _UNKNOWN

    def inside(self, rect: _Rect) -> _Rect:
        """
        Shrink a room to the space inside its walls.

        Parameters
        ----------
        rect : tuple of float
            (x0, y0, x1, y1) in map-relative units.

        Returns
        -------
        tuple of float
            The rectangle without the half wall that lies inside it on each side.

        """
        height, width = self.grid.shape
        dx = 0.5 * self.wall / width
        dy = 0.5 * self.wall / height
        x0, y0, x1, y1 = rect
        return (x0 + dx, y0 + dy, x1 - dx, y1 - dy)

    def cells(self, rect: _Rect) -> tuple[slice, slice]:
        """
        Return the rows and columns of the cells whose centres lie in a rectangle.

        Parameters
        ----------
        rect : tuple of float
            (x0, y0, x1, y1) in map-relative units.

        Returns
        -------
        tuple of slice
            (rows, columns), clipped to the grid; empty when the rectangle is.

        """
        height, width = self.grid.shape
        x0, y0, x1, y1 = rect
        cols = slice(*np.clip(np.rint([x0 * width, x1 * width]), 0, width).astype(int))
        rows = slice(*np.clip(np.rint([y0 * height, y1 * height]), 0, height).astype(int))
        return rows, cols

    def _band(self, orientation: str, position: float, start: float, stop: float,
              extra: float) -> _Rect:
        """
        Return the rectangle a wall segment covers.

        Parameters
        ----------
        orientation : str
            ``'vertical'`` or ``'horizontal'``.
        position : float
            The wall's x or y.
        start : float
            Where the segment starts along the wall.
        stop : float
            Where the segment stops along the wall.
        extra : float
            Wall widths added across the wall (a door cuts a little wider than the wall).

        Returns
        -------
        tuple of float
            (x0, y0, x1, y1) in map-relative units.

        """
        height, width = self.grid.shape
        across = (self.wall * (1.0 + extra)) / (width if orientation == 'vertical' else height)
        along = self.wall / (height if orientation == 'vertical' else width)
        low, high = position - 0.5 * across, position + 0.5 * across
        if orientation == 'vertical':
            return (low, start - 0.5 * along, high, stop + 0.5 * along)
        return (start - 0.5 * along, low, stop + 0.5 * along, high)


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
    plan, layout = _draw_floorplan(height, width, seed)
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
            drawn[door] = _OCCUPIED
        frame = drawn[row0:row1, col0:col1].copy()
        frame[~seen[np.ix_(rows[row0:row1], cols[col0:col1])]] = _UNKNOWN
        yield MapData(
            occupancy=frame, resolution=resolution,
            origin=((col0 - start_col) * resolution, (row0 - start_row) * resolution, 0.0),
            source=f'slam frame {index + 1}/{count}')


def _reveal_times(height: int, width: int, layout: _Layout) -> np.ndarray:
    """
    Return when the robot of :func:`slam_frames` first sees each part of the map.

    Parameters
    ----------
    height : int
        Rows of the map.
    width : int
        Columns of the map.
    layout : _Layout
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


def _first_door(plan: '_Plan', reveal: np.ndarray, rows: np.ndarray,
                cols: np.ndarray) -> tuple[slice, slice] | None:
    """
    Pick the door that the robot of :func:`slam_frames` sees whole first.

    Parameters
    ----------
    plan : _Plan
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
        if cells.size == 0 or np.any(cells != _FREE):
            continue
        time = float(reveal[np.ix_(rows[door_rows], cols[door_cols])].max())
        if time < best_time:
            best, best_time = (door_rows, door_cols), time
    return best


def _side_segment(rect: _Rect, side: str) -> _Segment:
    """
    Return one side of a rectangle as a wall segment.

    Parameters
    ----------
    rect : tuple of float
        (x0, y0, x1, y1).
    side : str
        ``'left'``, ``'right'``, ``'bottom'`` or ``'top'``.

    Returns
    -------
    tuple
        (orientation, position, start, stop) as :meth:`_Plan.door` takes them.

    """
    x0, y0, x1, y1 = rect
    if side in ('left', 'right'):
        return ('vertical', x0 if side == 'left' else x1, y0, y1)
    return ('horizontal', y0 if side == 'bottom' else y1, x0, x1)


def _split_block(block: _Rect, room_max: float,
                 rng: np.random.Generator) -> tuple[list[_Rect], list[_Segment]]:
    """
    Split a block into rooms by cutting the longer side until rooms are small enough.

    Parameters
    ----------
    block : tuple of float
        (x0, y0, x1, y1) of the block.
    room_max : float
        Longest side a room may keep.
    rng : numpy.random.Generator
        Draws where to cut.

    Returns
    -------
    rooms : list of tuple
        The rooms, as rectangles tiling the block.
    splits : list of tuple
        The walls between them, as (orientation, position, start, stop) segments.

    """
    pending = [block]
    rooms = []
    splits = []
    while pending:
        x0, y0, x1, y1 = pending.pop()
        if max(x1 - x0, y1 - y0) <= room_max:
            rooms.append((x0, y0, x1, y1))
        elif x1 - x0 >= y1 - y0:
            cut = x0 + (x1 - x0) * rng.uniform(0.35, 0.65)
            splits.append(('vertical', cut, y0, y1))
            pending.extend([(x0, y0, cut, y1), (cut, y0, x1, y1)])
        else:
            cut = y0 + (y1 - y0) * rng.uniform(0.35, 0.65)
            splits.append(('horizontal', cut, x0, x1))
            pending.extend([(x0, y0, x1, cut), (x0, cut, x1, y1)])
    return rooms, splits


def _furniture(inside: _Rect, rng: np.random.Generator) -> _Rect:
    """
    Place a piece of furniture in a room, clear of the walls.

    Parameters
    ----------
    inside : tuple of float
        The room's free space, (x0, y0, x1, y1).
    rng : numpy.random.Generator
        Draws its size and place.

    Returns
    -------
    tuple of float
        The furniture's rectangle.

    """
    x0, y0, x1, y1 = inside
    room_width, room_height = x1 - x0, y1 - y0
    width, height = rng.uniform(0.1, 0.3, size=2)
    left = rng.uniform(0.15, 0.85 - width)
    bottom = rng.uniform(0.15, 0.85 - height)
    return (x0 + left * room_width, y0 + bottom * room_height,
            x0 + (left + width) * room_width, y0 + (bottom + height) * room_height)


def _grid_shape(size: int | tuple[int, int]) -> tuple[int, int]:
    """
    Check a scenario size and return it as (height, width).

    Parameters
    ----------
    size : int or tuple of int
        Side length of a square map, or (height, width).

    Returns
    -------
    tuple of int
        (height, width).

    Raises
    ------
    InputError
        If a side is not an integer of at least 1.

    """
    sides = size if isinstance(size, tuple) and len(size) == 2 else (size, size)
    if not all(isinstance(side, Integral) and not isinstance(side, bool) and side >= 1
               for side in sides):
        raise InputError(f'size must be an integer of at least 1 or a (height, width) pair '
                         f'of them, not {size!r}.')
    return int(sides[0]), int(sides[1])


def _checked_seed(seed: int) -> int:
    """Check a scenario seed: an integer of at least 0."""
    return _checked_integer('seed', seed, 0)


def _checked_count(count: int) -> int:
    """Check a frame count: an integer of at least 1."""
    return _checked_integer('count', count, 1)


def _checked_integer(name: str, value: int, minimum: int) -> int:
    """
    Check an integer argument that has a lower bound.

    Parameters
    ----------
    name : str
        The argument's name, for the error message.
    value : int
        Its value.
    minimum : int
        The least value it may take.

    Returns
    -------
    int
        The value, as an int.

    Raises
    ------
    InputError
        If it is not an integer (a bool is not) of at least ``minimum``.

    """
    if not isinstance(value, Integral) or isinstance(value, bool) or value < minimum:
        raise InputError(f'{name} must be an integer of at least {minimum}, not {value!r}.')
    return int(value)


def _checked_name(name: str) -> str:
    """
    Check a scenario name.

    Parameters
    ----------
    name : str
        The name.

    Returns
    -------
    str
        The name.

    Raises
    ------
    InputError
        If it is not a key of :data:`SCENARIOS`.

    """
    if not isinstance(name, str) or name not in SCENARIOS:
        raise InputError(f'Unknown scenario {name!r}; the scenarios are '
                         f'{", ".join(sorted(SCENARIOS))}.')
    return name


def _checked_resolution(resolution: float) -> float:
    """
    Check a cell side.

    Parameters
    ----------
    resolution : float
        The side in metres.

    Returns
    -------
    float
        The side, as a float.

    Raises
    ------
    InputError
        If it is not a positive finite number.

    """
    if isinstance(resolution, bool) or not isinstance(resolution, Real) \
            or not math.isfinite(resolution) or resolution <= 0.0:
        raise InputError(f'resolution must be a positive finite number, not {resolution!r}.')
    return float(resolution)
