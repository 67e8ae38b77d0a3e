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
Budget sweep of the exact solver: ``python benchmarks/sweep.py [--out docs/results/sweep.md]``.

A user picks any budget, so each instance is solved through :func:`solvers.solve` at 20
budgets: D at 2, 5, 10, 20, 30, 45, 60, 75, 90 and 97 % of H(X), and D_hat at the same shares
of I(X;Y). Each budget is solved once with a 1 s time limit (the anytime gap), and again with
``--limit`` seconds if that did not prove it. The five slowest budgets of each instance are
then given to HiGHS on the same pruned core, with strict tolerances and the same
``mip_rel_gap``, capped at ``--highs-limit`` seconds, so that the ratio is measured side by
side in one run. The report, stamped with commit, date and CPU, is written to ``--out``.
"""

import argparse
from dataclasses import dataclass
from pathlib import Path
import statistics
import sys
import time

from ib_abstraction_ros import scenarios
from ib_abstraction_ros.maps import load_map, occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.solvers import informative_core, solve, solve_core_highs
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import page
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
import numpy as np

SHARES = (0.02, 0.05, 0.1, 0.2, 0.3, 0.45, 0.6, 0.75, 0.9, 0.97)
# Realistic maps must be proven within 2 s; quantised noise within a 1 % gap after 1 s.
INSTANCES = ('slam-256', 'slam-512', 'terrain-256', 'terrain-512', 'noise-256',
             'tb3_sandbox', 'depot', 'warehouse', 'terrain-128', 'floorplan-2048')
ROOT = Path(__file__).resolve().parent.parent
MAPS = ROOT.parent / 'shared' / 'maps'
TITLE = 'Every budget: the sweep of the exact solver'
PROOF_SECONDS = 2.0
ANYTIME_SECONDS = 1.0
SLOWEST = 5
MIP_REL_GAP = 1e-6
README_BEGIN = '<!-- sweep: begin (written by benchmarks/sweep.py --readme; do not edit) -->'
README_END = '<!-- sweep: end -->'


@dataclass(frozen=True)
class BudgetRow:
    """One budget of an instance: how long its proof took and what was left."""

    form: str
    share: float
    bound: float
    seconds: float
    optimal: bool
    gap: float
    gap_anytime: float
    objective: float


def occupancy_of(name: str) -> np.ndarray:
    """
    Return the int8 occupancy of an instance: a nav2 map, a scenario or quantised noise.

    A generated instance is KIND-SIZE, of seed 0, or KIND-SIZE@SEED (e.g. ``noise-256@2``).
    """
    if not name[-1].isdigit():
        return load_map(MAPS / f'{name}.yaml').occupancy
    name, _, seed = name.partition('@')
    kind, size = name.rsplit('-', 1)
    if kind == 'noise':
        levels = np.array([0, 50, 100], dtype=np.int8)
        return np.random.default_rng(int(seed or 0)).choice(levels, size=(int(size), int(size)))
    return scenarios.make_scenario(kind, int(size), seed=int(seed or 0))


def solve_budget(tree: QuadTree, form: str, share: float, limit: float) -> BudgetRow:
    """Solve one budget within 1 s, then within limit if that did not prove it."""
    bound = share * (tree.H_X if form == 'D' else tree.I_XY)
    first = solve(tree, time_limit=ANYTIME_SECONDS, mip_rel_gap=MIP_REL_GAP, **{form: bound})
    result = first
    if first.status != 'optimal':
        result = solve(tree, time_limit=limit, mip_rel_gap=MIP_REL_GAP, **{form: bound})
    return BudgetRow(form=form, share=share, bound=bound, seconds=result.seconds,
                     optimal=result.status == 'optimal', gap=result.gap or 0.0,
                     gap_anytime=first.gap or 0.0, objective=result.objective)


def highs_seconds(tree: QuadTree, row: BudgetRow, limit: float) -> tuple[float, bool]:
    """Return how long HiGHS on the pruned core takes to prove the budget, and if it did."""
    core = informative_core(tree)
    form = 'rate' if row.form == 'D' else 'relevance'
    start = time.perf_counter()
    status, _, _ = solve_core_highs(core.cost, core.gain, core.parent, form, row.bound, limit,
                                    MIP_REL_GAP, None)
    return time.perf_counter() - start, status == 'optimal'


def main(argv: list[str] | None = None) -> int:
    """Run the sweep, print its rows as they come and write the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('instances', nargs='*', default=list(INSTANCES))
    parser.add_argument('--limit', type=float, default=5.0,
                        help='seconds for a budget the 1 s solve did not prove')
    parser.add_argument('--highs-limit', type=float, default=60.0)
    parser.add_argument('--out', type=Path, default=None, help='the Markdown report')
    parser.add_argument('--readme', type=Path, default=None,
                        help='a README whose sweep block gets the per-instance table')
    args = parser.parse_args(argv)
    measured = stamp(ROOT)
    lines = ['| instance | size | core | p50 s | p90 s | max s | proven in 2 s | unproven | '
             'worst gap | worst gap at 1 s | 5 slowest: ours s | HiGHS s | ratio |',
             '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
    details = ['', '| instance | budget | seconds | status | gap | gap at 1 s | objective |',
               '| --- | --- | --- | --- | --- | --- | --- |']
    for name in args.instances:
        occupancy = occupancy_of(name)
        tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
        core_size = informative_core(tree).ids.size
        rows = [solve_budget(tree, form, share, args.limit)
                for form in ('D', 'D_hat') for share in SHARES]
        for row in rows:
            details.append(f'| {name} | {row.form} {row.share:g} | {row.seconds:.3f} | '
                           f'{"optimal" if row.optimal else "time_limit"} | {row.gap:.1e} | '
                           f'{row.gap_anytime:.1e} | {row.objective:.6g} |')
            print(details[-1], flush=True)
        slowest = sorted(rows, key=lambda row: -row.seconds)[:SLOWEST]
        ours = sum(row.seconds for row in slowest)
        highs = [highs_seconds(tree, row, args.highs_limit) for row in slowest]
        highs_total = sum(seconds for seconds, _ in highs)
        capped = not all(proven for _, proven in highs)
        seconds = sorted(row.seconds for row in rows)
        proven_fast = sum(row.optimal and row.seconds <= PROOF_SECONDS for row in rows)
        lines.append(
            f'| {name} | {occupancy.shape[1]}x{occupancy.shape[0]} | {core_size} | '
            f'{statistics.median(seconds):.3f} | {seconds[int(0.9 * len(seconds)) - 1]:.3f} | '
            f'{seconds[-1]:.3f} | {proven_fast} of {len(rows)} | '
            f'{sum(not row.optimal for row in rows)} | {max(row.gap for row in rows):.1e} | '
            f'{max(row.gap_anytime for row in rows):.1e} | {ours:.2f} | '
            f'{">" if capped else ""}{highs_total:.2f} | '
            f'{">" if capped else ""}{highs_total / max(ours, 1e-9):.1f}x |')
        print(lines[-1], flush=True)
    command = command_line('python benchmarks/sweep.py', argv)
    if args.out:
        write_page(args.out, TITLE, command, measured, lines + details)
    else:
        sys.stdout.write(page(TITLE, command, measured, lines + details))
    if args.readme:
        args.readme.write_text(readme_text(args.readme.read_text(), command, measured, lines))
    return 0


def readme_text(readme: str, command: str, measured: str, lines: list[str]) -> str:
    """Return the README with its sweep block replaced by the stamp and the table lines."""
    start, end = readme.index(README_BEGIN) + len(README_BEGIN), readme.index(README_END)
    block = [f'Measured by `{command}`: {measured}.', '', *lines]
    return readme[:start] + '\n' + '\n'.join(block) + '\n' + readme[end:]


if __name__ == '__main__':
    sys.exit(main())
