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
Live maps: ``python benchmarks/live_map.py [--out docs/results/live_map.md]``.

``abstraction_node`` runs in a process of its own with its defaults but ``D``, ``stability``
and a ``time_limit`` of one map period. It is sent the growing map of a robot that explores a
building (the ``slam`` scenario, ``--size`` 3000 x 4000 cells at the end, ``--frames`` frames)
at slam_toolbox's period (``map_update_interval``, ``--period`` 5 s), as slam_toolbox
publishes it: latched, each frame the whole map so far. Per frame the page gives the map's
size, the latency from its publication to its abstraction's status on ``/diagnostics`` (which
may come after the next frame; a frame the node gave up for a newer one has none), the
status and gap, the leaves and those not leaves of the last tree (with a stability), the peak
resident memory of the node and of its processes (solver processes included) over the
frame's period, and the sizes of the grid and marker messages received.
"""

import argparse
from dataclasses import dataclass
import os
from pathlib import Path
import sys
import time

from ib_abstraction_ros.ros.sequences import map_to_occupancy_grid
from ib_abstraction_ros.scenarios.exploration import slam_frames
from ib_abstraction_ros.testing.clients import node_session, SoakClient, status_values
from ib_abstraction_ros.testing.processes import NodeProcess
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import markdown_table
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
from rclpy.serialization import serialize_message
from visualization_msgs.msg import MarkerArray

ROOT = Path(__file__).resolve().parent.parent
NAMESPACE = '/live_map'
TITLE = 'Live maps: a growing building map at the SLAM period'
HEADER = ['frame', 'map', 'cells', 'latency s', 'status', 'gap', 'leaves', 'leaves changed',
          'peak RSS node MB', 'peak RSS processes MB', 'grid MB', 'markers MB']


@dataclass(frozen=True)
class FrameRow:
    """One frame: its map, what the node said of it and what it cost."""

    source: str
    shape: tuple[int, int]
    latency: float | None
    values: dict[str, str]
    peak_node_mb: float
    peak_tree_mb: float
    grid_mb: float | None
    markers_mb: float | None

    def cells(self) -> list[object]:
        """Return the page's cells of the frame."""
        values = self.values
        gap = values.get('gap', '')
        return [self.source.split()[-1], f'{self.shape[1]} x {self.shape[0]}',
                f'{self.shape[0] * self.shape[1] / 1e6:.1f} M',
                'none' if self.latency is None else f'{self.latency:.2f}',
                values.get('status', values.get('error', '-')),
                f'{float(gap):.1e}' if gap else '-', values.get('leaves', '-'),
                values.get('leaves_changed', '-'), f'{self.peak_node_mb:.0f}',
                f'{self.peak_tree_mb:.0f}', megabytes(self.grid_mb),
                megabytes(self.markers_mb)]


def megabytes(size: float | None) -> str:
    return '-' if size is None else f'{size:.2f}'


def last_size(messages: list, sec: int) -> float | None:
    """Return the serialized size in MB of the last message of a map stamp, None if none."""
    sizes = [len(serialize_message(msg)) / 1e6 for msg in messages if _stamp_of(msg) == sec]
    return sizes[-1] if sizes else None


def _stamp_of(msg) -> int | None:
    if isinstance(msg, MarkerArray):
        return msg.markers[0].header.stamp.sec if msg.markers else None
    return msg.header.stamp.sec


def run_frames(client: SoakClient, node: NodeProcess, markers: list,
               args: argparse.Namespace) -> list[FrameRow]:
    """Publish each frame at the period, then wait out the last answers; return the frames."""
    frames, published, peaks = [], [], []
    for sec, frame in enumerate(slam_frames(args.frames, (args.size[0], args.size[1]),
                                            args.seed), start=1):
        msg = map_to_occupancy_grid(frame)
        msg.header.stamp.sec = sec
        published.append(time.monotonic())
        client.publisher.publish(msg)
        client.spin_until(lambda: False, published[-1] + args.period - time.monotonic())
        frames.append((frame.source, frame.occupancy.shape))
        peaks.append(node.peak_since(published[-1]))
    # A frame's answer may come after the next frame: its latency counts all the same.
    client.spin_until(lambda: all(client.status_for(sec) for sec in range(1, len(frames) + 1)),
                      args.grace)
    rows = []
    for sec, ((source, shape), start, (peak_node, peak_tree, _)) in enumerate(
            zip(frames, published, peaks), start=1):
        answer = client.status_for(sec)
        rows.append(FrameRow(
            source, shape, None if answer is None else answer[0] - start,
            {} if answer is None else answer_values(answer[1]), peak_node / 1024, peak_tree / 1024,
            last_size([grid for _, grid in client.grids], sec), last_size(markers, sec)))
        print(' | '.join(map(str, rows[-1].cells())), flush=True)
    return rows


def answer_values(status) -> dict[str, str]:
    """Return a status's values, its message as 'error' on an ERROR."""
    values = status_values(status)
    if status.level == status.ERROR:
        values['error'] = 'ERROR: ' + status.message
    return values


def main(argv: list[str] | None = None) -> int:
    """Stream the frames to a node process and write the page."""
    parser = argparse.ArgumentParser(prog='python benchmarks/live_map.py',
                                     description=__doc__.splitlines()[1])
    parser.add_argument('--size', type=int, nargs=2, default=[3000, 4000],
                        metavar=('HEIGHT', 'WIDTH'), help='cells of the last frame')
    parser.add_argument('--frames', type=int, default=12)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--period', type=float, default=5.0, help='seconds between maps')
    parser.add_argument('--grace', type=float, default=30.0,
                        help='seconds to wait for the last answers after the last frame')
    parser.add_argument('--D', type=float, default=6.0, help='the rate budget, nats')
    parser.add_argument('--stability', type=float, default=1e-3)
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'results' / 'live_map.md')
    args = parser.parse_args(argv)
    measured = stamp(ROOT)
    domain_id = 30 + os.getpid() % 20
    parameters = {'D': args.D, 'stability': args.stability, 'time_limit': args.period}
    with node_session(NAMESPACE, domain_id, parameters) as (node, client):
        markers: list[MarkerArray] = []
        client.node.create_subscription(MarkerArray, 'abstract_map_markers', markers.append, 10)
        rows = run_frames(client, node, markers, args)
    answered = sum(row.latency is not None and row.latency <= args.period for row in rows)
    body = [__doc__.split('\n\n', 1)[1].strip().replace('``', '`'), '',
            *markdown_table(HEADER, [row.cells() for row in rows]), '',
            f'{answered} of {len(rows)} frames abstracted within the period of '
            f'{args.period:g} s.']
    write_page(args.out, TITLE, command_line('python benchmarks/live_map.py', argv), measured,
               body)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
