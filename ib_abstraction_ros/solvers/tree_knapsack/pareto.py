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


"""Pareto staircases of subtree frontiers, and the merge of two frontiers: by blocks or by key."""

from typing import Iterator, NamedTuple

import numpy as np

from .bounds import check_deadline, Objective
from .points import Points
from .tuning import Tuning

# The staircase keys: bits of a double dropped, and where the segment starts (a group of
# rows spans fewer than 2^(63 - _SEG_SHIFT) segments).
_KEY_BITS = 23
_KEY_ROUND = (1 << _KEY_BITS) - 1
_SEG_SHIFT = 64 - 1 - _KEY_BITS
_LOW_MASK = (1 << _SEG_SHIFT) - 1

# The blocks of a pair grid: segment, first and last + 1 row, first and last + 1 column.
Blocks = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class MergedPairs(NamedTuple):
    """
    The pairs a merge keeps, sorted by (segment, cost).

    Attributes
    ----------
    segment : numpy.ndarray
        Per pair, its segment: an index into the segments merged.
    acc_point, child_point : numpy.ndarray
        Per pair, its point of the accumulated frontier and of the child's.
    cost, gain : numpy.ndarray
        Per pair, the sums of its two points' cost and gain.

    """

    segment: np.ndarray
    acc_point: np.ndarray
    child_point: np.ndarray
    cost: np.ndarray
    gain: np.ndarray

    def take(self, index: np.ndarray) -> 'MergedPairs':
        """Return the pairs at index (an index array or a mask)."""
        return MergedPairs(self.segment[index], self.acc_point[index], self.child_point[index],
                           self.cost[index], self.gain[index])

    @staticmethod
    def concat(parts: list['MergedPairs']) -> 'MergedPairs':
        """Return the pairs of parts, one after another."""
        return MergedPairs(*(np.concatenate(column) for column in zip(*parts)))


class NodeValues(NamedTuple):
    """
    The node side of a merge, per node row of its level.

    Attributes
    ----------
    cost, gain : numpy.ndarray
        The node's own cost and gain, which its pairs do not count yet.
    outside : numpy.ndarray
        The outside value of its partial points, shape (rows, K): its outside and its
        children not yet merged.
    forced_cost : numpy.ndarray
        Its forced cost.

    """

    cost: np.ndarray
    gain: np.ndarray
    outside: np.ndarray
    forced_cost: np.ndarray


def ragged_range(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Return the concatenation of arange(s, s + n) over the pairs (s, n)."""
    lengths = np.asarray(lengths, np.int64)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    ends = np.cumsum(lengths)
    owner = np.repeat(np.arange(lengths.size), lengths)
    return (np.arange(total, dtype=np.int64) - (ends - lengths)[owner]
            + np.asarray(starts, np.int64)[owner])


def dense_ranks(values: np.ndarray) -> tuple[np.ndarray, int]:
    """Return the dense ranks of values (equal values share a rank) and how many there are."""
    order = np.argsort(values)
    ordered = values[order]
    step = np.empty(values.size, bool)
    step[0] = True
    step[1:] = ordered[1:] != ordered[:-1]
    ranks = np.empty(values.size, np.int64)
    ranks[order] = np.cumsum(step) - 1
    return ranks, int(ranks[order[-1]]) + 1


def segment_pareto(segment: np.ndarray, c: np.ndarray, g: np.ndarray) -> np.ndarray:
    """
    Return the indices of the strict Pareto staircase of each segment.

    The indices are sorted by (segment, cost); cost and gain strictly increase within a
    segment, and among equal (c, g) the first in input order wins. Costs and gains are
    replaced by their dense ranks, so one integer sort orders the points exactly.
    """
    if segment.size == 0:
        return np.zeros(0, np.int64)
    c_rank, c_count = dense_ranks(c)
    g_rank, g_count = dense_ranks(g)
    segments = int(segment.max()) + 1
    if segments * c_count * g_count < 2 ** 62:
        order = np.argsort((segment * c_count + c_rank) * g_count + (g_count - 1 - g_rank),
                           kind='stable')
    else:
        order = np.lexsort((-g_rank, c_rank, segment))
    # A point is on the staircase if its gain beats every earlier point of its segment.
    key = segment[order] * g_count + g_rank[order]
    best = np.maximum.accumulate(key)
    keep = np.empty(order.size, bool)
    keep[0] = True
    keep[1:] = key[1:] > best[:-1]
    return order[keep]


class Staircase:
    """
    The best gain found so far at each cost, per segment, over pairs already made.

    Non-negative doubles order as their bit patterns, so a pair is keyed by an int64: the
    segment in the high bits and the cost's bits less the _KEY_BITS lowest. Costs are rounded
    up and gains down where they are stored, and queried costs rounded down, so every answer is
    an existing pair's (within about 2e-9 of its cost), never a better one. The keys are kept
    sorted with the running maximum of the gain in each segment; dominated pairs are dropped
    as they come.
    """

    def __init__(self) -> None:
        self.key = np.zeros(0, np.int64)
        self.best = np.zeros(0, np.int64)
        self.base = 0

    def rebase(self, base: int) -> None:
        """Forget the segments below base and key the others from it, so keys stay small."""
        shift = base - self.base
        keep = self.key >= shift << _SEG_SHIFT
        self.key = self.key[keep] - (shift << _SEG_SHIFT)
        self.best = self.best[keep] - (shift << _SEG_SHIFT)
        self.base = base

    def _keys(self, segment: np.ndarray, value: np.ndarray, round_up: bool) -> np.ndarray:
        bits = (value + 0.0).view(np.int64)          # + 0.0 turns -0.0 into 0.0
        bits = (bits + _KEY_ROUND) >> _KEY_BITS if round_up else bits >> _KEY_BITS
        return ((segment - self.base).astype(np.int64) << _SEG_SHIFT) | bits

    def add(self, segment: np.ndarray, c: np.ndarray, g: np.ndarray) -> None:
        """Add the pairs (segment, c, g)."""
        key = np.concatenate([self.key, self._keys(segment, c, True)])
        best = np.concatenate([self.best, self._keys(segment, g, False)])
        order = np.argsort(key)
        key, best = key[order], np.maximum.accumulate(best[order])
        changed = np.empty(key.size, bool)
        changed[:1] = True
        changed[1:] = best[1:] != best[:-1]
        self.key, self.best = key[changed], best[changed]

    def beats(self, segment: np.ndarray, c: np.ndarray, g: np.ndarray) -> np.ndarray:
        """Return where a pair already made has cost <= c and gain > g in the same segment."""
        if self.key.size == 0:
            return np.zeros(np.shape(segment), bool)
        position = np.searchsorted(self.key, self._keys(segment, c, False), side='right') - 1
        best = self.best[np.maximum(position, 0)]
        gain = ((best & _LOW_MASK) << _KEY_BITS).view(np.float64)
        return ((position >= 0) & ((best >> _SEG_SHIFT) == segment - self.base)
                & (gain > g))


def merge_child(objective: Objective, merging: np.ndarray, acc: Points, child: Points,
                node: NodeValues, by_key: bool) -> MergedPairs:
    """
    Merge one child into the accumulated frontiers of the nodes merging: the kept pairs.

    acc and child hold a segment per node merging, node the values of every node row of the
    level. Returns the accumulated point and the child point of every kept pair, its segment
    (index into merging) and its cost and gain without the node itself, sorted by (segment,
    cost). A pair is kept if it is on its segment's Pareto staircase and passes the bounds, and
    in a coarse run (``objective.cost_bin``) if it is the best of its cost bin. With by_key, a
    segment whose pairs fall on few slots of the points' keys and shifts is merged by key
    (:func:`key_grid`, :func:`lattice_pairs`), the others block by block
    (:func:`block_pairs`). Equal pairs resolve the same way in both: the first in row-major
    order wins.
    """
    screen = None
    if objective.threshold is not None:
        lam = objective.lams[objective.screen]
        own = (node.gain[merging] - lam * node.cost[merging]
               + node.outside[merging, objective.screen])
        slack = 1e-10 * (objective.gain_scale + lam * objective.cost_scale)
        if objective.rate:
            floor = objective.threshold - lam * objective.budget - own - slack
        else:
            floor = objective.budget - lam * objective.threshold - own - slack
        screen = lam, floor
    grid = key_grid(objective.tuning, acc, child) if by_key else None

    def rows_screen(rows: np.ndarray) -> tuple[float, np.ndarray] | None:
        return None if screen is None else (screen[0], screen[1][rows])
    keyed = np.zeros(merging.size, bool)
    merged = []
    if grid is not None:
        keyed[grid.rows] = True
        merged.append((grid.rows, lattice_pairs(objective, rows_screen(grid.rows), grid,
                                                acc.segments(grid.rows),
                                                child.segments(grid.rows))))
    rows = np.flatnonzero(~keyed)
    if rows.size:
        merged.append((rows, block_pairs(objective, rows_screen(rows), acc.segments(rows),
                                         child.segments(rows))))
    parts = []
    for rows, staircases in merged:
        for pairs in staircases:
            nodes = merging[rows[pairs.segment]]
            selected = np.flatnonzero(objective.keep(
                pairs.cost + node.cost[nodes], pairs.gain + node.gain[nodes], node.outside,
                node.forced_cost, nodes))
            if objective.cost_bin:
                selected = selected[best_per_bin(pairs.segment[selected], pairs.cost[selected],
                                                 objective.cost_bin)]
            parts.append(MergedPairs(rows[pairs.segment[selected]], pairs.acc_point[selected],
                                     pairs.child_point[selected], pairs.cost[selected],
                                     pairs.gain[selected]))
    if not parts:
        empty = np.zeros(0, np.int64)
        return MergedPairs(empty, empty, empty, np.zeros(0), np.zeros(0))
    pairs = MergedPairs.concat(parts)
    if len(parts) > 1:
        # Each part is sorted by (segment, cost); a segment whose rows were split over parts is
        # a staircase again only once merged.
        part = np.repeat(np.arange(len(parts)), [each.segment.size for each in parts])
        selected = np.argsort(pairs.segment, kind='stable')
        if np.any((pairs.segment[selected][1:] == pairs.segment[selected][:-1])
                  & (part[selected][1:] != part[selected][:-1])):
            selected = segment_pareto(pairs.segment, pairs.cost, pairs.gain)
        pairs = pairs.take(selected)
    return pairs


class FrontierKeys(NamedTuple):
    """
    The keys of some segments of a frontier: their range, and the offsets of their points.

    Attributes
    ----------
    first, last : numpy.ndarray
        Per segment, its least and greatest key.
    classes : numpy.ndarray
        Per segment, its offset classes: its points' distinct shifts.
    point_class : numpy.ndarray
        Per point of the frontier, its offset class in its segment, 0 outside the segments.

    """

    first: np.ndarray
    last: np.ndarray
    classes: np.ndarray
    point_class: np.ndarray


class KeyGrid(NamedTuple):
    """
    The slots of the pairs of the segments merged by key.

    A pair of accumulated class a and child class b whose keys sum to k takes the slot
    ``(a * child_classes + b) * span + k - acc_first - child_first`` of its segment's.

    Attributes
    ----------
    rows : numpy.ndarray
        The segments merged by key, ascending.
    acc_first, child_first : numpy.ndarray
        Per segment, the least key of each frontier.
    span : numpy.ndarray
        Per segment, the keys a pair of one class pair may take.
    child_classes, classes : numpy.ndarray
        Per segment, the child frontier's offset classes, and the class pairs.
    acc_class, child_class : numpy.ndarray
        Per point of each frontier, its offset class (:class:`FrontierKeys`).

    """

    rows: np.ndarray
    acc_first: np.ndarray
    child_first: np.ndarray
    span: np.ndarray
    child_classes: np.ndarray
    classes: np.ndarray
    acc_class: np.ndarray
    child_class: np.ndarray


def frontier_keys(points: Points) -> FrontierKeys:
    """
    Return the keys of the (non-empty) segments of points.

    Points of one shift (an offset class) whose keys are equal have costs equal but for
    rounding (of the costs, and of the nodes' shifts: :func:`.levels.cost_lattice`), and in a
    segment of one class the keys rise with the costs.
    """
    length = points.length
    index = ragged_range(points.offset, length)
    keys, shifts = points.key[index], points.shift[index]
    starts = np.cumsum(length) - length
    ends = starts + length - 1
    changes = np.concatenate(([0], np.cumsum(shifts[1:] != shifts[:-1])))
    first, last = keys[starts], keys[ends]
    classes = np.ones(length.size, np.int64)
    point_class = np.zeros(points.key.size, np.int32)
    varied = np.flatnonzero(changes[ends] != changes[starts])
    if varied.size:
        inside = ragged_range(starts[varied], length[varied])
        inner_starts = np.cumsum(length[varied]) - length[varied]
        first[varied] = np.minimum.reduceat(keys[inside], inner_starts)
        last[varied] = np.maximum.reduceat(keys[inside], inner_starts)
        segment = np.repeat(np.arange(varied.size), length[varied])
        order = np.lexsort((shifts[inside], segment))
        segment, ordered = segment[order], shifts[inside][order]
        new = np.r_[True, (segment[1:] != segment[:-1]) | (ordered[1:] != ordered[:-1])]
        counts = np.bincount(segment, weights=new, minlength=varied.size).astype(np.int64)
        classes[varied] = counts
        point_class[index[inside[order]]] = (np.cumsum(new) - 1
                                             - (np.cumsum(counts) - counts)[segment])
    return FrontierKeys(first, last, classes, point_class)


def key_grid(tuning: Tuning, acc: Points, child: Points) -> KeyGrid | None:
    """
    Return the slots of the segments of the two frontiers to merge by key, None if none.

    A segment's pairs fall on the slots of its class pairs and keys; it is merged by key if its
    points have keys, its slots are at most ``tuning.lattice_spread`` per pair and
    ``tuning.lattice_pairs[1]`` in all, its pairs within ``tuning.lattice_pairs``, and those of
    the segments merged by key at least ``tuning.lattice_least``.
    """
    pairs = acc.length * child.length
    least, most = tuning.lattice_pairs
    rows = np.flatnonzero((pairs >= max(least, 1)) & (pairs <= most))
    if pairs[rows].sum() < tuning.lattice_least:
        return None
    # Segments with a point that has no key (NaN) go by blocks.
    keyless_acc = np.concatenate(([0], np.cumsum(np.isnan(acc.key))))
    keyless_child = np.concatenate(([0], np.cumsum(np.isnan(child.key))))
    acc_end, child_end = acc.offset + acc.length, child.offset + child.length
    rows = rows[(keyless_acc[acc_end[rows]] == keyless_acc[acc.offset[rows]])
                & (keyless_child[child_end[rows]] == keyless_child[child.offset[rows]])]
    if pairs[rows].sum() < tuning.lattice_least:
        return None
    acc_keys = frontier_keys(acc.segments(rows))
    child_keys = frontier_keys(child.segments(rows))
    span = (acc_keys.last - acc_keys.first + child_keys.last - child_keys.first
            + 1).astype(np.int64)
    classes = acc_keys.classes * child_keys.classes
    by_key = classes * span <= np.minimum(tuning.lattice_spread * pairs[rows], most)
    if by_key.sum() == 0 or pairs[rows[by_key]].sum() < tuning.lattice_least:
        return None
    return KeyGrid(rows[by_key], acc_keys.first[by_key], child_keys.first[by_key],
                   span[by_key], child_keys.classes[by_key], classes[by_key],
                   acc_keys.point_class, child_keys.point_class)


def lattice_pairs(objective: Objective, screen: tuple[float, np.ndarray] | None,
                  grid: KeyGrid, acc: Points, child: Points) -> Iterator[MergedPairs]:
    """
    Yield the staircases of every pair of the segments of grid, merged by cost key.

    acc and child hold the segments of grid.rows, in that order.

    A segment's pairs fall on its slots (:class:`KeyGrid`). Every pair is made, in row-major
    order, and each slot keeps the pair of most gain, the first among equals: the slots filled
    are the candidates of the staircase, in cost order if the segment has one class pair. The
    segments go in groups of about ``tuning.pair_chunk`` pairs and slots.
    """
    # Pair-sized arrays in 32 bits: a group holds under 2^31 pairs, slots and points.
    acc_keys = np.nan_to_num(acc.key).astype(np.int32)
    child_keys = np.nan_to_num(child.key).astype(np.int32)
    slots = grid.classes * grid.span
    group = np.cumsum(slots + acc.length * child.length) // objective.tuning.pair_chunk
    for members in np.split(np.arange(acc.offset.size), np.flatnonzero(np.diff(group)) + 1):
        check_deadline(objective.deadline)
        base = np.cumsum(slots[members]) - slots[members]
        rows = ragged_range(acc.offset[members], acc.length[members])
        row_segment = np.repeat(np.arange(members.size), acc.length[members])
        width = child.length[members][row_segment]
        row_start = np.cumsum(width) - width
        # Row by row, the pairs of each accumulated point with every child point.
        row_slot = ((base - grid.acc_first[members] - grid.child_first[members])[row_segment]
                    + acc_keys[rows]).astype(np.int32)
        shifted = bool(np.any(grid.classes[members] > 1))
        if shifted:
            class_stride = grid.span[members] * grid.child_classes[members]
            row_slot += (grid.acc_class[rows] * class_stride[row_segment]).astype(np.int32)
        child_point = np.repeat((child.offset[members][row_segment] - row_start)
                                .astype(np.int32), width)
        child_point += np.arange(child_point.size, dtype=np.int32)
        slot = np.repeat(row_slot, width)
        slot += child_keys[child_point]
        if shifted:
            slot += grid.child_class[child_point] * np.repeat(
                grid.span[members][row_segment].astype(np.int32), width)
        pair_gain = np.repeat(acc.gain[rows], width)
        pair_gain += child.gain[child_point]
        best = np.full(int(base[-1] + slots[members[-1]]), -np.inf)
        np.maximum.at(best, slot, pair_gain)
        top = np.flatnonzero(pair_gain == best[slot])
        first = np.full(best.size, slot.size)
        np.minimum.at(first, slot[top], top)
        filled = np.flatnonzero(first < slot.size)
        pair = first[filled]
        if shifted:
            pair.sort()              # row-major, for the tie breaks of segment_pareto
        row = np.searchsorted(row_start, pair, side='right') - 1
        acc_point = rows[row]
        segment = members[row_segment[row]]
        child_point = child_point[pair].astype(np.int64)
        c = acc.cost[acc_point] + child.cost[child_point]
        g = pair_gain[pair]
        if shifted:
            selected = segment_pareto(segment, c, g)
        else:
            # The slots are in key order per segment: a slot is on the staircase if it gains
            # more than every earlier one of its segment.
            g_rank, g_count = dense_ranks(g)
            key = segment * g_count + g_rank
            selected = np.flatnonzero(np.r_[True, key[1:] > np.maximum.accumulate(key)[:-1]])
        if screen is not None:
            lam, floor = screen
            selected = selected[g[selected] - lam * c[selected] >= floor[segment[selected]]]
        yield MergedPairs(segment, acc_point, child_point, c, g).take(selected)


def block_pairs(objective: Objective, screen: tuple[float, np.ndarray] | None, acc: Points,
                child: Points) -> Iterator[MergedPairs]:
    """
    Yield the staircases of the pairs of the segments, block by block, in groups of rows.

    acc and child hold the two frontiers of each segment. Both are sorted by cost, with gains
    non-decreasing, so a block of rows i0:i1 by columns j0:j1 of the pair grid costs at least
    ``c_a[i0] + c_b[j0]`` and gains at most ``g_a[i1 - 1] + g_b[j1 - 1]``. Blocks are split in
    four, and a block is dropped when a pair already made beats that corner (its corners are
    the pairs made), or when, with a screen, the corner misses the bound of one multiplier,
    linear in the pair. Pairs are made only in the blocks of at most ``tuning.leaf_pairs`` that
    remain, so the work follows the staircase rather than the grid. Rows are taken in groups of
    at most about ``tuning.pair_chunk`` pairs, so memory stays bounded and the deadline is
    checked between them.
    """
    made = Staircase()

    def passes(segment: np.ndarray, c: np.ndarray, g: np.ndarray) -> np.ndarray:
        kept = ~made.beats(segment, c, g)
        if screen is not None:
            kept &= g - screen[0] * c >= screen[1][segment]
        return kept
    row_start = np.cumsum(acc.length) - acc.length
    acc_segment = np.repeat(np.arange(acc.length.size), acc.length)
    ends = np.cumsum(child.length[acc_segment])
    chunk = objective.tuning.pair_chunk
    cuts = np.searchsorted(ends, np.arange(chunk, int(ends[-1]) if ends.size else 0, chunk),
                           side='right')
    for low, high in zip(np.concatenate(([0], cuts)), np.concatenate((cuts, [acc_segment.size]))):
        check_deadline(objective.deadline)
        if high <= low:
            continue
        segment = np.unique(acc_segment[low:high])
        segment = segment[child.length[segment] > 0]
        made.rebase(int(acc_segment[low]))
        blocks = (segment, np.maximum(low - row_start[segment], 0),
                  np.minimum(high - row_start[segment], acc.length[segment]),
                  np.zeros(segment.size, np.int64), child.length[segment].astype(np.int64))
        leaves = []
        if int(np.sum((blocks[2] - blocks[1]) * blocks[4])) <= objective.tuning.direct_pairs:
            leaves, blocks = [blocks], ()
        while blocks and blocks[0].size:
            check_deadline(objective.deadline)
            segment, row_lo, row_hi, col_lo, col_hi = blocks
            leaf = (row_hi - row_lo) * (col_hi - col_lo) <= objective.tuning.leaf_pairs
            leaves.append(tuple(column[leaf] for column in blocks))
            blocks = split_blocks(*(column[~leaf] for column in blocks))
            segment, row_lo, row_hi, col_lo, col_hi = blocks
            acc_first = acc.offset[segment] + row_lo
            acc_last = acc.offset[segment] + row_hi - 1
            child_first = child.offset[segment] + col_lo
            child_last = child.offset[segment] + col_hi - 1
            made.add(np.concatenate((segment, segment)),
                     np.concatenate((acc.cost[acc_first] + child.cost[child_last],
                                     acc.cost[acc_last] + child.cost[child_first])),
                     np.concatenate((acc.gain[acc_first] + child.gain[child_last],
                                     acc.gain[acc_last] + child.gain[child_first])))
            alive = passes(segment, acc.cost[acc_first] + child.cost[child_first],
                           acc.gain[acc_last] + child.gain[child_last])
            blocks = tuple(column[alive] for column in blocks)
        if not leaves:
            continue
        segment, row_lo, row_hi, col_lo, col_hi = (np.concatenate(column)
                                                   for column in zip(*leaves))
        width = col_hi - col_lo
        size = (row_hi - row_lo) * width
        block = np.repeat(np.arange(segment.size), size)
        in_block = np.arange(block.size) - np.repeat(np.cumsum(size) - size, size)
        pair_segment = segment[block]
        acc_point = acc.offset[pair_segment] + row_lo[block] + in_block // width[block]
        child_column = col_lo[block] + in_block % width[block]
        child_point = child.offset[pair_segment] + child_column
        c = acc.cost[acc_point] + child.cost[child_point]
        g = acc.gain[acc_point] + child.gain[child_point]
        # Row-major order, as if every pair were made: equal pairs resolve the same way.
        selected = np.flatnonzero(passes(pair_segment, c, g))
        selected = selected[np.argsort(acc_point[selected] * (int(child.length.max()) + 1)
                                       + child_column[selected], kind='stable')]
        selected = selected[segment_pareto(pair_segment[selected], c[selected], g[selected])]
        yield MergedPairs(pair_segment, acc_point, child_point, c, g).take(selected)


def best_root_pairs(objective: Objective, acc: Points, child: Points, node_cost: float,
                    node_gain: float) -> MergedPairs:
    """
    Merge the root's last child: only the best pairs, as merge_child returns them.

    acc and child hold one segment each: acc all its points, child the root's last child.
    Nothing is left outside, so a root point is only worth its objective. The child's points
    are sorted by cost with gains non-decreasing, so for each accumulated point the
    ``tuning.root_pairs`` cheapest children that reach the gain floor (relevance), or the
    ``tuning.root_pairs`` best that fit the cost cap (rate), hold its best pairs and their tie
    breaks, the rest being worse and kept only as the rounding fallbacks of the reconstruction.
    """
    child_offset, child_length = child.offset[0], child.length[0]
    span = slice(child_offset, child_offset + child_length)
    pairs = objective.tuning.root_pairs
    if objective.rate:
        last = np.searchsorted(child.cost[span], objective.cost_cap - node_cost - acc.cost,
                               side='right') - 1
        columns = last[:, None] - np.arange(pairs)[None, :]
        fits = columns >= 0
    else:
        first = np.searchsorted(child.gain[span], objective.gain_floor - node_gain - acc.gain,
                                side='left')
        columns = first[:, None] + np.arange(pairs)[None, :]
        fits = columns < child_length
    acc_point, column = np.nonzero(fits)
    child_point = child_offset + columns[acc_point, column]
    c = acc.cost[acc_point] + child.cost[child_point]
    g = acc.gain[acc_point] + child.gain[child_point]
    segment = np.zeros(acc_point.size, np.int64)
    selected = segment_pareto(segment, c, g)
    selected = selected[objective.keep(c[selected] + node_cost, g[selected] + node_gain,
                                       np.zeros((1, objective.lams.size)), np.zeros(1),
                                       segment[selected])]
    return MergedPairs(segment, acc_point, child_point, c, g).take(selected)


def best_per_bin(segment: np.ndarray, c: np.ndarray, width: float) -> np.ndarray:
    """
    Return the indices of the last point of each cost bin of width width, per segment.

    The points are staircases sorted by (segment, cost), so the last of a bin gains most.
    """
    cost_bin = np.floor(c / width)
    last = np.ones(segment.size, bool)
    last[:-1] = (segment[1:] != segment[:-1]) | (cost_bin[1:] != cost_bin[:-1])
    return np.flatnonzero(last)


def split_blocks(segment: np.ndarray, row_lo: np.ndarray, row_hi: np.ndarray,
                 col_lo: np.ndarray, col_hi: np.ndarray) -> Blocks:
    """Split each block of the pair grid in two along each side longer than 1."""
    row_mid, col_mid = (row_lo + row_hi) // 2, (col_lo + col_hi) // 2
    cut_rows, cut_cols = row_hi - row_lo > 1, col_hi - col_lo > 1
    lower = (segment, row_lo, np.where(cut_rows, row_mid, row_hi), col_lo,
             np.where(cut_cols, col_mid, col_hi))
    right = tuple(column[cut_cols] for column in
                  (segment, row_lo, np.where(cut_rows, row_mid, row_hi), col_mid, col_hi))
    upper = tuple(column[cut_rows] for column in
                  (segment, row_mid, row_hi, col_lo, np.where(cut_cols, col_mid, col_hi)))
    corner = cut_rows & cut_cols
    far = tuple(column[corner] for column in (segment, row_mid, row_hi, col_mid, col_hi))
    return tuple(np.concatenate(column) for column in zip(lower, right, upper, far))


def segment_sums(values: np.ndarray, segment: np.ndarray, count: int) -> np.ndarray:
    """Return the sums of the rows of values per sorted segment id, shape (count, ...)."""
    sums = np.zeros((count,) + values.shape[1:])
    if segment.size:
        starts = np.flatnonzero(np.concatenate(([True], segment[1:] != segment[:-1])))
        sums[segment[starts]] = np.add.reduceat(values, starts, axis=0)
    return sums
