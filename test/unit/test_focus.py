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

"""The focus prior without ROS: grid points, focus weights and focus trees."""

import math
import warnings

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.focus import focus_tree
from ib_abstraction_ros.focus import focus_weights
from ib_abstraction_ros.focus import grid_point
from ib_abstraction_ros.information import mutual_information
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
import numpy as np
import pytest

ORIGIN = (-3.0, 1.25, 0.4)  # x, y and yaw of the grid origin: a rotated map


def world(u, v):
    """Return the map-frame point of grid-local (u, v) metres under ORIGIN."""
    x0, y0, yaw = ORIGIN
    return (x0 + math.cos(yaw) * u - math.sin(yaw) * v,
            y0 + math.sin(yaw) * u + math.cos(yaw) * v)


def test_grid_point_undoes_a_rotated_origin():
    yaw = ORIGIN[2]
    quaternion = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    u, v = grid_point(world(2.5, -1.0), (ORIGIN[0], ORIGIN[1], 0.0), quaternion)
    assert math.isclose(u, 2.5) and math.isclose(v, -1.0, abs_tol=1e-12)
    assert grid_point((1.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)) == (1.0, 2.0)


def test_focus_weights_peak_at_the_focus_and_keep_a_floor():
    # exp(-d^2 / (2 sigma^2)) + floor over its largest value, 1 + floor at the focus.
    weights = focus_weights((40, 30), 0.5, (3.25, 7.25), 2.0, 0.01)
    assert weights.shape == (40, 30)
    assert np.unravel_index(weights.argmax(), weights.shape) == (14, 6)
    assert math.isclose(weights[14, 6], 1.0)
    assert math.isclose(weights.min(), 0.01 / 1.01, rel_tol=1e-6)
    assert math.isclose(weights[14 + 4, 6], (math.exp(-4.0 / 8.0) + 0.01) / 1.01)
    with pytest.raises(InputError):
        focus_weights((4, 4), 1.0, (0.0, 0.0), 0.0, 0.1)
    with pytest.raises(InputError):
        focus_weights((4, 4), 1.0, (0.0, 0.0), 1.0, -1e-300)


def test_focus_weights_of_a_far_focus_without_floor_are_seen_from_the_nearest_cell():
    # 1e6 m away, every exp(-d^2 / 2) underflows; the ratios are exp(-(d^2 - d_min^2) / 2).
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        weights = focus_weights((4, 4), 1.0, (1e6, 0.0), 1.0, 0.0)
    distance_x = 1e6 - (np.arange(4) + 0.5)
    expected_x = np.exp(-(distance_x ** 2 - distance_x[-1] ** 2) / 2.0)
    expected_y = np.exp(-((np.arange(4) + 0.5) ** 2 - 0.25) / 2.0)
    np.testing.assert_allclose(weights, np.multiply.outer(expected_y, expected_x), rtol=1e-9,
                               atol=1e-300)
    assert weights[0, 3] == 1.0
    # A tiny floor next to a vanishing Gaussian: the floor is all there is.
    np.testing.assert_array_equal(focus_weights((4, 4), 1.0, (1e6, 0.0), 1.0, 1e-300),
                                  np.ones((4, 4)))


@pytest.mark.parametrize('focus', [(1e308, 1e308), (-1e308, 2.0), (1.7e308, -1.7e308)])
@pytest.mark.parametrize('floor', [0.0, 5e-324, 0.01])
def test_focus_weights_at_extreme_poses_warn_of_nothing(focus, floor):
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        weights = focus_weights((8, 6), 0.05, focus, 1e-3, floor)
    assert np.isfinite(weights).all() and weights.max() == 1.0 and weights.min() >= 0.0


@pytest.mark.parametrize('size, sigma, floor, focus', [
    (512, 1.0, 0.0, (3.0, 3.0)), (400, 1.0, 0.0, (0.0, 0.0)), (256, 0.5, 0.0, (0.0, 0.0)),
    (512, 1.0, 1e-100, (30.0, 2.0)), (512, 1.0, 1e-300, (-5.0, -5.0)),
])
def test_focus_trees_of_tiny_weights_keep_the_mutual_information(size, sigma, floor, focus):
    # These underflowed: I(X;Y) was inf. The tree's I(X;Y), the sum of its dIy, must be the
    # grid's mutual information under the weighted prior (the chain rule).
    occupancy = make_scenario('terrain', size)
    p_occupied, prior = occupancy_to_probability(occupancy)
    weights = focus_weights(occupancy.shape, 0.05, focus, sigma, floor)
    tree = focus_tree(p_occupied, prior, weights)
    cell_prior = weights / weights.sum()
    reference = mutual_information(cell_prior * p_occupied, cell_prior * (1.0 - p_occupied))
    assert np.isfinite(tree.dIy).all()
    assert math.isclose(tree.I_XY, reference, rel_tol=1e-9)
    abstraction = solve(tree, D=3.0)
    # I_Y and I(X;Y) sum the same gains in other orders: they may differ in the last bit.
    assert abstraction.status == 'optimal' and 0.0 < abstraction.I_Y <= tree.I_XY * (1 + 1e-12)


def test_focus_tree_keeps_the_rate_and_weights_the_relevance():
    occupancy = make_scenario('terrain', 32)
    p_occupied, prior = occupancy_to_probability(occupancy)
    weights = focus_weights(occupancy.shape, 1.0, (4.0, 4.0), 3.0, 0.01)
    uniform = QuadTree.from_grid(p_occupied, prior)
    tree = focus_tree(p_occupied, prior, weights)
    np.testing.assert_array_equal(tree.dIx, uniform.dIx)
    assert tree.H_X == uniform.H_X
    weighted = QuadTree.from_grid(p_occupied, weights)
    np.testing.assert_array_equal(tree.dIy, weighted.dIy)
    assert math.isclose(tree.dIy.sum(), tree.I_XY)
    flat = focus_tree(p_occupied, prior, np.ones(occupancy.shape))
    np.testing.assert_allclose(flat.dIy, uniform.dIy, rtol=1e-12, atol=1e-18)
