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
from ib_abstraction_ros.scenarios import floorplan
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.scenarios import SCENARIOS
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
    assert {'terrain', 'floorplan'} <= set(SCENARIOS)
    assert SCENARIOS['terrain'] is terrain
    assert SCENARIOS['floorplan'] is floorplan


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
