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

"""The greedy ratio tree against a loop-based best-first walk, and the floor it puts under milp."""

import heapq
import math

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import greedy_tree, informative_core, METHODS, solve
from ib_abstraction_ros.solvers.tree_knapsack.greedy import fractional_bound, greedy_order
from ib_abstraction_ros.solvers.tree_knapsack.greedy import improve_greedily, ratio_greedy
from ib_abstraction_ros.solvers.tree_knapsack.levels import Tree
from knapsack_oracle import brute_force, closed_sets, random_instance
import numpy as np
import pytest


def best_first(cost, gain, parent, form, bound, start=None):
    """
    Walk the tree best first with a heap, one node at a time: the greedy's definition.

    The heap holds the nodes whose parent is chosen, keyed by their bottleneck ratio (highest
    first; the nodes of the start count as of infinite ratio) and then by index. Rate: a node
    that does not fit is skipped with its subtree. Relevance: nodes are taken until the gain
    reaches the floor. A start is chosen first.
    """
    n = len(parent)
    children = [[] for _ in range(n)]
    for node in range(1, n):
        children[parent[node]].append(node)
    bottleneck = [0.0] * n
    for node in range(n):
        free = start is not None and start[node]
        ratio = gain[node] / cost[node] if cost[node] > 0 and not free else math.inf
        bottleneck[node] = ratio if parent[node] < 0 else min(ratio, bottleneck[parent[node]])
    chosen = np.zeros(n, dtype=bool) if start is None else start.copy()
    heap = [(-bottleneck[node], node) for node in range(n)
            if not chosen[node] and (parent[node] < 0 or chosen[parent[node]])]
    heapq.heapify(heap)
    used = list(cost[chosen])
    while heap:
        if form == 'relevance' and math.fsum(gain[chosen]) >= bound:
            break
        _, node = heapq.heappop(heap)
        if form == 'rate' and cost[node] > (bound - math.fsum(used)) * (1 - 1e-12):
            continue
        chosen[node] = True
        used.append(cost[node])
        for child in children[node]:
            heapq.heappush(heap, (-bottleneck[child], child))
    return chosen


@pytest.mark.parametrize('form', ['rate', 'relevance'])
def test_greedy_is_the_best_first_walk(form):
    rng = np.random.default_rng(7)
    for trial in range(300):
        cost, gain, parent = random_instance(rng, trial)
        total = math.fsum(cost if form == 'rate' else gain)
        bound = float(rng.random() * total)
        chosen = ratio_greedy(Tree(cost, gain, parent), form, bound)
        np.testing.assert_array_equal(chosen, best_first(cost, gain, parent, form, bound),
                                      err_msg=f'trial {trial}')


@pytest.mark.parametrize('form', ['rate', 'relevance'])
def test_greedy_walks_on_from_a_start(form):
    rng = np.random.default_rng(5)
    for trial in range(200):
        cost, gain, parent = random_instance(rng, trial)
        sets = closed_sets(parent)
        start = sets[rng.integers(len(sets))]
        total = math.fsum(cost if form == 'rate' else gain)
        bound = float(rng.random() * total)
        if form == 'rate':
            bound = max(bound, math.fsum(cost[start]))
        chosen = ratio_greedy(Tree(cost, gain, parent), form, bound, start=start)
        assert np.all(chosen[start])
        np.testing.assert_array_equal(chosen, best_first(cost, gain, parent, form, bound, start),
                                      err_msg=f'trial {trial}')


@pytest.mark.parametrize('form', ['rate', 'relevance'])
def test_greedy_is_closed_and_feasible_and_its_bound_holds(form):
    rng = np.random.default_rng(11)
    for trial in range(200):
        cost, gain, parent = random_instance(rng, trial)
        total = math.fsum(cost if form == 'rate' else gain)
        bound = float(rng.random() * total)
        chosen = ratio_greedy(Tree(cost, gain, parent), form, bound)
        assert all(not chosen[i] or chosen[parent[i]] for i in range(1, len(parent)))
        c, g = math.fsum(cost[chosen]), math.fsum(gain[chosen])
        assert c <= bound if form == 'rate' else g >= bound
        best = brute_force(cost, gain, closed_sets(parent), form, bound)
        relaxed = fractional_bound(cost, gain, form, bound)
        if form == 'rate':
            assert g <= best[0] * (1 + 1e-12) + 1e-15
            assert best[0] <= relaxed * (1 + 1e-9) + 1e-15
        else:
            assert c >= -best[0] * (1 - 1e-12) - 1e-15
            assert -best[0] >= relaxed * (1 - 1e-9) - 1e-15


def test_greedy_order_puts_every_node_after_its_parent():
    rng = np.random.default_rng(3)
    for trial in range(50):
        cost, gain, parent = random_instance(rng, trial)
        rank = np.empty(len(parent), dtype=np.int64)
        rank[greedy_order(Tree(cost, gain, parent))] = np.arange(len(parent))
        assert np.all(rank[1:] > rank[parent[1:]])


MAPS = {
    'terrain64': make_scenario('terrain', 64),
    'floorplan128': make_scenario('floorplan', 128),
    'slam': make_scenario('slam', (96, 160), 1),
}


@pytest.mark.parametrize('name', sorted(MAPS))
@pytest.mark.parametrize('form', ['D', 'D_hat'])
def test_milp_is_never_worse_than_greedy_even_on_a_time_limit(name, form):
    tree = QuadTree.from_grid(*occupancy_to_probability(MAPS[name]))
    total = tree.H_X if form == 'D' else tree.I_XY
    for share in (0.02, 0.1, 0.3, 0.6, 0.9, 0.97):
        budget = {form: share * total}
        greedy = solve(tree, method='greedy', **budget)
        assert greedy.method == 'greedy' and greedy.status == 'feasible'
        assert greedy.I_X <= budget[form] if form == 'D' else greedy.I_Y >= budget[form]
        for time_limit in (1e-4, 60.0):
            milp = solve(tree, time_limit=time_limit, **budget)
            if form == 'D':
                assert milp.I_Y >= greedy.I_Y
                assert milp.I_Y <= greedy.dual_bound * (1 + 1e-9)
            else:
                assert milp.I_X <= greedy.I_X
                assert milp.I_X >= greedy.dual_bound * (1 - 1e-9)


def test_greedy_core_matches_the_tree_and_budgets_are_checked():
    tree = QuadTree.from_grid(*occupancy_to_probability(MAPS['terrain64']))
    core = informative_core(tree)
    result = greedy_tree(tree, D=2.0)
    chosen = ratio_greedy(Tree(core.cost, core.gain, core.parent), 'rate', 2.0)
    assert math.isclose(result.I_Y, math.fsum(core.gain[chosen]), rel_tol=1e-12)
    assert 'greedy' in METHODS
    with pytest.raises(InputError):
        greedy_tree(tree, D=-1.0)
    with pytest.raises(InputError):
        greedy_tree(tree)


@pytest.mark.parametrize('occupancy', [np.full((8, 8), 50, np.int8),
                                       np.full((60, 80), -1, np.int8)],
                         ids=['uniform', 'unknown'])
def test_every_method_keeps_the_root_leaf_of_a_map_without_information(occupancy):
    # An empty informative core: the root leaf is the tree at every budget.
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    assert tree.I_XY == 0.0
    for method in METHODS:
        budgets = [{'D': 0.0}, {'D': 1.0}, {'D_hat': 0.0}]
        if method in ('milp', 'milp-full', 'greedy'):
            budgets.append({'max_leaves': 4})
        for budget in budgets:
            result = solve(tree, method=method, **budget)
            assert not result.expanded.any() and len(result.leaves) == 1, (method, budget)
            assert result.I_X == 0.0 and result.I_Y == 0.0


@pytest.mark.parametrize('max_leaves', [1, 4, 30, 200])
def test_greedy_leaf_form_keeps_to_its_leaves_and_milp_beats_it(max_leaves):
    tree = QuadTree.from_grid(*occupancy_to_probability(MAPS['slam']))
    greedy = solve(tree, method='greedy', max_leaves=max_leaves)
    milp = solve(tree, max_leaves=max_leaves, time_limit=60.0)
    assert len(greedy.leaves) <= max_leaves and len(milp.leaves) <= max_leaves
    assert milp.status == 'optimal' and milp.I_Y >= greedy.I_Y
    assert milp.I_Y <= greedy.dual_bound * (1 + 1e-9)


@pytest.mark.parametrize('form', ['rate', 'relevance'])
def test_greedy_keeps_a_feasible_closed_set_and_never_worsens_it(form):
    rng = np.random.default_rng(17)
    for trial in range(60):
        cost, gain, parent = random_instance(rng, trial)
        tree = Tree(cost, gain, parent)
        rate = form == 'rate'
        bound = (cost.sum() if rate else math.fsum(gain)) * rng.choice([0.2, 0.5, 0.8])
        start = np.zeros(parent.size, bool) if rate else np.ones(parent.size, bool)
        chosen = improve_greedily(tree, start, bound, rate)
        assert all(not chosen[i] or chosen[parent[i]] for i in range(1, parent.size))
        if rate:
            assert math.fsum(cost[chosen]) <= bound
            assert math.fsum(gain[chosen]) >= math.fsum(gain[start])
        else:
            assert math.fsum(gain[chosen]) >= bound
            assert math.fsum(cost[chosen]) <= math.fsum(cost[start])
