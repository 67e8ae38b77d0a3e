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

"""Stable leaves: the last tree kept, or one near it, within the loss allowed of the optimum."""

import math

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import leaves_changed, solve
import numpy as np
import pytest


def tree_of(occupancy):
    return QuadTree.from_grid(*occupancy_to_probability(occupancy))


def changed(occupancy, rng, side):
    """Return the map with a square of side cells flipped, free to occupied and back."""
    occupancy = occupancy.copy()
    row, col = (int(rng.integers(0, extent - side)) for extent in occupancy.shape)
    patch = occupancy[row:row + side, col:col + side]
    occupancy[row:row + side, col:col + side] = np.where(patch == 0, 100, 0)
    return occupancy


def budgets(tree):
    return [{'D': 0.3 * tree.H_X}, {'D_hat': 0.9 * tree.I_XY}, {'max_leaves': 300}]


def loss(result, optimum):
    """Return the relative loss of result's objective against the exact optimum's."""
    return abs(result.objective - optimum.objective) / abs(optimum.objective)


def meets(result, budget):
    if 'D' in budget:
        return result.I_X <= budget['D']
    if 'D_hat' in budget:
        return result.I_Y >= budget['D_hat']
    return result.leaves.level.size <= budget['max_leaves']


@pytest.mark.parametrize('seed', range(4))
def test_stable_trees_meet_the_budget_within_the_loss_of_the_exact_optimum(seed):
    rng = np.random.default_rng(seed)
    before = make_scenario('floorplan', 128, seed=seed)
    after = changed(before, rng, 12)
    tree = tree_of(after)
    outcomes = set()
    for budget in budgets(tree):
        last = solve(tree_of(before), **budget)
        exact = solve(tree, mip_rel_gap=0.0, **budget)
        for stability in (1e-4, 1e-3, 3e-2):
            result = solve(tree, previous=last, stability=stability, **budget)
            report = result.stability
            outcomes.add(report.outcome)
            assert meets(result, budget) and tree.is_tree(result.expanded)
            assert loss(result, exact) <= stability + 1e-12
            assert report.loss <= stability
            assert report.leaves_changed == leaves_changed(last.leaves, result.leaves)
            assert report.leaves_changed <= leaves_changed(last.leaves, exact.leaves)
            if report.outcome == 'kept':
                # The last tree as it is, but where the change made a subtree uninformative.
                assert not np.any(result.expanded & ~last.expanded)
                assert report.last_loss == report.loss
    assert outcomes >= {'kept', 'near'}


def test_the_same_map_keeps_the_last_tree():
    occupancy = make_scenario('floorplan', 128, seed=5)
    tree = tree_of(occupancy)
    for budget in budgets(tree):
        last = solve(tree, **budget)
        result = solve(tree_of(occupancy), previous=last, stability=1e-3, **budget)
        assert result.stability.outcome == 'kept'
        assert np.array_equal(result.expanded, last.expanded)
        assert result.stability.leaves_changed == 0
        assert result.status == 'feasible' and result.gap == result.stability.loss


def test_no_stability_is_the_optimum_as_without_the_last_tree():
    rng = np.random.default_rng(9)
    before = make_scenario('floorplan', 64, seed=9)
    tree = tree_of(changed(before, rng, 8))
    for budget in budgets(tree):
        last = solve(tree_of(before), **budget)
        plain = solve(tree, **budget)
        result = solve(tree, previous=last, stability=0.0, **budget)
        assert result.stability is None and plain.stability is None
        assert np.array_equal(result.expanded, plain.expanded)
        assert result.objective == plain.objective and result.status == plain.status


def test_a_tree_that_misses_a_lower_budget_is_not_kept():
    occupancy = make_scenario('floorplan', 128, seed=3)
    tree = tree_of(occupancy)
    last = solve(tree, D=0.4 * tree.H_X)
    result = solve(tree, D=0.3 * tree.H_X, previous=last, stability=0.5)
    assert result.stability.last_loss is None
    assert result.stability.outcome != 'kept'
    assert result.I_X <= 0.3 * tree.H_X


def test_leaves_changed_counts_the_new_leaves():
    occupancy = make_scenario('floorplan', 64, seed=1)
    tree = tree_of(occupancy)
    coarse = solve(tree, max_leaves=40)
    fine = solve(tree, max_leaves=400)
    new = set(zip(fine.leaves.level, fine.leaves.row, fine.leaves.col))
    old = set(zip(coarse.leaves.level, coarse.leaves.row, coarse.leaves.col))
    assert leaves_changed(coarse.leaves, fine.leaves) == len(new - old)
    assert leaves_changed(fine.leaves, fine.leaves) == 0


@pytest.mark.parametrize('stability', [-1e-3, 1.0, math.nan, math.inf, 'much'])
def test_bad_stability_is_named(stability):
    tree = tree_of(make_scenario('floorplan', 32, seed=0))
    last = solve(tree, D=1.0)
    with pytest.raises(InputError, match='stability'):
        solve(tree, D=1.0, previous=last, stability=stability)


def test_a_last_tree_of_another_map_shape_or_method_is_refused():
    tree = tree_of(make_scenario('floorplan', 32, seed=0))
    other = tree_of(make_scenario('floorplan', 64, seed=0))
    with pytest.raises(InputError, match='previous'):
        solve(tree, D=1.0, previous=solve(other, D=1.0), stability=1e-3)
    with pytest.raises(InputError, match='stability is for milp'):
        solve(tree, D=1.0, method='greedy', previous=solve(tree, D=1.0), stability=1e-3)
