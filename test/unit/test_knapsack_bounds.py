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

"""The bounds of the tree knapsack: the windows of multipliers against every multiplier."""

from ib_abstraction_ros.solvers.tree_knapsack import bounds, levels, Tuning
import numpy as np
import pytest


@pytest.mark.parametrize('seed', range(4))
def test_bounds_are_the_best_line_of_every_multiplier(seed):
    # The windows of multipliers against every multiplier, on nodes of one to 40 points.
    rng = np.random.default_rng(500 + seed)
    count = 30
    tree = levels.Tree(rng.random(count), rng.random(count),
                       np.r_[-1, np.zeros(count - 1, np.int64)], Tuning(window_call=0))
    lams = bounds.fine_grid(tree, float(rng.uniform(0.2, 5.0)))
    # Outside values as the tables make them (sums of Q+ of items, convex in lam), and random
    # ones for a third of the nodes; points spread over narrow and wide ranges.
    gains, costs = rng.random((count, 1, 20)), rng.random((count, 1, 20))
    outside = np.maximum(gains - lams[None, :, None] * costs, 0.0).sum(2)
    outside[::3] = rng.random((len(outside[::3]), lams.size))
    rows = np.repeat(np.arange(count), rng.integers(1, 41, count))
    spread = rng.choice([0.01, 0.1, 2.0], count)[rows]
    c = rng.random(count)[rows] + rng.random(rows.size) * spread
    g = rng.random(count)[rows] + rng.random(rows.size) * spread
    forced_cost = rng.random(count) * 0.2
    for rate in (True, False):
        objective = bounds.Objective(tree, rate, 1.0, lams, None, outside)
        got = objective.score(c, g, outside, forced_cost, rows)
        if rate:
            want = g + (lams * (1.0 - c[:, None]) + outside[rows]).min(1)
            want[c + forced_cost[rows] > objective.cost_cap] = -np.inf
        else:
            positive = lams > 0
            want = c + np.maximum(((1.0 - g[:, None] - outside[rows][:, positive])
                                   / lams[positive]).max(1), forced_cost[rows])
            want[g + outside[rows, 0] < 1.0 - 1e-11 * objective.gain_scale] = np.inf
        assert np.array_equal(np.isinf(got), np.isinf(want))
        finite = np.isfinite(want)
        assert np.allclose(got[finite], want[finite], rtol=1e-13, atol=0)
