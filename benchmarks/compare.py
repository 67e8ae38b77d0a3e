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
Before and after, side by side: ``python benchmarks/compare.py REVISION INSTANCE:FORM:SHARE...``.

The tree-knapsack package of a git revision (e.g. ``main``) is extracted into a temporary
package and imported next to the working tree's, and both solve the same informative cores
(the instances of :mod:`sweep`, e.g. ``warehouse:D_hat:0.6``), interleaved, ``--repeats``
times each with a ``--limit`` seconds deadline and ``rel_gap`` 1e-6, so that the machine's
load falls on both alike. Per budget it prints the median seconds, the median proven gap and
whether every run proved the optimum, for the revision and for the working tree, and the
ratio of the medians. The revision's solver runs in one process and the working tree's too,
unless ``--revision-workers N`` and ``--workers N`` give them N (``HEAD --workers 2``
compares one process with two, same code). A generated instance may name its seed:
``noise-256@2``.
"""

import argparse
import importlib
from pathlib import Path
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ib_abstraction_ros.maps import occupancy_to_probability  # noqa: E402
from ib_abstraction_ros.quadtree import QuadTree  # noqa: E402
from ib_abstraction_ros.solvers import informative_core  # noqa: E402
from ib_abstraction_ros.solvers.tree_knapsack import TreeKnapsack  # noqa: E402
import numpy as np  # noqa: E402
from sweep import MIP_REL_GAP, occupancy_of  # noqa: E402

REPOSITORY = Path(__file__).resolve().parents[1]
# The package name the revision's copy is imported under.
BEFORE = 'ib_before'


def extract_package(revision: str, into: Path) -> Path:
    """Extract the package of a git revision into the folder into; return its folder."""
    archive = into / 'before.tar'
    subprocess.run(['git', '-C', str(REPOSITORY), 'archive', '-o', str(archive), revision,
                    'ib_abstraction_ros'], check=True)
    with tarfile.open(archive) as files:
        files.extractall(into, filter='data')
    return into / 'ib_abstraction_ros'


def import_revision(revision: str, into: Path) -> type:
    """Return the TreeKnapsack class of a git revision, extracted into the folder into."""
    extract_package(revision, into).rename(into / BEFORE)
    sys.path.insert(0, str(into))
    # The tree knapsack moved under solvers/ in the restructuring of issue 14.
    layout = 'solvers.tree_knapsack' if (into / BEFORE / 'solvers').is_dir() else 'tree_knapsack'
    return importlib.import_module(f'{BEFORE}.{layout}').TreeKnapsack


def core_of(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Return the cost, gain and parent of an instance's informative core, H(X) and I(X;Y)."""
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy_of(name)))
    core = informative_core(tree)
    return core.cost, core.gain, core.parent, tree.H_X, tree.I_XY


def run(solver: type, core: tuple, form: str, budget: float, limit: float,
        **options) -> tuple[float, float, bool, float]:
    """Solve one budget; return the seconds, the proven gap, optimality and the value."""
    cost, gain, parent = core[:3]
    started = time.perf_counter()
    result = solver(cost, gain, parent).solve(form, budget, deadline=time.monotonic() + limit,
                                              rel_gap=MIP_REL_GAP, **options)
    seconds = time.perf_counter() - started
    gap = abs(result.bound - result.value) / max(abs(result.value), 1e-300)
    return seconds, gap, result.optimal, result.value


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and print a Markdown table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('revision', help='the git revision to compare with, e.g. main')
    parser.add_argument('budgets', nargs='+', help='INSTANCE:FORM:SHARE, FORM D or D_hat')
    parser.add_argument('--limit', type=float, default=30.0, help='seconds per solve')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--workers', type=int, default=1,
                        help="processes of the working tree's solver")
    parser.add_argument('--revision-workers', type=int, default=1,
                        help="processes of the revision's solver")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        before = import_revision(args.revision, Path(folder))
        now = 'now' if args.workers == 1 else f'now, {args.workers} workers,'
        revision = (args.revision if args.revision_workers == 1
                    else f'{args.revision}, {args.revision_workers} workers,')
        print(f'| budget | {revision} s | {revision} gap | {now} s | {now} gap | '
              f'ratio | same optimum |')
        print('| --- | --- | --- | --- | --- | --- | --- |')
        # Revisions from before the workers take no such option.
        revision_options = ({'workers': args.revision_workers} if args.revision_workers > 1
                            else {})
        cores = {}
        for budget_name in args.budgets:
            name, form_name, share = budget_name.split(':')
            if name not in cores:
                cores[name] = core_of(name)
            core = cores[name]
            form = 'rate' if form_name == 'D' else 'relevance'
            budget = float(share) * (core[3] if form == 'rate' else core[4])
            runs = {before: [], TreeKnapsack: []}
            for _ in range(args.repeats):
                runs[before].append(run(before, core, form, budget, args.limit,
                                        **revision_options))
                runs[TreeKnapsack].append(run(TreeKnapsack, core, form, budget, args.limit,
                                              workers=args.workers))
            cells = []
            for solver in runs:
                seconds = statistics.median(row[0] for row in runs[solver])
                gap = statistics.median(row[1] for row in runs[solver])
                proven = all(row[2] for row in runs[solver])
                cells += [f'{seconds:.3f}', f'{gap:.1e}{"" if proven else " (limit)"}']
            ratio = (statistics.median(row[0] for row in runs[before])
                     / max(statistics.median(row[0] for row in runs[TreeKnapsack]), 1e-9))
            values = [row[3] for solver in runs for row in runs[solver] if row[2]]
            same = ('yes' if not values or max(values) - min(values)
                    <= MIP_REL_GAP * max(abs(value) for value in values) else 'NO')
            print(f'| {budget_name} | {" | ".join(cells)} | {ratio:.2f}x | {same} |',
                  flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
