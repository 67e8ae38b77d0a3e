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
An exact solver for the tree knapsack of the informative core.

The tree is given in preorder (``parent[i] < i``, ``parent[0] = -1``) with a cost c >= 0 and
a gain g >= 0 per node. A solution is an ancestor-closed set z of nodes:

- rate form: maximise g.z subject to c.z <= D, ties broken by the lower cost;
- relevance form: minimise c.z subject to g.z >= D_hat, ties broken by the higher gain;

and no chosen node has a chosen subtree of total gain exactly 0.

The algorithm:

1. Lagrangian tables. For a grid of multipliers lam_k, bottom-up
   ``Q_t = g_t - lam c_t + sum_ch max(0, Q_ch)`` and top-down
   ``Out_t = Out_p + Q_p - max(0, Q_t)``. For any set containing t, the (gain - lam cost) of
   its part outside subtree(t) is at most ``Out_t``.
2. Top assignments. Much of the Lagrangian gap comes from a few big, low-ratio nodes at the
   top of the quadtree. A branching with bound pruning, a top node at a time over all partial
   assignments at once, enumerates the ancestor-closed subsets sigma of the top tree
   ``T0 = {level <= k0}``; each sigma fixes those nodes, and the forest below
   has a tighter Lagrangian bound. Once an incumbent is known, the top tree grows a level at a
   time while the enumeration against the incumbent stays small and tightens the bound. An
   enumeration at a threshold inside the incumbent prunes far harder: one that lists no
   assignment proves its threshold, and one whose threshold reaches the deeper level's best
   bound finds that bound.
3. Per top assignment, an exact bottom-up Pareto DP over subtree frontiers, level by level
   and vectorised over all nodes of a level (ragged numpy arrays). Every frontier point,
   partial sums included, is pruned with ``g + min_k [lam_k (D - c) + Out_k] < LB`` (rate) or
   the analogous cost bound (relevance), plus the cost cap from forced ancestors. Two
   frontiers are merged by refining their grid of pairs in blocks: a block goes whole when a
   pair already made dominates its cheapest corner or its best corner misses the bound of one
   multiplier, linear in the pair; pairs are made only in the small blocks left. Under a
   uniform prior a node wholly inside the map costs a multiple of the smallest nodes' cost,
   and a node that touches the padding is off that lattice by one of a few offsets. Where a
   node's pairs fall on few slots (a cost key on one of the lattices shifted by the offsets),
   every pair is made and each slot keeps its pair of most gain: about 3x faster than blocks
   on grids of hundreds to millions of pairs per node. Pairs of one slot differ in cost by
   rounding only; should the root's best point fail the budget for it, the DP runs again
   block by block. At a
   threshold, each finished level tightens the values above it: a set that reaches the
   threshold takes one of each node's points there, so the node is worth at most its frontier
   value V <= Q+; Q and Out, recomputed above the level with V, prune the level again and the
   next one. The root's last merge makes only the best pairs of each accumulated point.
4. Incumbent and verification. The best feasible Lagrangian set, greedily filled (rate) or
   trimmed (relevance), a given start, greedy walks from the Lagrangian sets of the best top
   assignments and, on a large tree whose incumbent is still more than 1% from the bound, a
   coarse run on them give a feasible incumbent. An exact run at a threshold t prunes every
   point whose bound misses t, so it finds the optimum if the optimum reaches t and proves
   that it does not otherwise. Runs at thresholds from just inside the bound out towards the
   incumbent (a threshold near the bound prunes far more), each window about doubling the
   run's time and at most doubling itself (a run that finds nothing stops early, so its time
   understates the last run's), end with the first that finds a set; a run at the incumbent
   itself, less the relative gap allowed, is tried between them once its time, predicted
   from theirs, is no more than they took. On a small tree, whose runs cost about their fixed
   work per level, that try is the only run, and on a large one when the incumbent is within
   3e-4 of the bound. Each run enumerates the deepest top tree of which few assignments reach
   its threshold. On a large tree a rung that finds nothing deepens the top tree again, at
   thresholds from the bound it proved towards the incumbent, its enumerations given about
   the rung's time; a deepening that tightens the bound starts the ladder again from there.
   With workers, once a rung that ran a DP takes 50 ms the rungs run in forked worker
   processes, as many at once: each next one a step beyond the widest running, the first to
   find a set ends the solve (it has found the optimum), and one that finds nothing stops
   those inside it.

Back-pointers are kept per level and round, so the chosen set is rebuilt top-down, vectorised.

Glossary
--------
cost c, gain g
    Per node, or the totals of a set or of a frontier point (c, g of the points).
budget B
    D in the rate form (the cost allowed), D_hat in the relevance form (the gain needed).
multiplier lam
    A Lagrange multiplier (price of cost); ``lams`` is the grid, K multipliers.
Q, Q+
    ``Q_t``: the best gain - lam cost of a rooted part of subtree(t); ``Q+ = max(Q, 0)``, the
    value of subtree(t) to its parent. One column per multiplier.
frontier value V, tightened values Q', Out'
    ``V_t``: the best g - lam c of the points of t's frontier at a threshold, at most Q+_t;
    Q' and Out' are Q and Out with V in place of Q+ at the finished level.
outside value Out
    The bound on the gain - lam cost of the part of a set outside subtree(t); the outside of
    a partial point also counts the node's children not yet merged.
forced cost
    The cost outside a node's subtree that every set through it pays: its chosen top nodes.
top tree, top level, top assignment
    The top tree is {level <= k0} (``top_level`` in the code, ``SolveStats.k0``); a top
    assignment fixes which of its nodes are chosen (an ancestor-closed subset), and the DP
    runs on the forest below its chosen nodes.
deepening, top trees of the runs
    A deepening grows the top tree a level at a time while that tightens the bound; the
    levels it reached are the top trees the runs may enumerate, each run the deepest of them
    that lists few assignments at its threshold. An enumeration keeps a number of partial
    assignments, its branches, and overflows past its limit of them.
frontier
    The Pareto frontier of a subtree: its (c, g) points, none dominated, sorted by cost.
staircase
    The strict Pareto staircase of some points (cost and gain both rising): a frontier. A
    merge keeps the staircase of the pairs it has made so far, to drop the blocks it beats.
segment
    The points of one node in a ragged array of many nodes' points.
cost lattice, cost key, shift, offset class, slot
    The multiples of the most common positive cost, its unit (``Tree.cost_unit``); a node's
    key is its cost in units, rounded (``Tree.cost_key``), and its shift its cost less its
    key's, an integer number of 2^-48 of the total cost (``Tree.cost_shift``): 0 on the
    lattice, one of a few values for the nodes that touch the padding. A point's key and shift
    are the sums of its nodes'. The points of a segment with one shift form an offset class; a
    pair's slot is its two points' classes and its key. A segment whose pairs fall on few
    slots is merged by key.
round
    A level's merges: round r merges the child r of every node with more than r children.
threshold run
    A DP run that prunes every point whose bound misses a threshold t.
window
    The distance from a threshold run's threshold to the bound; a run's time grows about as
    a power of it.
incumbent
    The best feasible set found so far; the threshold runs only need to beat it.
rung, try, ladder
    A rung is a threshold run inside the incumbent's window; a try is a run at the incumbent
    less the gap allowed, which ends the solve either way; the ladder is their sequence.
worker
    A forked process that runs one step of the ladder and sends back its result.
coarse run, cost bin
    The heuristic mode of a run at the incumbent: each merge keeps, per node, only its point
    of most gain in each cost bin (an interval of cost of a fixed width).

Modules: :mod:`.levels` (the level structure and the tables Q+, Out), :mod:`.bounds` (the
objective, its bounds, the multiplier grids), :mod:`.points` (ragged frontier points),
:mod:`.pareto` (staircases and the merge), :mod:`.top` (top assignments), :mod:`.dp` (the level
DP and the reconstruction), :mod:`.greedy` (the greedy ratio tree and its fractional bound),
:mod:`.runs` (the threshold runs and the greedy walks), :mod:`.search` (:class:`TreeKnapsack`:
the solve schedule), :mod:`.verification` (deeper top trees and the ladder's climb),
:mod:`.ladder` (the verification's thresholds), :mod:`.workers` (tasks in forked worker
processes),
:mod:`.solutions` (candidate sets, their exact sums and the tie rule, the solve's progress),
:mod:`.tuning` (:class:`Tuning`: the knobs that trade time and memory, with the measurements
behind their defaults), :mod:`.inputs` (the checks of the input arrays).
"""

from .search import KnapsackResult, TreeKnapsack
from .solutions import SolveStats
from .tuning import Tuning

__all__ = ['KnapsackResult', 'SolveStats', 'TreeKnapsack', 'Tuning']
