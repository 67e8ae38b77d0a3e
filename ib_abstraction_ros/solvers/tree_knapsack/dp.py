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

from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from .bounds import check_deadline, Objective
from .levels import Tree
from .pareto import (best_root_pairs, merge_child, MergedPairs, NodeValues, ragged_range,
                     segment_sums)
from .points import Points
from .top import TopAssignment


@dataclass(frozen=True, slots=True)
class PointLinks:
    """The back-pointers of one merge round: the accumulated point and the child point."""

    previous: np.ndarray
    child: np.ndarray


@dataclass(frozen=True, slots=True)
class MergeRound:
    """The points of one merge round of a level, a segment per node, and their back-pointers."""

    links: PointLinks
    points: Points


@dataclass(frozen=True, slots=True)
class LevelFrontier:
    """The frontiers of the active nodes of a level, a segment per node, sorted by cost."""

    nodes: np.ndarray
    points: Points


@dataclass(frozen=True, slots=True)
class Candidates:
    """
    The candidate points of a level's frontiers, one entry per point.

    Attributes
    ----------
    node : numpy.ndarray
        Its node's row in the level.
    source : numpy.ndarray
        Its point in the round of its node's last child, -1 if none.
    empty : numpy.ndarray
        Whether it is the empty point (the node not chosen).
    cost, gain, key, shift : numpy.ndarray
        As those of :class:`.points.Points`.

    """

    node: np.ndarray
    source: np.ndarray
    empty: np.ndarray
    cost: np.ndarray
    gain: np.ndarray
    key: np.ndarray
    shift: np.ndarray

    def take(self, index: np.ndarray) -> 'Candidates':
        """Return the points at index (an index array or a mask)."""
        return Candidates(self.node[index], self.source[index], self.empty[index],
                          self.cost[index], self.gain[index], self.key[index],
                          self.shift[index])

    @staticmethod
    def concat(parts: list['Candidates']) -> 'Candidates':
        """Return the points of parts, one after another."""
        return Candidates(*(np.concatenate([getattr(part, field.name) for part in parts])
                            for field in fields(Candidates)))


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


class LevelNodes(NamedTuple):
    """
    The node side of a level's merges and candidates, per node row.

    Attributes
    ----------
    nodes : numpy.ndarray
        The active nodes of the level.
    cost, gain, key, shift : numpy.ndarray
        Their own cost, gain, cost key and shift.
    outside : numpy.ndarray
        Their outside values, shape (nodes, K): Out, or Out' once the level below tightened it.
    forced_cost, forced : numpy.ndarray
        Their forced cost, and whether they are forced.
    child_row : numpy.ndarray
        Per active node of the level below, its parent's row.
    child_count, child_start : numpy.ndarray
        Their active children, and the row of the first in the level below.

    """

    nodes: np.ndarray
    cost: np.ndarray
    gain: np.ndarray
    key: np.ndarray
    shift: np.ndarray
    outside: np.ndarray
    forced_cost: np.ndarray
    forced: np.ndarray
    child_row: np.ndarray
    child_count: np.ndarray
    child_start: np.ndarray


class PrunedLevel(NamedTuple):
    """
    A finished level: its frontiers and what the level above takes from it.

    Attributes
    ----------
    frontier : LevelFrontier
        The frontiers of its nodes.
    candidates : Candidates
        Their points, for the trace.
    values : numpy.ndarray or None
        The frontier values V of its nodes if it tightened the values, shape (nodes, K).
    outside_above : numpy.ndarray or None
        Then Out' of the level above, shape (nodes above, K).

    """

    frontier: LevelFrontier
    candidates: Candidates
    values: np.ndarray | None
    outside_above: np.ndarray | None


def frontier_values(objective: Objective, frontier: LevelFrontier) -> np.ndarray:
    """Return V: the best g - lam c of each node's frontier points, shape (nodes, K)."""
    values = np.multiply(frontier.points.cost[:, None], -objective.lams[None, :])
    values += frontier.points.gain[:, None]
    return np.maximum.reduceat(values, frontier.points.offset, axis=0)


def level_nodes(tree: Tree, assignment: TopAssignment, levels: list[ActiveLevel], depth: int,
                below: PrunedLevel | None) -> LevelNodes:
    """Return the node side of the level at depth; below is the level below, if any."""
    nodes = levels[depth].nodes
    count = nodes.size
    if below is not None:
        child_row = levels[depth + 1].parent_row
        child_count = np.bincount(child_row, minlength=count)
        child_start = np.cumsum(child_count) - child_count
    else:
        child_row = np.zeros(0, np.int64)
        child_count = np.zeros(count, np.int64)
        child_start = np.zeros(count, np.int64)
    outside = (assignment.outside(nodes) if below is None or below.outside_above is None
               else below.outside_above)
    return LevelNodes(nodes, tree.cost[nodes], tree.gain[nodes], tree.cost_key[nodes],
                      tree.cost_shift[nodes], outside, assignment.forced_cost(nodes),
                      assignment.forced[nodes], child_row, child_count, child_start)


def merge_children(objective: Objective, assignment: TopAssignment, level: LevelNodes,
                   below: PrunedLevel | None, root: bool) -> list[MergeRound]:
    """
    Return the merge rounds of a level: round r merges the child r of each node into its points.

    The outside of a partial point counts the node's outside and its children not yet merged.
    The root's last merge makes only its best pairs (:func:`.pareto.best_root_pairs`).
    """
    count = level.nodes.size
    most_children = int(level.child_count.max())
    if not most_children:
        return []
    frontier = below.frontier
    child_values = (assignment.values(frontier.nodes) if below.values is None
                    else below.values)
    outside = segment_sums(child_values, level.child_row, count)
    outside += level.outside
    node = NodeValues(level.cost, level.gain, outside, level.forced_cost)
    acc = Points(np.arange(count, dtype=np.int64), np.ones(count, np.int64), np.zeros(count),
                 np.zeros(count), np.zeros(count), np.zeros(count, np.int64))
    rounds = []
    for merged in range(most_children):
        check_deadline(objective.deadline)
        merging = np.flatnonzero(level.child_count > merged)
        child_rows = level.child_start[merging] + merged
        outside[merging] -= child_values[child_rows]     # node.outside: in place, per round
        child = frontier.points.segments(child_rows)
        if root and merged == most_children - 1:
            pairs = best_root_pairs(objective, acc, child, level.cost[0], level.gain[0])
        else:
            pairs = merge_child(objective, merging, acc.segments(merging), child, node,
                                objective.merges_by_key)
        acc = merged_points(acc, frontier.points, pairs, merging)
        rounds.append(MergeRound(PointLinks(pairs.acc_point, pairs.child_point), acc))
    return rounds


def merged_points(acc: Points, child: Points, pairs: MergedPairs,
                  merging: np.ndarray) -> Points:
    """Return the accumulated points after a merge: the pairs, a segment per node."""
    new_length = np.bincount(pairs.segment, minlength=merging.size)
    offset = np.zeros(acc.offset.size, np.int64)
    offset[merging] = np.cumsum(new_length) - new_length
    length = np.zeros(acc.offset.size, np.int64)
    length[merging] = new_length
    return Points(offset, length, pairs.cost, pairs.gain,
                  acc.key[pairs.acc_point] + child.key[pairs.child_point],
                  acc.shift[pairs.acc_point] + child.shift[pairs.child_point])


def level_candidates(objective: Objective, level: LevelNodes, rounds: list[MergeRound]
                     ) -> tuple[Candidates, np.ndarray]:
    """
    Return the candidate points of a level, sorted by node, and which pass the bounds so far.

    A node with j children takes the points of round j - 1, a leaf (0, 0), the node's own cost,
    gain, key and shift added; the empty points of the free nodes come first.
    """
    def zero_points(nodes: np.ndarray, empty: bool) -> Candidates:
        return Candidates(nodes, np.full(nodes.size, -1, np.int64), np.full(nodes.size, empty),
                          np.zeros(nodes.size), np.zeros(nodes.size), np.zeros(nodes.size),
                          np.zeros(nodes.size, np.int64))
    parts = [zero_points(np.flatnonzero(~level.forced), True),
             zero_points(np.flatnonzero(level.child_count == 0), False)]
    for children in range(1, len(rounds) + 1):
        parents = np.flatnonzero(level.child_count == children)
        if parents.size == 0:
            continue
        last = rounds[children - 1].points
        points = ragged_range(last.offset[parents], last.length[parents])
        parts.append(Candidates(np.repeat(parents, last.length[parents]), points,
                                np.zeros(points.size, bool), last.cost[points],
                                last.gain[points], last.key[points], last.shift[points]))
    candidates = Candidates.concat(parts)
    # The points that take their node add its own values, in place (concat made new arrays).
    taken = ~candidates.empty
    nodes = candidates.node[taken]
    candidates.cost[taken] += level.cost[nodes]
    candidates.gain[taken] += level.gain[nodes]
    candidates.key[taken] += level.key[nodes]
    candidates.shift[taken] += level.shift[nodes]
    kept = np.ones(candidates.node.size, bool)
    kept[taken] = (objective.keep(candidates.cost[taken], candidates.gain[taken],
                                  level.outside, level.forced_cost, nodes)
                   & ((candidates.gain[taken] > 0) | level.forced[nodes]))
    order = np.argsort(candidates.node, kind='stable')
    return candidates.take(order), kept[order]


def prune_level(objective: Objective, tightened: TightenedValues | None, depth: int,
                level: LevelNodes, candidates: Candidates, kept: np.ndarray
                ) -> PrunedLevel | None:
    """
    Return the frontiers of a level: its candidates kept, None if a forced node lost them all.

    Pass 0 keeps the points that pass the bounds so far. With a threshold and more than
    ``tuning.tighten_points`` points per node, each next pass keeps those that pass the values
    tightened by this level's frontiers (:class:`TightenedValues`; stale values stay valid
    bounds), and the level above is pruned at them.
    """
    count = level.nodes.size
    frontier = values = outside_above = None
    tighten = tightened is not None and kept.sum() > objective.tuning.tighten_points * count
    for prune_pass in range(objective.tuning.prune_passes + 1 if tighten else 1):
        if prune_pass:
            values = frontier_values(objective, frontier)
            outside_here, outside_above = tightened.outside(depth, values)
            kept = candidates.empty | objective.keep(candidates.cost, candidates.gain,
                                                     outside_here, level.forced_cost,
                                                     candidates.node)
            if kept.all():
                break
        candidates = candidates.take(kept)
        length = np.bincount(candidates.node, minlength=count).astype(np.int64)
        if (length == 0).any():
            return None
        frontier = LevelFrontier(level.nodes, Points(np.cumsum(length) - length, length,
                                                     candidates.cost, candidates.gain,
                                                     candidates.key, candidates.shift))
    return PrunedLevel(frontier, candidates, values, outside_above)


def level_dp(objective: Objective, assignment: TopAssignment
             ) -> tuple[np.ndarray, np.ndarray, list[LevelTrace | None]] | None:
    """
    Run the exact pruned Pareto DP of a top assignment, a level at a time from the bottom.

    Each level merges its nodes' children (:func:`merge_children`), makes its candidate
    points (:func:`level_candidates`) and prunes them (:func:`prune_level`): with a
    threshold, a finished level whose frontiers hold more than ``tuning.tighten_points``
    points per node tightens the values above it (:class:`TightenedValues`). Returns (cost,
    gain, traces), the root frontier and the back-pointers of every level, or None if nothing
    survives.
    """
    tree = objective.tree
    levels = active_levels(tree, assignment.active)
    tightened = (TightenedValues(objective, assignment, levels)
                 if objective.threshold is not None else None)
    traces = [None] * tree.level_count
    below = None
    for depth in range(tree.level_count - 1, -1, -1):
        check_deadline(objective.deadline)
        if levels[depth].nodes.size == 0:
            if depth == 0:
                return None
            continue
        level = level_nodes(tree, assignment, levels, depth, below)
        rounds = merge_children(objective, assignment, level, below, depth == 0)
        candidates, kept = level_candidates(objective, level, rounds)
        below = prune_level(objective, tightened, depth, level, candidates, kept)
        if below is None:
            return None     # a forced node lost all its points: the top assignment is dead
        traces[depth] = LevelTrace(level.nodes, tuple(each.links for each in rounds),
                                   below.candidates.source, below.candidates.empty,
                                   level.child_count, level.child_start)
    return below.frontier.points.cost, below.frontier.points.gain, traces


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
