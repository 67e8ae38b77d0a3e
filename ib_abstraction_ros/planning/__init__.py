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

Vertices (eq. pieces).  The vertices V are rectangles of free cells, each inside one leaf:
a leaf of free space is one vertex, its box clipped to the map; the free cells of a leaf
that holds blocked cells are cut into a few rectangles, the rows' runs of free cells joined
down the rows while their columns agree, or the same along the columns, whichever cut has
the least perimeter (a wall along the rows, cut by rows, would leave strips a cell thick
whose gates are points). |V| follows the number of leaves, so the budget sets the size of
the graph, and every vertex is convex: a straight way between two of its points touches
only its own cells. This is what the graph precomputes once, at build, that
a query would otherwise search for on the fine grid (as HPA* does inside its clusters).

Gates (eq. gate).  Two vertices that share a side share one segment of it; their gate runs
along that segment from the middle of its first unit piece to the middle of its last, so
that every cell beside a gate belongs to one of the two and a path through a gate's end
keeps half a cell off the segment's ends. The gates are the edges; the portal of a gate is
its middle.

Route (eqs. route, crossing, cost).  A* over the vertices: a vertex u is entered at a point
q (the start in the start's vertex) and left to the point c of one of its gates that
minimises |q - c| + |c - goal|, at the cost r |q - c| (1 + lambda o_u), with r the
resolution, o_u the mean occupancy / 100 of u's cells (unknown ones count as 50) and lambda
the occupancy weight; the goal is reached straight from its vertex's entry. The heuristic,
the least 1 + lambda o times the straight distance to the goal, is admissible and never
falls along an arc, so the search is goal-directed and settles a vertex once, in compiled
code. A route exists exactly where the free cells connect.

Corridor and funnel (eqs. corridor, funnel).  The route's gates, each seen from the vertex
it leaves, bound a corridor of convex vertices; the funnel algorithm pulls the path taut
through them: the shortest polyline inside the corridor, which bends at gate ends, beside
the corners of walls. Where the route enters and leaves a vertex on one side of its
rectangle and the way along that side would touch a blocked cell beyond it, a point half
a cell inside is a gate of its own. Every segment of the funnel's polyline then lies in
the corridor and touches only its cells.

Taut (eq. taut).  String pulling then joins each corner to the farthest of the next ones
that it sees: the straight segment between them touches only free cells of no higher
weight than the route's costliest vertex, so a shortcut crosses no blocked cell and no
costlier space than the route. The path is checked against the blocked cells once more
before it is returned.

A query touches no fine cell beyond those its path's segments cross: its cost follows the
route's vertices, and a coarse budget answers as fast as a fine one.
"""

from .geometry import blocked_cells, grid_graph, route_of, segments_clear, string_pull
from .graph import Gates, LeafGraph, Plan, warm_up
from .kernels import funnel

__all__ = ['blocked_cells', 'funnel', 'Gates', 'grid_graph', 'LeafGraph', 'Plan', 'route_of',
           'segments_clear', 'string_pull', 'warm_up']
