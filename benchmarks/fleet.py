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
Benchmark of many budgets on one map: ``python benchmarks/fleet.py``.

For N budgets on the same map it times the node's work for one map, as its solver process
does it (the tree and its gains, the tradeoff curve, a fallback tree and the MILP per budget,
the painted grids), side by side in one run: one solve of all N budgets on the one tree
(``budgets``), under the node's time limit T for them all and under N T, and N
single-budget solves, each building its own tree under T, as N nodes would. Messages and
processes are left out: they cost the same every way.
"""

import argparse
from pathlib import Path
import statistics
import sys
import time

from ib_abstraction_ros.maps import load_map
from ib_abstraction_ros.pipeline import map_tree
from ib_abstraction_ros.pipeline import PLANE_POINTS
from ib_abstraction_ros.pipeline import PLANE_SHARE
from ib_abstraction_ros.pipeline import Settings
from ib_abstraction_ros.pipeline import solve_map
from ib_abstraction_ros.plane import tradeoff_curve
from ib_abstraction_ros.scenarios import make_scenario
import numpy as np

__all__ = ['BUDGET_LADDER', 'COUNTS', 'fleet_rows', 'main']

# The first N of these rate budgets, in nats, are the N budgets of a row.
BUDGET_LADDER = (1.0, 3.0, 5.0, 2.0, 4.0)
COUNTS = (1, 3, 5)
# The nav2 maps lie beside the checkout, which the benchmark is run from.
MAPS = Path('..') / 'shared' / 'maps'


def _instances(maps: Path) -> list[tuple[str, np.ndarray]]:
    """Return the benchmark's maps: floorplan 512 and, when its file is there, depot."""
    instances = [('floorplan-512', make_scenario('floorplan', 512))]
    depot = maps / 'depot.yaml'
    if depot.exists():
        instances.append(('depot', load_map(depot).occupancy))
    return instances


def _run(occupancy: np.ndarray, settings) -> tuple[float, list]:
    """Solve a map as a solver process does; return the seconds and the final outcomes."""
    outcomes = []
    start = time.monotonic()
    solve_map(occupancy, settings, start,
              lambda final, outcome: outcomes.append(outcome) if final else None)
    return time.monotonic() - start, outcomes


def _shared_seconds(occupancy: np.ndarray, settings) -> tuple[float, float]:
    """Return the seconds the node takes to build a map's tree, and then its curve."""
    start = time.monotonic()
    tree, _ = map_tree(occupancy, settings)
    built = time.monotonic()
    tradeoff_curve(tree, PLANE_POINTS, start + PLANE_SHARE * settings.time_limit)
    return built - start, time.monotonic() - built


def _optimal(outcomes: list) -> int:
    """Return how many outcomes are optimal."""
    return sum(outcome.status == 'optimal' for outcome in outcomes)


def _same(first: list, second: list) -> bool:
    """Return whether two lists of outcomes keep the same I_Y, budget by budget."""
    return len(first) == len(second) and all(
        abs(a.I_Y - b.I_Y) <= 1e-9 * max(abs(b.I_Y), 1e-300) for a, b in zip(first, second))


def fleet_rows(instances=None, counts=COUNTS, repeat: int = 3,
               time_limit: float = 10.0) -> list[dict]:
    """
    Time N budgets on one tree against N single-budget solves, for each map and N.

    Parameters
    ----------
    instances : list of tuple, optional
        ``(name, occupancy)`` pairs; floorplan 512 and depot (when ``../shared/maps`` has
        it) by default.
    counts : iterable of int
        The numbers of budgets N, each at most ``len(BUDGET_LADDER)``.
    repeat : int
        Runs per row, alternating the two ways; the medians are reported.
    time_limit : float
        The node's time_limit in seconds: for all N budgets of the shared solve together,
        and for each single-budget solve.

    Returns
    -------
    list of dict
        One row per map and N: ``instance``, ``size`` (W x H), ``N``, ``budgets``,
        ``tree`` and ``curve`` (seconds to build the tree and its gains, and the tradeoff
        curve: what the budgets share), the median seconds
        ``shared`` (N budgets on one tree under T), ``shared_NT`` (the same under N T) and
        ``separate`` (N single-budget solves under T each), ``ratio`` (separate / shared)
        and ``ratio_NT`` (separate / shared_NT), ``optimal`` (budgets solved to optimality
        in the three ways) and ``same`` (whether shared_NT and separate kept the same I_Y at
        every budget).

    """
    if instances is None:
        instances = _instances(MAPS)
    rows = []
    for name, occupancy in instances:
        for count in counts:
            budgets = BUDGET_LADDER[:count]
            ways = {'shared': Settings(time_limit=time_limit, budgets=budgets),
                    'shared_NT': Settings(time_limit=time_limit * count, budgets=budgets)}
            times = {way: [] for way in (*ways, 'separate', 'tree', 'curve')}
            outcomes = {}
            for _ in range(repeat):
                for way, settings in ways.items():
                    seconds, outcomes[way] = _run(occupancy, settings)
                    times[way].append(seconds)
                start, outcomes['separate'] = time.monotonic(), []
                for budget in budgets:
                    separate = Settings(time_limit=time_limit, D=budget)
                    outcomes['separate'] += _run(occupancy, separate)[1]
                times['separate'].append(time.monotonic() - start)
                tree, curve = _shared_seconds(occupancy, ways['shared'])
                times['tree'].append(tree)
                times['curve'].append(curve)
            median = {way: statistics.median(seconds) for way, seconds in times.items()}
            rows.append({
                'instance': name, 'size': f'{occupancy.shape[1]}x{occupancy.shape[0]}',
                'N': count, 'budgets': list(budgets), **median,
                'ratio': median['separate'] / median['shared'],
                'ratio_NT': median['separate'] / median['shared_NT'],
                'optimal': tuple(_optimal(outcomes[way])
                                 for way in ('shared', 'shared_NT', 'separate')),
                'same': _same(outcomes['shared_NT'], outcomes['separate']),
            })
    return rows


def main(argv=None) -> int:
    """
    Print the table of :func:`fleet_rows`.

    Parameters
    ----------
    argv : list of str, optional
        Command line arguments, ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        0.

    """
    parser = argparse.ArgumentParser(prog='python benchmarks/fleet.py',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--maps', default=str(MAPS), help='folder of the nav2 maps')
    parser.add_argument('--counts', type=int, nargs='*', default=list(COUNTS),
                        help='numbers of budgets N')
    parser.add_argument('--repeat', type=int, default=3, help='runs per row, median taken')
    parser.add_argument('--time-limit', type=float, default=10.0,
                        help="the node's time_limit, seconds")
    args = parser.parse_args(argv)
    if any(not 1 <= count <= len(BUDGET_LADDER) for count in args.counts):
        parser.error(f'--counts must lie in 1..{len(BUDGET_LADDER)}')
    print(f'time limit T = {args.time_limit:g} s; medians of {args.repeat} runs; N nodes = N '
          'single-budget solves, each building its own tree', flush=True)
    print(f'{"instance":>14} {"size":>9} {"N":>2} {"budgets D (nats)":>16} {"tree s":>7} '
          f'{"curve s":>7} {"shared T":>9} {"shared NT":>10} {"N nodes":>8} {"ratio T":>8} '
          f'{"ratio NT":>9} {"optimal":>8} {"same":>5}', flush=True)
    for instance in _instances(Path(args.maps)):
        for count in args.counts:
            (row,) = fleet_rows([instance], [count], args.repeat, args.time_limit)
            budgets = ', '.join(f'{budget:g}' for budget in row['budgets'])
            optimal = '/'.join(str(number) for number in row['optimal'])
            print(f'{row["instance"]:>14} {row["size"]:>9} {row["N"]:>2} {budgets:>16} '
                  f'{row["tree"]:>7.3f} {row["curve"]:>7.3f} {row["shared"]:>9.3f} '
                  f'{row["shared_NT"]:>10.3f} {row["separate"]:>8.3f} {row["ratio"]:>7.2f}x '
                  f'{row["ratio_NT"]:>8.2f}x {optimal:>8} {str(row["same"]):>5}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
