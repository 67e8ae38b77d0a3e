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

"""The Pareto merges of the tree knapsack's DP against every pair, made and sorted."""

from dataclasses import replace

from ib_abstraction_ros.solvers.tree_knapsack import bounds, levels, pareto
from ib_abstraction_ros.solvers.tree_knapsack.points import Points
from knapsack_oracle import merge_by_key_whenever
import numpy as np
import pytest


def staircases(rng, nseg, longest, unit=0.0, shifted=None):
    """
    Return ragged frontiers sorted by cost with non-decreasing gains, ties included.

    With a unit, the costs are multiples of it (exact in binary), with gains tied at some; in
    the segments shifted, each point is off the lattice by 0, 2^-34, 1/4 or 5/8 of the unit.
    """
    lens = rng.integers(1, longest + 1, nseg)
    c, g = [], []
    for segment, n in enumerate(lens):
        if unit:
            step_c = rng.integers(0, 4, n) * unit
            step_g = rng.integers(0, 3, n) / 2
        else:
            step_c = rng.random(n) * (rng.random(n) < 0.8) / n
            step_g = rng.random(n) * (rng.random(n) < 0.8)
        cost = np.cumsum(step_c)
        if shifted is not None and shifted[segment]:
            cost = np.sort(cost + rng.choice([0.0, 2.0 ** -34, 0.25, 0.625], n) * unit)
        c.append(cost)
        g.append(np.cumsum(step_g) / n)
    return np.cumsum(lens) - lens, lens, np.concatenate(c), np.concatenate(g)


def lattice_of(cost, unit):
    """Return the keys of exactly summed costs, and their shifts in 2^-50 (exact here)."""
    keys = np.rint(cost / unit)
    return keys, np.rint((cost - keys * unit) * 2.0 ** 50).astype(np.int64)


def slot_spread(offset, length, cost, unit):
    """Return per segment its least and greatest key and its distinct offsets."""
    keys = np.rint(cost / unit)
    spans = [(keys[o:o + n].min(), keys[o:o + n].max(),
              np.unique(cost[o:o + n] - keys[o:o + n] * unit).size)
             for o, n in zip(offset, length)]
    return np.array(spans).T


@pytest.mark.parametrize('lattice', ['off', 'on', 'shifted'])
@pytest.mark.parametrize('seed', range(6))
def test_merge_is_the_staircase_of_all_pairs(seed, lattice):
    # The merge, block-refined and by key, against every pair made, Pareto-filtered and kept
    # by the bounds; in 'shifted', some segments' points off the lattice by a few offsets.
    tuning = merge_by_key_whenever()
    rng = np.random.default_rng(300 + seed)
    nseg = int(rng.integers(1, 6))
    parent = np.r_[-1, np.zeros(nseg - 1, np.int64)]
    tree = levels.Tree(rng.random(nseg), rng.random(nseg), parent, tuning)
    lams = bounds.coarse_grid(tree)
    q_plus, outside = tree.lagrangian(lams)
    P = np.arange(nseg)
    unit = None if lattice == 'off' else 2.0 ** -7
    shifted = rng.random(nseg) < 0.6 if lattice == 'shifted' else None
    a_off, a_len, acc_c, acc_g = staircases(rng, nseg, 60, unit or 0.0, shifted)
    b_off, b_len, ch_c, ch_g = staircases(rng, nseg, 60, unit or 0.0, shifted)
    acc = Points(a_off, a_len, acc_c, acc_g, *lattice_of(acc_c, unit or 1.0))
    child = Points(b_off, b_len, ch_c, ch_g, *lattice_of(ch_c, unit or 1.0))
    if unit:
        # Merged by key: the segments whose class pairs and keys make few slots per pair.
        a_first, a_last, a_classes = slot_spread(a_off, a_len, acc_c, unit)
        b_first, b_last, b_classes = slot_spread(b_off, b_len, ch_c, unit)
        slots = a_classes * b_classes * (a_last - a_first + b_last - b_first + 1)
        expected = np.flatnonzero(slots <= tuning.lattice_spread * a_len * b_len)
        grid = pareto.key_grid(tuning, acc, child)
        assert np.array_equal(grid.rows if grid else [], expected)
        if lattice == 'shifted':
            assert np.array_equal(grid.classes, (a_classes * b_classes)[expected])
    a_seg = np.repeat(P, a_len)
    rows = np.repeat(np.arange(a_seg.size), b_len[a_seg])
    seg = a_seg[rows]
    ia = np.arange(acc_c.size)[rows]
    row_start = np.cumsum(b_len[a_seg]) - b_len[a_seg]
    ib = b_off[seg] + np.arange(rows.size) - np.repeat(row_start, b_len[a_seg])
    c, g = acc_c[ia] + ch_c[ib], acc_g[ia] + ch_g[ib]
    for rate in (True, False):
        ctx = bounds.Objective(tree, rate, 0.5 * (c.max() + tree.cost.max()), lams, q_plus,
                               outside)
        fc = np.zeros(nseg)
        scores = ctx.score(c + tree.cost[seg], g + tree.gain[seg], outside, fc, seg)
        finite = scores[np.isfinite(scores)]
        thresholds = [None] + [float(np.quantile(finite, q)) if finite.size else None
                               for q in (0.2, 0.6, 0.95)]
        for thr, cost_bin in zip(thresholds * 2, [0.0] * 4 + [0.03 * c.max()] * 4):
            ctx = replace(ctx, threshold=thr, cost_bin=cost_bin)
            sel = pareto.segment_pareto(seg, c, g)
            sel = sel[ctx.keep(c[sel] + tree.cost[seg[sel]], g[sel] + tree.gain[seg[sel]],
                               outside, fc, seg[sel])]
            if cost_bin:
                # A coarse merge: the pair of most gain of each segment's cost bins.
                cells = seg[sel] * (int(c.max() / cost_bin) + 1) + np.floor(c[sel] / cost_bin)
                best = {cell: index for index, cell in sorted(zip(sel, cells),
                                                              key=lambda item: g[item[0]])}
                sel = np.array(sorted(best.values(), key=lambda index: (seg[index], c[index])),
                               np.int64)
            want = (seg[sel], ia[sel], ib[sel], c[sel], g[sel])
            got = pareto.merge_child(ctx, P, acc, child,
                                     pareto.NodeValues(tree.cost, tree.gain, outside, fc),
                                     unit is not None)
            for got_column, want_column in zip(got, want):
                assert np.array_equal(got_column, want_column)


@pytest.mark.parametrize('seed', range(6))
def test_root_pairs_hold_the_best_pair(seed):
    # The root's last merge against every pair: the best feasible pair, its ties broken.
    rng = np.random.default_rng(400 + seed)
    tree = levels.Tree(np.array([0.1]), np.array([0.2]), np.array([-1]))
    lams = bounds.coarse_grid(tree)
    q_plus, outside = tree.lagrangian(lams)
    for trial in range(20):
        acc_offset, acc_length, acc_c, acc_g = staircases(rng, 1, 30)
        child_offset, child_length, child_c, child_g = staircases(rng, 2, 30)
        acc = Points(acc_offset, acc_length, acc_c, acc_g, *lattice_of(acc_c, 1.0))
        child = Points(child_offset[1:], child_length[1:], child_c, child_g,
                       *lattice_of(child_c, 1.0))
        span = slice(child_offset[1], child_offset[1] + child_length[1])
        c = (acc_c[:, None] + child_c[None, span]).ravel() + 0.1
        g = (acc_g[:, None] + child_g[None, span]).ravel() + 0.2
        for rate in (True, False):
            budget = float(rng.choice(c if rate else g)) if trial % 2 else float(
                rng.uniform(c.min(), c.max()) if rate else rng.uniform(g.min(), g.max()))
            objective = bounds.Objective(tree, rate, budget, lams, q_plus, outside)
            feasible = c <= objective.cost_cap if rate else g >= objective.gain_floor
            if not feasible.any():
                continue
            keys = np.where(feasible, -g, np.inf) if rate else np.where(feasible, c, np.inf)
            ties = np.flatnonzero(keys == keys.min())
            want = min(ties, key=lambda pair: (c[pair], -g[pair]) if rate
                       else (-g[pair], c[pair]))
            got = pareto.best_root_pairs(objective, acc, child, 0.1, 0.2)
            segment, acc_point, child_point, got_c, got_g = got
            assert np.all(segment == 0)
            assert np.array_equal(got_c, acc_c[acc_point] + child_c[child_point])
            assert np.array_equal(got_g, acc_g[acc_point] + child_g[child_point])
            got_c, got_g = got_c + 0.1, got_g + 0.2
            fits = got_c <= objective.cost_cap if rate else got_g >= objective.gain_floor
            order = np.lexsort((got_c, -got_g) if rate else (-got_g, got_c))
            best = order[fits[order]][0]
            assert (got_c[best], got_g[best]) == (c[want], g[want])
