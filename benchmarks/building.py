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
Building scale: ``python benchmarks/building.py [--out docs/results/building.md]``.

The frames of 4 M cells and more of the ``slam`` scenario's stream (a robot exploring a
building of ``--size`` 3000 x 4000 cells, ``--frames`` 12 frames, partly unknown until the
last) and the ``floorplan`` scenario at 2200 x 2200, each solved at the six budgets D 0.1,
0.3 and 0.5 H(X), D_hat 0.5, 0.9 and 0.99 I(X;Y) with a ``--time-limit`` of one map period
(5 s) and ``mip_rel_gap`` 1e-6, with two workers as the node's defaults. Per budget the page
gives the seconds of the solve, its status and the gap it proved, with the seconds that the
map's tree took to build; then how many budgets were proven, and how many reached a gap of
1e-4 within the time limit.
"""

import argparse
from pathlib import Path
import sys
import time

from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.scenarios.exploration import slam_frames
from ib_abstraction_ros.solvers import informative_core, solve
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import markdown_table
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
TITLE = 'Building scale: six budgets per map of 4 to 12 M cells in one map period'
HEADER = ['map', 'cells', 'core', 'tree s', 'budget', 'seconds', 'status', 'gap']
BUDGETS = (('D', 0.1), ('D', 0.3), ('D', 0.5), ('D_hat', 0.5), ('D_hat', 0.9), ('D_hat', 0.99))
LEAST_CELLS = 4_000_000
TARGET_GAP = 1e-4


def building_maps(args: argparse.Namespace) -> list[tuple[str, np.ndarray]]:
    """Return the maps: the SLAM frames of 4 M cells and more, then the floor plan."""
    maps = [(frame.source, frame.occupancy)
            for frame in slam_frames(args.frames, tuple(args.size), args.seed)
            if frame.occupancy.size >= LEAST_CELLS]
    return maps + [('floorplan 2200 x 2200', make_scenario('floorplan', 2200, args.seed))]


def map_rows(name: str, occupancy: np.ndarray, args: argparse.Namespace) -> list[list[object]]:
    """Solve the six budgets of one map; return a row each."""
    started = time.perf_counter()
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy), copy=False)
    built = time.perf_counter() - started
    core = informative_core(tree).ids.size
    rows = []
    for form, share in BUDGETS:
        bound = share * (tree.H_X if form == 'D' else tree.I_XY)
        started = time.perf_counter()
        result = solve(tree, time_limit=args.time_limit, mip_rel_gap=1e-6, workers=2,
                       **{form: bound})
        seconds = time.perf_counter() - started
        rows.append([name, f'{occupancy.size / 1e6:.1f} M', core, f'{built:.2f}',
                     f'{form} {share:g}', f'{seconds:.2f}', result.status,
                     f'{result.gap:.1e}'])
        print(' | '.join(map(str, rows[-1])), flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    """Solve every budget of every map and write the page."""
    parser = argparse.ArgumentParser(prog='python benchmarks/building.py',
                                     description=__doc__.splitlines()[1])
    parser.add_argument('--size', type=int, nargs=2, default=[3000, 4000],
                        metavar=('HEIGHT', 'WIDTH'), help='cells of the last SLAM frame')
    parser.add_argument('--frames', type=int, default=12)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--time-limit', type=float, default=5.0, help='seconds per solve')
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'results' / 'building.md')
    args = parser.parse_args(argv)
    measured = stamp(ROOT)
    rows = [row for name, occupancy in building_maps(args)
            for row in map_rows(name, occupancy, args)]
    proven = sum(row[6] == 'optimal' for row in rows)
    close = sum(float(row[7]) <= TARGET_GAP for row in rows)
    body = [__doc__.split('\n\n', 1)[1].strip().replace('``', '`'), '',
            *markdown_table(HEADER, rows), '',
            f'{proven} of {len(rows)} budgets proven within {args.time_limit:g} s; {close} of '
            f'{len(rows)} at a gap of {TARGET_GAP:.0e} or less.']
    write_page(args.out, TITLE, command_line('python benchmarks/building.py', argv), measured,
               body)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
