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
Shortest paths on the leaves of an abstraction, checked on the fine grid.

Blocked cells.  A cell x of the map is blocked when occupancy(x) >= ``lethal``, or when it is
unknown (-1) and unknown space is not allowed; space outside the map is blocked. Cells are
closed squares: a segment touches every cell it meets, a corner included.

Vertices (eq. components).  The vertices V are the side-connected components of the free
cells of each leaf: a leaf of free space is one vertex, a leaf that a wall cuts in two is
two, a leaf of blocked cells none. |V| is about the number of leaves, so the budget sets
the size of the graph; a leaf of mean occupancy 6 may hold a wall, and its vertex then
holds only the cells on one side.

Edges (eq. cost).  u ~ v when cells of u and v share a side; their shared boundary lies on
one side of a leaf, and the portal p_uv is the midpoint of its middle unit piece, between a
cell of u and a cell of v. The edge costs, in metres,

    w_uv = r (|c_u - p_uv| (1 + lambda o_u) + |p_uv - c_v| (1 + lambda o_v)),

with r the resolution, c the centroid of a vertex's cells, o in [0, 1) their mean
occupancy / 100 (unknown cells count as 50) and lambda the occupancy weight.

Route.  Dijkstra from the start's vertex gives the vertices u_0..u_k; the route runs from the
start through the portals to the goal, and the leg through u_i from its entry to its exit
is straight where that touches no blocked cell, and otherwise 8-connected Dijkstra over u_i's
cells (no corner cutting), which connects them as u_i is connected. Every piece then touches
only free cells. A route exists exactly where the free cells connect.

Gates (eq. gate).  The route may cross from u_i to u_i+1 anywhere on their gate: the gapless
run of unit pieces of their shared boundary that holds the portal, from the midpoint of its
first piece to that of its last. Every cell beside a gate belongs to u_i or u_i+1, so a
segment along it is clear, and a path through a gate's end keeps off the run's end.

Smoothing (eqs. funnel, taut).  The funnel algorithm pulls the route taut through its gates
(the start, the goal and a detour's cell centres are gates of one point): the shortest
polyline through them, which bends at gate ends, beside the corners of walls, rather than at
portal midpoints. It is exact where the route's vertices are convex, as free leaves are; a
funnel segment that is not clear, across a vertex that a wall makes non-convex, is replaced
by the route's poses between its ends. String pulling then joins each pose of the taut
polyline, which has a pose wherever it crosses a gate's line, to the farthest of the next
ones that it sees inside the corridor: the straight segment between them touches only cells
of the route's vertices and of their neighbours of no higher weight, so it crosses no blocked
cell and no costlier space than the route.
"""

from .geometry import blocked_cells, grid_graph, route_of, segments_clear, string_pull
from .graph import Gates, LeafGraph, Plan, warm_up
from .kernels import funnel

__all__ = ['blocked_cells', 'funnel', 'Gates', 'grid_graph', 'LeafGraph', 'Plan', 'route_of',
           'segments_clear', 'string_pull', 'warm_up']
