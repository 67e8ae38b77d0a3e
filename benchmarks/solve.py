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
Benchmark of the exact solves at map scale: ``python benchmarks/solve.py``.

Each row is one instance and budget, solved end to end from the int8 grid to the leaves, and
the same model given whole to HiGHS (``milp-full``) in a child process capped in time, so
that the ratio is measured side by side in one run. Peak memory of the largest instances is
measured in child processes of their own.
"""

import argparse
import json
import math
from pathlib import Path
import resource
import statistics
import subprocess
import sys
import time

from ib_abstraction_ros.maps import load_map, occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import informative_core, solve
import numpy as np

__all__ = ['main']

# The nav2 maps lie beside the checkout, which the benchmark is run from.
MAPS = Path('..') / 'shared' / 'maps'
BUDGETS = (('D_hat', 0.5), ('D_hat', 0.9), ('D_hat', 0.99), ('D', 0.3), ('D', 0.6))
TARGETS = {'terrain-128': 0.05, 'tb3_sandbox': 0.1, 'depot': 0.3, 'warehouse': 1.0,
           'terrain-1024': 5.0, 'floorplan-2048': 2.0}


def _instance(name: str, maps: Path) -> np.ndarray | None:
    """Return the occupancy of a benchmark instance, None if its map file is absent."""
    if '-' in name:
        scenario, size = name.split('-')
        return make_scenario(scenario, int(size), seed=0)
    path = maps / f'{name}.yaml'
    return load_map(path).occupancy if path.exists() else None


def _solve_end_to_end(occupancy: np.ndarray, form: str, fraction: float, mip_rel_gap: float,
                      time_limit: float, method: str = 'milp') -> dict:
    """Solve from the int8 grid to the leaves; return the stage times and the result."""
    start = time.perf_counter()
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    gains = time.perf_counter()
    bound = fraction * (tree.I_XY if form == 'D_hat' else tree.H_X)
    result = solve(tree, method=method, mip_rel_gap=mip_rel_gap, time_limit=time_limit,
                   **{form: bound})
    end = time.perf_counter()
    return {'gains': gains - start, 'solve': end - gains, 'total': end - start,
            'objective': result.objective, 'gap': result.gap, 'status': result.status,
            'nodes': tree.num_nodes, 'leaves': len(result.leaves)}


def _local_change(occupancy: np.ndarray) -> np.ndarray:
    """Return the map with an 8 x 8 block at its centre made occupied: a door closing."""
    changed = occupancy.copy()
    row, col = occupancy.shape[0] // 2, occupancy.shape[1] // 2
    changed[row:row + 8, col:col + 8] = 100
    return changed


def _local_change_row(occupancy: np.ndarray, form: str, fraction: float, time_limit: float,
                      repeat: int) -> dict:
    """
    Time a local change of a solved map: its gains anew and updated, its solve cold and warm.

    Warm is from the last map's tree of the same budget, as the node starts each solve.
    """
    before = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    bound = fraction * (before.I_XY if form == 'D_hat' else before.H_X)
    last = solve(before, time_limit=time_limit, **{form: bound}).expanded
    changed = occupancy_to_probability(_local_change(occupancy))
    times = {'fresh': [], 'updated': [], 'cold': [], 'warm': []}
    for _ in range(repeat):
        start = time.perf_counter()
        tree = QuadTree.from_grid(*changed)
        times['fresh'].append(time.perf_counter() - start)
        start = time.perf_counter()
        tree = before.updated(*changed)
        times['updated'].append(time.perf_counter() - start)
        bound = fraction * (tree.I_XY if form == 'D_hat' else tree.H_X)
        start = time.perf_counter()
        cold = solve(tree, time_limit=time_limit, **{form: bound})
        times['cold'].append(time.perf_counter() - start)
        start = time.perf_counter()
        warm = solve(tree, time_limit=time_limit, start=last, **{form: bound})
        times['warm'].append(time.perf_counter() - start)
    row = {key: statistics.median(values) for key, values in times.items()}
    row['agree'] = math.isclose(cold.objective, warm.objective, rel_tol=2e-6)
    return row


def _peak_rss_mb() -> float:
    """
    Return this process's peak resident memory in MB.

    VmHWM is counted from the process's own start; ``ru_maxrss`` would also count the
    benchmark process it was forked from.
    """
    with open('/proc/self/status') as status:
        for line in status:
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _child(args: argparse.Namespace) -> None:
    """Run one solve in this process and print its figures and peak memory as JSON."""
    occupancy = _instance(args.child, Path(args.maps))
    row = _solve_end_to_end(occupancy, args.form, args.fraction, args.mip_rel_gap,
                            args.time_limit, args.method)
    row['peak_rss_mb'] = _peak_rss_mb()
    print(json.dumps(row))


def _in_child(name: str, maps: Path, form: str, fraction: float, method: str,
              mip_rel_gap: float, cap: float) -> dict | None:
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
    return json.loads(done.stdout.strip().splitlines()[-1])


def _conversion_seconds(side: int) -> tuple[float, float]:
    """Return the median seconds of OccupancyGrid -> numpy and back at side x side cells."""
    from nav_msgs.msg import MapMetaData
    from std_msgs.msg import Header

    from .conversions import array_to_occupancy_grid, occupancy_grid_to_array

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
        assert np.array_equal(back, occupancy)
    return statistics.median(to_array), statistics.median(to_msg)


def _row(cells) -> str:
    widths = (16, 11, 9, 7, 11, 7, 7, 7, 8, 12, 9, 9, 11, 8)
    return ' '.join(str(cell).rjust(width) for cell, width in zip(cells, widths))


def main(argv=None) -> int:
    """
    Run the benchmark and print its table.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments; see ``--help``.

    Returns
    -------
    int
        0.

    """
    parser = argparse.ArgumentParser(prog='python benchmarks/solve.py',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--maps', default=str(MAPS), help='folder of the nav2 maps')
    parser.add_argument('--instances', nargs='*',
                        default=['terrain-128', 'tb3_sandbox', 'depot', 'warehouse',
                                 'terrain-1024', 'floorplan-2048', 'terrain-4096'])
    parser.add_argument('--repeat', type=int, default=3, help='runs per row, median taken')
    parser.add_argument('--full-cap', type=float, default=60.0,
                        help='seconds the whole-tree model may take (0 skips it)')
    parser.add_argument('--full-instances', nargs='*',
                        default=['terrain-128', 'tb3_sandbox', 'depot', 'warehouse'],
                        help='instances also solved as the whole-tree model')
    parser.add_argument('--child', help=argparse.SUPPRESS)
    parser.add_argument('--form', help=argparse.SUPPRESS)
    parser.add_argument('--fraction', type=float, help=argparse.SUPPRESS)
    parser.add_argument('--method', default='milp', help=argparse.SUPPRESS)
    parser.add_argument('--mip-rel-gap', type=float, default=1e-6, help=argparse.SUPPRESS)
    parser.add_argument('--time-limit', type=float, default=10.0,
                        help='time limit of each solve, as the node parameter time_limit')
    parser.add_argument('--local-change-instances', nargs='*',
                        default=['depot', 'warehouse', 'floorplan-2048'],
                        help='instances also timed after a local change, as the node solves '
                             'it: gains updated above the changed cells, MILP started from '
                             'the last tree')
    args = parser.parse_args(argv)
    if args.child:
        _child(args)
        return 0
    maps = Path(args.maps)
    to_array, to_msg = _conversion_seconds(4096)
    print(f'OccupancyGrid <-> numpy at 4096 x 4096: to numpy {1000 * to_array:.1f} ms, '
          f'to message {1000 * to_msg:.1f} ms (target <= 100 ms each way)')
    print(_row(['instance', 'size', 'nodes', 'core', 'budget', 'gains', 'solve', 'total',
                'gap0 s', 'objective', 'gap', 'status', 'full s', 'ratio']))
    for name in args.instances:
        occupancy = _instance(name, maps)
        if occupancy is None:
            print(f'{name}: skipped, {maps / (name + ".yaml")} is absent')
            continue
        size = f'{occupancy.shape[1]}x{occupancy.shape[0]}'
        tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
        core = informative_core(tree).ids.size
        del tree
        totals = []
        for form, fraction in BUDGETS:
            limit = args.time_limit
            if name == 'terrain-4096':
                runs = [_in_child(name, maps, form, fraction, 'milp', 1e-6, limit)]
            else:
                runs = [_solve_end_to_end(occupancy, form, fraction, 1e-6, limit)
                        for _ in range(args.repeat)]
            exact = _solve_end_to_end(occupancy, form, fraction, 0.0, limit)
            median = {key: statistics.median(run[key] for run in runs)
                      for key in ('gains', 'solve', 'total')}
            totals.append(median['total'])
            full_seconds, ratio = '-', '-'
            if args.full_cap > 0 and name in args.full_instances:
                full = _in_child(name, maps, form, fraction, 'milp-full', 1e-6, args.full_cap)
                if full is None or full['status'] != 'optimal':
                    full_seconds = f'>{args.full_cap:.0f}'
                    ratio = f'>{args.full_cap / median["total"]:.0f}x'
                else:
                    full_seconds = f'{full["total"]:.2f}'
                    ratio = f'{full["total"] / median["total"]:.1f}x'
                    if not math.isclose(full['objective'], runs[0]['objective'], rel_tol=1e-5):
                        ratio += ' (differs)'
            gap = runs[0]['gap']
            print(_row([name, size, runs[0]['nodes'], core, f'{form} {fraction:g}',
                        f'{median["gains"]:.3f}', f'{median["solve"]:.3f}',
                        f'{median["total"]:.3f}', f'{exact["total"]:.3f}',
                        f'{runs[0]["objective"]:.6g}', '-' if gap is None else f'{gap:.1e}',
                        runs[0]['status'], full_seconds, ratio]))
            if name == 'terrain-4096':
                print(f'    peak memory {runs[0]["peak_rss_mb"]:.0f} MB (target <= 2048 MB)')
        if name in TARGETS:
            worst = max(totals)
            verdict = 'met' if worst <= TARGETS[name] else \
                f'missed by {worst / TARGETS[name]:.1f}x'
            print(f'    target <= {TARGETS[name]:g} s: worst budget {worst:.3f} s, {verdict}')
    if args.local_change_instances:
        print('\nAfter a local change (an 8 x 8 block at the centre made occupied):')
        print(_row(['instance', 'budget', 'gains new', 'updated', 'solve cold', 'warm',
                    'agree']))
    for name in args.local_change_instances:
        occupancy = _instance(name, maps)
        if occupancy is None:
            print(f'{name}: skipped, {maps / (name + ".yaml")} is absent')
            continue
        for form, fraction in BUDGETS:
            row = _local_change_row(occupancy, form, fraction, args.time_limit, args.repeat)
            print(_row([name, f'{form} {fraction:g}', f'{row["fresh"]:.3f}',
                        f'{row["updated"]:.3f}', f'{row["cold"]:.3f}', f'{row["warm"]:.3f}',
                        'yes' if row['agree'] else 'NO']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
