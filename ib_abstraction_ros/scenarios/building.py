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
The ``floorplan`` scenario: a building of rooms off two crossing corridors.

The plan is drawn in map-relative coordinates (x across columns, y along rows, 0..1) by
:class:`Plan`; :func:`draw_floorplan` also returns where its corridors lie, along which the
robot of :mod:`~ib_abstraction_ros.scenarios.exploration` drives.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .common import checked_seed, FREE, grid_shape, OCCUPIED, UNKNOWN

__all__ = ['Layout', 'Plan', 'draw_floorplan', 'floorplan']

# Floorplan lengths, as fractions of the map's side.
_WALL = 0.008
_DOOR = 0.035
_CORRIDOR = 0.06
_ROOM_MAX = (0.16, 0.26)
_UNEXPLORED_ROOM_CHANCE = 0.25
_FURNISHED_ROOM_CHANCE = 0.6
_SIDE_INDEX = {'left': 0, 'bottom': 1, 'right': 2, 'top': 3}

_Rect = tuple[float, float, float, float]
_Segment = tuple[str, float, float, float]


@dataclass(frozen=True)
class Layout:
    """Where a floor plan's building and corridors lie, in map-relative units."""

    left: float
    bottom: float
    right: float
    top: float
    cross_x: float
    cross_y: float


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
    height, width = grid_shape(size)
    plan, _ = draw_floorplan(height, width, checked_seed(seed))
    return plan.grid


def draw_floorplan(height: int, width: int, seed: int) -> tuple['Plan', Layout]:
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
    plan : Plan
        The drawn plan: its grid and the doors it opened.
    layout : Layout
        Where the building and the corridors lie.

    """
    rng = np.random.default_rng(seed)
    plan = Plan(height, width)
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
    plan.fill((left, bottom, right, top), FREE)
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
            plan.fill(plan.inside(room), UNKNOWN)
        elif rng.random() < _FURNISHED_ROOM_CHANCE:
            for _ in range(rng.integers(1, 3)):
                plan.fill(_furniture(plan.inside(room), rng), OCCUPIED)
    plan.keep_reachable(rooms)
    return plan, Layout(left, bottom, right, top, cross_x, cross_y)


class Plan:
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
        self.grid = np.full((height, width), UNKNOWN, dtype=np.int8)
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
            self.fill(self._band(*_side_segment(rect, segment), 0.0), OCCUPIED)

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
        self.fill(self._band(orientation, position, start, stop, 1.0), FREE)
        self.doors.append(self._band(orientation, position, start, stop, 0.0))

    def keep_reachable(self, rooms: list[_Rect]) -> None:
        """
        Keep only the largest free region: rooms it does not reach become unknown inside.

        Parameters
        ----------
        rooms : list of tuple of float
            The rooms, (x0, y0, x1, y1) in map-relative units.

        """
        labels, count = ndimage.label(self.grid == FREE)
        if count < 2:
            return
        largest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
        for room in rooms:
            inside = self.cells(self.inside(room))
            if not np.any(labels[inside] == largest):
                self.grid[inside] = UNKNOWN
        self.grid[(labels != 0) & (labels != largest)] = UNKNOWN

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
        (orientation, position, start, stop) as :meth:`Plan.door` takes them.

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
