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
Stable leaves: ``python benchmarks/stability.py [--out docs/results/stability.md]``.

Each map is solved at a rate budget; then, per change, a square of ``--side`` cells at a seeded
place is flipped (free to occupied and back, as a door or a SLAM update) and the changed map
is solved twice, side by side, each started from the last tree as the node does: the optimum,
and with ``stability`` eps (``solve(..., previous=last, stability=eps)``). Per change the page
gives the share of the leaves that are not leaves of the last tree, the loss of each tree
against the optimum, the outcome of the stability rule and the seconds of each solve.
"""

import argparse
from dataclasses import dataclass
from pathlib import Path
import statistics
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ib_abstraction_ros.maps import occupancy_to_probability  # noqa: E402
from ib_abstraction_ros.quadtree import QuadTree  # noqa: E402
from ib_abstraction_ros.solvers import Abstraction, leaves_changed, solve  # noqa: E402
from ib_abstraction_ros.testing.report import command_line  # noqa: E402
from ib_abstraction_ros.testing.report import markdown_table  # noqa: E402
from ib_abstraction_ros.testing.report import stamp  # noqa: E402
from ib_abstraction_ros.testing.report import write_page  # noqa: E402
import numpy as np  # noqa: E402
from sweep import occupancy_of  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TITLE = 'Stable leaves: the last tree kept within a loss of the optimum'
HEADER = ['map', 'D nats', 'change at', 'optimum: leaves changed', 'stable: leaves changed',
          'stable: loss', 'outcome', 'last tree: loss', 'optimum s', 'stable s']
COLUMNS = ' '.join([
    'Each row is one change: a square flipped at (row, column). *leaves changed* is the share',
    'of the leaves of the new tree that are not leaves of the last one, for the optimum (started',
    'from the last tree) and for the tree the stability rule chose; *loss* is the relative',
    "loss of I_Y against the solver's bound, of that tree and of the last tree evaluated on the",
    'new map ("misses" where it breaks the budget). *outcome* is kept, near or optimum',
    '(docs/solver.md); the seconds are those of each solve, measured in turn.',
])


@dataclass(frozen=True)
class ChangeRow:
    """One change: where, and what the optimum and the stable tree did with it."""

    at: tuple[int, int]
    optimum: Abstraction
    stable: Abstraction
    leaves: int


def flipped(occupancy: np.ndarray, at: tuple[int, int], side: int) -> np.ndarray:
    """Return the map with the square of side cells at ``at`` flipped, free to occupied."""
    occupancy = occupancy.copy()
    row, col = at
    patch = occupancy[row:row + side, col:col + side]
    occupancy[row:row + side, col:col + side] = np.where(patch == 0, 100, 0)
    return occupancy


def changes_of(occupancy: np.ndarray, last: Abstraction, args: argparse.Namespace
               ) -> list[ChangeRow]:
    """Solve the map after each seeded change, without and with stability."""
    rng = np.random.default_rng(args.seed)
    rows = []
    for _ in range(args.changes):
        at = tuple(int(rng.integers(0, extent - args.side)) for extent in occupancy.shape)
        tree = QuadTree.from_grid(*occupancy_to_probability(flipped(occupancy, at, args.side)))
        optimum = solve(tree, D=args.D, start=last.expanded)
        stable = solve(tree, D=args.D, start=last.expanded, previous=last,
                       stability=args.stability)
        rows.append(ChangeRow(at, optimum, stable, last.leaves.level.size))
    return rows


def table_row(name: str, budget: float, row: ChangeRow, last: Abstraction) -> list[object]:
    """Return the page's cells of one change."""
    report = row.stable.stability
    share = 100.0 / row.leaves
    return [name, f'{budget:g}', f'{row.at[0]}, {row.at[1]}',
            f'{leaves_changed(last.leaves, row.optimum.leaves) * share:.2f}%',
            f'{report.leaves_changed * share:.2f}%', f'{report.loss:.1e}', report.outcome,
            'misses' if report.last_loss is None else f'{report.last_loss:.1e}',
            f'{row.optimum.seconds:.2f}', f'{row.stable.seconds:.2f}']


def main(argv: list[str] | None = None) -> int:
    """Run the changes of each map, print the rows as they come and write the page."""
    parser = argparse.ArgumentParser(prog='python benchmarks/stability.py',
                                     description=__doc__.splitlines()[1])
    parser.add_argument('maps', nargs='*', default=['warehouse', 'floorplan-2048'],
                        help='instances as benchmarks/sweep.py names them')
    parser.add_argument('--D', type=float, default=6.0, help='the rate budget, nats')
    parser.add_argument('--stability', type=float, default=1e-3)
    parser.add_argument('--side', type=int, default=20, help='cells of the square flipped')
    parser.add_argument('--changes', type=int, default=10, help='changes per map')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'results' / 'stability.md')
    args = parser.parse_args(argv)
    measured = stamp(ROOT)
    cells, summary = [], []
    for name in args.maps:
        occupancy = occupancy_of(name)
        last = solve(QuadTree.from_grid(*occupancy_to_probability(occupancy)), D=args.D)
        rows = changes_of(occupancy, last, args)
        for row in rows:
            cells.append(table_row(name, args.D, row, last))
            print(' | '.join(map(str, cells[-1])), flush=True)
        shares = [row.stable.stability.leaves_changed / row.leaves for row in rows]
        summary.append(f'- {name}: the stable tree changed at most {100 * max(shares):.2f}% '
                       f'of the leaves (median {100 * statistics.median(shares):.2f}%), at a '
                       f'loss of at most {max(r.stable.stability.loss for r in rows):.1e}.')
    body = [COLUMNS, '', *markdown_table(HEADER, cells), '', *summary]
    write_page(args.out, TITLE, command_line('python benchmarks/stability.py', argv), measured,
               body)
    return 0


if __name__ == '__main__':
    sys.exit(main())
