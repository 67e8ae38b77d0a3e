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
Map updates: ``python benchmarks/updates.py [--out docs/results/updates.md]``.

``abstraction_node`` runs in a process of its own with its defaults but ``D``. Per map it is
sent the map, then ``--changes`` pairs of maps of the same shape, in turn: the last map with
a square of ``--side`` cells flipped at a seeded place (free to occupied and back, a door or
a SLAM update), and the last map mirrored top to bottom (a change everywhere). Each map is
sent once the one before has its status. Per map the page gives the median, over its
changes, of the latency from publication to the abstraction's status on ``/diagnostics`` and
of the node's ``solve_seconds``, for each kind of change and their ratio, side by side in one
run, and how many of the solves were proven optimal and had their gains updated.
"""

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import statistics
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ib_abstraction_ros.maps import MapData  # noqa: E402
from ib_abstraction_ros.ros.sequences import map_to_occupancy_grid  # noqa: E402
from ib_abstraction_ros.testing.clients import node_session, SoakClient  # noqa: E402
from ib_abstraction_ros.testing.report import command_line  # noqa: E402
from ib_abstraction_ros.testing.report import markdown_table  # noqa: E402
from ib_abstraction_ros.testing.report import stamp  # noqa: E402
from ib_abstraction_ros.testing.report import write_page  # noqa: E402
from live_map import answer_values  # noqa: E402
import numpy as np  # noqa: E402
from stability import flipped  # noqa: E402
from sweep import occupancy_of  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NAMESPACE = '/updates'
TITLE = 'Map updates: a small change against a change everywhere, in the node'
KINDS = ('small', 'everywhere')
HEADER = ['map', 'D nats', 'changes', 'small: latency s', 'everywhere: latency s',
          'latency ratio', 'small: solve s', 'everywhere: solve s', 'solve ratio',
          'optimal', 'gains updated (small)']


@dataclass(frozen=True)
class Answer:
    """What the node said of one map: the kind of change, its latency and its values."""

    kind: str
    latency: float
    values: dict[str, str]


def changed_maps(occupancy: np.ndarray, changes: int, side: int, seed: int):
    """Yield (kind, map): per change the last map with a square flipped, then it mirrored."""
    rng = np.random.default_rng(seed)
    height, width = occupancy.shape
    for _ in range(changes):
        at = (int(rng.integers(0, height - side)), int(rng.integers(0, width - side)))
        occupancy = flipped(occupancy, at, side)
        yield 'small', occupancy
        occupancy = np.ascontiguousarray(occupancy[::-1])
        yield 'everywhere', occupancy


def send(client: SoakClient, occupancy: np.ndarray, sec: int, grace: float
         ) -> tuple[float, dict[str, str]]:
    """Publish a map and wait for its status; return the latency and the status's values."""
    msg = map_to_occupancy_grid(MapData(occupancy, 0.05, (0.0, 0.0, 0.0)))
    msg.header.stamp.sec = sec
    published = time.monotonic()
    client.publisher.publish(msg)
    if not client.spin_until(lambda: client.status_for(sec) is not None, grace):
        raise RuntimeError(f'no status for the map of stamp {sec} within {grace} s')
    when, status = client.status_for(sec)
    return when - published, answer_values(status)


def map_answers(client: SoakClient, name: str, args: argparse.Namespace,
                first: int) -> list[Answer]:
    """Send a map, then its changes, each once the last has its status; return the answers."""
    occupancy = occupancy_of(name)
    send(client, occupancy, first, args.grace)
    answers = []
    for sec, (kind, changed) in enumerate(
            changed_maps(occupancy, args.changes, args.side, args.seed), start=first + 1):
        latency, values = send(client, changed, sec, args.grace)
        answers.append(Answer(kind, latency, values))
        print(name, kind, f'{latency:.2f}', values.get('status'), values.get('solve_seconds'),
              flush=True)
    return answers


def summary_row(name: str, D: float, answers: list[Answer]) -> list[object]:
    """Return the page's row of a map: the medians of each kind and their ratios."""
    def median(kind, of):
        return statistics.median(of(answer) for answer in answers if answer.kind == kind)

    latency = [median(kind, lambda answer: answer.latency) for kind in KINDS]
    solve = [median(kind, lambda answer: float(answer.values['solve_seconds']))
             for kind in KINDS]
    optimal = sum(answer.values.get('status') == 'optimal' for answer in answers)
    small = [answer for answer in answers if answer.kind == 'small']
    updated = sum(answer.values.get('gains_updated') == 'True' for answer in small)
    return [name, f'{D:g}', len(small), f'{latency[0]:.2f}', f'{latency[1]:.2f}',
            f'{latency[1] / latency[0]:.2f}x', f'{solve[0]:.2f}', f'{solve[1]:.2f}',
            f'{solve[1] / solve[0]:.2f}x', f'{optimal} of {len(answers)}',
            f'{updated} of {len(small)}']


def main(argv: list[str] | None = None) -> int:
    """Send each map's changes to a node process and write the page."""
    parser = argparse.ArgumentParser(prog='python benchmarks/updates.py',
                                     description=__doc__.splitlines()[1])
    parser.add_argument('--maps', nargs='+', default=['warehouse', 'floorplan-2048'])
    parser.add_argument('--D', type=float, default=6.0, help='the rate budget, nats')
    parser.add_argument('--changes', type=int, default=8)
    parser.add_argument('--side', type=int, default=20, help='cells of the flipped square')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--grace', type=float, default=60.0,
                        help='seconds to wait for a status')
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'results' / 'updates.md')
    args = parser.parse_args(argv)
    measured = stamp(ROOT)
    domain_id = 30 + os.getpid() % 20
    rows = []
    with node_session(NAMESPACE, domain_id, {'D': args.D}) as (_, client):
        for index, name in enumerate(args.maps):
            answers = map_answers(client, name, args, first=1 + index * (2 * args.changes + 1))
            rows.append(summary_row(name, args.D, answers))
    body = [__doc__.split('\n\n', 1)[1].strip().replace('``', '`'), '',
            *markdown_table(HEADER, rows)]
    write_page(args.out, TITLE, command_line('python benchmarks/updates.py', argv), measured,
               body)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
