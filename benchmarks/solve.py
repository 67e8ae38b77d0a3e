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
Benchmark of the exact solves: ``python benchmarks/solve.py [--out docs/results/solve.md]``.

Each row is one instance and budget, solved end to end from the int8 grid to the leaves, and
the same model given whole to HiGHS (``milp-full``) in a child process capped in time, so
that the ratio is measured side by side in one run. Peak memory of the largest instances is
measured in child processes of their own. The page, stamped with commit, date and CPU, is
written to ``--out``; the rows are printed as they are measured.
"""

import argparse
from dataclasses import asdict
from dataclasses import dataclass
import json
import math
from pathlib import Path
import statistics
import subprocess
import sys
import time

from ib_abstraction_ros.maps import load_map, occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros.conversions import array_to_occupancy_grid
from ib_abstraction_ros.ros.conversions import occupancy_grid_to_array
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import informative_core, solve
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import markdown_table
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
from nav_msgs.msg import MapMetaData
import numpy as np
from std_msgs.msg import Header

__all__ = ['main']

ROOT = Path(__file__).resolve().parent.parent
# The nav2 maps lie beside the checkout, which the benchmark is run from.
MAPS = Path('..') / 'shared' / 'maps'
BUDGETS = (('D_hat', 0.5), ('D_hat', 0.9), ('D_hat', 0.99), ('D', 0.3), ('D', 0.6))
INSTANCES = ('terrain-128', 'tb3_sandbox', 'depot', 'warehouse', 'terrain-1024',
             'floorplan-2048', 'terrain-4096')
# Seconds the worst budget of an instance may take end to end.
TARGETS = {'terrain-128': 0.05, 'tb3_sandbox': 0.1, 'depot': 0.3, 'warehouse': 1.0,
           'terrain-1024': 5.0, 'floorplan-2048': 2.0}
# Solved in a child process of their own, to measure their peak memory.
IN_CHILD = ('terrain-4096',)
PEAK_TARGET_MB = 2048
CONVERSION_SIDE = 4096
CONVERSION_TARGET_MS = 100

HEADER = ['instance', 'size', 'nodes', 'core', 'budget', 'gains s', 'solve s', 'total s',
          'gap0 s', 'objective', 'gap', 'status', 'full s', 'ratio', 'peak MB']
LOCAL_HEADER = ['instance', 'budget', 'gains new s', 'updated s', 'solve cold s', 'warm s',
                'agree']
COLUMNS = ' '.join([
    'Each row is one instance and budget: D_hat at 50, 90 and 99% of I(X;Y), D at 30 and 60%',
    'of H(X). *nodes* counts the quadtree, *core* the informative core the exact solver',
    'works on. *gains*, *solve* and *total* are the seconds from the int8 grid to the tree and',
    'its gains, then to the leaves, median of `--repeat` runs at the default `mip_rel_gap`',
    "1e-6, each under the node's default time limit (`--time-limit`, 10 s). *gap0* is the",
    'total once at `mip_rel_gap` 0 (exact). *objective*, *gap* and *status* are those of the',
    'first run. *full* is the whole-tree model (`milp-full`) in a child process capped at',
    '`--full-cap` seconds in the same run (`>cap` when it did not finish), and *ratio* is',
    '*full* over *total*, marked "(differs)" if the two objectives differ by more than 1e-5.',
    '*peak MB* is the peak resident memory (VmHWM) of an instance solved in a child process',
    'of its own, which does not count the benchmark process it is started from.',
])
LOCAL_CHANGE = ' '.join([
    'An 8 x 8 block at the centre of the map made occupied, as a door closing, timed as the',
    'node handles it (medians of `--repeat` runs): the gains built anew (*gains new*) and',
    "updated from the last map's tree (*updated*), the MILP solved cold and started from the",
    "last map's tree of the same budget (*warm*); *agree* says whether the two objectives",
    'agree to 2e-6.',
])


@dataclass(frozen=True)
class EndToEnd:
    """One solve from the int8 grid to the leaves: its stage seconds and its result."""

    gains: float
    solve: float
    total: float
    objective: float
    gap: float | None
    status: str
    nodes: int
    leaves: int
    peak_mb: float | None = None


@dataclass(frozen=True)
class LocalChange:
    """Median seconds of a local change: its gains anew and updated, its solve cold and warm."""

    fresh: float
    updated: float
    cold: float
    warm: float
    agree: bool


def _instance(name: str, maps: Path) -> np.ndarray | None:
    """Return the occupancy of a benchmark instance, None if its map file is absent."""
    if '-' in name:
        scenario, size = name.split('-')
        return make_scenario(scenario, int(size), seed=0)
    path = maps / f'{name}.yaml'
    return load_map(path).occupancy if path.exists() else None


def _bound(tree: QuadTree, form: str, fraction: float) -> float:
    """Return a budget's bound: a share of I(X;Y) for D_hat, of H(X) for D."""
    return fraction * (tree.I_XY if form == 'D_hat' else tree.H_X)


def _solve_end_to_end(occupancy: np.ndarray, form: str, fraction: float, mip_rel_gap: float,
                      time_limit: float, method: str = 'milp') -> EndToEnd:
    """Solve from the int8 grid to the leaves; return the stage times and the result."""
    start = time.perf_counter()
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    gains = time.perf_counter()
    result = solve(tree, method=method, mip_rel_gap=mip_rel_gap, time_limit=time_limit,
                   **{form: _bound(tree, form, fraction)})
    end = time.perf_counter()
    return EndToEnd(gains=gains - start, solve=end - gains, total=end - start,
                    objective=result.objective, gap=result.gap, status=result.status,
                    nodes=tree.num_nodes, leaves=len(result.leaves))


def _local_change(occupancy: np.ndarray) -> np.ndarray:
    """Return the map with an 8 x 8 block at its centre made occupied: a door closing."""
    changed = occupancy.copy()
    row, col = occupancy.shape[0] // 2, occupancy.shape[1] // 2
    changed[row:row + 8, col:col + 8] = 100
    return changed


def _local_change_row(occupancy: np.ndarray, form: str, fraction: float, time_limit: float,
                      repeat: int) -> LocalChange:
    """
    Time a local change of a solved map: its gains anew and updated, its solve cold and warm.

    Warm is from the last map's tree of the same budget, as the node starts each solve.
    """
    before = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    last = solve(before, time_limit=time_limit,
                 **{form: _bound(before, form, fraction)}).expanded
    changed = occupancy_to_probability(_local_change(occupancy))
    fresh, updated, cold_seconds, warm_seconds = [], [], [], []
    for _ in range(repeat):
        start = time.perf_counter()
        QuadTree.from_grid(*changed)
        fresh.append(time.perf_counter() - start)
        start = time.perf_counter()
        tree = before.updated(*changed)
        updated.append(time.perf_counter() - start)
        budget = {form: _bound(tree, form, fraction)}
        start = time.perf_counter()
        cold = solve(tree, time_limit=time_limit, **budget)
        cold_seconds.append(time.perf_counter() - start)
        start = time.perf_counter()
        warm = solve(tree, time_limit=time_limit, start=last, **budget)
        warm_seconds.append(time.perf_counter() - start)
    return LocalChange(fresh=statistics.median(fresh), updated=statistics.median(updated),
                       cold=statistics.median(cold_seconds),
                       warm=statistics.median(warm_seconds),
                       agree=math.isclose(cold.objective, warm.objective, rel_tol=2e-6))


def _peak_mb() -> float:
    """
    Return this process's peak resident memory in MB.

    VmHWM is counted from the process's own start; ``ru_maxrss`` would also count the
    benchmark process it was started from.
    """
    with open('/proc/self/status') as status:
        for line in status:
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024
    raise RuntimeError('/proc/self/status has no VmHWM line')


def _child(args: argparse.Namespace) -> None:
    """Run one solve in this process and print its figures and peak memory as JSON."""
    occupancy = _instance(args.child, Path(args.maps))
    row = _solve_end_to_end(occupancy, args.form, args.fraction, args.mip_rel_gap,
                            args.time_limit, args.method)
    print(json.dumps(asdict(row) | {'peak_mb': _peak_mb()}))


def _in_child(name: str, maps: Path, form: str, fraction: float, method: str,
              mip_rel_gap: float, cap: float) -> EndToEnd | None:
    """Solve in a child process killed after ``cap`` seconds; None when it was."""
    command = [sys.executable, str(Path(__file__).resolve()), '--child', name,
               '--maps', str(maps), '--form', form, '--fraction', str(fraction),
               '--method', method, '--mip-rel-gap', str(mip_rel_gap),
               '--time-limit', str(cap)]
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=cap + 30)
    except subprocess.TimeoutExpired:
        return None
    if done.returncode != 0:
        raise RuntimeError(done.stderr.strip().splitlines()[-1])
    return EndToEnd(**json.loads(done.stdout.strip().splitlines()[-1]))


def _conversion_ms(side: int) -> tuple[float, float]:
    """Return the median milliseconds of OccupancyGrid -> numpy and back at side x side."""
    occupancy = make_scenario('floorplan', side, seed=0)
    info = MapMetaData(resolution=0.05, width=side, height=side)
    header = Header(frame_id='map')
    to_msg, to_array = [], []
    for _ in range(5):
        start = time.perf_counter()
        msg = array_to_occupancy_grid(occupancy, header, info)
        middle = time.perf_counter()
        back = occupancy_grid_to_array(msg)
        to_array.append(time.perf_counter() - middle)
        to_msg.append(middle - start)
        if not np.array_equal(back, occupancy):
            raise RuntimeError(f'the {side} x {side} grid did not come back from its message')
    return 1e3 * statistics.median(to_array), 1e3 * statistics.median(to_msg)


def _verdict(worst: float, target: float, unit: str) -> str:
    """Return whether the worst figure met its target, and by how much it missed."""
    met = 'met' if worst <= target else f'missed by {worst / target:.1f}x'
    digits = 3 if unit == 's' else 1
    return f'target <= {target:g} {unit}, worst {worst:.{digits}f} {unit}: {met}'


def _parser() -> argparse.ArgumentParser:
    """Return the command line: the options, and those of a child solve, hidden."""
    parser = argparse.ArgumentParser(prog='python benchmarks/solve.py',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--maps', default=str(MAPS), help='folder of the nav2 maps')
    parser.add_argument('--instances', nargs='*', default=list(INSTANCES))
    parser.add_argument('--repeat', type=int, default=3, help='runs per row, median taken')
    parser.add_argument('--full-cap', type=float, default=60.0,
                        help='seconds the whole-tree model may take (0 skips it)')
    parser.add_argument('--full-instances', nargs='*',
                        default=['terrain-128', 'tb3_sandbox', 'depot', 'warehouse'],
                        help='instances also solved as the whole-tree model')
    parser.add_argument('--time-limit', type=float, default=10.0,
                        help='time limit of each solve, as the node parameter time_limit')
    parser.add_argument('--local-change-instances', nargs='*',
                        default=['depot', 'warehouse', 'floorplan-2048'],
                        help='instances also timed after a local change, as the node solves '
                             'it: gains updated above the changed cells, MILP started from '
                             'the last tree')
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'results' / 'solve.md',
                        help='the Markdown page (default docs/results/solve.md)')
    parser.add_argument('--child', help=argparse.SUPPRESS)
    parser.add_argument('--form', help=argparse.SUPPRESS)
    parser.add_argument('--fraction', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--method', default='milp', help=argparse.SUPPRESS)
    parser.add_argument('--mip-rel-gap', type=float, default=1e-6, help=argparse.SUPPRESS)
    return parser


def _instance_rows(name: str, occupancy: np.ndarray, args: argparse.Namespace,
                   maps: Path) -> tuple[list[list[str]], list[float], list[float]]:
    """Solve an instance at every budget; return its table rows, totals and peak memories."""
    size = f'{occupancy.shape[1]}x{occupancy.shape[0]}'
    core = informative_core(QuadTree.from_grid(*occupancy_to_probability(occupancy))).ids.size
    rows, totals, peaks = [], [], []
    for form, fraction in BUDGETS:
        if name in IN_CHILD:
            runs = [_in_child(name, maps, form, fraction, 'milp', 1e-6, args.time_limit)]
            peaks.append(runs[0].peak_mb)
        else:
            runs = [_solve_end_to_end(occupancy, form, fraction, 1e-6, args.time_limit)
                    for _ in range(args.repeat)]
        exact = _solve_end_to_end(occupancy, form, fraction, 0.0, args.time_limit)
        gains, solved, total = (statistics.median(getattr(run, stage) for run in runs)
                                for stage in ('gains', 'solve', 'total'))
        totals.append(total)
        full_seconds, ratio = '-', '-'
        if args.full_cap > 0 and name in args.full_instances:
            full = _in_child(name, maps, form, fraction, 'milp-full', 1e-6, args.full_cap)
            if full is None or full.status != 'optimal':
                full_seconds, ratio = f'>{args.full_cap:.0f}', f'>{args.full_cap / total:.0f}x'
            else:
                full_seconds, ratio = f'{full.total:.2f}', f'{full.total / total:.1f}x'
                if not math.isclose(full.objective, runs[0].objective, rel_tol=1e-5):
                    ratio += ' (differs)'
        first = runs[0]
        rows.append([name, size, first.nodes, core, f'{form} {fraction:g}', f'{gains:.3f}',
                     f'{solved:.3f}', f'{total:.3f}', f'{exact.total:.3f}',
                     f'{first.objective:.6g}', '-' if first.gap is None else f'{first.gap:.1e}',
                     first.status, full_seconds, ratio,
                     '-' if first.peak_mb is None else f'{first.peak_mb:.0f}'])
        print(markdown_table(HEADER, rows[-1:])[-1], flush=True)
    return rows, totals, peaks


def main(argv: list[str] | None = None) -> int:
    """
    Run the benchmark, print its rows as they come and write its page.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments; see ``--help``.

    Returns
    -------
    int
        0.

    """
    parser = _parser()
    args = parser.parse_args(argv)
    if args.child:
        _child(args)
        return 0
    measured, maps = stamp(ROOT), Path(args.maps)
    to_array, to_msg = _conversion_ms(CONVERSION_SIDE)
    targets = [f'- OccupancyGrid <-> numpy at {CONVERSION_SIDE} x {CONVERSION_SIDE}: to numpy '
               f'{to_array:.1f} ms, to message {to_msg:.1f} ms; '
               + _verdict(max(to_array, to_msg), CONVERSION_TARGET_MS, 'ms')]
    print(targets[0], flush=True)
    rows, skipped = [], []
    for name in args.instances:
        occupancy = _instance(name, maps)
        if occupancy is None:
            skipped.append(f'- {name}: skipped, {maps / (name + ".yaml")} is absent')
            print(skipped[-1], flush=True)
            continue
        instance_rows, totals, peaks = _instance_rows(name, occupancy, args, maps)
        rows, verdicts = rows + instance_rows, len(targets)
        if name in TARGETS:
            targets.append(f'- {name}, end to end: ' + _verdict(max(totals), TARGETS[name], 's'))
        if peaks:
            targets.append(f'- {name}, peak memory: '
                           + _verdict(max(peaks), PEAK_TARGET_MB, 'MB'))
        print(*targets[verdicts:], sep='\n', flush=True)
    local_rows = []
    for name in args.local_change_instances:
        occupancy = _instance(name, maps)
        if occupancy is None:
            continue
        for form, fraction in BUDGETS:
            row = _local_change_row(occupancy, form, fraction, args.time_limit, args.repeat)
            local_rows.append([name, f'{form} {fraction:g}', f'{row.fresh:.3f}',
                               f'{row.updated:.3f}', f'{row.cold:.3f}', f'{row.warm:.3f}',
                               'yes' if row.agree else 'NO'])
            print(markdown_table(LOCAL_HEADER, local_rows[-1:])[-1], flush=True)
    write_page(args.out, 'The five benchmark budgets', command_line(parser.prog, argv),
               measured, [COLUMNS, '', *markdown_table(HEADER, rows), '', '## Targets', '',
                          *targets, *skipped, '', '## After a local change', '', LOCAL_CHANGE,
                          '', *markdown_table(LOCAL_HEADER, local_rows)])
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
