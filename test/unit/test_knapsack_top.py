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

"""Top assignments: the enumeration against every ancestor-closed subset of the top tree."""

from ib_abstraction_ros.solvers.tree_knapsack import bounds, levels, top
from knapsack_oracle import closed_sets, random_tree
import numpy as np
import pytest


@pytest.mark.parametrize('seed', range(6))
def test_top_assignments_are_every_closed_top_set_that_reaches(seed):
    # The enumeration against every ancestor-closed subset of the top tree, each bounded whole.
    rng = np.random.default_rng(500 + seed)
    for trial in range(12):
        n = int(rng.integers(2, 40))
        parent = random_tree(rng, n)
        tree = levels.Tree(rng.random(n) * (rng.random(n) < 0.9), rng.random(n) ** 3, parent)
        lams = bounds.coarse_grid(tree)
        q_plus, outside = tree.lagrangian(lams)
        top_level = int(rng.integers(0, tree.level_count))
        while tree.levels_up_to(top_level) > 12:
            top_level -= 1
        top_nodes = np.flatnonzero(tree.level <= top_level)
        slot = np.full(n, -1)
        slot[top_nodes] = np.arange(top_nodes.size)
        masks = closed_sets(np.r_[-1, slot[parent[top_nodes[1:]]]])
        row_of = {tuple(mask): row for row, mask in enumerate(masks)}
        for rate in (True, False):
            budget = rng.random() * (tree.cost.sum() if rate else tree.gain.sum())
            objective = bounds.Objective(tree, rate, budget, lams, q_plus, outside)
            whole = np.array([bounds.top_bound(objective, *bounds.top_value(
                tree, q_plus, top_level, mask)) for mask in masks]) - objective.rounding
            finite = whole[np.isfinite(whole)]
            thresholds = [None] + ([float(np.quantile(finite, 0.5))] if finite.size else [])
            for threshold in thresholds:
                reaches = (np.isfinite(whole) if threshold is None else
                           whole >= threshold - objective.tolerance if rate else
                           whole <= threshold + objective.tolerance)
                listing = top.enumerate_top_assignments(objective, top_level, threshold,
                                                        limit=10 ** 6)
                assert not listing.overflowed
                listed = listing.ranked
                rows = [row_of[tuple(ranked.mask)] for ranked in listed]
                assert sorted(rows) == list(np.flatnonzero(reaches))
                got = np.array([ranked.bound for ranked in listed])
                assert np.array_equal(got, np.sort(got)[::-1] if rate else np.sort(got))
                assert np.allclose(got, whole[rows], rtol=1e-12, atol=1e-12)
                best = top.enumerate_top_assignments(
                    objective, top_level, threshold, limit=10 ** 6, best_only=True).best
                if not listed:
                    assert best is None
                    continue
                best_bound, best_mask = best
                assert best_bound == pytest.approx(listed[0].bound, rel=1e-12, abs=1e-12)
                assert whole[row_of[tuple(best_mask)]] == pytest.approx(best_bound, rel=1e-12,
                                                                        abs=1e-12)
