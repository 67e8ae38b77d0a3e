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
Planning benchmark: the abstraction's leaf graph against compiled grid A*, the grid and uniform.

``python benchmarks/planning.py [--pairs 100] [--doc docs/results/planning.md]`` from the checkout,
with the ``bench`` extra (``pip install '.[bench]'``: pyastar2d and matplotlib).

On each map, seeded random start/goal pairs of free cells are planned, in one run, by

- ``astar``: pyastar2d, a C++ A* on the full grid, 8-connected, the planner a user would run
  instead (as nav2's Smac 2D); its steps all cost one cell and it cuts corners, so its paths
  are neither any-angle nor clear of corners;
- ``grid``: 8-connected Dijkstra on the full grid (scipy.sparse.csgraph), no corner cutting,
  single-source to every cell, as nav2's NavFn; its path lengths are the optimum every
  ratio is against;
- ``ib``: :class:`~ib_abstraction_ros.planning.LeafGraph` on the exact abstraction at
  ``max_leaves`` 5,000 and 20,000, at relevance floors D_hat = share x I(X;Y), and at
  ``max_leaves`` equal to each uniform grid's vertex count;
- ``uniform``: 8-connected Dijkstra on the grid downsampled 2, 4, 8 and 16 times, a block
  blocked when its worst cell is (as nav2 Smac's ``downsample_costmap``), the path through
  block centres string-pulled on the fine grid.

A cell is blocked at occupancy >= 65 or unknown. Reported per planner: graph vertices, solve
and graph build seconds, the median, mean, 99th percentile and largest query milliseconds,
the speedup of the median and of the mean over ``astar``, success (a route found where the
grid has one), the mean and largest path length over the grid optimum, and paths that touch
a blocked cell. The table goes to a doc page stamped with commit, date and CPU, the figure
(length ratio, success and query time against vertices) beside it.
"""

import argparse
from dataclasses import dataclass
import gc
import math
from pathlib import Path
import platform
import sys
import time

from ib_abstraction_ros.maps import load_map, occupancy_to_probability
from ib_abstraction_ros.planning import blocked_cells, grid_graph, LeafGraph, segments_clear
from ib_abstraction_ros.planning import route_of, string_pull, warm_up
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import floorplan, SCENARIO_RESOLUTION
from ib_abstraction_ros.solvers import solve
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
import numpy as np
import pyastar2d
from scipy.sparse.csgraph import dijkstra

ROOT = Path(__file__).resolve().parent.parent
MAPS = ('tb3_sandbox', 'depot', 'warehouse', 'floorplan-2048')
LEAF_BUDGETS = (5000, 20000)
SHARES = (0.5, 0.9, 0.99, 0.999)
FACTORS = (2, 4, 8, 16)
LETHAL = 65


METHOD = ' '.join([
    'Run from the checkout with the `bench` extra: `python benchmarks/planning.py` (options:',
    '`--pairs`, `--maps`, `--time-limit`, `--doc`). Every planner plans the same pairs of free',
    'cell centres in the same run, one after another on one core. `astar` is pyastar2d, a',
    'C++ A* over the full grid, 8-connected: the compiled peer, as nav2 Smac 2D; every step,',
    'diagonal or not, costs it one cell, so the route it finds is not the shortest one and its',
    'lengths run above the optimum, and it cuts corners, so its paths touch blocked corners.',
    '`grid` is 8-connected Dijkstra on the full grid without corner',
    'cutting, single-source to every cell like nav2 NavFn, and its lengths are the optimum',
    'the ratios are against. `uniform` downsamples the grid, a block blocked when its worst',
    'cell is, as nav2 Smac does, and string-pulls the route on the fine grid. `ib` is',
    '`planning.LeafGraph` on the exact abstraction, at `max_leaves` 5,000 and 20,000, at',
    'relevance floors D_hat = share x I(X;Y) and at `max_leaves` equal to the vertex count of',
    'each uniform grid. A cell is blocked at occupancy >= 65 or unknown. Vertices are those',
    'of the graph: for `ib`, the free rectangles of the leaves, a leaf that holds blocked',
    'cells cut into a few. A query is the whole call: for `ib` the A* over the vertices, the',
    "funnel and string pulling in compiled code; for `grid` and `uniform` scipy's Dijkstra,",
    'the path and its smoothing. Times are per query in milliseconds, "x A*" the A* median',
    "(mean) over the planner's median (mean). Success is the share of the pairs the grid",
    'connects that the planner connects; crossings count the paths that touch a blocked cell,',
    'checked on the fine grid. Each planner runs its pairs with the garbage collector paused',
    "(after a collection), so that no pause of it lands in one planner's queries. A uniform",
    'grid without a free block is left out of the figure.',
])


@dataclass
class Row:
    """One planner on one map."""

    name: str
    planner: str
    budget: str
    leaves: int | None
    vertices: int
    status: str
    share: float | None
    solve_seconds: float | None
    graph_seconds: float
    query_ms: np.ndarray
    success: float
    ratio_mean: float
    ratio_max: float
    crossings: int
    false_routes: int

    @property
    def median_ms(self) -> float:
        """Return the median query time."""
        return float(np.median(self.query_ms))

    @property
    def mean_ms(self) -> float:
        """Return the mean query time."""
        return float(np.mean(self.query_ms))


def load(name: str) -> tuple[np.ndarray, float, tuple]:
    """Return a benchmark map's occupancy, resolution and origin."""
    if name == 'floorplan-2048':
        return floorplan(2048), SCENARIO_RESOLUTION, (0.0, 0.0, 0.0)
    map_data = load_map(Path('/work/shared/maps') / f'{name}.yaml')
    return map_data.occupancy, map_data.resolution, map_data.origin


class GridPlanner:
    """8-connected Dijkstra on the full grid, or on a worst-cell downsampled grid."""

    def __init__(self, blocked: np.ndarray, resolution: float, factor: int = 1) -> None:
        started = time.perf_counter()
        height, width = blocked.shape
        rows, cols = -(-height // factor), -(-width // factor)
        padded = np.zeros((rows * factor, cols * factor), dtype=bool)
        padded[:height, :width] = blocked
        worst = padded.reshape(rows, factor, cols, factor).any(axis=(1, 3))
        self.factor, self.blocked, self.resolution = factor, blocked, resolution
        self.graph, self.ids = grid_graph(~worst, resolution * factor)
        cells = np.argwhere(~worst)
        # Centres of the blocks' parts inside the map, (x, y) in fine cells.
        bottom = np.minimum((cells + 1) * factor, (height, width))
        self.centre = np.stack([cells[:, 1] * factor + bottom[:, 1],
                                cells[:, 0] * factor + bottom[:, 0]], axis=1) / 2.0
        self.vertices = int(cells.shape[0])
        self.seconds = time.perf_counter() - started

    def plan(self, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray | None, float]:
        """Return the path in fine cells (None without a route) and the query seconds."""
        started = time.perf_counter()
        source = self.ids[int(start[1]) // self.factor, int(start[0]) // self.factor]
        target = self.ids[int(goal[1]) // self.factor, int(goal[0]) // self.factor]
        if source < 0 or target < 0:
            return None, time.perf_counter() - started
        distance, predecessor = dijkstra(self.graph, indices=source, return_predecessors=True)
        if not np.isfinite(distance[target]):
            return None, time.perf_counter() - started
        corners = self.centre[route_of(predecessor, source, target)]
        if self.factor == 1:
            points = corners
        else:
            points = np.concatenate([start[None], corners[1:-1], goal[None]])
            points = string_pull(lambda a, b: segments_clear(self.blocked, a, b), points)
        return points, time.perf_counter() - started


class AStarPlanner:
    """pyastar2d's compiled A* on the full grid: unit weights, blocked cells infinite."""

    def __init__(self, blocked: np.ndarray) -> None:
        started = time.perf_counter()
        self.weights = np.where(blocked, np.inf, 1.0).astype(np.float32)
        self.vertices = int((~blocked).sum())
        self.seconds = time.perf_counter() - started

    def plan(self, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray | None, float]:
        """Return the path of cell centres (None without a route) and the query seconds."""
        started = time.perf_counter()
        path = pyastar2d.astar_path(self.weights, (int(start[1]), int(start[0])),
                                    (int(goal[1]), int(goal[0])), allow_diagonal=True)
        seconds = time.perf_counter() - started
        return (None if path is None else path[:, ::-1] + 0.5), seconds


def timed(plan, pairs) -> list:
    """Plan every pair, the garbage collector's pass made before and paused during."""
    gc.collect()
    gc.disable()
    try:
        return [plan(start, goal) for start, goal in pairs]
    finally:
        gc.enable()


def length(points: np.ndarray, resolution: float) -> float:
    """Return the length of a polyline in fine cells, in metres."""
    return float(np.hypot(*np.diff(points, axis=0).T).sum()) * resolution


def evaluate(name: str, planner: str, budget: str, plans: list, optimum: np.ndarray,
             blocked: np.ndarray, resolution: float, vertices: int, graph_seconds: float,
             **extra) -> Row:
    """Score the plans of one planner against the full grid."""
    found = np.array([points is not None for points, _ in plans])
    reachable = np.isfinite(optimum)
    lengths = np.array([length(points, resolution) if points is not None else np.nan
                        for points, _ in plans])
    both = found & reachable
    ratio = lengths[both] / np.maximum(optimum[both], 1e-12)
    crossings = sum(not segments_clear(blocked, points[:-1], points[1:]).all()
                    for points, _ in plans if points is not None and len(points) > 1)
    return Row(name=name, planner=planner, budget=budget, vertices=vertices,
               graph_seconds=graph_seconds,
               query_ms=1e3 * np.array([seconds for _, seconds in plans]),
               success=float(both.sum() / max(reachable.sum(), 1)),
               ratio_mean=float(ratio.mean()) if ratio.size else math.nan,
               ratio_max=float(ratio.max()) if ratio.size else math.nan,
               crossings=int(crossings), false_routes=int((found & ~reachable).sum()),
               **{'leaves': None, 'status': '', 'share': None, 'solve_seconds': None,
                  **extra})


def ib_row(name, budget_label, tree, occupancy, resolution, pairs_metres, optimum, blocked,
           time_limit, **budget) -> Row:
    """Solve one budget, build its leaf graph and plan every pair."""
    started = time.perf_counter()
    result = solve(tree, time_limit=time_limit, **budget)
    solve_seconds = time.perf_counter() - started
    graph = LeafGraph.build(result.leaves, occupancy, resolution=resolution, lethal=LETHAL)
    plans = [(graph.to_cells(plan.poses) if plan.found else None, plan.seconds)
             for plan in timed(graph.plan, pairs_metres)]
    return evaluate(name, 'ib', budget_label, plans, optimum, blocked, resolution,
                    graph.num_vertices, graph.seconds, leaves=len(result.leaves),
                    status=result.status, share=result.I_Y / tree.I_XY if tree.I_XY else 1.0,
                    solve_seconds=solve_seconds)


def run_map(name: str, count: int, seed: int, time_limit: float, log) -> tuple[list[Row], int]:
    """Benchmark every planner on one map; return the rows and the map's cells."""
    occupancy, resolution, _ = load(name)
    blocked = blocked_cells(occupancy, LETHAL)
    rng = np.random.default_rng(seed)
    free = np.argwhere(~blocked)
    chosen = free[rng.integers(len(free), size=(count, 2))]
    # (x, y) cell centres; the planners see metres from a zero origin.
    pairs_cells = chosen[:, :, ::-1] + 0.5
    pairs_metres = pairs_cells * resolution
    rows = []
    full = GridPlanner(blocked, resolution)
    plans = timed(full.plan, pairs_cells)
    optimum = np.array([length(points, resolution) if points is not None else np.inf
                        for points, _ in plans])
    rows.append(evaluate(name, 'grid', '1x', plans, optimum, blocked, resolution,
                         full.vertices, full.seconds))
    log(rows[-1])
    astar = AStarPlanner(blocked)
    rows.append(evaluate(name, 'astar', '1x', timed(astar.plan, pairs_cells), optimum,
                         blocked, resolution, astar.vertices, astar.seconds))
    log(rows[-1])
    uniform_vertices = []
    for factor in FACTORS:
        planner = GridPlanner(blocked, resolution, factor)
        plans = timed(planner.plan, pairs_cells)
        rows.append(evaluate(name, 'uniform', f'{factor}x', plans, optimum, blocked,
                             resolution, planner.vertices, planner.seconds))
        uniform_vertices.append(planner.vertices)
        log(rows[-1])
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    budgets = [(f'max_leaves {leaves}', {'max_leaves': leaves}) for leaves in LEAF_BUDGETS]
    budgets += [(f'D_hat {share:g} I', {'D_hat': share * tree.I_XY}) for share in SHARES]
    # A uniform grid without a free block is matched by the root alone.
    budgets += [(f'max_leaves {max(vertices, 1)} (={factor}x)', {'max_leaves': max(vertices, 1)})
                for factor, vertices in zip(FACTORS, uniform_vertices)]
    for label, budget in budgets:
        rows.append(ib_row(name, label, tree, occupancy, resolution, pairs_metres, optimum,
                           blocked, time_limit, **budget))
        log(rows[-1])
    return rows, int(occupancy.size)


def fmt(value, spec: str) -> str:
    """Format a value, '-' for None or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return '-'
    return format(value, spec)


def table(rows: list[Row]) -> list[str]:
    """Return the Markdown table of the rows."""
    lines = ['| map | planner | budget | I(T;Y) share | leaves | vertices | status | '
             'solve s | graph s | query ms median / mean / p99 / max | x A* median / mean | '
             'success | length ratio mean / max | crossings |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    peers = {row.name: row for row in rows if row.planner == 'astar'}
    for row in rows:
        peer = peers[row.name]
        times = row.query_ms
        lines.append(
            f'| {row.name} | {row.planner} | {row.budget} | {fmt(row.share, ".4f")} | '
            f'{fmt(row.leaves, ",")} | {row.vertices:,} | {row.status or "-"} | '
            f'{fmt(row.solve_seconds, ".2f")} | {row.graph_seconds:.3f} | '
            f'{np.median(times):.2f} / {times.mean():.2f} / {np.percentile(times, 99):.2f} / '
            f'{times.max():.2f} | {speedup(peer, row, "median")} / {speedup(peer, row, "mean")}'
            f' | {100 * row.success:.0f}% | {fmt(row.ratio_mean, ".3f")} / '
            f'{fmt(row.ratio_max, ".3f")} | {row.crossings} |')
    return lines


def speedup(peer: Row, row: Row, statistic: str) -> str:
    """Return the peer's median or mean query time over the row's, as '12.3x'."""
    ours = getattr(row, f'{statistic}_ms')
    return f'{getattr(peer, f"{statistic}_ms") / max(ours, 1e-9):.1f}x'


def targets(rows: list[Row], cells: dict[str, int]) -> list[str]:
    """Check the issue's targets on the rows."""
    ib = [row for row in rows if row.planner == 'ib']
    peers = {row.name: row for row in rows if row.planner == 'astar'}
    crossings = sum(row.crossings for row in ib)
    false_routes = sum(row.false_routes for row in ib)
    missed = sum(row.success < 1 for row in ib)
    lines = [f'- Crossings of a blocked (lethal or unknown) cell by any IB path: **{crossings}**'
             f' (target 0); IB routes where the grid has none: {false_routes}; IB rows that '
             f'miss a pair the grid connects: {missed} (targets 0). A* (which cuts corners) '
             f'crossed in {sum(row.crossings for row in peers.values())} paths.']
    for budget, floor in (('max_leaves 5000', 10.0), ('max_leaves 20000', 10.0),
                          ('D_hat 0.99 I', 5.0)):
        for row in (row for row in ib if row.budget == budget and cells[row.name] >= 10 ** 6):
            peer = peers[row.name]
            median, mean = (getattr(peer, f'{s}_ms') / getattr(row, f'{s}_ms')
                            for s in ('median', 'mean'))
            verdict = 'met' if min(median, mean) >= floor else 'NOT met'
            lines.append(f'- {row.name} ({cells[row.name]:,} cells), {budget} ({row.vertices:,} '
                         f'vertices): {median:.1f}x the A* median, {mean:.1f}x its mean '
                         f'(target >= {floor:g}x): {verdict}.')
    small = [row for row in ib if row.leaves is not None and row.leaves <= 20000]
    worst = max(small, key=lambda row: row.query_ms.max())
    lines.append(f'- Worst query at <= 20,000 leaves: {worst.query_ms.max():.2f} ms '
                 f'({worst.name}, {worst.budget}; target <= 5 ms).')
    for label, chosen in (('max_leaves 5000 and 20000 and D_hat 0.99',
                           [row for row in ib if row.budget in ('max_leaves 5000',
                                                                'max_leaves 20000',
                                                                'D_hat 0.99 I')]),
                          ('every IB row', ib)):
        worst_mean = max(chosen, key=lambda row: row.ratio_mean)
        worst_max = max(chosen, key=lambda row: row.ratio_max)
        lines.append(f'- Length over the 8-connected optimum, {label}: mean at most '
                     f'{worst_mean.ratio_mean:.3f} ({worst_mean.name}, {worst_mean.budget}; '
                     f'target <= 1.02), largest {worst_max.ratio_max:.3f} ({worst_max.name}, '
                     f'{worst_max.budget}; target <= 1.10).')
    for row in (row for row in ib if row.budget == 'max_leaves 20000'):
        lines.append(f'- Graph build, {row.name} at 20,000 leaves: {row.graph_seconds:.3f} s '
                     f'(target <= 0.5 s on warehouse).')
    for name in (name for name in peers if cells[name] < 10 ** 6):
        slowest = max((row for row in ib if row.name == name), key=lambda row: row.mean_ms)
        peer = peers[name]
        lines.append(f'- {name}: the slowest IB row ({slowest.budget}) runs at '
                     f'{peer.median_ms / slowest.median_ms:.1f}x the A* median and '
                     f'{peer.mean_ms / slowest.mean_ms:.1f}x its mean (target: no slower).')
    return lines


def figure(rows: list[Row], path: Path) -> None:
    """Plot length ratio, success and query time against vertices, per map."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    names = list(dict.fromkeys(row.name for row in rows))
    fig, axes = plt.subplots(3, len(names), figsize=(4 * len(names), 9.5), squeeze=False)
    for column, name in enumerate(names):
        for planner, style in (('ib', 'o-'), ('uniform', 's--')):
            chosen = sorted((row for row in rows if row.name == name and row.planner == planner
                             and row.vertices), key=lambda row: row.vertices)
            vertices = [row.vertices for row in chosen]
            axes[0, column].plot(vertices, [row.ratio_mean for row in chosen], style,
                                 label=planner)
            axes[1, column].plot(vertices, [100 * row.success for row in chosen], style,
                                 label=planner)
            axes[2, column].plot(vertices, [row.median_ms for row in chosen], style,
                                 label=planner)
        for planner, style in (('astar', 'r-'), ('grid', 'k:')):
            peer = next(row for row in rows if row.name == name and row.planner == planner)
            axes[2, column].axhline(peer.median_ms, color=style[0], linestyle=style[1:],
                                    label=f'{planner} (full grid)')
        axes[0, column].set_title(name)
        for row_index, label in ((0, 'length / grid optimum'), (1, 'success %'),
                                 (2, 'median query ms')):
            axes[row_index, column].set_xscale('log')
            axes[row_index, column].set_xlabel('graph vertices')
            axes[row_index, column].set_ylabel(label)
            axes[row_index, column].grid(True, alpha=0.3)
        axes[2, column].set_yscale('log')
        axes[0, column].legend()
        axes[2, column].legend(fontsize='small')
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def write_doc(rows: list[Row], cells: dict[str, int], doc: Path, figure_path: Path, command: str,
              measured: str, pairs: int, seconds: float) -> None:
    """Write the doc page: stamp, table, targets and figure."""
    setting = (f'Python {platform.python_version()}, NumPy {np.__version__}; {pairs} seeded '
               f'start/goal pairs per map, {seconds / 60:.1f} min in all.')
    write_page(doc, 'Planning benchmark: the leaf graph against grid A*', command, measured, [
        setting,
        '',
        METHOD,
        '',
        *table(rows),
        '',
        '## Targets',
        '',
        *targets(rows, cells),
        '',
        f'![length ratio, success and query time against vertices]({figure_path.name})',
    ])


def main(argv=None) -> int:
    """Run the benchmark and write the doc page and figure."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--maps', nargs='+', default=list(MAPS), choices=MAPS)
    parser.add_argument('--pairs', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--time-limit', type=float, default=60.0,
                        help='seconds each exact solve may take')
    parser.add_argument('--doc', type=Path, default=ROOT / 'docs' / 'results' / 'planning.md')
    args = parser.parse_args(argv)
    started, measured = time.perf_counter(), stamp(ROOT)

    def log(row: Row) -> None:
        print(f'{row.name:>15} {row.planner:>8} {row.budget:>26} V {row.vertices:>9,} '
              f'solve {fmt(row.solve_seconds, ".2f")} s graph {row.graph_seconds:.2f} s '
              f'{row.status:>10} query median {row.median_ms:8.3f} mean {row.mean_ms:8.3f} '
              f'max {row.query_ms.max():8.3f} ms success {100 * row.success:5.1f}% '
              f'ratio {fmt(row.ratio_mean, ".3f")} crossings {row.crossings}', flush=True)

    warm_up()
    rows, cells = [], {}
    for name in args.maps:
        map_rows, cells[name] = run_map(name, args.pairs, args.seed, args.time_limit, log)
        rows += map_rows
    figure_path = args.doc.with_suffix('.png')
    figure_path.parent.mkdir(parents=True, exist_ok=True)
    figure(rows, figure_path)
    write_doc(rows, cells, args.doc, figure_path,
              command_line('python benchmarks/planning.py', argv), measured, args.pairs,
              time.perf_counter() - started)
    print(f'wrote {args.doc} and {figure_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
