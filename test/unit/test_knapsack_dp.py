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

"""The level DP at a threshold against every closed set of each top assignment."""

from dataclasses import replace

from ib_abstraction_ros.solvers.tree_knapsack import bounds, dp, levels, top, Tuning
from knapsack_oracle import closed_sets, random_instance
import numpy as np
import pytest


@pytest.mark.parametrize('seed', range(6))
def test_tightened_runs_keep_exactly_the_best_set_that_reaches(seed):
    # A run at a threshold, every level tightened by its frontiers, against every closed set
    # of each top assignment: it finds the best set if it reaches the threshold and nothing
    # otherwise, and its tightened outside values are never looser than Out.
    rng = np.random.default_rng(700 + seed)
    for trial in range(25):
        cost, gain, parent = random_instance(rng, trial)
        tree = levels.Tree(cost, gain, parent, Tuning(tighten_points=0))
        sets = closed_sets(parent)
        lams = bounds.fine_grid(tree, float(gain.sum() / max(cost.sum(), 1e-300)))
        q_plus, outside = tree.lagrangian(lams)
        top_level = min(int(trial % 2), tree.level_count - 1)
        top_nodes = np.flatnonzero(tree.level <= top_level)
        for rate in (True, False):
            total = cost.sum() if rate else gain.sum()
            budget = total * float(rng.choice([0.2, 0.5, 0.8]))
            objective = bounds.Objective(tree, rate, budget, lams, q_plus, outside)
            set_cost, set_gain = sets @ cost, sets @ gain
            feasible = set_cost <= budget if rate else set_gain >= budget
            for mask in {tuple(row) for row in sets[:, top_nodes]}:
                mine = feasible & np.all(sets[:, top_nodes] == mask, axis=1)
                if not mask[0] or not mine.any():
                    continue
                values = set_gain[mine] if rate else set_cost[mine]
                best = values.max() if rate else values.min()
                step = 1e-6 * (gain.sum() if rate else cost.sum()) + 2 * objective.tolerance
                for threshold in (best, best + step if rate else best - step,
                                  float(np.median(values))):
                    run = replace(objective, threshold=threshold)
                    assignment = top.TopAssignment(run, top_level, np.array(mask))
                    frontier = dp.level_dp(run, assignment)
                    reaches = best >= threshold if rate else best <= threshold
                    fits = (np.zeros(0, bool) if frontier is None else
                            frontier[0] <= objective.cost_cap if rate
                            else frontier[1] >= objective.gain_floor)
                    if not reaches:
                        assert not fits.any()
                        continue
                    got = frontier[1][fits].max() if rate else frontier[0][fits].min()
                    assert got == pytest.approx(best, rel=1e-12, abs=1e-12)
                    active = dp.active_levels(tree, assignment.active)
                    deepest = max(depth for depth, level in enumerate(active)
                                  if level.nodes.size)
                    nodes = active[deepest].nodes
                    tightened = dp.TightenedValues(run, assignment, active)
                    below, _ = tightened.outside(deepest, assignment.values(nodes))
                    assert np.all(below <= assignment.outside(nodes) + 1e-12)
