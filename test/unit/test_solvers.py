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

"""Solvers against brute-force enumeration of every rooted subtree, and edge cases."""

import functools
import math
import re

from ib_abstraction_ros import solvers
from ib_abstraction_ros.errors import InputError, SolverError
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers.milp import repair_rounded
import numpy as np
import pytest

TOLERANCE = 1e-9


def enumerate_trees(tree):
    """Return every rooted subtree of the full tree as rows of a boolean matrix."""
    ids = np.arange(tree.num_nodes)
    parents = tree.parents(ids)
    children = {node: np.flatnonzero(parents == node) for node in ids}

    def options(node):
        # Subtrees rooted at node: not expanded, or expanded with any choice per child.
        rows = [np.zeros((1, tree.num_nodes), dtype=bool)]
        expanded = np.zeros((1, tree.num_nodes), dtype=bool)
        expanded[0, node] = True
        for child in children[node]:
            child_rows = options(child)
            expanded = (expanded[:, None, :] | child_rows[None, :, :]).reshape(-1, tree.num_nodes)
        rows.append(expanded)
        return np.concatenate(rows)

    return options(0)


@functools.lru_cache(maxsize=None)
def brute_force(shape, seed):
    rng = np.random.default_rng(seed)
    p = rng.random(shape)
    p[rng.random(shape) < 0.3] = 0.5
    tree = QuadTree.from_grid(p, rng.random(shape) if seed % 2 else None)
    trees = enumerate_trees(tree)
    return tree, trees, trees @ tree.dIx, trees @ tree.dIy


def test_enumeration_counts():
    assert len(brute_force((4, 4), 0)[1]) == 17
    assert len(brute_force((8, 8), 0)[1]) == 83522


def assert_minimal(result):
    tree = result.tree
    assert tree.is_tree(result.expanded)
    for node in np.flatnonzero(result.expanded):
        below = np.zeros(tree.num_nodes, dtype=bool)
        below[node] = True
        parents = np.maximum(tree.parents(np.arange(tree.num_nodes)), 0)
        for _ in range(tree.depth):
            below |= result.expanded & below[parents]
        assert tree.dIy[below & result.expanded].sum() > 0


CASES = [((4, 4), 0), ((3, 2), 1), ((2, 4), 2), ((8, 8), 3), ((5, 7), 4), ((6, 3), 5),
         ((8, 5), 6)]


@pytest.mark.parametrize('method', ['milp', 'milp-full'])
@pytest.mark.parametrize('shape,seed', CASES)
@pytest.mark.parametrize('fraction', [0.0, 0.05, 0.2, 0.45, 0.7, 1.001])
def test_rate_form_matches_brute_force(shape, seed, fraction, method):
    tree, _, cost, gain = brute_force(shape, seed)
    budget = fraction * tree.H_X
    best = gain[cost <= budget].max()
    result = solvers.solve(tree, D=budget, method=method, mip_rel_gap=0.0)
    assert result.status == 'optimal'
    assert result.I_X <= budget
    assert math.isclose(result.I_Y, best, rel_tol=TOLERANCE, abs_tol=1e-15)
    assert math.isclose(result.objective, result.I_Y)
    assert_minimal(result)


@pytest.mark.parametrize('method', ['milp', 'milp-full'])
@pytest.mark.parametrize('shape,seed', CASES)
@pytest.mark.parametrize('fraction', [0.0, 0.1, 0.5, 0.9, 0.99, 1.0])
def test_relevance_form_matches_brute_force(shape, seed, fraction, method):
    tree, _, cost, gain = brute_force(shape, seed)
    floor = fraction * tree.I_XY
    best = cost[gain >= floor * (1 - 1e-12)].min()
    result = solvers.solve(tree, D_hat=floor, method=method, mip_rel_gap=0.0)
    assert result.status == 'optimal'
    # At fraction 1 the floor is I(X;Y), a rounded sum: the core's exact sum may be an ulp less.
    assert result.I_Y >= floor * (1 - 1e-12)
    assert math.isclose(result.I_X, best, rel_tol=TOLERANCE, abs_tol=1e-15)
    assert_minimal(result)


@pytest.mark.parametrize('shape,seed', CASES)
@pytest.mark.parametrize('beta', [0.5, 5.0, 50.0, math.inf])
def test_qtree_search_maximises_the_lagrangian(shape, seed, beta):
    tree, _, cost, gain = brute_force(shape, seed)
    result = solvers.qtree_search(tree, beta)
    best = (gain - cost / beta).max()
    assert math.isclose(result.I_Y - result.I_X / beta, best, rel_tol=1e-12, abs_tol=1e-15)
    assert_minimal(result)


@pytest.mark.parametrize('shape,seed', CASES)
@pytest.mark.parametrize('fraction', [0.1, 0.3, 0.6])
def test_milp_dominates_qtree_and_relaxation(shape, seed, fraction):
    tree, _, cost, gain = brute_force(shape, seed)
    relaxed = solvers.convex_relaxation(tree, D=fraction * tree.H_X)
    assert tree.is_tree(relaxed.expanded)
    assert relaxed.dual_bound >= gain[cost <= fraction * tree.H_X].max() - 1e-12
    searched = solvers.qtree_search(tree, 1.0 / (fraction * 0.1))
    for other in (relaxed, searched):
        milp = solvers.solve(tree, D=other.I_X, mip_rel_gap=0.0)
        assert milp.I_Y >= other.I_Y - 1e-12
        assert milp.I_X <= other.I_X


@pytest.mark.parametrize('fraction', [0.2, 0.6])
def test_relaxation_relevance_form_is_a_tree(fraction):
    tree, _, cost, gain = brute_force((8, 8), 3)
    relaxed = solvers.convex_relaxation(tree, D_hat=fraction * tree.I_XY)
    assert tree.is_tree(relaxed.expanded)
    assert relaxed.dual_bound <= cost[gain >= fraction * tree.I_XY].min() + 1e-12


def test_full_model_agrees_with_core_model():
    tree, _, cost, gain = brute_force((5, 7), 4)
    for budget in (0.3 * tree.H_X, 0.8 * tree.H_X):
        core = solvers.solve(tree, D=budget, mip_rel_gap=0.0)
        full = solvers.solve(tree, D=budget, method='milp-full', mip_rel_gap=0.0)
        assert full.method == 'milp-full'
        assert math.isclose(core.I_Y, full.I_Y, rel_tol=TOLERANCE)


def test_uniform_grid_gives_one_leaf():
    tree = QuadTree.from_grid(np.full((7, 5), 0.2))
    for result in (solvers.solve(tree, D=100.0), solvers.solve(tree, D_hat=0.0),
                   solvers.qtree_search(tree, 10.0), solvers.convex_relaxation(tree, D=5.0)):
        assert len(result.leaves) == 1 and result.I_X == 0 and result.I_Y == 0
        assert not result.expanded.any()


def test_zero_budget_is_the_root_alone():
    tree, _, _, _ = brute_force((8, 8), 3)
    result = solvers.solve(tree, D=0.0)
    assert not result.expanded.any() and len(result.leaves) == 1
    assert result.I_Y == 0 and result.status == 'optimal'


def test_budget_above_entropy_keeps_all_information():
    tree, _, _, _ = brute_force((5, 7), 4)
    result = solvers.solve(tree, D=tree.H_X + 1.0)
    assert math.isclose(result.I_Y, tree.I_XY, rel_tol=1e-12)
    assert result.I_X <= tree.H_X * (1 + 1e-12)
    floor = solvers.solve(tree, D_hat=tree.I_XY)
    assert math.isclose(floor.I_Y, tree.I_XY, rel_tol=1e-12)
    assert math.isclose(floor.I_X, result.I_X, rel_tol=1e-12)


@pytest.mark.parametrize('seed', [186, 150, 151, 152])
def test_budget_of_exactly_the_entropy_keeps_all_information(seed):
    # The whole tree's summed dIx may come out an ulp above H(X); D = H(X) still buys it.
    rng = np.random.default_rng(seed)
    occupancy = rng.integers(-1, 101, size=rng.integers(4, 25, size=2)).astype(np.int8)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    for method in solvers.METHODS:
        result = solvers.solve(tree, D=tree.H_X, method=method)
        assert math.isclose(result.I_Y, tree.I_XY, rel_tol=1e-12), method
        assert result.I_X <= tree.H_X * (1 + 1e-12)
    assert solvers.solve(tree, D=tree.H_X * (1 - 1e-9)).I_Y < tree.I_XY


def test_a_tree_cut_back_into_its_budget_is_not_reported_optimal():
    # A budget on a tie (D = 4.5 log 2 = 36 cost units of log(2) / 8): HiGHS's optimum costs
    # an ulp more than D by the plain sum, is cut back to 35 units, and is 6.7% short of
    # HiGHS's bound, far beyond mip_rel_gap.
    rows = ['5544', '5445', '4555', '5444', '4454', '5445', '5444', '5444', '4445', '5545',
            '5555', '5555', '5445', '4445', '5544', '4544']
    occupancy = np.array([[55 if c == '5' else 40 for c in row] for row in rows], np.int8)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    result = solvers.solve(tree, D=0.75 * tree.H_X, method='milp-full')
    assert result.I_X <= 0.75 * tree.H_X
    assert result.status == 'feasible' and result.gap > 0.05
    exact = solvers.solve(tree, D=0.75 * tree.H_X)
    assert exact.status == 'optimal' and exact.gap <= 1e-6
    assert exact.I_Y == pytest.approx(result.I_Y, rel=1e-12)


def test_exact_zero_and_one_probabilities():
    p = np.zeros((8, 8))
    p[:4, :4] = 1.0
    p[5, 6] = 1.0
    tree = QuadTree.from_grid(p)
    result = solvers.solve(tree, D=tree.H_X)
    assert math.isclose(result.I_Y, tree.I_XY, rel_tol=1e-12)
    assert set(result.leaves.p_occupied.tolist()) == {0.0, 1.0}
    # Blocks of one value are never split: 3 quadrants, 3 blocks of 2x2 and 4 cells.
    assert sorted(result.leaves.size.tolist()) == [1] * 4 + [2] * 3 + [4] * 3


def test_one_cell_map_solves():
    tree = QuadTree.from_grid([[0.7]])
    result = solvers.solve(tree, D=1.0)
    assert len(result.leaves) == 1 and result.I_Y == 0 and result.status == 'optimal'


def test_padding_is_not_expanded():
    rng = np.random.default_rng(9)
    tree = QuadTree.from_grid(rng.random((5, 3)))
    result = solvers.solve(tree, D=tree.H_X)
    assert math.isclose(result.I_Y, tree.I_XY, rel_tol=1e-12)
    level, row, col = tree.coordinates(np.flatnonzero(result.expanded))
    size = 1 << (tree.depth - level)
    assert ((row * size < 5) & (col * size < 3)).all()


def test_relevance_floor_above_information_is_an_error():
    tree, _, _, _ = brute_force((4, 4), 0)
    with pytest.raises(SolverError, match='exceeds the information'):
        solvers.solve(tree, D_hat=tree.I_XY * 1.01)
    # Just above it, the message still tells the two numbers apart.
    with pytest.raises(SolverError) as raised:
        solvers.solve(tree, D_hat=tree.I_XY * (1 + 1e-9))
    floor, information = re.findall(r'= ([-+.e0-9]+) nats', str(raised.value))
    assert float(floor) > float(information)


@pytest.mark.parametrize('kwargs,match', [
    ({'D': -1.0}, '>= 0'), ({'D': math.nan}, 'finite'), ({'D': math.inf}, 'finite'),
    ({'D_hat': -0.1}, '>= 0'), ({}, 'exactly one'), ({'D': 1.0, 'D_hat': 1.0}, 'exactly one'),
    ({'D': 'x'}, 'number'), ({'D': 1.0, 'method': 'simplex'}, 'unknown method'),
    ({'method': 'qtree'}, 'beta'), ({'method': 'qtree', 'beta': 0.0}, '> 0'),
    ({'D': 1.0, 'time_limit': 0.0}, 'time_limit'), ({'D': 1.0, 'mip_rel_gap': -1.0}, 'gap'),
])
def test_bad_arguments_are_rejected(kwargs, match):
    tree, _, _, _ = brute_force((4, 4), 0)
    with pytest.raises(InputError, match=match):
        solvers.solve(tree, **kwargs)


@pytest.mark.parametrize('shape,seed', CASES[:5])
@pytest.mark.parametrize('fraction', [0.0, 0.2, 0.5, 0.9])
def test_qtree_for_a_budget_is_the_best_lagrangian_tree_within_it(shape, seed, fraction):
    tree, trees, cost, gain = brute_force(shape, seed)
    # Every Lagrangian-optimal tree over a fine grid of prices.
    candidates = [solvers.qtree_search(tree, beta) for beta in np.geomspace(1e-3, 1e6, 400)]
    rate = solvers.qtree_search(tree, D=fraction * tree.H_X)
    assert rate.I_X <= fraction * tree.H_X
    assert rate.I_Y >= max(c.I_Y for c in candidates if c.I_X <= fraction * tree.H_X) - 1e-12
    floor = fraction * tree.I_XY
    relevance = solvers.qtree_search(tree, D_hat=floor)
    assert relevance.I_Y >= floor
    assert relevance.I_X <= min(c.I_X for c in candidates if c.I_Y >= floor) + 1e-12
    milp = solvers.solve(tree, D=rate.I_X, mip_rel_gap=0.0)
    assert milp.I_Y >= rate.I_Y - 1e-12


@pytest.mark.parametrize('form', ['D', 'D_hat'])
def test_exact_solver_agrees_with_highs_on_a_scenario(form):
    tree = QuadTree.from_grid(*occupancy_to_probability(make_scenario('floorplan', 48, 1)))
    for fraction in (0.3, 0.6, 0.9):
        bound = fraction * (tree.H_X if form == 'D' else tree.I_XY)
        exact = solvers.solve(tree, mip_rel_gap=0.0, **{form: bound})
        fast = solvers.solve(tree, **{form: bound})
        full = solvers.solve(tree, method='milp-full', mip_rel_gap=0.0, **{form: bound})
        assert exact.status == fast.status == full.status == 'optimal' and exact.gap == 0
        assert math.isclose(exact.objective, full.objective, rel_tol=1e-9)
        # At the default mip_rel_gap of 1e-6 the tree is proven within 1e-6 of the optimum.
        assert 0 <= fast.gap <= 1e-6
        assert math.isclose(fast.objective, full.objective, rel_tol=1e-6)


@pytest.mark.parametrize('form', ['D', 'D_hat'])
def test_a_start_from_the_map_before_a_local_change_leaves_the_optimum(form):
    occupancy = make_scenario('floorplan', 64, 4)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    bound = 0.6 * (tree.H_X if form == 'D' else tree.I_XY)
    before = solvers.solve(tree, mip_rel_gap=0.0, **{form: bound})
    changed = occupancy.copy()
    changed[20:28, 30:34] = 100                 # a door closes
    after_tree = tree.updated(*occupancy_to_probability(changed))
    bound = 0.6 * (after_tree.H_X if form == 'D' else after_tree.I_XY)
    plain = solvers.solve(after_tree, mip_rel_gap=0.0, **{form: bound})
    started = solvers.solve(after_tree, mip_rel_gap=0.0, start=before.expanded, **{form: bound})
    assert started.status == plain.status == 'optimal' and started.gap == 0
    assert started.objective == plain.objective
    with pytest.raises(InputError, match='start'):
        solvers.solve(after_tree, start=before.expanded[:-1], **{form: bound})


def test_time_limit_returns_a_feasible_tree_with_its_gap():
    tree = QuadTree.from_grid(*occupancy_to_probability(make_scenario('terrain', 256, 2)))
    result = solvers.solve(tree, D_hat=0.9 * tree.I_XY, time_limit=1e-3)
    assert result.I_Y >= 0.9 * tree.I_XY and tree.is_tree(result.expanded)
    assert result.status in ('optimal', 'time_limit')
    if result.status == 'time_limit':
        assert result.dual_bound <= result.I_X and result.gap >= 0


def test_time_limit_keeps_at_least_the_coarsening_within_the_budget():
    tree = QuadTree.from_grid(*occupancy_to_probability(make_scenario('floorplan', 256, 3)))
    levels = tree.coordinates(np.arange(tree.num_nodes))[0]
    budget = 0.4 * tree.H_X
    cuts = [k for k in range(tree.depth + 1) if tree.dIx[levels < k].sum() <= budget]
    coarse = tree.dIy[levels < max(cuts)].sum()
    result = solvers.solve(tree, D=budget, time_limit=1e-6)
    assert result.I_X <= budget and tree.is_tree(result.expanded)
    assert result.I_Y >= coarse - 1e-12
    if result.status == 'time_limit':
        assert result.dual_bound >= result.I_Y - 1e-12


def test_repair_closes_under_ancestors_and_meets_the_budget():
    parent = np.array([-1, 0, 1, 2, 0, 4])
    cost = np.array([1.0, 1.0, 1.0, 1.0, 2.0, 2.0])
    gain = np.array([0.1, 0.2, 0.3, 0.4, 0.1, 0.1])
    chosen = np.array([True, False, True, True, True, True])
    repaired = repair_rounded(cost, gain, parent, chosen, 'rate', 3.0)
    assert repaired.tolist() == [True, False, False, False, True, False]
    floor = repair_rounded(cost, gain, parent, np.zeros(6, dtype=bool), 'relevance', 0.5)
    assert gain[floor].sum() >= 0.5 and floor[0]


@pytest.mark.parametrize('method', ['milp', 'milp-full'])
@pytest.mark.parametrize('shape,seed', CASES + [((1, 7), 7), ((7, 1), 8)])
def test_leaf_form_matches_brute_force(shape, seed, method):
    tree, trees, _, gain = brute_force(shape, seed)
    leaves = 1 + trees @ solvers.leaf_costs(tree)
    # The costs count the leaves over the map, checked on up to 300 of the trees.
    sample = np.random.default_rng(seed).permutation(len(trees))[:300]
    assert leaves[sample].tolist() == [len(tree.leaves(trees[index])) for index in sample]
    for max_leaves in sorted({1, 2, 3, 4, 7, 10, int(leaves.max()) // 2, int(leaves.max())}):
        best = gain[leaves <= max_leaves].max()
        result = solvers.solve(tree, max_leaves=max_leaves, method=method, mip_rel_gap=0.0)
        assert result.status == 'optimal'
        assert len(result.leaves) <= max_leaves
        assert math.isclose(result.I_Y, best, rel_tol=TOLERANCE, abs_tol=1e-15)
        assert math.isclose(result.objective, result.I_Y)
        assert_minimal(result)


def test_leaf_form_on_a_map_beyond_the_exact_limits():
    occupancy = make_scenario('floorplan', size=(96, 80), seed=1)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy, 'probability', 0.5))
    results = [solvers.solve(tree, max_leaves=count, mip_rel_gap=0.0) for count in (50, 400)]
    assert [len(result.leaves) <= count for result, count in zip(results, (50, 400))] == \
        [True, True]
    assert results[0].I_Y < results[1].I_Y <= tree.I_XY
    assert all(result.status == 'optimal' for result in results)
    # The optimal tree at a leaf budget is at least as informative as a tree of that size
    # from the rate form.
    rate = solvers.solve(tree, D=2.0, mip_rel_gap=0.0)
    assert solvers.solve(tree, max_leaves=len(rate.leaves), mip_rel_gap=0.0).I_Y >= \
        rate.I_Y - 1e-12


@pytest.mark.parametrize('max_leaves', [0, 2.5, True, -3])
def test_leaf_form_refuses_a_bad_budget(max_leaves):
    tree = brute_force((4, 4), 0)[0]
    with pytest.raises(InputError, match='max_leaves'):
        solvers.solve(tree, max_leaves=max_leaves)
    with pytest.raises(InputError, match='exactly one'):
        solvers.solve(tree, D=1.0, max_leaves=4)
    with pytest.raises(InputError, match='qtree'):
        solvers.solve(tree, max_leaves=4, method='qtree')
