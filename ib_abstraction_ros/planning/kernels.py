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
The compiled loops of a query (numba): A* over the vertices, the corridor and the funnel.

Each kernel works on arrays in cell units, a graph's in a :class:`GraphArrays` record and a
query's ends in a :class:`Query`, and releases the GIL, so that concurrent queries run side by
side. They are compiled once and cached beside the package (or in the user's numba cache
where that is not writable).
"""

from typing import NamedTuple

import numba
import numpy as np

__all__ = ['corridor', 'funnel', 'GraphArrays', 'plan_path', 'pull_taut', 'Query',
           'route_astar', 'segments_touch']

# Slack of the cell tests: a segment within it of a cell's side touches the cell.
TOUCH = 1e-9

_KERNEL = {'cache': True, 'nogil': True}


class GraphArrays(NamedTuple):
    """
    The arrays of a leaf graph that a query reads, in cell units: the graph's own, not copies.

    Attributes
    ----------
    tail, head, axis, line, low, high, indptr, of_vertex : numpy.ndarray
        The gates, as the fields of the same names of ``planning.Gates``.
    box : numpy.ndarray of int64
        (n, 4) every vertex's rectangle: first row, first column, end row, end column.
    weight : numpy.ndarray
        (n,) every vertex's weight, eq. (cost).
    cheapest : float
        The least weight, the heuristic's factor of eq. (route).
    blocked : numpy.ndarray of bool
        (H, W), the cells a path may not touch.
    cell_weight : numpy.ndarray of float32
        (H, W), the weight of every free cell's vertex, inf on blocked cells.

    """

    tail: np.ndarray
    head: np.ndarray
    axis: np.ndarray
    line: np.ndarray
    low: np.ndarray
    high: np.ndarray
    indptr: np.ndarray
    of_vertex: np.ndarray
    box: np.ndarray
    weight: np.ndarray
    cheapest: float
    blocked: np.ndarray
    cell_weight: np.ndarray


class Query(NamedTuple):
    """
    The ends of one query, in cell units.

    Attributes
    ----------
    source, target : int
        The vertices of the start and of the goal, of one component.
    start, goal : numpy.ndarray
        (2,) the points (x, y).

    """

    source: int
    target: int
    start: np.ndarray
    goal: np.ndarray


@numba.njit(**_KERNEL)
def plan_path(graph, query, window):
    """
    Return the path of a query between two points of one component, eqs. (route)-(taut).

    The route's gates by :func:`route_astar`, the corridor through them, the funnel's
    polyline, pulled taut twice, joining up to ``window`` corners ahead, among cells of no
    higher weight than the route's costliest vertex. ``graph`` is a :class:`GraphArrays`,
    ``query`` a :class:`Query`, as for the kernels it calls. Returns the corners, the route's
    vertices and whether the corners' segments touch no blocked cell, as they never should.
    """
    route = route_astar(graph, query)
    left, right, vertices = corridor(route, graph, query)
    limit = np.float32(graph.weight[vertices].max())
    corners = funnel(left, right)[1]
    for _ in range(2):
        corners = pull_taut(corners, graph.cell_weight, limit, window)
    clear = not segments_touch(graph.blocked, 0, corners[:-1], corners[1:]).any()
    return corners, vertices, clear


@numba.njit(**_KERNEL)
def route_astar(graph, query):
    """
    Return the gates of a route from the start to the goal, eq. (route), by A*.

    A vertex is entered at a point, the start for the start's vertex, and left straight to
    a point c of one of its gates, at |q - c| times its weight, where c is the point of the
    gate that minimises |q - c| + |c - goal| (eq. crossing); the next vertex is entered
    there, and the goal is reached straight from its vertex's entry. Each vertex is settled
    once, with the entry of its least cost. The heuristic, ``cheapest`` (the least weight)
    times the straight distance from the entry to the goal, never overestimates the cost
    left and never falls along an arc: in open space the search runs along the straight
    line to the goal, and it widens only where walls make it bend.

    Returns the gates crossed, in order: empty without a route, or where it stays in the
    start's vertex.
    """
    # The records' fields are read once: a field read in the loop costs a query some 2%.
    indptr, of_vertex, tail, head = graph.indptr, graph.of_vertex, graph.tail, graph.head
    axis, line, low, high = graph.axis, graph.line, graph.low, graph.high
    weight, cheapest = graph.weight, graph.cheapest
    source, target, start, goal = query.source, query.target, query.start, query.goal
    count = weight.shape[0]
    goal_node = count
    cost = np.full(count + 1, np.inf)
    parent = np.empty(count + 1, dtype=np.int64)
    through = np.empty(count + 1, dtype=np.int64)
    entry = np.empty((count + 1, 2))
    settled = np.zeros(count + 1, dtype=np.bool_)
    # A push relaxes an arc out of a settled vertex, once each, or reaches the goal.
    keys = np.empty(of_vertex.shape[0] + 2)
    items = np.empty(keys.shape[0], dtype=np.int64)
    cost[source], entry[source] = 0.0, start
    size = _push(keys, items, 0, 0.0, source)
    while size > 0:
        node, size = _pop(keys, items, size)
        if settled[node]:
            continue
        settled[node] = True
        if node == goal_node:
            break
        here_x, here_y = entry[node, 0], entry[node, 1]
        if node == target:
            step = cost[node] + _norm(goal[0] - here_x, goal[1] - here_y) * weight[node]
            if step < cost[goal_node]:
                cost[goal_node], parent[goal_node] = step, node
                size = _push(keys, items, size, step, goal_node)
        for slot in range(indptr[node], indptr[node + 1]):
            gate = of_vertex[slot]
            other = head[gate] if tail[gate] == node else tail[gate]
            if settled[other]:
                continue
            cross_x, cross_y = _crossing(axis[gate], line[gate], low[gate], high[gate],
                                         here_x, here_y, goal[0], goal[1])
            step = cost[node] + _norm(cross_x - here_x, cross_y - here_y) * weight[node]
            if step < cost[other]:
                cost[other], parent[other], through[other] = step, node, gate
                entry[other, 0], entry[other, 1] = cross_x, cross_y
                guess = cheapest * _norm(cross_x - goal[0], cross_y - goal[1])
                size = _push(keys, items, size, step + guess, other)
    if not settled[goal_node]:
        return np.zeros(0, dtype=np.int64)
    steps = 0
    node = parent[goal_node]
    while node != source:
        steps += 1
        node = parent[node]
    route = np.empty(steps, dtype=np.int64)
    node = parent[goal_node]
    for index in range(steps - 1, -1, -1):
        route[index] = through[node]
        node = parent[node]
    return route


@numba.njit(inline='always', **_KERNEL)
def _crossing(axis, line, low, high, from_x, from_y, to_x, to_y):
    """
    Return the point c of a gate that minimises |from - c| + |c - to|, eq. (crossing).

    It is where the straight way from ``from`` to ``to`` (mirrored across the gate's line
    when both lie on one side) meets the line, moved onto the gate: the sum is convex
    along the line, so the nearest point of the gate to that meeting is the least.
    """
    if axis == 0:
        normal_from, normal_to, along_from, along_to = from_x, to_x, from_y, to_y
    else:
        normal_from, normal_to, along_from, along_to = from_y, to_y, from_x, to_x
    gap_from, gap_to = normal_from - line, normal_to - line
    if gap_from * gap_to > 0:
        gap_to = -gap_to
    span = gap_from - gap_to
    along = along_from if span == 0 else along_from + (along_to - along_from) * gap_from / span
    along = min(max(along, low), high)
    return (line, along) if axis == 0 else (along, line)


@numba.njit(inline='always', **_KERNEL)
def _norm(x, y):
    """Return sqrt(x^2 + y^2); np.hypot's care for overflow costs a query a third."""
    return np.sqrt(x * x + y * y)


@numba.njit(inline='always', **_KERNEL)
def _push(keys, items, size, key, item):
    """Push an item on a binary min-heap of keys; return the new size."""
    index = size
    while index > 0:
        up = (index - 1) >> 1
        if keys[up] <= key:
            break
        keys[index], items[index] = keys[up], items[up]
        index = up
    keys[index], items[index] = key, item
    return size + 1


@numba.njit(inline='always', **_KERNEL)
def _pop(keys, items, size):
    """Pop the item of the least key from a binary min-heap."""
    top = items[0]
    size -= 1
    key, item = keys[size], items[size]
    index = 0
    while True:
        child = 2 * index + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= key:
            break
        keys[index], items[index] = keys[child], items[child]
        index = child
    keys[index], items[index] = key, item
    return top, size


@numba.njit(**_KERNEL)
def corridor(route, graph, query):
    """
    Return the funnel's gates along a route, eq. (corridor), and its vertices.

    Gate i of the route is seen from the vertex it leaves: its (left, right) ends as seen
    going through it. Where a vertex is entered and left on one side of its rectangle and
    the way along that side between the two touches a blocked cell beyond it, a point half
    a cell inside, between the two, is a gate of its own. The start and the goal are gates
    of one point.

    Returns the (m, 2) left and right ends and the (k + 1,) vertices, start to goal.
    """
    left, right, vertices, stop_axis, stop_line = _oriented(route, graph, query)
    inner, after = _inner_points(left, right, vertices, stop_axis, stop_line, graph.box,
                                 graph.blocked)
    if inner.shape[0] == 0:
        return left, right, vertices
    out_left = np.empty((left.shape[0] + inner.shape[0], 2))
    out_right = np.empty((left.shape[0] + inner.shape[0], 2))
    position, pending = 0, 0
    for index in range(left.shape[0]):
        out_left[position], out_right[position] = left[index], right[index]
        position += 1
        if pending < inner.shape[0] and after[pending] == index:
            out_left[position], out_right[position] = inner[pending], inner[pending]
            position += 1
            pending += 1
    return out_left, out_right, vertices


@numba.njit(**_KERNEL)
def _oriented(route, graph, query):
    """
    Return the route's stops, each as (left, right) ends seen going through it.

    Stop 0 is the start, stop i the route's gate i - 1, the last the goal; also the vertices
    from the start's to the goal's, and each stop's line (its axis, -1 for a point, and its
    coordinate).
    """
    tail, head, axis, line, low, high = (graph.tail, graph.head, graph.axis, graph.line,
                                         graph.low, graph.high)
    source, start, goal = query.source, query.start, query.goal
    steps = route.shape[0]
    vertices = np.empty(steps + 1, dtype=np.int64)
    vertices[0] = source
    stop_axis = np.full(steps + 2, -1, dtype=np.int64)
    stop_line = np.zeros(steps + 2)
    left = np.empty((steps + 2, 2))
    right = np.empty((steps + 2, 2))
    left[0], right[0] = start, start
    left[steps + 1], right[steps + 1] = goal, goal
    for index in range(steps):
        gate = route[index]
        forward = tail[gate] == vertices[index]
        vertices[index + 1] = head[gate] if forward else tail[gate]
        stop_axis[index + 1], stop_line[index + 1] = axis[gate], line[gate]
        normal, along = axis[gate], 1 - axis[gate]
        # Vertical gates (axis 0) have the tail on the left: going right, left is up.
        # Horizontal ones have it below: going up, left is towards -x.
        upper_first = forward == (axis[gate] == 0)
        left[index + 1, normal] = right[index + 1, normal] = line[gate]
        left[index + 1, along] = high[gate] if upper_first else low[gate]
        right[index + 1, along] = low[gate] if upper_first else high[gate]
    return left, right, vertices, stop_axis, stop_line


@numba.njit(**_KERNEL)
def _inner_points(left, right, vertices, stop_axis, stop_line, box, blocked):
    """
    Return the points half a cell inside the vertices entered and left on one side.

    Vertex i lies between stops i and i + 1. Where both are on one side's line of its box and
    the way along that line between them touches a blocked cell, the point half a cell in,
    between them, comes after stop i. Returns the points and the stops they come after.
    """
    inner = np.empty((vertices.shape[0], 2))
    after = np.empty(vertices.shape[0], dtype=np.int64)
    count = 0
    for index in range(vertices.shape[0]):
        top, first_col, bottom, end_col = box[vertices[index]]
        for side_axis, side, inward in ((0, first_col, 0.5), (0, end_col, -0.5),
                                        (1, top, 0.5), (1, bottom, -0.5)):
            if not (_on_side(stop_axis[index], stop_line[index], left[index], side_axis, side)
                    and _on_side(stop_axis[index + 1], stop_line[index + 1], left[index + 1],
                                 side_axis, side)):
                continue
            along = 1 - side_axis
            gap_low = min(max(left[index, along], right[index, along]),
                          max(left[index + 1, along], right[index + 1, along]))
            gap_high = max(min(left[index, along], right[index, along]),
                           min(left[index + 1, along], right[index + 1, along]))
            if side_axis == 0:
                beyond = _touches(blocked, 0, side, gap_low, side, gap_high)
            else:
                beyond = _touches(blocked, 0, gap_low, side, gap_high, side)
            if beyond:
                span = (first_col, end_col) if along == 0 else (top, bottom)
                inner[count, side_axis] = side + inward
                inner[count, along] = min(max(0.5 * (gap_low + gap_high), span[0] + 0.5),
                                          span[1] - 0.5)
                after[count] = index
                count += 1
            break
    return inner[:count].copy(), after[:count].copy()


@numba.njit(**_KERNEL)
def _on_side(stop_axis, stop_line, point, side_axis, side):
    """Whether a stop (a gate on a line, or a point for axis -1) lies on a side's line."""
    if stop_axis < 0:
        return point[side_axis] == side
    return stop_axis == side_axis and stop_line == side


@numba.njit(**_KERNEL)
def funnel(left, right):
    """
    Return the shortest polyline through a sequence of gates, eq. (funnel).

    Gate i is the segment from left[i] to right[i], its ends named as seen going through
    it; the first and last gates are points. The polyline is pulled taut like a string: from
    its last corner, the apex, the gates ahead are seen inside a funnel between a left and a
    right ray, each narrowed to a gate's end while that end lies inside. A gate end beyond
    the other ray makes that ray's end the next corner (the simple stupid funnel algorithm).
    Where the gates bound a convex corridor, no shorter polyline goes through them all.

    Parameters
    ----------
    left, right : numpy.ndarray
        (n, 2) ends (x, y) of the gates, n >= 2.

    Returns
    -------
    tuple of numpy.ndarray
        The (k,) gate of each corner, increasing, and the (k, 2) corners, each a gate end:
        the first gate's point first, the last one's last.

    """
    last = left.shape[0] - 1
    gates = np.empty(last + 1, dtype=np.int64)
    corners = np.empty((last + 1, 2))
    gates[0], corners[0] = 0, left[0]
    count = 1
    apex_x, apex_y = left[0, 0], left[0, 1]
    left_x, left_y, right_x, right_y = apex_x, apex_y, apex_x, apex_y
    left_gate = right_gate = 0
    gate = 1
    while gate <= last:
        new_right_x, new_right_y = right[gate, 0], right[gate, 1]
        new_left_x, new_left_y = left[gate, 0], left[gate, 1]
        corner = -1
        if _turn(apex_x, apex_y, right_x, right_y, new_right_x, new_right_y) >= 0:
            if (right_x == apex_x and right_y == apex_y) or \
                    _turn(apex_x, apex_y, left_x, left_y, new_right_x, new_right_y) < 0:
                right_x, right_y, right_gate = new_right_x, new_right_y, gate
            else:
                corner, apex_x, apex_y = left_gate, left_x, left_y
        if corner < 0 and _turn(apex_x, apex_y, left_x, left_y, new_left_x, new_left_y) <= 0:
            if (left_x == apex_x and left_y == apex_y) or \
                    _turn(apex_x, apex_y, right_x, right_y, new_left_x, new_left_y) > 0:
                left_x, left_y, left_gate = new_left_x, new_left_y, gate
            else:
                corner, apex_x, apex_y = right_gate, right_x, right_y
        if corner < 0:
            gate += 1
            continue
        gates[count], corners[count, 0], corners[count, 1] = corner, apex_x, apex_y
        count += 1
        left_x, left_y, right_x, right_y = apex_x, apex_y, apex_x, apex_y
        left_gate = right_gate = corner
        gate = corner + 1
    if gates[count - 1] != last:
        gates[count], corners[count] = last, left[last]
        count += 1
    return gates[:count].copy(), corners[:count].copy()


@numba.njit(**_KERNEL)
def _turn(apex_x, apex_y, end_x, end_y, x, y):
    """Return > 0 where (x, y) lies left of the ray from the apex through an end."""
    return (end_x - apex_x) * (y - apex_y) - (end_y - apex_y) * (x - apex_x)


@numba.njit(**_KERNEL)
def segments_touch(cost, limit, start, end):
    """
    Return, for each segment, whether it touches a cell of cost above a limit, or leaves.

    Cell (i, j) is the closed square [j, j + 1] x [i, i + 1]. A segment meets the columns
    ceil(x_min) - 1 .. floor(x_max); over column j it spans y in [y_a, y_b], so it meets rows
    ceil(y_a) - 1 .. floor(y_b) there, each within ``TOUCH``. ``cost`` is a blocked mask
    (limit 0) or a grid of cell weights, inf on blocked cells.
    """
    touches = np.zeros(start.shape[0], dtype=np.bool_)
    for index in range(start.shape[0]):
        touches[index] = _touches(cost, limit, start[index, 0], start[index, 1],
                                  end[index, 0], end[index, 1])
    return touches


@numba.njit(**_KERNEL)
def _touches(cost, limit, low_x, low_y, high_x, high_y):
    """Whether one segment touches a cell of cost above the limit, or leaves the map."""
    height, width = cost.shape
    if low_x > high_x:
        low_x, low_y, high_x, high_y = high_x, high_y, low_x, low_y
    run = high_x - low_x
    slope = (high_y - low_y) / run if run > 0 else 0.0
    for col in range(int(np.ceil(low_x - TOUCH)) - 1, int(np.floor(high_x + TOUCH)) + 1):
        if run > 0:
            y_a = low_y + (max(col, low_x) - low_x) * slope
            y_b = low_y + (min(col + 1, high_x) - low_x) * slope
        else:
            y_a, y_b = low_y, high_y
        for row in range(int(np.ceil(min(y_a, y_b) - TOUCH)) - 1,
                         int(np.floor(max(y_a, y_b) + TOUCH)) + 1):
            if not (0 <= row < height and 0 <= col < width) or cost[row, col] > limit:
                return True
    return False


@numba.njit(**_KERNEL)
def pull_taut(points, cost, limit, window):
    """
    Shorten a polyline: join each pose to the farthest of the next ``window`` it sees.

    A pose sees another where the segment between them touches no cell of cost above the
    limit (eq. taut); the next pose is always seen, as the polyline's segments are clear.
    """
    kept = np.empty(points.shape[0], dtype=np.int64)
    kept[0], count, current = 0, 1, 0
    last = points.shape[0] - 1
    while current < last:
        ahead = min(current + window, last)
        while ahead > current + 1 and _touches(cost, limit, points[current, 0],
                                               points[current, 1], points[ahead, 0],
                                               points[ahead, 1]):
            ahead -= 1
        kept[count], count, current = ahead, count + 1, ahead
    return points[kept[:count]]
