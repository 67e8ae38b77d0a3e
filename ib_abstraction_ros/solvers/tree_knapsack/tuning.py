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
The tuning of the exact solver: every knob that trades time or memory, none that changes a result.

A :class:`Tuning` is passed to :class:`.search.TreeKnapsack`, which hands it to the tree, the
objective and the verification. Each default is the value measured best on the nav2 maps and the
generated benchmark maps (``benchmarks/sweep.py``, ``benchmarks/solve.py``); the comments say
what was measured. The tests pass their own tunings to force each code path (a merge by key of
every segment, a ladder on every tree, groups of three pairs): whatever the tuning, the optimum,
its bound and the status are the same.

>>> from ib_abstraction_ros.solvers.tree_knapsack import Tuning
>>> Tuning().small_tree
5000
>>> from dataclasses import replace
>>> replace(Tuning(), small_tree=0).small_tree
0
"""

from dataclasses import dataclass

# Over this many nodes, the rounding of the shifts could exceed the slack of the budget
# (:mod:`.levels`).
SHIFTED_NODES_MOST = 512


@dataclass(frozen=True, slots=True)
class Tuning:
    """
    The solver's knobs, grouped by the module that reads them; the comments give the reasons.

    Raises
    ------
    ValueError
        If ``shifted_nodes`` exceeds :data:`SHIFTED_NODES_MOST`.

    """

    # levels: nodes of a level whose Lagrangian tables are computed at once (temporaries stay
    # small), the pairs of n x K tables kept, and the most nodes off the cost lattice that get
    # shifts (434 on the nav2 warehouse, with 17 offsets; with more, they get no key). At most
    # SHIFTED_NODES_MOST, so that the shifts' rounding stays within the budget's slack.
    table_rows: int = 1 << 16
    tables_kept: int = 1
    shifted_nodes: int = 512
    # bounds: rows of a bound computed at once over every multiplier; the most multipliers a
    # point's bound is computed over one at a time; the points a node, and a bound call, need
    # for their window of multipliers to be looked for; trees larger than wide_nodes get fewer
    # far multipliers (the tables' memory).
    bound_rows: int = 1 << 16
    window_lines: int = 8
    window_points: int = 4
    window_call: int = 1024
    wide_nodes: int = 250_000
    # bounds: the zooms on the best multiplier of the best top assignment, and their points.
    refine_rounds: int = 3
    refine_points: int = 17
    # pareto: pairs of a merge's grid taken at once; the most pairs a block has when they are
    # made; grids of at most direct_pairs pairs are made whole (refining costs more than it
    # saves).
    pair_chunk: int = 1 << 20
    leaf_pairs: int = 16
    direct_pairs: int = 1 << 16
    # pareto: a segment is merged by key if its pairs fall on at most lattice_spread slots each
    # (and lattice_pairs[1] in all) and number from lattice_pairs[0] to [1], and the segments of
    # a merge that qualify have lattice_least pairs in all: below, the fixed work costs more than
    # blocks (nav2 warehouse, 2048 x 2048 floor plan); above, a segment's pairs and slots take too
    # much memory at once (about 20 and 16 bytes each).
    lattice_spread: int = 4
    lattice_pairs: tuple[int, int] = (8, 1 << 22)
    lattice_least: int = 1 << 12
    # pareto: the best pairs the root's last merge makes per accumulated point.
    root_pairs: int = 8
    # dp: passes that prune a finished level again at the values its frontiers give; a level
    # tightens the values only if its frontiers hold more points per node than tighten_points
    # (with fewer, the merges above cost less than the tightening).
    prune_passes: int = 1
    tighten_points: int = 4
    # top: the most assignments an enumeration lists by default.
    assignment_limit: int = 3000
    # search: the least and most nodes of the enumerated top tree, the tree nodes per top node,
    # and at most one top node per tiny_per_top nodes (a tiny tree's top would be most of it,
    # and its many top assignments as many DPs: 141 on a 57-node tree).
    top_nodes: tuple[int, int] = (40, 100)
    core_per_top: int = 100
    tiny_per_top: int = 16
    # search: the limit of the enumerations before the ladder that try one more level of the
    # top tree, one per nodes_per_assignment nodes of the tree, at least deepen_least (the
    # enumeration can cost more than a small tree's DP).
    deepen_limit: int = 1000
    nodes_per_assignment: int = 8
    deepen_least: int = 500
    # search: the Lagrangian sets of the coarse multipliers, best first, checked exactly for the
    # first incumbent.
    lagrangian_candidates: int = 16
    # search: the best top assignments whose Lagrangian sets are walked on greedily, the most
    # the enumeration lists for them, and the sets walked on per assignment and side.
    lagrangian_assignments: int = 2
    lagrangian_limit: int = 300
    lagrangian_starts: int = 1
    # search: on a tree that is not small whose incumbent is more than coarse_gap_rate (rate
    # form) or coarse_gap_relevance from the bound (relative), a coarse run at the incumbent on
    # the best coarse_assignments top assignments keeps, per node, the best point of each cost
    # bin of cost_bin times the budget (rate) or the incumbent's cost (relevance): on quantised
    # noise it takes a gap of 1.1% at D = 0.45 H(X) to 0.7% in 0.1 s. In the rate form the bins
    # fall on the budget's side and the gain is kept exactly: on the building maps of 11 and 12 M
    # cells of a SLAM stream at D = 0.3 H(X) the coarse run, in 0.1 to 0.3 s, finds a set from
    # which the solve proves the optimum in 0.4 and 1.1 s, where the ladder alone was 3e-4 and
    # 6e-3 from it after 5 s. In the relevance form they fall on the objective, the cost, and
    # the run costs more than it finds, so it runs only far from the bound.
    coarse_gap_rate: float = 1e-4
    coarse_gap_relevance: float = 1e-2
    coarse_assignments: int = 2
    cost_bin: float = 1e-4
    # search: the root points, best first, of which the first that meets the budget is the set.
    root_candidates: int = 8
    # verification: the most nodes a deepened top tree may have, at most one per
    # core_per_deep_top nodes of the tree.
    top_nodes_deepest: int = 400
    core_per_deep_top: int = 50
    # verification: on a tree that is not small each deeper level is enumerated at thresholds
    # these shares of the way from the bound to the incumbent, before the ladder and after a
    # failed rung, keeping as many branches as branches_per_second of the rung's seconds (about
    # what they cost), within least_branches and run_branches, once that is twice the last
    # deepening's (those that fit kept up to 72,000 on the nav2 maps and the large generated
    # ones, those that did not over 870,000). A run enumerates a deeper level if at most
    # run_assignments of its assignments reach its threshold, within run_branches branches.
    deepen_shares: tuple[float, ...] = (2.0 ** -4, 2.0 ** -2, 1.0)
    branches_per_second: float = 400_000
    least_branches: int = 10_000
    run_branches: int = 100_000
    run_assignments: int = 16
    # verification: a try at the incumbent alone on a tree of at most small_tree nodes (the
    # rungs' fixed work per level would cost more than they save), and on a larger one when the
    # incumbent is within near_gap of the bound: most incumbents within 3e-4 were optimal, most
    # from there to 1e-3 not.
    small_tree: int = 5000
    near_gap: float = 3e-4
    # verification: with more than one worker, the steps run in worker processes once a rung
    # has taken fork_seconds (forking and reaping one takes about 5 ms, and two runs at once
    # each run about 20% slower), on trees of at most fork_nodes nodes (each worker's tables are
    # its own).
    fork_seconds: float = 0.05
    fork_nodes: int = 250_000
    # ladder: the first window's share of the gap, the factor by which a rung's run should take
    # longer than the last, and the steps of a window (at most a doubling: runs that find
    # nothing stop early and understate the last run's time).
    first_share: float = 2.0 ** -6
    run_growth: float = 2.0
    window_steps: tuple[float, float] = (2.0 ** 0.25, 2.0)
    # ladder: the limits of the power of the window that predicts the try at the incumbent; the
    # share of the rungs' time tries may take, and the multiple of its predicted time a try gets.
    window_power: tuple[float, float] = (1.0, 3.0)
    incumbent_share: float = 0.5
    prediction_slack: float = 2.0

    def __post_init__(self) -> None:
        if self.shifted_nodes > SHIFTED_NODES_MOST:
            raise ValueError(f'shifted_nodes must be at most {SHIFTED_NODES_MOST}, not '
                             f'{self.shifted_nodes}: the shifts would round past the slack')
