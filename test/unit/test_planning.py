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

"""The leaf graph and its plans against loop-based references on the fine grid."""

from collections import deque
import heapq
import math

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.planning import blocked_cells, funnel, LeafGraph, segments_clear
from ib_abstraction_ros.planning.kernels import segments_touch
from ib_abstraction_ros.quadtree import Leaves, QuadTree
from ib_abstraction_ros.scenarios import floorplan
from ib_abstraction_ros.solvers import solve
import numpy as np
import pytest
from reference import path_clear


def components(blocked):
    """Label the side-connected components of free cells by breadth-first search."""
    label = np.full(blocked.shape, -1)
    height, width = blocked.shape
    count = 0
    for start in zip(*np.nonzero(~blocked)):
        if label[start] >= 0:
            continue
        label[start] = count
        queue = deque([start])
        while queue:
            row, col = queue.popleft()
            for near in ((row + 1, col), (row - 1, col), (row, col + 1), (row, col - 1)):
                if 0 <= near[0] < height and 0 <= near[1] < width and not blocked[near] \
                        and label[near] < 0:
                    label[near] = count
                    queue.append(near)
        count += 1
    return label


def grid_optimum(blocked, start, goal):
    """Return the 8-connected shortest path between two cells without corner cutting."""
    height, width = blocked.shape
    best, queue = {start: 0.0}, [(0.0, start)]
    while queue:
        cost, (row, col) = heapq.heappop(queue)
        if (row, col) == goal:
            return cost
        if cost > best[row, col]:
            continue
        for step_row in (-1, 0, 1):
            for step_col in (-1, 0, 1):
                near = (row + step_row, col + step_col)
                if not (0 <= near[0] < height and 0 <= near[1] < width) or blocked[near] \
                        or blocked[row, near[1]] or blocked[near[0], col] or near == (row, col):
                    continue
                step = cost + math.hypot(step_row, step_col)
                if step < best.get(near, math.inf):
                    best[near] = step
                    heapq.heappush(queue, (step, near))
    return math.inf


def abstraction_of(occupancy, **budget):
    """Solve an abstraction of an occupancy grid."""
    p_occupied, prior = occupancy_to_probability(occupancy, 'probability', 0.5)
    return solve(QuadTree.from_grid(p_occupied, prior), **budget)


def test_segments_touch_a_weight_above_the_limit_as_a_blocked_cell():
    rng = np.random.default_rng(4)
    weight = rng.choice([1.0, 1.5, 2.0, np.inf], size=(10, 12), p=[0.6, 0.2, 0.15, 0.05])
    start, end = rng.uniform(-0.5, 12.5, (300, 2)), rng.uniform(-0.5, 12.5, (300, 2))
    for limit in (1.0, 1.5, 2.0):
        expected = [path_clear(weight > limit, np.array([p, q])) for p, q in zip(start, end)]
        touches = segments_touch(weight.astype(np.float32), np.float32(limit), start, end)
        assert (~touches).tolist() == expected


def test_segments_clear_matches_clipping():
    rng = np.random.default_rng(3)
    blocked = rng.random((12, 14)) < 0.05
    # Random points, cell corners and half cells, and axis-parallel segments.
    points = np.concatenate([rng.uniform(-1, 15, (300, 2)),
                             rng.integers(0, 14, (200, 2)).astype(float),
                             rng.integers(0, 28, (100, 2)) / 2.0])
    start = np.concatenate([points, points[:40]])
    shifts = np.array([[0.0, 3.0]] * 20 + [[2.0, 0.0]] * 20)
    end = np.concatenate([points + rng.integers(-8, 9, points.shape) / 2.0, points[:40] + shifts])
    expected = [path_clear(blocked, np.array([p, q])) for p, q in zip(start, end)]
    assert segments_clear(blocked, start, end).tolist() == expected
    assert 100 < sum(expected) < len(expected) - 100


def staircase(rng, count):
    """Return gates (left, right) between a chain of rectangles going right or up."""
    low, high = np.zeros(2), rng.uniform(1, 6, 2)
    left, right = [], []
    for _ in range(count):
        axis = int(rng.integers(2))
        # The next rectangle shares part of the side at high[axis].
        span = np.sort(rng.uniform(low[1 - axis], high[1 - axis], 2))
        ends = np.zeros((2, 2))
        ends[:, axis], ends[:, 1 - axis] = high[axis], span
        # Going right, the left end is the upper one; going up, the one of smaller x.
        left.append(ends[1] if axis == 0 else ends[0])
        right.append(ends[0] if axis == 0 else ends[1])
        low = ends[0].copy()
        low[axis] = high[axis]
        high = ends[1].copy()
        high[axis] += rng.uniform(0.5, 6)
    return low, high, np.array(left), np.array(right)


def test_funnel_is_the_shortest_polyline_through_the_gates():
    rng = np.random.default_rng(7)
    for _ in range(30):
        count = int(rng.integers(1, 9))
        first, last = rng.uniform(0, 1, 2), None
        low, high, left, right = staircase(rng, count)
        last = rng.uniform(low, high)
        left = np.concatenate([[first], left, [last]])
        right = np.concatenate([[first], right, [last]])
        gates, corners = funnel(left, right)
        length = np.hypot(*np.diff(corners, axis=0).T).sum()
        # Every corner is an end of its gate, and every gate is crossed in order.
        assert gates[0] == 0 and gates[-1] == count + 1 and (np.diff(gates) > 0).all()
        assert all(np.allclose(corner, left[gate]) or np.allclose(corner, right[gate])
                   for gate, corner in zip(gates, corners))
        for gate in range(1, count + 1):
            segment = np.searchsorted(gates, gate, side='right') - 1
            tail, head = corners[segment], corners[min(segment + 1, len(corners) - 1)]
            run, across = head - tail, right[gate] - left[gate]
            # The segment meets the gate: solve tail + s run = left + t across.
            matrix = np.array([run, -across]).T
            s, t = np.linalg.lstsq(matrix, left[gate] - tail, rcond=None)[0]
            assert np.allclose(tail + s * run, left[gate] + t * across, atol=1e-9)
            assert -1e-9 <= s <= 1 + 1e-9 and -1e-9 <= t <= 1 + 1e-9
        # Brute force: the shortest path through 201 points of each gate, by layers.
        fractions = np.linspace(0, 1, 201)[:, None]
        best, previous = np.zeros(1), first[None]
        for gate in range(1, count + 2):
            samples = left[gate] + fractions * (right[gate] - left[gate])
            steps = np.hypot(*(samples[None] - previous[:, None]).transpose(2, 0, 1))
            best, previous = (best[:, None] + steps).min(axis=0), samples
        spacing = max(np.hypot(*(right - left).T).max() / 200, 1e-12)
        assert length <= best.min() + 1e-9
        assert length >= best.min() - count * spacing


def test_vertices_are_free_rectangles_of_the_leaves_and_gates_join_touching_ones():
    occupancy = floorplan(48, seed=2)
    leaves = abstraction_of(occupancy, D=1.5).leaves
    graph = LeafGraph.build(leaves, occupancy)
    blocked = blocked_cells(occupancy)
    assert np.array_equal(graph.vertex_of >= 0, ~blocked)
    leaf_of = leaves.index_grid()
    for vertex, (top, left, bottom, right) in enumerate(graph.box):
        # Each vertex is exactly the cells of its box, all free and of one leaf.
        assert (graph.vertex_of == vertex).sum() == (bottom - top) * (right - left)
        assert (graph.vertex_of[top:bottom, left:right] == vertex).all()
        assert (leaf_of[top:bottom, left:right] == graph.leaf[vertex]).all()
    # A leaf without blocked cells is one vertex, its box clipped to the map.
    for leaf in range(len(leaves)):
        cells = leaf_of == leaf
        if not (blocked & cells).any():
            assert np.unique(graph.vertex_of[cells]).size == 1
    assert len(leaves) < graph.num_vertices
    assert 1 < graph.num_edges < 4 * graph.num_vertices
    touching = {}
    height, width = blocked.shape
    for row in range(height):
        for col in range(width):
            for axis, near in enumerate(((row, col + 1), (row + 1, col))):
                if near[0] < height and near[1] < width:
                    u, v = graph.vertex_of[row, col], graph.vertex_of[near]
                    if u >= 0 and v >= 0 and u != v:
                        # A unit piece on x = col + 1 or y = row + 1, its middle along it.
                        line, along = (col + 1, row + 0.5) if axis == 0 else (row + 1,
                                                                              col + 0.5)
                        touching.setdefault((u, v), []).append((axis, line, along))
    gates = graph.gates
    assert len(gates) == len(touching)
    for gate in range(len(gates)):
        pieces = touching[gates.tail[gate], gates.head[gate]]
        # The gate spans the middles of the first and last piece of one gapless segment.
        assert {(axis, line) for axis, line, _ in pieces} == {(gates.axis[gate],
                                                              gates.line[gate])}
        along = sorted(middle for _, _, middle in pieces)
        assert np.array_equal(np.diff(along), np.ones(len(along) - 1))
        assert (gates.low[gate], gates.high[gate]) == (along[0], along[-1])
        middle = (along[0] + along[-1]) / 2
        expected = (gates.line[gate], middle) if gates.axis[gate] == 0 else \
            (middle, gates.line[gate])
        assert tuple(gates.portal[gate]) == expected
        for vertex in (gates.tail[gate], gates.head[gate]):
            listed = gates.of_vertex[gates.indptr[vertex]:gates.indptr[vertex + 1]]
            assert gate in listed


@pytest.mark.parametrize('transpose', [False, True])
def test_a_leaf_a_wall_cuts_is_cut_along_the_wall(transpose):
    # One 16 x 16 leaf, a wall with a door along its columns (or, transposed, its rows):
    # cut across the wall it would leave a strip a cell thick over the door.
    occupancy = np.zeros((16, 16), dtype=np.int8)
    occupancy[:13, 7] = 100
    occupancy = occupancy.T.copy() if transpose else occupancy
    zero = np.zeros(1, dtype=np.int64)
    root = Leaves(shape=(16, 16), depth=4, level=zero, row=zero, col=zero, size=zero + 16,
                  mass=np.ones(1), occupied=np.full(1, 13 / 256))
    graph = LeafGraph.build(root, occupancy)
    sides = np.sort(graph.box[:, 2:] - graph.box[:, :2], axis=1)
    assert graph.num_vertices == 3 and sorted(sides.tolist()) == [[1, 3], [7, 16], [8, 16]]
    start, goal = (np.array([2.5, 2.5]), np.array([13.5, 2.5]))
    if transpose:
        start, goal = start[::-1], goal[::-1]
    plan = graph.plan(start, goal)
    # Over the door's gate ends, half a cell above the wall's end at y = 13.
    assert plan.found and path_clear(graph.blocked, plan.poses)
    assert plan.length == pytest.approx(math.hypot(4.5, 11) + 1 + math.hypot(5.5, 11))


def test_plans_are_clear_and_found_exactly_where_the_grid_connects():
    occupancy = floorplan(64, seed=5)
    blocked = blocked_cells(occupancy)
    label = components(blocked)
    rng = np.random.default_rng(0)
    free = np.argwhere(~blocked)
    for budget in ({'D': 0.0}, {'D': 1.0}, {'D_hat': 0.99 * abstraction_of(
            occupancy, D=100.0).I_Y}):
        graph = LeafGraph.build(abstraction_of(occupancy, **budget).leaves, occupancy,
                                resolution=0.05, origin=(-1.0, 2.0, 0.0))
        for _ in range(40):
            first, second = free[rng.integers(len(free), size=2)]
            offsets = rng.uniform(0.1, 0.9, 4)
            start = np.array([first[1] + offsets[0], first[0] + offsets[1]])
            goal = np.array([second[1] + offsets[2], second[0] + offsets[3]])
            plan = graph.plan(graph.to_metres(start)[0], graph.to_metres(goal)[0])
            assert plan.found == (label[tuple(first)] == label[tuple(second)]), plan.reason
            if plan.found:
                cells = graph.to_cells(plan.poses)
                assert np.allclose(cells[0], start) and np.allclose(cells[-1], goal)
                assert path_clear(blocked, cells)
                assert plan.length >= 0.05 * np.hypot(*(goal - start)) - 1e-9
                assert plan.reached_goal
            else:
                assert plan.poses.shape == (0, 2) and 'not reachable' in plan.reason


def test_a_wall_inside_one_leaf_is_not_crossed():
    occupancy = np.zeros((16, 16), dtype=np.int8)
    occupancy[:, 8] = 100
    occupancy[13, 8] = 0
    # D = 0 keeps the root: one leaf of mean occupancy 6 holds the wall and its door.
    abstraction = abstraction_of(occupancy, D=0.0)
    assert len(abstraction.leaves) == 1
    graph = LeafGraph.build(abstraction.leaves, occupancy)
    plan = graph.plan((2.5, 2.5), (13.5, 2.5))
    assert plan.found and path_clear(graph.blocked, plan.poses)
    assert any(pose[1] > 12 for pose in plan.poses)
    assert plan.length == pytest.approx(2 * math.hypot(6, 11), rel=0.05)
    occupancy[13, 8] = 100
    closed = LeafGraph.build(abstraction.leaves, occupancy).plan((2.5, 2.5), (13.5, 2.5))
    assert not closed.found and 'not reachable' in closed.reason


def test_a_vertex_entered_and_left_on_one_side_keeps_off_the_wall_between():
    # The right half is one 8 x 8 leaf; a wall along row 4 cuts the left half, so the way
    # from below the wall to above it enters the right leaf and leaves it on its left side.
    occupancy = np.zeros((8, 16), dtype=np.int8)
    occupancy[4, :8] = 100
    zero = np.zeros(5)
    leaves = Leaves(shape=(8, 16), depth=4, level=np.array([1, 2, 2, 2, 2]),
                    row=np.array([0, 0, 0, 4, 4]), col=np.array([8, 0, 4, 0, 4]),
                    size=np.array([8, 4, 4, 4, 4]), mass=zero + 0.2, occupied=zero)
    graph = LeafGraph.build(leaves, occupancy)
    plan = graph.plan((6.5, 2.5), (6.5, 5.5))
    assert plan.found and path_clear(graph.blocked, plan.poses)
    # Half a cell inside the right leaf, beside the wall's end at (8, 4)..(8, 5).
    assert np.allclose(plan.poses[2], (8.5, 4.5))
    shortest = math.hypot(1.5, 1.5) + 1 + math.hypot(1.5, 0.5)
    assert shortest < plan.length < shortest + 1.0


def test_paths_bend_at_the_corners_of_a_wall_not_at_portal_midpoints():
    occupancy = np.zeros((32, 32), dtype=np.int8)
    occupancy[:20, 14:18] = 100
    graph = LeafGraph.build(abstraction_of(occupancy, D=100.0).leaves, occupancy)
    start, goal = (4.5, 4.5), (27.5, 4.5)
    plan = graph.plan(start, goal)
    assert plan.found and path_clear(graph.blocked, plan.poses)
    # Over the wall's top corners (14, 20) and (18, 20): the shortest way, not attained
    # since touching a corner is crossing; string pulling between portal midpoints alone,
    # bent at (16, 22.5) and (28.5, 8), made 44.24.
    shortest = 2 * math.hypot(14 - 4.5, 20 - 4.5) + 4
    assert shortest < plan.length < 1.02 * shortest
    assert plan.length < grid_optimum(graph.blocked, (4, 4), (4, 27))
    assert np.isclose(plan.poses[1:-1, 1], 20, atol=0.5).all()


def test_paths_on_the_99_percent_abstraction_are_near_the_grid_optimum():
    occupancy = floorplan(96, seed=3)
    blocked = blocked_cells(occupancy)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy, 'probability', 0.5))
    graph = LeafGraph.build(solve(tree, D_hat=0.99 * tree.I_XY).leaves, occupancy)
    rng = np.random.default_rng(0)
    free = np.argwhere(~blocked)
    ratios = []
    while len(ratios) < 30:
        first, second = (tuple(cell) for cell in free[rng.integers(len(free), size=2)])
        optimum = grid_optimum(blocked, first, second)
        if not 10 < optimum < math.inf:
            continue
        plan = graph.plan((first[1] + 0.5, first[0] + 0.5), (second[1] + 0.5, second[0] + 0.5))
        assert plan.found and path_clear(blocked, plan.poses)
        ratios.append(plan.length / optimum)
    # 0.969 mean and 1.026 largest; string pulling between portal midpoints alone made 0.982
    # and 1.055.
    assert np.mean(ratios) < 0.975 and max(ratios) < 1.04


def test_goal_tolerance_ends_at_the_nearest_reachable_cell():
    occupancy = np.zeros((20, 20), dtype=np.int8)
    occupancy[5:15, 10:14] = 100
    graph = LeafGraph.build(abstraction_of(occupancy, D=0.5).leaves, occupancy)
    goal = (12.2, 9.2)
    refused = graph.plan((1.5, 1.5), goal)
    assert not refused.found and 'in a blocked cell' in refused.reason
    plan = graph.plan((1.5, 1.5), goal, tolerance=2.5)
    assert plan.found and not plan.reached_goal
    free = np.argwhere(~graph.blocked)
    gaps = np.hypot(free[:, 1] + 0.5 - goal[0], free[:, 0] + 0.5 - goal[1])
    assert np.allclose(plan.poses[-1], (free[np.argmin(gaps), 1] + 0.5,
                                        free[np.argmin(gaps), 0] + 0.5))
    assert np.hypot(*(plan.poses[-1] - goal)) == pytest.approx(gaps.min())
    assert not graph.plan((1.5, 1.5), goal, tolerance=2.3).found
    assert 'outside the map' in graph.plan((-1.0, 1.5), goal).reason
    # On the side of the block: its free cell is reachable, the point itself touches the wall.
    assert 'the goal (14, 9.2) lies on the side of a blocked cell' in \
        graph.plan((1.5, 1.5), (14.0, 9.2)).reason
    assert graph.plan((1.5, 1.5), (14.0, 9.2), tolerance=0.6).found


def test_unknown_space_is_crossed_only_when_allowed():
    occupancy = np.zeros((10, 30), dtype=np.int8)
    occupancy[:, 12:18] = -1
    leaves = abstraction_of(occupancy, D=1.0).leaves
    assert not LeafGraph.build(leaves, occupancy).plan((2.5, 5.5), (27.5, 5.5)).found
    plan = LeafGraph.build(leaves, occupancy, allow_unknown=True).plan((2.5, 5.5), (27.5, 5.5))
    assert plan.found and plan.length == pytest.approx(25.0)


def test_the_occupancy_weight_steers_around_costly_cells():
    occupancy = np.zeros((16, 16), dtype=np.int8)
    occupancy[4:12, 4:12] = 60
    leaves = abstraction_of(occupancy, D=100.0).leaves
    straight = LeafGraph.build(leaves, occupancy, occupancy_weight=0.0)
    around = LeafGraph.build(leaves, occupancy, occupancy_weight=10.0)
    start, goal = (0.5, 8.0), (15.5, 8.0)
    assert straight.plan(start, goal).length == pytest.approx(15.0)
    assert around.plan(start, goal).length > 17.0
    assert blocked_cells(occupancy, lethal=60).sum() == 64


def test_bad_input_is_named():
    occupancy = np.zeros((8, 8), dtype=np.int8)
    leaves = abstraction_of(occupancy, D=0.0).leaves
    with pytest.raises(InputError, match='plan_lethal'):
        LeafGraph.build(leaves, occupancy, lethal=0)
    with pytest.raises(InputError, match=r'shape \(8, 8\)'):
        LeafGraph.build(leaves, np.zeros((8, 9), dtype=np.int8))
    with pytest.raises(InputError, match='-1..100'):
        LeafGraph.build(leaves, np.full((8, 8), 101))
    graph = LeafGraph.build(leaves, occupancy)
    with pytest.raises(InputError, match='tolerance'):
        graph.plan((1, 1), (2, 2), tolerance=-1.0)
    with pytest.raises(InputError, match='goal'):
        graph.plan((1, 1), (2, float('nan')))
