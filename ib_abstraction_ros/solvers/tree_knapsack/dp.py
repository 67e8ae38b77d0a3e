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


"""The level DP of a top assignment, and the reconstruction of its chosen set."""

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .bounds import check_deadline, Objective
from .levels import Tree
from .pareto import best_root_pairs, merge_child, NodeValues, ragged_range, segment_sums
from .points import Points
from .top import TopAssignment

# Passes that prune a finished level again at the values its own frontiers give.
_PRUNE_PASSES = 1
# A finished level tightens the values only if its frontiers hold more points per node than
# this: with fewer, the merges above cost less than the tightening.
_TIGHTEN_POINTS = 4


@dataclass(frozen=True, slots=True)
class PointLinks:
    """The back-pointers of one merge round: the accumulated point and the child point."""

    previous: np.ndarray
    child: np.ndarray


@dataclass(frozen=True, slots=True)
class MergeRound:
    """The points of one merge round of a level, ragged per node, and their back-pointers."""

    links: PointLinks
    offset: np.ndarray
    length: np.ndarray
    cost: np.ndarray
    gain: np.ndarray
    key: np.ndarray
    shift: np.ndarray


@dataclass(frozen=True, slots=True)
class LevelFrontier:
    """
    The frontiers of the active nodes of a level, ragged per node and sorted by cost.

    key and shift are each point's cost in lattice units, rounded, and its offset from it: the
    sums of its nodes' ``Tree.cost_key`` and ``Tree.cost_shift``.
    """

    nodes: np.ndarray
    offset: np.ndarray
    length: np.ndarray
    cost: np.ndarray
    gain: np.ndarray
    key: np.ndarray
    shift: np.ndarray


@dataclass(frozen=True, slots=True)
class LevelTrace:
    """
    What the reconstruction needs of a level.

    Attributes
    ----------
    nodes : numpy.ndarray
        The active nodes of the level; the traces index them by row.
    rounds : tuple of PointLinks
        The back-pointers of each merge round: round r merged the child r of every node with
        more than r children.
    source : numpy.ndarray
        Per frontier point, its point in the round of its node's last child, -1 if none.
    empty : numpy.ndarray
        Per frontier point, whether it is the empty point (the node not chosen).
    child_count, child_start : numpy.ndarray
        Per node row, its active children and the row of the first in the level below.

    """

    nodes: np.ndarray
    rounds: tuple[PointLinks, ...]
    source: np.ndarray
    empty: np.ndarray
    child_count: np.ndarray
    child_start: np.ndarray


class ActiveLevel(NamedTuple):
    """The active nodes of a level and the row of each one's parent in the level above."""

    nodes: np.ndarray
    parent_row: np.ndarray


def active_levels(tree: Tree, active: np.ndarray) -> list[ActiveLevel]:
    """Return the active nodes of each level, with their parents' rows (0 at the root)."""
    levels, row_of = [], np.full(tree.n, -1, np.int64)
    for nodes in tree.levels:
        nodes = nodes[active[nodes]]
        row_of[nodes] = np.arange(nodes.size)
        parent_row = row_of[tree.parent[nodes]] if levels else np.zeros(nodes.size, np.int64)
        levels.append(ActiveLevel(nodes, parent_row))
    return levels


class TightenedValues:
    """
    The Lagrangian values of a top assignment's active tree, tightened by a finished level.

    Once a level's frontiers are pruned at the threshold, a set that reaches it takes in each
    subtree of the level one of the root's points, or one they dominate (the empty point
    included). So the value of such a node t is at most its frontier value
    ``V_t = max over its points of (g - lam c)``, itself at most Q+_t. Above the level,
    ``Q'_t = g_t - lam c_t + sum_ch V_ch`` and ``V_t = max(Q'_t, 0)`` (``Q'_t`` if t is forced);
    top-down, ``Out'_t = Out'_p + Q'_p - V_t`` with ``Out'_root = 0``, a tighter Out.
    """

    def __init__(self, objective: Objective, assignment: TopAssignment,
                 levels: list[ActiveLevel]) -> None:
        self._tree = objective.tree
        self._lams = objective.lams
        self._forced = assignment.forced
        self._levels = levels

    def outside(self, depth: int, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return Out' at depth and at the level above, given the frontier values at depth."""
        tree, lams, levels = self._tree, self._lams, self._levels
        level_values, subtree = [values], []
        for upper in range(depth - 1, -1, -1):
            nodes = levels[upper].nodes
            value = np.multiply(tree.cost[nodes][:, None], -lams[None, :])
            value += tree.gain[nodes][:, None]
            value += segment_sums(level_values[-1], levels[upper + 1].parent_row, nodes.size)
            subtree.append(value)
            level_values.append(np.where(self._forced[nodes][:, None], value,
                                         np.maximum(value, 0.0)))
        outside = above = np.zeros((levels[0].nodes.size, lams.size))
        for lower in range(1, depth + 1):
            rows = levels[lower].parent_row
            above = outside
            outside = (above[rows] + subtree[depth - lower][rows]
                       - level_values[depth - lower])
        return outside, above


def frontier_values(objective: Objective, frontier: LevelFrontier) -> np.ndarray:
    """Return V: the best g - lam c of each node's frontier points, shape (nodes, K)."""
    values = np.multiply(frontier.cost[:, None], -objective.lams[None, :])
    values += frontier.gain[:, None]
    return np.maximum.reduceat(values, frontier.offset, axis=0)


def level_dp(objective: Objective, assignment: TopAssignment
             ) -> tuple[np.ndarray, np.ndarray, list[LevelTrace | None]] | None:
    """
    Run the exact pruned Pareto DP of a top assignment.

    With a threshold, each finished level whose frontiers hold more than
    _TIGHTEN_POINTS points per node tightens the values above it (:class:`TightenedValues`):
    its frontiers are pruned again at them, and the next level is pruned at them. The root's
    last merge makes only its best pairs (:func:`best_root_pairs`).
    Returns (cost, gain, traces), the root frontier and the back-pointers of every level, or
    None if nothing survives.
    """
    tree = objective.tree
    cost, gain = tree.cost, tree.gain
    cost_key, cost_shift = tree.cost_key, tree.cost_shift
    by_key = objective.merges_by_key
    forced = assignment.forced
    levels = active_levels(tree, assignment.active)
    tightened = (TightenedValues(objective, assignment, levels)
                 if objective.threshold is not None else None)
    traces = [None] * tree.level_count
    below = below_values = above_outside = None
    for depth in range(tree.level_count - 1, -1, -1):
        check_deadline(objective.deadline)
        nodes = levels[depth].nodes
        count = nodes.size
        if count == 0:
            if depth == 0:
                return None
            traces[depth] = None
            continue
        node_cost, node_gain, node_key = cost[nodes], gain[nodes], cost_key[nodes]
        node_shift = cost_shift[nodes]
        node_outside = assignment.outside(nodes) if above_outside is None else above_outside
        forced_cost = assignment.forced_cost(nodes)
        is_forced = forced[nodes]
        if below is not None:
            child_row = levels[depth + 1].parent_row
            child_count = np.bincount(child_row, minlength=count)
            child_start = np.cumsum(child_count) - child_count
            child_values = (assignment.values(below.nodes) if below_values is None
                            else below_values)
        else:
            child_count = np.zeros(count, np.int64)
            child_start = np.zeros(count, np.int64)
        most_children = int(child_count.max())
        rounds = []
        acc_offset = np.arange(count, dtype=np.int64)
        acc_length = np.ones(count, np.int64)
        acc_cost = np.zeros(count)
        acc_gain = np.zeros(count)
        acc_key = np.zeros(count)
        acc_shift = np.zeros(count, np.int64)
        if most_children:
            # The outside of a partial point: the node's outside and its unmerged children.
            outside = segment_sums(child_values, child_row, count)
            outside += node_outside
            node = NodeValues(node_cost, node_gain, outside, forced_cost)
            for merged in range(most_children):
                check_deadline(objective.deadline)
                merging = np.flatnonzero(child_count > merged)
                child = child_start[merging] + merged
                outside[merging] -= child_values[child]
                acc = Points(acc_offset, acc_length, acc_cost, acc_gain, acc_key, acc_shift)
                child_points = Points(below.offset[child], below.length[child], below.cost,
                                      below.gain, below.key, below.shift)
                if depth == 0 and merged == most_children - 1:
                    segment, acc_point, child_point, c, g = best_root_pairs(
                        objective, acc, child_points, node_cost[0], node_gain[0])
                else:
                    segment, acc_point, child_point, c, g = merge_child(
                        objective, merging, acc.segments(merging), child_points, node, by_key)
                new_length = np.bincount(segment, minlength=merging.size)
                acc_offset = np.zeros(count, np.int64)
                acc_offset[merging] = np.cumsum(new_length) - new_length
                acc_length = np.zeros(count, np.int64)
                acc_length[merging] = new_length
                acc_cost, acc_gain = c, g
                acc_key = acc_key[acc_point] + below.key[child_point]
                acc_shift = acc_shift[acc_point] + below.shift[child_point]
                rounds.append(MergeRound(PointLinks(acc_point, child_point), acc_offset,
                                         acc_length, acc_cost, acc_gain, acc_key, acc_shift))
        # Candidate points: a node with j children uses round j - 1, a leaf (0, 0); the empty
        # points of the free nodes come first.
        point_node = [np.flatnonzero(~is_forced)]
        point_cost = [np.zeros(point_node[0].size)]
        point_gain = [np.zeros(point_node[0].size)]
        point_source = [np.full(point_node[0].size, -1, np.int64)]
        point_key = [np.zeros(point_node[0].size)]
        point_shift = [np.zeros(point_node[0].size, np.int64)]
        empty_count = point_node[0].size
        leaf = np.flatnonzero(child_count == 0)
        point_node.append(leaf)
        point_cost.append(np.zeros(leaf.size))
        point_gain.append(np.zeros(leaf.size))
        point_source.append(np.full(leaf.size, -1, np.int64))
        point_key.append(np.zeros(leaf.size))
        point_shift.append(np.zeros(leaf.size, np.int64))
        for children in range(1, most_children + 1):
            parents = np.flatnonzero(child_count == children)
            if parents.size == 0:
                continue
            last_round = rounds[children - 1]
            points = ragged_range(last_round.offset[parents], last_round.length[parents])
            point_node.append(np.repeat(parents, last_round.length[parents]))
            point_cost.append(last_round.cost[points])
            point_gain.append(last_round.gain[points])
            point_source.append(points)
            point_key.append(last_round.key[points])
            point_shift.append(last_round.shift[points])
        point_node = np.concatenate(point_node)
        point_cost = np.concatenate(point_cost)
        point_gain = np.concatenate(point_gain)
        point_source = np.concatenate(point_source)
        point_key = np.concatenate(point_key)
        point_shift = np.concatenate(point_shift)
        point_empty = np.zeros(point_node.size, bool)
        point_empty[:empty_count] = True
        taken = ~point_empty
        point_cost[taken] += node_cost[point_node[taken]]
        point_gain[taken] += node_gain[point_node[taken]]
        point_key[taken] += node_key[point_node[taken]]
        point_shift[taken] += node_shift[point_node[taken]]
        kept = np.ones(point_node.size, bool)
        kept[taken] = (objective.keep(point_cost[taken], point_gain[taken], node_outside,
                                      forced_cost, point_node[taken])
                       & ((point_gain[taken] > 0) | is_forced[point_node[taken]]))
        order = np.argsort(point_node, kind='stable')
        point_node, point_cost = point_node[order], point_cost[order]
        point_gain, point_source = point_gain[order], point_source[order]
        point_key, point_shift = point_key[order], point_shift[order]
        point_empty, kept = point_empty[order], kept[order]
        # Pass 0 keeps the points that pass the bounds so far; each next pass, those that pass
        # the values tightened by this level's frontiers (stale values stay valid bounds).
        below_values = above_outside = None
        tighten = tightened is not None and kept.sum() > _TIGHTEN_POINTS * count
        for prune_pass in range(_PRUNE_PASSES + 1 if tighten else 1):
            if prune_pass:
                below_values = frontier_values(objective, below)
                outside_here, above_outside = tightened.outside(depth, below_values)
                kept = point_empty | objective.keep(point_cost, point_gain, outside_here,
                                                    forced_cost, point_node)
                if kept.all():
                    break
            point_node, point_cost, point_gain = (point_node[kept], point_cost[kept],
                                                  point_gain[kept])
            point_source, point_empty = point_source[kept], point_empty[kept]
            point_key, point_shift = point_key[kept], point_shift[kept]
            length = np.bincount(point_node, minlength=count).astype(np.int64)
            if (length == 0).any():
                return None     # a forced node lost all its points: the top assignment is dead
            below = LevelFrontier(nodes, np.cumsum(length) - length, length, point_cost,
                                  point_gain, point_key, point_shift)
        traces[depth] = LevelTrace(nodes, tuple(merge_round.links for merge_round in rounds),
                                   point_source, point_empty, child_count, child_start)
    return below.cost, below.gain, traces


def reconstruct(tree: Tree, traces: list[LevelTrace | None], root_point: int) -> np.ndarray:
    """Return the chosen mask of a flat point index of the root frontier."""
    chosen = np.zeros(tree.n, bool)
    rows = np.array([0], np.int64)
    points = np.array([int(root_point)], np.int64)
    for depth in range(tree.level_count):
        trace = traces[depth]
        taken = ~trace.empty[points]
        rows, points = rows[taken], points[taken]
        if rows.size == 0:
            break
        chosen[trace.nodes[rows]] = True
        child_count = trace.child_count[rows]
        if depth + 1 >= tree.level_count or child_count.max() == 0:
            break
        source = trace.source[points].copy()
        child_rows, child_points = [], []
        for merged in range(int(child_count.max()), 0, -1):
            merging = np.flatnonzero(child_count >= merged)
            links = trace.rounds[merged - 1]
            at = source[merging]
            child_rows.append(trace.child_start[rows[merging]] + merged - 1)
            child_points.append(links.child[at])
            source[merging] = links.previous[at]
        rows = np.concatenate(child_rows)
        points = np.concatenate(child_points)
    return chosen
