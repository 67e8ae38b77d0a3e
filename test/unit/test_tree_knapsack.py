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

"""The exact tree-knapsack solver, end to end, against brute-force enumeration of closed sets."""

from dataclasses import replace
import math
import time

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.solvers import informative_core
from ib_abstraction_ros.solvers.tree_knapsack import levels, pareto, search
from ib_abstraction_ros.solvers.tree_knapsack import TreeKnapsack, Tuning
from knapsack_oracle import brute_force, check, closed_sets, merge_by_key_whenever
from knapsack_oracle import random_instance, random_tree
import numpy as np
import pytest


@pytest.mark.parametrize('chunk', range(6))
def test_random_trees_match_brute_force(chunk):
    # Every other chunk with every level tightened by its frontiers, however few their points;
    # the first three with the top tree as deep as it goes (a tiny tree's is the root alone);
    # two with the coarse run (in bins that drop points) and the ladder of a large tree; the
    # others merging on the cost lattice wherever it holds (ties in quarters).
    tuning = Tuning(tighten_points=0) if chunk % 2 else merge_by_key_whenever()
    if chunk % 3 == 1:
        tuning = replace(tuning, small_tree=0, coarse_gap_rate=0.0,
                         coarse_gap_relevance=0.0, cost_bin=0.05)
    if chunk < 3:
        tuning = replace(tuning, tiny_per_top=1)
    rng = np.random.default_rng(1000 + chunk)
    for trial in range(50):
        cost, gain, parent = random_instance(rng, trial)
        sets = closed_sets(parent)
        for form in ('rate', 'relevance'):
            total = cost.sum() if form == 'rate' else math.fsum(gain)
            fractions = [0.0, 0.2, 0.5, 0.8, 1.0] + ([1.1] if form == 'rate' else [])
            bound = total * fractions[rng.integers(len(fractions))]
            check(cost, gain, parent, sets, form, bound, tuning=tuning)


def deepen_on_every_rung(tuning=Tuning()):
    """Return tuning whose failed rungs deepen the top tree to the end, and every run lists it."""
    return replace(tuning, branches_per_second=1e15, least_branches=0, core_per_deep_top=1,
                   run_assignments=10 ** 6)


@pytest.mark.parametrize('small_tree, near_gap, workers, deep', [
    (0, 0.0, 1, False), (0, math.inf, 1, False), (10 ** 9, 0.0, 1, False), (0, 0.0, 2, False),
    (10 ** 9, 0.0, 2, False), (0, 0.0, 1, True), (0, 0.0, 2, True)])
@pytest.mark.parametrize('seed', range(8))
def test_quadtree_core_matches_brute_force(monkeypatch, seed, small_tree, near_gap, workers,
                                           deep):
    # Each start of the verification: the ladder from the bound, a try at the incumbent as a
    # large tree makes it when the gap is small, and a small tree's try; in-process, and with
    # every step of the ladder in two workers (whatever the cores); and with a top tree
    # deepened on the ladder. A large tree makes a coarse run first, whatever its gap, in bins
    # that drop points on odd seeds. Frontiers merge by key on the even seeds' lattice.
    tuning = replace(merge_by_key_whenever(), small_tree=small_tree, coarse_gap_rate=0.0,
                     coarse_gap_relevance=0.0, cost_bin=0.05 if seed % 2 else 1e-4,
                     near_gap=near_gap, fork_seconds=0.0)
    if seed % 2:
        tuning = replace(tuning, tiny_per_top=1)     # a top tree of up to 40 nodes
    if deep:
        tuning = deepen_on_every_rung(tuning)
    monkeypatch.setattr(search, 'available_cores', lambda: 2)
    rng = np.random.default_rng(seed)
    p = rng.random((8, 8))
    p[rng.random((8, 8)) < 0.3] = 0.5
    tree = QuadTree.from_grid(p, rng.random((8, 8)) if seed % 2 else None)
    core = informative_core(tree)
    assert core.parent.size > 1
    sets = closed_sets(core.parent)
    for form in ('rate', 'relevance'):
        for fraction in (0.05, 0.3, 0.6, 0.95):
            bound = fraction * (core.cost.sum() if form == 'rate' else math.fsum(core.gain))
            check(core.cost, core.gain, core.parent, sets, form, bound, workers, tuning)


@pytest.mark.parametrize('shifted', [True, False])
@pytest.mark.parametrize('seed', range(3))
def test_padded_quadtree_cores_match_brute_force(monkeypatch, seed, shifted):
    # Under the uniform prior the nodes that touch the padding are off the lattice by a few
    # offsets: their frontiers merge by key on shifted lattices, against brute force; with too
    # many of them for their shifts, they have no key, and their frontiers go by blocks.
    tuning = merge_by_key_whenever(Tuning() if shifted else Tuning(shifted_nodes=0))
    classes = []

    def recorded(objective, screen, grid, *frontiers):
        classes.append(int(grid.classes.max()))
        return lattice_pairs(objective, screen, grid, *frontiers)

    lattice_pairs = pareto.lattice_pairs
    monkeypatch.setattr(pareto, 'lattice_pairs', recorded)
    rng = np.random.default_rng(600 + seed)
    for shape in ((5, 7), (6, 6), (7, 8), (3, 5), (8, 6), (7, 7)):
        p = rng.random(shape)
        p[rng.random(shape) < 0.3] = 0.5
        core = informative_core(QuadTree.from_grid(p))
        assert levels.Tree(core.cost, core.gain, core.parent).cost_unit is not None
        sets = closed_sets(core.parent)
        for form in ('rate', 'relevance'):
            for fraction in (0.05, 0.3, 0.6, 0.95):
                bound = fraction * (core.cost.sum() if form == 'rate'
                                    else math.fsum(core.gain))
                check(core.cost, core.gain, core.parent, sets, form, bound, tuning=tuning)
    assert max(classes) > 1 if shifted else max(classes) == 1


def test_near_twin_costs_off_the_lattice_match_brute_force():
    # Two pairs of nodes off the lattice whose offsets differ by under 1e-12 of the total cost:
    # told apart by their shifts, the set at the budget, which takes the cheaper twins, is
    # found; kept in one slot with the dearer twins, it was lost.
    parent = np.array([-1, 0, 1, 2, 2, 1, 5, 5])
    gain = np.array([0, 0, 10, 1, 1.01, 0.1, 5, 5.01])
    total = 6.2
    for _ in range(2):
        step = 2.0 ** -40 * total
        low = (round(0.3 / step) - 0.48) * step
        high = (round(0.3 / step) + 0.48) * step
        cost = np.array([1, 1, 1, low, low + 0.95 * step, 1, 1 - high,
                         1 - high + 0.95 * step])
        total = cost.sum()
    sets = closed_sets(parent)
    check(cost, gain, parent, sets, 'rate', math.fsum(cost[[0, 1, 2, 3, 5, 6]]),
          tuning=merge_by_key_whenever())


@pytest.mark.parametrize('seed', range(3))
def test_screened_chunked_merges_match_brute_force(seed):
    # Every merge's grid taken a few pairs at a time and cut down to single pairs, and the
    # Lagrangian tables and the bounds done a few nodes at a time.
    tuning = Tuning(leaf_pairs=1, pair_chunk=3, table_rows=2, bound_rows=2)
    rng = np.random.default_rng(2000 + seed)
    for trial in range(40):
        cost, gain, parent = random_instance(rng, trial)
        sets = closed_sets(parent)
        for form in ('rate', 'relevance'):
            total = cost.sum() if form == 'rate' else math.fsum(gain)
            check(cost, gain, parent, sets, form, total * rng.choice([0.2, 0.5, 0.8]),
                  tuning=tuning)


@pytest.mark.parametrize('lattice', [False, True])
@pytest.mark.parametrize('form, fraction', [('rate', 0.2), ('rate', 0.5), ('relevance', 0.5),
                                            ('relevance', 0.9)])
def test_screened_chunked_merges_keep_the_optimum(form, fraction, lattice):
    # Merged block by block, or by key where the segments are small, in small groups.
    core = grid_core(5, size=32)
    bound = fraction * (core.cost.sum() if form == 'rate' else math.fsum(core.gain))
    plain = TreeKnapsack(core.cost, core.gain, core.parent).solve(form, bound)
    tuning = merge_by_key_whenever() if lattice else Tuning(lattice_spread=0)
    tuning = replace(tuning, leaf_pairs=2, pair_chunk=64, table_rows=5, bound_rows=5)
    screened = TreeKnapsack(core.cost, core.gain, core.parent, tuning).solve(form, bound)
    assert plain.optimal and screened.optimal
    assert screened.value == plain.value
    assert np.array_equal(screened.chosen, plain.chosen)


def test_rate_budgets_at_a_set_cost_on_a_rounded_lattice_match_brute_force():
    # Costs in tenths: sets of one cost key differ by rounding, and at a budget that is the
    # exact cost of a set, only the cheaper may fit; the DP then runs again off the lattice.
    tuning = merge_by_key_whenever()
    reruns = 0
    rng = np.random.default_rng(7)
    for trial in range(300):
        n = int(rng.integers(3, 13))
        parent = random_tree(rng, n)
        cost = rng.integers(1, 4, n) * 0.1
        gain = rng.random(n)
        sets = closed_sets(parent)
        for chosen in sets[rng.integers(len(sets), size=3)]:
            budget = math.fsum(cost[chosen])
            check(cost, gain, parent, sets, 'rate', budget, tuning=tuning)
            solver = TreeKnapsack(cost, gain, parent, tuning)
            solver.solve('rate', budget)
            reruns += solver.stats.off_lattice_runs
    assert reruns


@pytest.mark.parametrize('rel_gap', [1e-6, 1e-3, 0.05])
def test_rel_gap_stops_within_the_gap_of_the_optimum(rel_gap):
    # Top trees as deep as they go, whose bounds settle within a wide gap before any DP.
    tuning = Tuning(tiny_per_top=1)
    rng = np.random.default_rng(41)
    stopped_early = 0
    for trial in range(60):
        cost, gain, parent = random_instance(rng, trial)
        sets = closed_sets(parent)
        for form in ('rate', 'relevance'):
            total = cost.sum() if form == 'rate' else math.fsum(gain)
            bound = total * rng.choice([0.2, 0.5, 0.8])
            optimum = brute_force(cost, gain, sets, form, bound)[0]
            optimum = optimum if form == 'rate' else -optimum
            result = TreeKnapsack(cost, gain, parent, tuning).solve(form, bound, rel_gap=rel_gap)
            chosen = result.chosen
            assert result.optimal
            assert all(not chosen[i] or chosen[parent[i]] for i in range(1, len(parent)))
            if form == 'rate':
                assert math.fsum(cost[chosen]) <= bound
                assert optimum - result.value <= rel_gap * result.value + 1e-12
                assert result.value <= optimum + 1e-12 <= result.bound + 2e-12
                assert result.bound - result.value <= rel_gap * result.value
            else:
                assert math.fsum(gain[chosen]) >= bound
                assert result.value - optimum <= rel_gap * result.value + 1e-12
                assert result.bound - 2e-12 <= optimum - 1e-12 <= result.value
                assert result.value - result.bound <= rel_gap * result.value
            stopped_early += result.value != optimum
    if rel_gap >= 0.05:
        assert stopped_early > 0


def test_any_start_leaves_the_optimum():
    # A start is only an incumbent: optimal, random, infeasible or empty, the optimum stays.
    rng = np.random.default_rng(43)
    for trial in range(60):
        cost, gain, parent = random_instance(rng, trial)

        for form in ('rate', 'relevance'):
            total = cost.sum() if form == 'rate' else math.fsum(gain)
            bound = total * rng.choice([0.2, 0.5, 0.8])
            plain = TreeKnapsack(cost, gain, parent).solve(form, bound)
            for start in (plain.chosen, rng.random(parent.size) < 0.5,
                          np.ones(parent.size, bool), np.zeros(parent.size, bool)):
                result = TreeKnapsack(cost, gain, parent).solve(form, bound, start=start)
                assert result.optimal and result.value == plain.value
    with pytest.raises(InputError, match='start'):
        TreeKnapsack(cost, gain, parent).solve('rate', 0.0, start=np.ones(parent.size + 1, bool))
    with pytest.raises(InputError, match='start'):
        TreeKnapsack(cost, gain, parent).solve('rate', 0.0, start=np.ones(parent.size))


@pytest.mark.parametrize('seed', range(4))
def test_top_trees_deepened_on_the_ladder_keep_the_optimum(seed):
    # Each failed rung deepens the top tree from its threshold, and each run lists the deepest
    # level it can: the optima are those of the plain solve (checked by brute force above),
    # and the ladder does start again from deeper top trees.
    core = grid_core(seed, size=32)
    budgets = [('rate', fraction * core.cost.sum()) for fraction in (0.2, 0.45)]
    budgets += [('relevance', fraction * math.fsum(core.gain)) for fraction in (0.5, 0.9)]
    plain = [TreeKnapsack(core.cost, core.gain, core.parent).solve(form, bound)
             for form, bound in budgets]
    tuning = deepen_on_every_rung(Tuning(small_tree=0, near_gap=0.0, top_nodes=(1, 1),
                                         deepen_limit=1))
    restarts = 0
    for (form, bound), expected in zip(budgets, plain):
        solver = TreeKnapsack(core.cost, core.gain, core.parent, tuning)
        result = solver.solve(form, bound)
        assert result.optimal and expected.optimal
        assert result.value == expected.value == result.bound == expected.bound
        restarts += solver.stats.restarts
    assert restarts


def test_runs_at_the_incumbent_that_run_out_of_time_leave_the_optimum():
    # Every verification climbs the ladder and tries the incumbent early (its run predicted to
    # take as long as the last one inside, with no cap on the share), given no time: the first
    # try runs out of it, and the ladder's last try, with all the time there is, ends it.
    early = Tuning(small_tree=0, near_gap=0.0, window_power=(0.0, 0.0),
                   incumbent_share=math.inf, prediction_slack=0.0)
    core = grid_core(7, size=32)
    ran_out = 0
    for form, fraction in (('rate', 0.3), ('relevance', 0.5), ('relevance', 0.9)):
        bound = fraction * (core.cost.sum() if form == 'rate' else math.fsum(core.gain))
        solver = TreeKnapsack(core.cost, core.gain, core.parent, early)
        result = solver.solve(form, bound)
        ran_out += solver.stats.tries_run_out
        plain = TreeKnapsack(core.cost, core.gain, core.parent,
                             replace(early, incumbent_share=0.0)).solve(form, bound)
        assert result.optimal and plain.optimal
        assert result.value == plain.value == result.bound
    assert ran_out


def check_timed_out(result, exact, core, form, bound):
    """Check a timed-out result: feasible, exactly valued, bound on the right side."""
    chosen = result.chosen
    assert not result.optimal and exact.optimal
    assert all(not chosen[i] or chosen[core.parent[i]] for i in range(1, chosen.size))
    if form == 'rate':
        assert math.fsum(core.cost[chosen]) <= bound
        assert result.value == math.fsum(core.gain[chosen])
        assert result.value <= exact.value <= result.bound * (1 + 1e-9)
    else:
        assert math.fsum(core.gain[chosen]) >= bound
        assert result.value == math.fsum(core.cost[chosen])
        assert result.bound * (1 - 1e-9) <= exact.value <= result.value


def grid_core(seed, size=16):
    rng = np.random.default_rng(seed)
    return informative_core(QuadTree.from_grid(rng.random((size, size))))


def test_deadline_passed_returns_feasible_incumbent():
    core = grid_core(7)
    solver = TreeKnapsack(core.cost, core.gain, core.parent)
    past = time.monotonic() - 1.0
    for form, bound in (('rate', 0.3 * core.cost.sum()),
                        ('relevance', 0.5 * math.fsum(core.gain))):
        result = solver.solve(form, bound, deadline=past)
        check_timed_out(result, solver.solve(form, bound), core, form, bound)


def test_plain_ends_are_proven_before_any_deadline():
    # The whole tree within the budget, the root over it, the floor at the total gain.
    rng = np.random.default_rng(77)
    past = time.monotonic() - 1.0
    for trial in range(60):
        cost, gain, parent = random_instance(rng, trial)
        cost[0] = max(cost[0], 1e-3)
        sets = closed_sets(parent)
        total_cost, total_gain = math.fsum(cost), math.fsum(gain)
        for form, bound in (('rate', total_cost), ('rate', total_cost * 2.0),
                            ('rate', cost[0] * 0.5), ('relevance', total_gain)):
            result = TreeKnapsack(cost, gain, parent).solve(form, bound, deadline=past)
            assert result.optimal and result.bound == result.value
            best = brute_force(cost, gain, sets, form, bound)[0]
            assert result.value == pytest.approx(best if form == 'rate' else -best,
                                                 rel=1e-12, abs=1e-15)


@pytest.mark.parametrize('checks', [1, 2, 5, 10, 20, 40, 80])
def test_deadline_during_solve(monkeypatch, checks):
    # A clock that passes the deadline after a given number of deadline checks.
    core = grid_core(11)
    solver = TreeKnapsack(core.cost, core.gain, core.parent)
    timed_out = []
    for form, bound in (('rate', 0.3 * core.cost.sum()),
                        ('relevance', 0.5 * math.fsum(core.gain))):
        exact = solver.solve(form, bound)
        calls = iter(range(10 ** 9))
        monkeypatch.setattr(time, 'monotonic', lambda: 0.0 if next(calls) < checks else 2.0)
        result = solver.solve(form, bound, deadline=1.0)
        monkeypatch.undo()
        timed_out.append(not result.optimal)
        if result.optimal:
            assert result.value == exact.value and result.bound == result.value
        else:
            check_timed_out(result, exact, core, form, bound)
    # Past the deadline from the second check on, both forms stop; 80 checks let both finish.
    if checks == 1:
        assert all(timed_out)
    if checks == 80:
        assert not any(timed_out)


def test_generous_deadline_is_optimal():
    cost = np.array([1.0, 0.5, 0.5, 0.25])
    gain = np.array([0.1, 0.4, 0.3, 0.2])
    parent = np.array([-1, 0, 0, 1])
    result = TreeKnapsack(cost, gain, parent).solve('rate', 1.6, deadline=time.monotonic() + 60)
    assert result.optimal
    assert result.value == math.fsum([0.1, 0.4])


def test_bad_input():
    cost = np.array([1.0, 0.5])
    gain = np.array([0.1, 0.4])
    solver = TreeKnapsack(cost, gain, [-1, 0])
    with pytest.raises(InputError, match='exceeds the total gain'):
        solver.solve('relevance', 0.6)
    with pytest.raises(InputError):
        solver.solve('rel', 0.1)
    with pytest.raises(InputError):
        solver.solve('rate', math.nan)
    with pytest.raises(InputError):
        solver.solve('rate', -1.0)
    for rel_gap in (-1e-6, math.inf, math.nan, '0'):
        with pytest.raises(InputError, match='rel_gap'):
            solver.solve('rate', 1.0, rel_gap=rel_gap)
    with pytest.raises(InputError):
        TreeKnapsack(cost, gain, [0, 0])
    with pytest.raises(InputError):
        TreeKnapsack(cost, gain, [-1, 1])
    with pytest.raises(InputError):
        TreeKnapsack(cost[:1], gain, [-1, 0])
    # 0 -> (1, 2), 1 -> 4, 2 -> 3: level 2 lists node 3 (of parent 2) before node 4 (of 1).
    with pytest.raises(InputError, match='node 4 of parent 1 comes after node 3 of parent 2'):
        TreeKnapsack(np.ones(5), np.ones(5), [-1, 0, 0, 2, 1])
    with pytest.raises(InputError):
        TreeKnapsack([1.0, math.inf], gain, [-1, 0])
    with pytest.raises(InputError, match='non-negative'):
        TreeKnapsack([1.0, -0.5], gain, [-1, 0])
    noisy = TreeKnapsack([1.0, -1e-20], [0.1, -0.0], [-1, 0])
    assert noisy.solve('rate', 1.0).value == 0.1
