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

"""Sequences of scenario maps placed in the world: :func:`scenario_frames`."""

from collections.abc import Iterator

from .common import checked_count, checked_resolution, checked_seed, grid_shape
from .common import SCENARIO_RESOLUTION
from .exploration import slam_frames, SLAM_SIZE
from .registry import checked_name, make_scenario
from ..maps import MapData

__all__ = ['DEFAULT_FRAME_COUNTS', 'scenario_frames']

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
    checked_name(name)
    count = DEFAULT_FRAME_COUNTS[name] if count is None else checked_count(count)
    if name == 'slam':
        return slam_frames(count, SLAM_SIZE if size is None else size, seed, resolution)
    if size is not None:
        grid_shape(size)
    first_seed = checked_seed(seed)
    resolution = checked_resolution(resolution)
    return (MapData(make_scenario(name, size, first_seed + index), resolution, (0.0, 0.0, 0.0),
                    f'{name} seed {first_seed + index}')
            for index in range(count))
