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
processes are left out: they cost the same every way. The page, stamped with commit, date
and CPU, is written to ``--out``; the rows are printed as they are measured.
"""

import argparse
from dataclasses import dataclass
from pathlib import Path
import statistics
import sys
import time

from ib_abstraction_ros.maps import load_map
from ib_abstraction_ros.pipeline import map_tree
from ib_abstraction_ros.pipeline import Outcome
from ib_abstraction_ros.pipeline import PLANE_POINTS
from ib_abstraction_ros.pipeline import PLANE_SHARE
from ib_abstraction_ros.pipeline import Settings
from ib_abstraction_ros.pipeline import solve_map
from ib_abstraction_ros.plane import tradeoff_curve
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import markdown_table
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
import numpy as np

__all__ = ['BUDGET_LADDER', 'COUNTS', 'FleetRow', 'fleet_rows', 'main']

ROOT = Path(__file__).resolve().parent.parent
# The first N of these rate budgets, in nats, are the N budgets of a row.
BUDGET_LADDER = (1.0, 3.0, 5.0, 2.0, 4.0)
COUNTS = (1, 3, 5)
# The nav2 maps lie beside the checkout, which the benchmark is run from.
MAPS = Path('..') / 'shared' / 'maps'
HEADER = ['instance', 'size', 'N', 'budgets D (nats)', 'tree s', 'curve s', 'shared T s',
          'shared NT s', 'N nodes s', 'ratio T', 'ratio NT', 'optimal', 'same']
COLUMNS = ' '.join([
    'Each row is one map and a number N of rate budgets, the first N of 1, 3, 5, 2 and 4 nats,',
    "timed as the node's solver process does the work of one map (the tree and its gains, the",
    'tradeoff curve, a fallback tree and the MILP per budget, the painted grids; messages and',
    'processes cost the same every way and are left out). *shared T* solves the N budgets on',
    "one tree under the node's time limit T for them all, *shared NT* the same under N T (each",
    "budget with about one node's time), and *N nodes* is N single-budget solves, each",
    'building its own tree under T, as N nodes would; seconds are medians of `--repeat` runs',
    'alternating the ways. *tree* and *curve* are the seconds of what the budgets share: the',
    'tree with its gains, and the tradeoff curve. *ratio T* and *ratio NT* are *N nodes* over',
    '*shared T* and over *shared NT*. *optimal* counts the budgets solved to optimality in the',
    'three ways (shared T / shared NT / N nodes); *same* says whether shared NT and N nodes',
    'kept the same I_Y at every budget.',
])


@dataclass(frozen=True)
class FleetRow:
    """
    N budgets of one map, on one tree against N single-budget solves.

    Attributes
    ----------
    instance, size : str
        The map's name and its W x H.
    budgets : tuple of float
        The N rate budgets, in nats.
    tree, curve : float
        Median seconds to build the tree and its gains, and then the tradeoff curve: what
        the budgets share.
    shared, shared_NT : float
        Median seconds of the N budgets on one tree, under T and under N T.
    separate : float
        Median seconds of N single-budget solves under T each.
    optimal : tuple of int
        Budgets solved to optimality: shared, shared_NT, separate.
    same : bool
        Whether shared_NT and separate kept the same I_Y at every budget.

    """

    instance: str
    size: str
    budgets: tuple[float, ...]
    tree: float
    curve: float
    shared: float
    shared_NT: float
    separate: float
    optimal: tuple[int, int, int]
    same: bool

    @property
    def ratio(self) -> float:
        """N single-budget solves over the N budgets on one tree under T."""
        return self.separate / self.shared

    @property
    def ratio_NT(self) -> float:
        """N single-budget solves over the N budgets on one tree under N T."""
        return self.separate / self.shared_NT

    def cells(self) -> list[str]:
        """Return the row's cells under :data:`HEADER`."""
        return [self.instance, self.size, str(len(self.budgets)),
                ', '.join(f'{budget:g}' for budget in self.budgets), f'{self.tree:.3f}',
                f'{self.curve:.3f}', f'{self.shared:.3f}', f'{self.shared_NT:.3f}',
                f'{self.separate:.3f}', f'{self.ratio:.2f}x', f'{self.ratio_NT:.2f}x',
                '/'.join(map(str, self.optimal)), 'yes' if self.same else 'NO']


def _instances(maps: Path) -> list[tuple[str, np.ndarray]]:
    """Return the benchmark's maps: floorplan 512 and, when its file is there, depot."""
    instances = [('floorplan-512', make_scenario('floorplan', 512))]
    depot = maps / 'depot.yaml'
    if depot.exists():
        instances.append(('depot', load_map(depot).occupancy))
    return instances


def _run(occupancy: np.ndarray, settings: Settings) -> tuple[float, list[Outcome]]:
    """Solve a map as a solver process does; return the seconds and the final outcomes."""
    outcomes = []
    start = time.monotonic()
    solve_map(occupancy, settings, start,
              lambda final, outcome: outcomes.append(outcome) if final else None)
    return time.monotonic() - start, outcomes


def _shared_seconds(occupancy: np.ndarray, settings: Settings) -> tuple[float, float]:
    """Return the seconds the node takes to build a map's tree, and then its curve."""
    start = time.monotonic()
    tree, _ = map_tree(occupancy, settings)
    built = time.monotonic()
    tradeoff_curve(tree, PLANE_POINTS, start + PLANE_SHARE * settings.time_limit)
    return built - start, time.monotonic() - built


def _optimal(outcomes: list[Outcome]) -> int:
    """Return how many outcomes are optimal."""
    return sum(outcome.status == 'optimal' for outcome in outcomes)


def _same(first: list[Outcome], second: list[Outcome]) -> bool:
    """Return whether two lists of outcomes keep the same I_Y, budget by budget."""
    return len(first) == len(second) and all(
        abs(a.I_Y - b.I_Y) <= 1e-9 * max(abs(b.I_Y), 1e-300) for a, b in zip(first, second))


def fleet_rows(instances: list[tuple[str, np.ndarray]] | None = None, counts=COUNTS,
               repeat: int = 3, time_limit: float = 10.0) -> list[FleetRow]:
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
        Runs per row, alternating the ways; the medians are reported.
    time_limit : float
        The node's time_limit in seconds: for all N budgets of the shared solve together,
        and for each single-budget solve.

    Returns
    -------
    list of FleetRow
        One row per map and N.

    """
    if instances is None:
        instances = _instances(MAPS)
    rows = []
    for name, occupancy in instances:
        for count in counts:
            budgets = BUDGET_LADDER[:count]
            shared = Settings(time_limit=time_limit, budgets=budgets)
            shared_NT = Settings(time_limit=time_limit * count, budgets=budgets)
            times = {way: [] for way in ('shared', 'shared_NT', 'separate', 'tree', 'curve')}
            for _ in range(repeat):
                seconds, shared_outcomes = _run(occupancy, shared)
                times['shared'].append(seconds)
                seconds, shared_NT_outcomes = _run(occupancy, shared_NT)
                times['shared_NT'].append(seconds)
                start, separate_outcomes = time.monotonic(), []
                for budget in budgets:
                    separate_outcomes += _run(occupancy, Settings(time_limit=time_limit,
                                                                  D=budget))[1]
                times['separate'].append(time.monotonic() - start)
                tree, curve = _shared_seconds(occupancy, shared)
                times['tree'].append(tree)
                times['curve'].append(curve)
            rows.append(FleetRow(
                instance=name, size=f'{occupancy.shape[1]}x{occupancy.shape[0]}',
                budgets=budgets,
                **{way: statistics.median(seconds) for way, seconds in times.items()},
                optimal=(_optimal(shared_outcomes), _optimal(shared_NT_outcomes),
                         _optimal(separate_outcomes)),
                same=_same(shared_NT_outcomes, separate_outcomes)))
    return rows


def main(argv: list[str] | None = None) -> int:
    """
    Run :func:`fleet_rows`, print its rows as they come and write its page.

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
    parser.add_argument('--out', type=Path,
                        default=ROOT / 'docs' / 'results' / 'fleet_benchmark.md',
                        help='the Markdown page (default docs/results/fleet_benchmark.md)')
    args = parser.parse_args(argv)
    if any(not 1 <= count <= len(BUDGET_LADDER) for count in args.counts):
        parser.error(f'--counts must lie in 1..{len(BUDGET_LADDER)}')
    measured = stamp(ROOT)
    setting = (f'Time limit T = {args.time_limit:g} s; medians of {args.repeat} runs; N nodes '
               '= N single-budget solves, each building its own tree.')
    print(setting, *markdown_table(HEADER, [])[:2], sep='\n', flush=True)
    rows = []
    for instance in _instances(Path(args.maps)):
        for count in args.counts:
            rows += fleet_rows([instance], [count], args.repeat, args.time_limit)
            print(markdown_table(HEADER, [rows[-1].cells()])[-1], flush=True)
    write_page(args.out, 'The cost of N budgets', command_line(parser.prog, argv), measured,
               [COLUMNS, '', setting, '', *markdown_table(HEADER, [row.cells() for row in rows])])
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
