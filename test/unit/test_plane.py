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

"""Tests of the information plane: uniform coarsening and the dominance of the MILP."""

import json
import math
import subprocess
import sys

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.information import entropy, mutual_information
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.plane import (COMPARISONS, default_betas, default_budgets,
                                      dominance_pairs, information_plane, kept_share,
                                      milp_curve, qtree_points, tradeoff_curve, uniform_points,
                                      uniform_tree)
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import informative_core, qtree_search, solve
from ib_abstraction_ros.solvers.tree_knapsack import TreeKnapsack
import numpy as np
import pytest

PARAMETERS = {'milp': 'D', 'qtree': 'beta', 'relaxation': 'D', 'uniform': 'k'}


def scenario_tree(name, size, seed=0, policy='probability'):
    return QuadTree.from_grid(*occupancy_to_probability(make_scenario(name, size, seed), policy))


def blocky_tree(seed, shape=(16, 16)):
    """Return the tree of a random map of a few levels in blocks: many ties between trees."""
    rng = np.random.default_rng(seed)
    coarse = rng.choice([0.0, 0.2, 0.5, 1.0], size=(shape[0] // 2 + 1, shape[1] // 2 + 1))
    grid = np.repeat(np.repeat(coarse, 2, 0), 2, 1)[:shape[0], :shape[1]]
    noise = rng.random(shape) < 0.1
    grid[noise] = rng.random(int(noise.sum()))
    return QuadTree.from_grid(grid)


@pytest.fixture(scope='module')
def terrain():
    tree = scenario_tree('terrain', 16, 1)
    return tree, information_plane(tree, points=21, betas=25, relaxations=8)


@pytest.fixture(scope='module')
def floorplan():
    tree = scenario_tree('floorplan', 24, 2)
    return tree, information_plane(tree, points=15, betas=20, relaxations=6)


def block_information(p_occupied, side):
    """Return (I_X, I_Y) of the map cut into side x side blocks, computed directly."""
    height, width = p_occupied.shape
    rows, cols = -(-height // side), -(-width // side)
    padded = np.zeros((rows * side, cols * side))
    padded[:height, :width] = p_occupied
    mass = np.zeros_like(padded)
    mass[:height, :width] = 1.0 / p_occupied.size
    blocks = mass.reshape(rows, side, cols, side).sum(axis=(1, 3)).ravel()
    occupied = (mass * padded).reshape(rows, side, cols, side).sum(axis=(1, 3)).ravel()
    return entropy(blocks), mutual_information(occupied, blocks - occupied)


@pytest.mark.parametrize('shape', [(20, 37), (32, 32), (1, 9), (5, 1)])
def test_uniform_coarsening_is_the_map_at_a_coarser_resolution(shape):
    p_occupied = np.random.default_rng(shape[0]).random(shape)
    tree = QuadTree.from_grid(p_occupied)
    points = uniform_points(tree)
    assert [point['k'] for point in points] == list(range(tree.depth + 1))
    for point in points:
        expanded = uniform_tree(tree, point['k'])
        assert tree.is_tree(expanded)
        side = 1 << point['k']
        leaves = tree.leaves(expanded)
        assert set(leaves.size.tolist()) == {side}
        assert point['num_leaves'] == len(leaves) == -(-shape[0] // side) * -(-shape[1] // side)
        i_x, i_y = block_information(p_occupied, side)
        assert math.isclose(point['I_X'], i_x, rel_tol=1e-12, abs_tol=1e-14)
        assert math.isclose(point['I_Y'], i_y, rel_tol=1e-9, abs_tol=1e-14)
    assert math.isclose(points[0]['I_X'], tree.H_X, rel_tol=1e-12)
    assert math.isclose(points[0]['I_Y'], tree.I_XY, rel_tol=1e-12)
    assert points[-1]['I_X'] == points[-1]['I_Y'] == 0.0


def test_uniform_tree_rejects_a_bad_k():
    tree = scenario_tree('terrain', 8)
    for k in (-1, tree.depth + 1, 1.5, True):
        with pytest.raises(InputError):
            uniform_tree(tree, k)


def test_points_follow_the_json_schema(terrain, floorplan):
    for tree, points in (terrain, floorplan):
        assert {point['method'] for point in points} == {'milp', *COMPARISONS}
        for point in points:
            parameter = PARAMETERS[point['method']]
            extra = {'status'} if point['method'] != 'uniform' else set()
            assert set(point) == {'method', parameter, 'I_X', 'I_Y', 'num_leaves'} | extra
            assert 0.0 <= point['I_X'] <= tree.H_X + 1e-9
            assert 0.0 <= point['I_Y'] <= tree.I_XY + 1e-12
        assert json.loads(json.dumps(points)) == points


def test_every_milp_point_dominates_at_equal_or_lower_rate(terrain, floorplan):
    for _, points in (terrain, floorplan):
        others = [point for point in points if point['method'] != 'milp']
        pairs = dominance_pairs(points)
        assert [other for other, _ in pairs] == others
        for other, best in pairs:
            assert best['D'] == other['I_X'] and best['I_X'] <= other['I_X']
            assert best['I_Y'] >= other['I_Y'] - 1e-12, other


def test_every_milp_point_dominates_every_point_at_lower_rate(terrain, floorplan):
    for _, points in (terrain, floorplan):
        milp = [point for point in points if point['method'] == 'milp']
        for other in points:
            for best in milp:
                if best['D'] >= other['I_X']:
                    assert best['I_Y'] >= other['I_Y'] - 1e-12


def test_uniform_coarsening_is_never_above_the_milp(terrain, floorplan):
    for _, points in (terrain, floorplan):
        pairs = [(other, best) for other, best in dominance_pairs(points)
                 if other['method'] == 'uniform']
        assert len(pairs) == len([p for p in points if p['method'] == 'uniform'])
        for other, best in pairs:
            assert best['I_Y'] >= other['I_Y'] - 1e-12
    # On the floor plan uniform blocks waste rate on walls and unknown space alike.
    _, points = floorplan
    assert any(best['I_Y'] > other['I_Y'] + 1e-3 for other, best in dominance_pairs(points)
               if other['method'] == 'uniform')


def test_milp_curve_is_monotone_in_d(terrain, floorplan):
    for _, points in (terrain, floorplan):
        milp = [point for point in points if point['method'] == 'milp']
        budgets = [point['D'] for point in milp]
        assert budgets == sorted(set(budgets))
        for low, high in zip(milp, milp[1:]):
            assert high['I_Y'] >= low['I_Y']
        for point in milp:
            assert point['I_X'] <= point['D'] and point['status'] == 'optimal'


def test_the_curve_jumps_when_the_root_is_expanded(terrain):
    tree, points = terrain
    milp = [point for point in points if point['method'] == 'milp']
    root = float(tree.dIx[0])
    assert all(point['I_Y'] == 0.0 for point in milp if point['D'] < root)
    at_root = next(point for point in milp if point['D'] == root)
    assert math.isclose(at_root['I_Y'], tree.dIy[0], rel_tol=1e-12)
    assert at_root['I_Y'] > 0.1 * tree.I_XY
    assert milp[-1]['I_Y'] == pytest.approx(tree.I_XY, rel=1e-12)


@pytest.mark.parametrize('seed', range(4))
def test_dominance_on_maps_with_ties(seed):
    tree = blocky_tree(seed, (16, 12) if seed % 2 else (16, 16))
    points = information_plane(tree, points=9, betas=15, relaxations=5)
    for other, best in dominance_pairs(points):
        assert best['I_Y'] >= other['I_Y'] - 1e-12


def test_qtree_points_are_distinct_lagrangian_trees(terrain):
    tree, points = terrain
    qtree = [point for point in points if point['method'] == 'qtree']
    assert len(qtree) >= 5
    assert len({(point['I_X'], point['I_Y']) for point in qtree}) == len(qtree)
    for point in qtree[::4]:
        result = qtree_search(tree, point['beta'])
        assert (result.I_X, result.I_Y) == (point['I_X'], point['I_Y'])
    betas = default_betas(tree, 10)
    assert betas == sorted(betas) and len(betas) == 10
    assert qtree_points(tree, betas[:1])[0]['I_X'] == 0.0
    assert qtree_points(tree, betas[-1:])[0]['I_Y'] == pytest.approx(tree.I_XY, rel=1e-12)


def test_budgets_and_the_milp_curve(terrain):
    tree, _ = terrain
    budgets = default_budgets(tree, 5)
    assert budgets[0] == 0.0 and float(tree.dIx[0]) in budgets and len(budgets) == 6
    assert budgets[-1] == pytest.approx(math.fsum(informative_core(tree).cost))
    curve = milp_curve(tree, [2.0, 1.0, 2.0])
    assert [point['D'] for point in curve] == [1.0, 2.0]
    assert curve[1]['I_Y'] == solve(tree, D=2.0, mip_rel_gap=0.0).I_Y
    with pytest.raises(InputError):
        default_budgets(tree, -1)
    with pytest.raises(InputError):
        information_plane(tree, methods=('uniform', 'random'))


def test_maps_without_information_and_of_one_cell():
    for grid in (np.full((6, 5), 0.3), np.array([[1.0]])):
        tree = QuadTree.from_grid(grid)
        points = information_plane(tree)
        assert all(point['I_Y'] == 0.0 for point in points)
        assert not [point for point in points if point['method'] == 'qtree']
        assert [point['k'] for point in points if point['method'] == 'uniform'] == \
            list(range(tree.depth + 1))
        for other, best in dominance_pairs(points):
            assert best['I_Y'] >= other['I_Y']


def lagrangian_points(tree, prices):
    """Return (I_X, I_Y) of the Lagrangian trees of the prices, summed one by one with fsum."""
    core = informative_core(tree)
    take = TreeKnapsack(core.cost, core.gain, core.parent).lagrangian_sets(prices)
    return [(math.fsum(core.cost[column]), math.fsum(core.gain[column])) for column in take.T]


@pytest.mark.parametrize('name, size, seed', [('terrain', 32, 3), ('floorplan', 40, 1),
                                              ('slam', 48, 0)])
def test_tradeoff_curve_is_the_hull_of_the_lagrangian_trees(name, size, seed):
    tree = scenario_tree(name, size, seed)
    curve = tradeoff_curve(tree, max_points=1000)
    assert tuple(curve[0]) == (0.0, 0.0, 1.0) and curve[-1, 2] == tree.shape[0] * tree.shape[1]
    vertices = curve[1:-1]
    slopes = np.diff(curve[:-1, 1]) / np.diff(curve[:-1, 0])
    assert (np.diff(curve[:-1, 0]) > 0).all() and (np.diff(slopes) < 0).all()
    # Every vertex is a Lagrangian tree, summed exactly: at a price between its two slopes.
    middles = np.append(np.sqrt(slopes[:-1] * slopes[1:]), 0.0)
    assert lagrangian_points(tree, middles) == [tuple(row) for row in vertices[:, :2]]
    # No Lagrangian tree lies above the hull.
    for i_x, i_y in lagrangian_points(tree, np.geomspace(slopes[0] * 2, slopes[-1] / 2, 200)):
        assert i_y <= np.interp(i_x, curve[:-1, 0], curve[:-1, 1]) * (1 + 1e-12) + 1e-300
    # Each vertex is what the MILP keeps at D = its I_X, exactly.
    for i_x, i_y, leaves in vertices[np.linspace(0, len(vertices) - 1, 6).astype(int)]:
        abstraction = solve(tree, D=i_x, mip_rel_gap=0.0)
        assert (abstraction.I_X, abstraction.I_Y, len(abstraction.leaves)) == (i_x, i_y, leaves)


def test_tradeoff_curve_within_its_points_and_deadline():
    tree = scenario_tree('terrain', 32, 3)
    whole = tradeoff_curve(tree, max_points=1000)
    for most in (2, 3, 10):
        curve = tradeoff_curve(tree, max_points=most)
        assert len(curve) <= max(most, 3)
        assert set(map(tuple, curve)) <= set(map(tuple, whole))
    late = tradeoff_curve(tree, max_points=100, deadline=0.0)
    np.testing.assert_array_equal(late, whole[[0, -2, -1]])
    with pytest.raises(InputError):
        tradeoff_curve(tree, max_points=1)


def test_kept_share():
    assert kept_share(0.5, 2.0) == 0.25
    assert kept_share(0.0, 0.0) == 1.0


def test_only_some_methods():
    tree = scenario_tree('terrain', 16)
    points = information_plane(tree, methods=['uniform'], points=0)
    assert {point['method'] for point in points} == {'milp', 'uniform'}
    assert len(dominance_pairs(points)) == tree.depth + 1
    assert len([point for point in points if point['method'] == 'milp']) == tree.depth + 1


def test_plane_module_does_not_import_matplotlib():
    code = ('import sys; import ib_abstraction_ros.plane; '
            'print("matplotlib" in sys.modules)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.strip() == 'False'
