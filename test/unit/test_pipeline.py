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

"""The node's ROS-free pipeline: fallback trees, the preferred tree, feasibility, painting."""

import dataclasses
import math
import time

from ib_abstraction_ros import pipeline
from ib_abstraction_ros.errors import SolverError
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import leaf_occupancy
from ib_abstraction_ros.quadtree import paint_leaves
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
from ib_abstraction_ros.solvers import StabilityReport
import numpy as np
import pytest
from reference import reference_index_grid

D = 3.0


def settings(**changes):
    """Return solve settings: the node's defaults, D = 3 nats, with ``changes``."""
    return pipeline.Settings(**{'D': D, **changes})


def test_a_solver_error_is_reported_not_the_fallback(monkeypatch):
    def failing(*args, **kwargs):
        raise SolverError('HiGHS rejected the model')
    monkeypatch.setattr(pipeline, 'solve', failing)
    sent = []
    occupancy = make_scenario('terrain', 32)
    pipeline.solve_map(occupancy, settings(), time.monotonic(),
                       lambda final, outcome: sent.append((final, outcome)))
    (first, fallback), (last, outcome) = sent
    assert not first and fallback.leaves is not None and fallback.I_X <= D
    assert last and outcome.error == 'HiGHS rejected the model'
    assert pipeline.preferred(outcome, fallback, settings()) is outcome


@pytest.mark.parametrize('method', ['milp', 'greedy'])
def test_an_unknown_map_gets_the_root_leaf(method):
    # Every SLAM start: no cell known yet, so no information to keep.
    sent = []
    pipeline.solve_map(np.full((60, 80), -1, np.int8), settings(method=method),
                       time.monotonic(), lambda final, outcome: sent.append((final, outcome)))
    assert sent and sent[-1][0]
    for _, outcome in sent:
        assert outcome.error is None and len(outcome.leaves) == 1 and outcome.I_Y == 0.0


@pytest.mark.parametrize('occupancy', [
    make_scenario('terrain', 64), make_scenario('floorplan', 128), make_scenario('terrain', 7),
    np.where(make_scenario('floorplan', (40, 90), 2) == 100, 100, -1).astype(np.int8),
], ids=['terrain64', 'floorplan128', 'terrain7', 'walls-and-unknown'])
def test_fallback_tree_meets_its_budget_and_its_bound_holds(occupancy):
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    for mode, bound in [('rate', 0.0), ('rate', 1.0), ('rate', 3.0), ('rate', 6.0),
                        ('rate', 1e9), ('relevance', 0.0), ('relevance', 0.5 * tree.I_XY),
                        ('relevance', tree.I_XY)]:
        case = settings(budget_mode=mode, **({'D': bound} if mode == 'rate' else
                                             {'D_hat': bound}))
        fallback = pipeline.fallback_tree(tree, case)
        assert pipeline.infeasibility(fallback, case) is None, (mode, bound)
        assert math.isclose(sum(fallback.leaves.information()), fallback.I_X + fallback.I_Y,
                            rel_tol=1e-9, abs_tol=1e-12)
        exact = solve(tree, **({'D': bound} if mode == 'rate' else {'D_hat': bound}))
        assert exact.status == 'optimal'
        if mode == 'rate':
            assert fallback.I_Y <= exact.I_Y * (1 + 1e-9) + 1e-15
            assert exact.I_Y <= fallback.bound * (1 + 1e-9) + 1e-15
        else:
            assert fallback.I_X >= exact.I_X * (1 - 1e-9) - 1e-15
            assert exact.I_X >= fallback.bound * (1 - 1e-9) - 1e-15


def test_preferred_tree_is_the_better_one_with_the_tighter_bound():
    Outcome = pipeline.Outcome
    rate = settings()
    milp = Outcome(I_X=2.9, I_Y=0.20, status='time_limit', bound=0.30, gap=0.5)
    greedy = Outcome(I_X=3.0, I_Y=0.25, status='time_limit', bound=0.40, fallback=True)
    best = pipeline.preferred(milp, greedy, rate)
    assert best.fallback and best.I_Y == 0.25 and best.status == 'time_limit'
    assert math.isclose(best.gap, (0.30 - 0.25) / 0.25)
    assert pipeline.preferred(milp, None, rate) is milp
    optimal = Outcome(I_X=2.9, I_Y=0.2, status='optimal', bound=0.2, gap=0.0)
    assert pipeline.preferred(optimal, greedy, rate) is optimal
    relevance = settings(budget_mode='relevance', D_hat=0.1)
    milp = Outcome(I_X=5.0, I_Y=0.1, status='time_limit', bound=2.0)
    greedy = Outcome(I_X=4.0, I_Y=0.1, status='time_limit', bound=1.0, fallback=True)
    best = pipeline.preferred(milp, greedy, relevance)
    assert best.I_X == 4.0 and math.isclose(best.gap, (4.0 - 2.0) / 4.0)


@pytest.mark.parametrize('outcome', ['kept', 'near'])
def test_a_tree_the_stability_chose_is_kept_over_a_better_fallback(outcome):
    Outcome = pipeline.Outcome
    report = StabilityReport(outcome, 1e-4, 3, 1e-4)
    milp = Outcome(I_X=2.9, I_Y=0.2999, status='time_limit', bound=0.30, stability=report)
    greedy = Outcome(I_X=3.0, I_Y=0.29995, status='time_limit', bound=0.40, fallback=True)
    assert pipeline.preferred(milp, greedy, settings()) is milp
    # The optimum of a solve that ran out of time still gives way to a better fallback.
    optimum = dataclasses.replace(milp, stability=report._replace(outcome='optimum'))
    assert pipeline.preferred(optimum, greedy, settings()).fallback


def test_an_infeasible_tree_is_never_published():
    Outcome = pipeline.Outcome
    assert pipeline.infeasibility(Outcome(I_X=3.0 + 1e-6, I_Y=1.0), settings())
    assert pipeline.infeasibility(Outcome(I_X=3.0, I_Y=1.0), settings()) is None
    floor = settings(budget_mode='relevance', D_hat=0.2)
    assert pipeline.infeasibility(Outcome(I_X=1.0, I_Y=0.19), floor)
    assert pipeline.infeasibility(Outcome(I_X=1.0, I_Y=0.2, status='infeasible'), floor)


def test_index_grid_and_painting_match_the_quadtree():
    rng = np.random.default_rng(4)
    for shape in [(1, 1), (1, 2), (3, 5), (7, 1), (33, 17), (64, 64), (100, 37), (1, 300)]:
        occupancy = rng.choice(np.array([-1, 0, 30, 100], dtype=np.int8), shape)
        tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
        for budget in [0.0, 1.0, 3.0, 1e9]:
            leaves = solve(tree, D=budget).leaves
            index = leaves.index_grid()
            np.testing.assert_array_equal(reference_index_grid(leaves), index)
            values, painted = paint_leaves(leaves, occupancy)
            np.testing.assert_array_equal(values, leaf_occupancy(leaves, occupancy))
            np.testing.assert_array_equal(painted, values[index])


def final_outcomes(occupancy, solve_settings, memory):
    """Return the final outcomes of one map, solved as a solver process does."""
    sent = []
    pipeline.solve_map(occupancy, solve_settings, time.monotonic(),
                       lambda final, outcome: sent.append(outcome) if final else None, memory)
    return sent


@pytest.mark.parametrize('stability', [0.0, 1e-3, 0.5])
def test_a_stability_keeps_the_last_tree_of_each_budget_within_it(stability):
    # Two maps in a row, a block closed between them, as a SLAM update; two budgets.
    before = make_scenario('floorplan', 128, seed=2)
    after = before.copy()
    after[60:70, 60:70] = np.where(after[60:70, 60:70] == 0, 100, 0)
    memory = pipeline.Memory()
    chosen = settings(stability=stability, budgets=(2.0, 4.0))
    first = final_outcomes(before, chosen, memory)
    second = final_outcomes(after, chosen, memory)
    exact = final_outcomes(after, settings(budgets=(2.0, 4.0), mip_rel_gap=0.0), None)
    assert [outcome.budget for outcome in second] == [0, 1]
    for old, new, best in zip(first, second, exact):
        assert old.stability is None and new.started_from_last
        assert new.I_X <= chosen.budgets[new.budget]
        assert new.I_Y >= (1.0 - stability) * best.I_Y - 1e-12
        if stability == 0.0:
            assert new.stability is None and new.I_Y == pytest.approx(best.I_Y, rel=1e-6)
        else:
            assert new.stability.outcome in ('kept', 'near', 'optimum')
    if stability == 0.5:       # a loss of half the information: the last trees stay
        assert all(new.stability.outcome == 'kept' for new in second)
