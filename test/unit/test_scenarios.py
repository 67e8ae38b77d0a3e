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


"""Tests of ib_abstraction_ros.scenarios: deterministic synthetic occupancy maps."""

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.maps import MapData
from ib_abstraction_ros.scenarios import DEFAULT_FRAME_COUNTS
from ib_abstraction_ros.scenarios import floorplan
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.scenarios import scenario_frames
from ib_abstraction_ros.scenarios import SCENARIOS
from ib_abstraction_ros.scenarios import slam
from ib_abstraction_ros.scenarios import slam_frames
from ib_abstraction_ros.scenarios import terrain
import numpy as np
import pytest
from scipy import ndimage

NAMES = sorted(SCENARIOS)


def block_ranges(occupancy, block):
    """Return the value range (max - min) of every block x block tile."""
    height, width = occupancy.shape
    tiles = occupancy[:height - height % block, :width - width % block].astype(int)
    tiles = tiles.reshape(height // block, block, width // block, block)
    return tiles.max(axis=(1, 3)) - tiles.min(axis=(1, 3))


def test_registry():
    assert {'terrain', 'floorplan', 'slam'} <= set(SCENARIOS)
    assert SCENARIOS['terrain'] is terrain
    assert SCENARIOS['floorplan'] is floorplan
    assert SCENARIOS['slam'] is slam
    assert set(DEFAULT_FRAME_COUNTS) == set(SCENARIOS)


@pytest.mark.parametrize('name', NAMES)
def test_deterministic_by_seed(name):
    first = make_scenario(name, size=96, seed=7)
    np.testing.assert_array_equal(first, make_scenario(name, size=96, seed=7))
    assert not np.array_equal(first, make_scenario(name, size=96, seed=8))
    assert not np.array_equal(make_scenario(name, size=96),
                              make_scenario(name, size=96, seed=1))


@pytest.mark.parametrize('name', NAMES)
@pytest.mark.parametrize('size', [1, 2, 3, 5, 17, 100, 129])
def test_any_size(name, size):
    occupancy = make_scenario(name, size=size, seed=3)
    assert occupancy.shape == (size, size)
    assert occupancy.dtype == np.int8
    assert occupancy.min() >= -1 and occupancy.max() <= 100


@pytest.mark.parametrize('name', NAMES)
def test_rectangular_and_large(name):
    assert make_scenario(name, size=(30, 70)).shape == (30, 70)
    large = make_scenario(name, size=2048, seed=2)
    assert large.shape == (2048, 2048) and large.dtype == np.int8


def test_default_sizes():
    assert make_scenario('terrain').shape == (128, 128)
    assert make_scenario('floorplan').shape == (256, 256)
    assert make_scenario('slam').shape == (128, 128)
    np.testing.assert_array_equal(make_scenario('terrain', seed=4), terrain(seed=4))
    np.testing.assert_array_equal(make_scenario('floorplan', seed=4), floorplan(seed=4))


def test_terrain_known_with_uniform_and_varied_regions():
    occupancy = terrain(128, seed=0)
    assert occupancy.min() == 0 and occupancy.max() == 100
    assert np.count_nonzero(occupancy == 0) / occupancy.size == pytest.approx(0.25, abs=0.02)
    assert np.count_nonzero(occupancy == 100) / occupancy.size == pytest.approx(0.12, abs=0.02)
    assert np.count_nonzero((occupancy > 0) & (occupancy < 100)) / occupancy.size > 0.5
    assert len(np.unique(occupancy)) == 101
    ranges = block_ranges(occupancy, 8)
    assert np.count_nonzero(ranges == 0) >= 20
    assert np.count_nonzero(ranges > 10) >= 20


def test_terrain_is_smooth():
    occupancy = terrain(128, seed=1).astype(int)
    assert np.abs(np.diff(occupancy, axis=0)).max() <= 20
    assert np.abs(np.diff(occupancy, axis=1)).max() <= 20


def test_terrain_same_world_at_every_size():
    coarse = terrain(64, seed=5).astype(float)
    fine = terrain(128, seed=5).astype(float).reshape(64, 2, 64, 2).mean(axis=(1, 3))
    assert np.abs(coarse - fine).mean() < 1.0


def test_floorplan_has_unknown_free_and_walls():
    occupancy = floorplan(256, seed=0)
    assert set(np.unique(occupancy)) == {-1, 0, 100}
    assert np.all(occupancy[0] == -1) and np.all(occupancy[-1] == -1)
    assert np.all(occupancy[:, 0] == -1) and np.all(occupancy[:, -1] == -1)
    fractions = [np.count_nonzero(occupancy == value) / occupancy.size for value in (-1, 0, 100)]
    assert fractions[0] > 0.1 and fractions[1] > 0.3 and 0.03 < fractions[2] < 0.2


@pytest.mark.parametrize('seed', range(5))
@pytest.mark.parametrize('size', [32, 100, 256, (120, 300)])
def test_floorplan_free_space_is_connected(size, seed):
    free = floorplan(size, seed=seed) == 0
    _, components = ndimage.label(free)
    assert components == 1


def test_floorplan_has_unexplored_rooms_inside():
    occupancy = floorplan(256, seed=0)
    inside = occupancy[20:-20, 20:-20]
    labels, count = ndimage.label(inside == -1)
    sizes = np.bincount(labels.ravel())[1:]
    assert count >= 1 and sizes.max() >= 400


@pytest.mark.parametrize('name', ['', 'slam_loop', 'Terrain', None, 3])
def test_unknown_name(name):
    with pytest.raises(InputError, match='Unknown scenario') as error:
        make_scenario(name)
    assert all(valid in str(error.value) for valid in NAMES)


@pytest.mark.parametrize('size', [0, -1, 1.5, True, '64', (0, 5), (5, 2.0), (1, 2, 3), [4, 4]])
@pytest.mark.parametrize('name', NAMES)
def test_bad_size(name, size):
    with pytest.raises(InputError, match='size must be an integer of at least 1'):
        make_scenario(name, size=size)


@pytest.mark.parametrize('seed', [-1, 1.0, None, False])
@pytest.mark.parametrize('name', NAMES)
def test_bad_seed(name, seed):
    with pytest.raises(InputError, match='seed must be an integer of at least 0'):
        make_scenario(name, size=8, seed=seed)


def world_grid(frame, final):
    """Place a slam frame on the final frame's grid; -2 marks cells outside the frame."""
    resolution = final.resolution
    row0 = round((frame.origin[1] - final.origin[1]) / resolution)
    col0 = round((frame.origin[0] - final.origin[0]) / resolution)
    height, width = frame.occupancy.shape
    placed = np.full(final.occupancy.shape, -2, dtype=int)
    placed[row0:row0 + height, col0:col0 + width] = frame.occupancy
    return placed


@pytest.mark.parametrize('count', [1, 2, 3, 10, 25])
@pytest.mark.parametrize('size', [1, 7, 64, (40, 90)])
def test_slam_ends_with_the_floorplan(count, size):
    frames = list(slam_frames(count, size, seed=3))
    assert len(frames) == count
    assert all(isinstance(frame, MapData) for frame in frames)
    final = frames[-1].occupancy
    np.testing.assert_array_equal(final, floorplan(size, seed=3))
    np.testing.assert_array_equal(final, slam(size, seed=3))
    np.testing.assert_array_equal(final, make_scenario('slam', size, seed=3))
    assert [frame.source for frame in frames] == [
        f'slam frame {index}/{count}' for index in range(1, count + 1)]


def test_slam_frames_are_deterministic_by_seed():
    first = list(slam_frames(6, 80, seed=4))
    again = list(slam_frames(6, 80, seed=4))
    other = list(slam_frames(6, 80, seed=5))
    for frame, same, different in zip(first, again, other):
        np.testing.assert_array_equal(frame.occupancy, same.occupancy)
        assert frame.origin == same.origin and frame.resolution == same.resolution
    assert any(frame.occupancy.shape != different.occupancy.shape
               or not np.array_equal(frame.occupancy, different.occupancy)
               for frame, different in zip(first, other))


@pytest.mark.parametrize('seed', range(4))
@pytest.mark.parametrize('size', [48, 128, (100, 160)])
def test_slam_grows_shifts_and_changes(size, seed):
    frames = list(slam_frames(10, size, seed))
    shapes = [frame.occupancy.shape for frame in frames]
    origins = [frame.origin for frame in frames]
    for (height, width), (next_height, next_width) in zip(shapes, shapes[1:]):
        assert next_height >= height and next_width >= width
    assert shapes[0][0] < 0.6 * shapes[-1][0] and shapes[0][1] < 0.6 * shapes[-1][1]
    for (x, y, yaw), (next_x, next_y, next_yaw) in zip(origins, origins[1:]):
        assert next_x <= x and next_y <= y and yaw == next_yaw == 0.0
    assert origins[-1][0] < origins[0][0] and origins[-1][1] < origins[0][1]
    for frame, following in zip(frames, frames[1:]):
        assert frame.occupancy.shape != following.occupancy.shape \
            or not np.array_equal(frame.occupancy, following.occupancy)
    unknown = [np.count_nonzero(world_grid(frame, frames[-1]) < 0) for frame in frames]
    assert unknown == sorted(unknown, reverse=True) and unknown[-1] < unknown[0]


@pytest.mark.parametrize('seed', range(3))
def test_slam_world_stays_put_and_a_door_toggles(seed):
    frames = list(slam_frames(10, 128, seed))
    final = frames[-1]
    placed = [world_grid(frame, final) for frame in frames]
    changed = np.zeros(final.occupancy.shape, dtype=bool)
    for grid in placed:
        known = grid >= 0
        changed |= known & (grid != final.occupancy)
    # Every known cell of every frame is the final map's, but for the door.
    rows, cols = np.nonzero(changed)
    assert 0 < rows.size <= 16
    assert rows.max() - rows.min() < 8 and cols.max() - cols.min() < 8
    assert np.all(final.occupancy[changed] == 0)
    states = [tuple(grid[changed]) for grid in placed if np.all(grid[changed] >= 0)]
    assert len(set(states)) == 2 and len(states) >= 6
    closed = [bool(np.all(grid[changed] == 100)) for grid in placed]
    assert closed == [False, False, True, True, False, False, True, True, False, False]


def test_slam_starts_at_the_map_origin():
    for frame in slam_frames(5, 128, seed=1):
        col = round(-frame.origin[0] / frame.resolution)
        row = round(-frame.origin[1] / frame.resolution)
        assert frame.occupancy[row, col] == 0
        assert frame.resolution == 0.05


def test_slam_resolution():
    frames = list(slam_frames(3, 32, seed=0, resolution=0.1))
    assert all(frame.resolution == 0.1 for frame in frames)
    assert frames[-1].origin[0] == pytest.approx(
        2 * next(iter(slam_frames(1, 32, seed=0))).origin[0])


@pytest.mark.parametrize('count', [0, -1, 1.5, True, '3', None])
def test_slam_bad_count(count):
    with pytest.raises(InputError, match='count must be an integer of at least 1'):
        slam_frames(count, 32)


@pytest.mark.parametrize('resolution', [0, -0.05, float('nan'), float('inf'), True, '0.05'])
def test_slam_bad_resolution(resolution):
    with pytest.raises(InputError, match='resolution must be a positive finite number'):
        slam_frames(3, 32, resolution=resolution)


def test_slam_frames_checks_before_the_first_frame():
    with pytest.raises(InputError, match='size'):
        slam_frames(3, 0)
    with pytest.raises(InputError, match='seed'):
        slam_frames(3, 32, seed=-1)


@pytest.mark.parametrize('name', ['terrain', 'floorplan'])
def test_scenario_frames_of_a_still_scenario(name):
    frames = list(scenario_frames(name, count=3, size=24, seed=5))
    assert [frame.source for frame in frames] == [f'{name} seed {seed}' for seed in (5, 6, 7)]
    for frame, seed in zip(frames, (5, 6, 7)):
        np.testing.assert_array_equal(frame.occupancy, make_scenario(name, 24, seed))
        assert frame.origin == (0.0, 0.0, 0.0) and frame.resolution == 0.05
    default = list(scenario_frames(name))
    assert len(default) == 1
    np.testing.assert_array_equal(default[0].occupancy, make_scenario(name))


def test_scenario_frames_of_slam():
    frames = list(scenario_frames('slam', size=40, seed=2))
    assert len(frames) == DEFAULT_FRAME_COUNTS['slam'] == 10
    for frame, expected in zip(frames, slam_frames(10, 40, 2)):
        np.testing.assert_array_equal(frame.occupancy, expected.occupancy)
        assert frame.origin == expected.origin
    assert next(scenario_frames('slam', count=1)).occupancy.shape == (128, 128)


@pytest.mark.parametrize('arguments, message', [
    (('slam_loop',), 'Unknown scenario'),
    (('terrain', 0), 'count must be'),
    (('terrain', 2, 0), 'size must be'),
    (('floorplan', 2, 8, -1), 'seed must be'),
    (('slam', 2, 8, 0, 0.0), 'resolution must be'),
    (('terrain', 2, 8, 0, -1.0), 'resolution must be'),
])
def test_scenario_frames_bad_arguments(arguments, message):
    with pytest.raises(InputError, match=message):
        scenario_frames(*arguments)
