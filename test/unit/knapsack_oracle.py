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

"""
The brute-force oracle of the tree-knapsack tests: every ancestor-closed set, enumerated.

:func:`closed_sets` lists them for a small tree, :func:`brute_force` finds the best under a
budget with exactly rounded sums, and :func:`check` solves an instance and holds the result
against it; :func:`random_instance` makes the instances, and :func:`merge_by_key_whenever`
tunes the DP to merge on the cost lattice wherever it can.
"""

from dataclasses import replace
import math

from ib_abstraction_ros.solvers.tree_knapsack import KnapsackResult, TreeKnapsack, Tuning
import numpy as np

REL = 1e-12


def random_tree(rng, n):
    """Return the parent vector of a random preorder tree with at most 4 children per node."""
    parent = [-1]
    nch = [0]
    stack = [0]
    while len(parent) < n:
        open_nodes = [v for v in stack if nch[v] < 4]
        if rng.random() < 0.5:
            v = open_nodes[rng.integers(len(open_nodes))]
        else:
            v = stack[-1] if nch[stack[-1]] < 4 else open_nodes[0]
        # Preorder: the new node is a child of a node on the rightmost path.
        while stack and stack[-1] != v:
            stack.pop()
        parent.append(v)
        nch[v] += 1
        nch.append(0)
        stack.append(len(parent) - 1)
    return np.array(parent)


def closed_sets(parent):
    """Return every ancestor-closed node set of a preorder tree as rows of a boolean matrix."""
    n = len(parent)
    children = [[] for _ in range(n)]
    for i in range(1, n):
        children[parent[i]].append(i)

    def options(node):
        rows = [np.zeros((1, n), dtype=bool)]
        expanded = np.zeros((1, n), dtype=bool)
        expanded[0, node] = True
        for child in children[node]:
            child_rows = options(child)
            expanded = (expanded[:, None, :] | child_rows[None, :, :]).reshape(-1, n)
        rows.append(expanded)
        return np.concatenate(rows)

    return options(0)


def exact_best(cost, gain, sets, rows, form, bound):
    """Return the best exactly rounded (primary, secondary) key over the given rows, or None."""
    best = None
    for i in rows:
        c = math.fsum(cost[sets[i]])
        g = math.fsum(gain[sets[i]])
        if (c > bound) if form == 'rate' else (g < bound):
            continue
        key = (g, -c) if form == 'rate' else (-c, g)
        if best is None or key > best:
            best = key
    return best


def brute_force(cost, gain, sets, form, bound):
    """Return the best (primary, secondary) key over the sets, or None if none is feasible."""
    # Screen with fast sums; decide the feasibility boundary and the near-best sets with fsum.
    c = sets @ cost
    g = sets @ gain
    slack = 1e-9 * max(1.0, abs(bound))
    candidates = np.flatnonzero((c <= bound + slack) if form == 'rate' else (g >= bound - slack))
    if candidates.size == 0:
        return None
    primary = g[candidates] if form == 'rate' else -c[candidates]
    top = primary.max()
    near = candidates[primary >= top - 1e-9 * max(1.0, abs(top))]
    best = exact_best(cost, gain, sets, near, form, bound)
    return best if best is not None else exact_best(cost, gain, sets, candidates, form, bound)


def check(cost, gain, parent, sets, form, bound, workers=1, tuning=Tuning()):
    """Solve one instance, tuned as given, and compare it with brute force."""
    expected = brute_force(cost, gain, sets, form, bound)
    assert expected is not None
    result = TreeKnapsack(cost, gain, parent, tuning).solve(form, bound, workers=workers)
    assert isinstance(result, KnapsackResult)
    chosen = result.chosen
    assert chosen.dtype == bool and chosen.shape == (len(parent),)
    assert result.optimal
    assert result.bound == result.value
    c = math.fsum(cost[chosen])
    g = math.fsum(gain[chosen])
    assert result.value == (g if form == 'rate' else c)
    key = (g, -c) if form == 'rate' else (-c, g)
    # The objective is the optimum's; its tie break (the cost, or the gain) no worse. Merged by
    # key, sets whose costs differ by rounding only tie, and the one of more gain wins.
    (got, got_tie), (want, want_tie) = key, expected
    assert abs(got - want) <= REL * max(1.0, abs(want))
    assert got_tie >= want_tie - REL * max(1.0, abs(want_tie))
    assert all(not chosen[i] or chosen[parent[i]] for i in range(1, len(parent)))
    assert (c <= bound) if form == 'rate' else (g >= bound)
    # No chosen node has a chosen subtree of total gain exactly 0.
    sub = gain * chosen
    for i in range(len(parent) - 1, 0, -1):
        sub[parent[i]] += sub[i]
    assert not np.any(chosen & (sub == 0))


def random_instance(rng, trial):
    """Return a random small instance (cost, gain, parent), with zeros and ties by trial."""
    n = int(rng.integers(1, 13))
    parent = random_tree(rng, n)
    cost = rng.random(n) * (4.0 ** -np.minimum(np.arange(n) % 3, 2))
    gain = rng.random(n) * rng.random(n)
    if trial % 3 == 0:
        gain[rng.random(n) < 0.3] = 0.0
    if trial % 5 == 0:
        cost[rng.random(n) < 0.2] = 0.0
    if trial % 7 == 0:      # ties
        cost = np.round(cost * 4) / 4
        gain = np.round(gain * 4) / 4
    return cost, gain, parent


def merge_by_key_whenever(tuning=Tuning()):
    """Return tuning that merges every segment on the cost lattice by key, however few pairs."""
    return replace(tuning, lattice_pairs=(1, 1 << 18), lattice_least=0)
