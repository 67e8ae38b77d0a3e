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
Big maps: ``python benchmarks/big_map.py [--before REV] [--out docs/results/big_map.md]``.

The CLI: ``ib-abstraction solve scenario:floorplan:6000 --max-leaves 20000`` (a 6000 x 6000
building map), each run a process of its own, this checkout and the package of git revision
``--before`` in turn, ``--repeats`` times. The page gives the median wall time (map made,
tree built, solved) and peak resident memory of each, their ratios, and the bytes a map cell.

The node: ``abstraction_node`` with its defaults, in a process of its own, is sent building
maps of ``--node-sides`` (latched, one each, ``--period`` s apart at least). Per map the page
gives the latency from its publication to its abstraction's status on ``/diagnostics``, the
status and gap, the leaves, the peak resident memory of the node and of its processes
(solver processes included) from its publication to its status, and the sizes of the grid
and marker messages received. A solver process forks workers for a slow proof: the RSS of
each counts the pages it shares with its solver process, so summed RSS counts them once a
process; summed PSS counts each page once, the memory the processes take.
"""

import argparse
from dataclasses import dataclass
import json
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare import extract_package  # noqa: E402
from ib_abstraction_ros.maps import MapData  # noqa: E402
from ib_abstraction_ros.ros.sequences import map_to_occupancy_grid  # noqa: E402
from ib_abstraction_ros.scenarios import make_scenario  # noqa: E402
from ib_abstraction_ros.testing.clients import node_session  # noqa: E402
from ib_abstraction_ros.testing.processes import Peak  # noqa: E402
from ib_abstraction_ros.testing.report import command_line  # noqa: E402
from ib_abstraction_ros.testing.report import markdown_table  # noqa: E402
from ib_abstraction_ros.testing.report import stamp  # noqa: E402
from ib_abstraction_ros.testing.report import write_page  # noqa: E402
from live_map import answer_values, last_size, megabytes  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NAMESPACE = '/big_map'
TITLE = 'Big maps: time and memory of the CLI and the node'
CLI_HEADER = ['package', 'median s', 'peak RSS MB', 'B a map cell', 'status', 'I_Y', 'leaves']
NODE_HEADER = ['map', 'cells', 'latency s', 'status', 'gap', 'leaves', 'peak RSS node MB',
               'peak RSS processes MB', 'peak PSS processes MB', 'grid MB', 'markers MB']
# The commit before the tree followed the map's cells.
BEFORE = 'e55ab93'
_RUN_CLI = 'import sys; from ib_abstraction_ros.cli import main; sys.exit(main(sys.argv[1:]))'


@dataclass(frozen=True)
class CliRun:
    """One CLI solve: its wall time, peak RSS and answer."""

    seconds: float
    peak_kib: int
    answer: dict


def run_cli(package_root: Path, arguments: list[str]) -> CliRun:
    """Run the CLI of the package under a folder in a process of its own, from that folder."""
    environment = dict(os.environ, PYTHONPATH=str(package_root))
    started = time.perf_counter()
    process = subprocess.Popen([sys.executable, '-c', _RUN_CLI, *arguments, '--json'],
                               cwd=package_root, env=environment, stdout=subprocess.PIPE,
                               text=True)
    output = process.stdout.read()
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    if status != 0:
        raise RuntimeError(f'the CLI of {package_root} failed with status {status}')
    return CliRun(seconds, usage.ru_maxrss, json.loads(output))


def cli_rows(args: argparse.Namespace) -> list[list[object]]:
    """Run both packages in turn; return a row each and one of ratios."""
    arguments = ['solve', f'scenario:floorplan:{args.cli_side}', '--max-leaves',
                 str(args.max_leaves)]
    cells = args.cli_side * args.cli_side
    with tempfile.TemporaryDirectory() as folder:
        packages = {'this checkout': ROOT,
                    args.before: extract_package(args.before, Path(folder)).parent}
        runs = {name: [] for name in packages}
        for _ in range(args.repeats):
            for name, root in packages.items():
                runs[name].append(run_cli(root, arguments))
    rows, medians = [], {}
    for name, done in runs.items():
        seconds = statistics.median(run.seconds for run in done)
        peak = statistics.median(run.peak_kib for run in done) * 1024
        medians[name] = (seconds, peak)
        answer = done[0].answer
        rows.append([name, f'{seconds:.2f}', f'{peak / 1e6:.0f}', f'{peak / cells:.1f}',
                     answer['status'], f'{answer["I_Y"]:.12g}', answer['num_leaves']])
    (now, now_peak), (then, then_peak) = medians['this checkout'], medians[args.before]
    rows.append(['ratio', f'{now / then:.2f}x', f'{now_peak / then_peak:.2f}x', '', '', '', ''])
    return rows


def node_rows(args: argparse.Namespace) -> list[list[object]]:
    """Send each map to a node with its defaults; return a row each."""
    domain_id = 30 + os.getpid() % 20
    with node_session(NAMESPACE, domain_id, {}, proportional=True) as (node, client):
        markers: list[MarkerArray] = []
        client.node.create_subscription(MarkerArray, 'abstract_map_markers', markers.append, 10)
        rows = []
        for sec, side in enumerate(args.node_sides, start=1):
            occupancy = make_scenario('floorplan', side)
            msg = map_to_occupancy_grid(MapData(occupancy, 0.05, (0.0, 0.0, 0.0)))
            del occupancy
            msg.header.stamp.sec = sec
            published = time.monotonic()
            client.publisher.publish(msg)
            del msg
            client.spin_until(lambda: client.status_for(sec) is not None, args.grace)
            answer = client.status_for(sec)
            client.spin_for(max(args.period - (time.monotonic() - published), 1.0))
            rows.append(_node_row(side, published, answer, node.peak_since(published),
                                  last_size([grid for _, grid in client.grids], sec),
                                  last_size(markers, sec)))
            print(' | '.join(map(str, rows[-1])), flush=True)
            client.grids.clear()
            markers.clear()
    return rows


def _node_row(side: int, published: float, answer, peak: Peak, grid_mb: float | None,
              markers_mb: float | None) -> list[object]:
    """Return the page's row of one map."""
    values = {} if answer is None else answer_values(answer[1])
    gap = values.get('gap', '')
    return [f'{side} x {side}', f'{side * side / 1e6:.1f} M',
            'none' if answer is None else f'{answer[0] - published:.2f}',
            values.get('status', values.get('error', '-')), f'{float(gap):.1e}' if gap else '-',
            values.get('leaves', '-'), f'{peak.node / 1024:.0f}', f'{peak.processes / 1024:.0f}',
            f'{peak.processes_pss / 1024:.0f}', megabytes(grid_mb), megabytes(markers_mb)]


def main(argv: list[str] | None = None) -> int:
    """Measure the CLI side by side with a revision, then the node; write the page."""
    parser = argparse.ArgumentParser(prog='python benchmarks/big_map.py',
                                     description=__doc__.splitlines()[1])
    parser.add_argument('--before', default=BEFORE, help='git revision to compare the CLI with')
    parser.add_argument('--cli-side', type=int, default=6000)
    parser.add_argument('--max-leaves', type=int, default=20000)
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--node-sides', type=int, nargs='+', default=[6000, 8192])
    parser.add_argument('--period', type=float, default=5.0,
                        help='least seconds from one map to the next')
    parser.add_argument('--grace', type=float, default=120.0,
                        help="seconds to wait for a map's status")
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'results' / 'big_map.md')
    args = parser.parse_args(argv)
    measured = stamp(ROOT)
    cli = cli_rows(args)
    for row in cli:
        print(' | '.join(map(str, row)), flush=True)
    node = node_rows(args)
    intro = __doc__.split('\n\n', 1)[1].strip().replace('``', '`').split('\n\n')
    body = [intro[0], '', *markdown_table(CLI_HEADER, cli), '', intro[1], '',
            *markdown_table(NODE_HEADER, node)]
    write_page(args.out, TITLE, command_line('python benchmarks/big_map.py', argv), measured,
               body)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
