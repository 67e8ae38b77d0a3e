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
Burst benchmark: a burst of get_plan requests to the node while it abstracts new maps.

``python benchmarks/plan_burst.py [--requests 200] [--doc docs/results/plan_burst.md]`` from the
checkout. ``abstraction_node`` runs in a process of its own (``budget_mode leaves``,
``max_leaves`` 20,000) on warehouse; once its first abstraction is out, the client sends a
new map every second for ``--window`` seconds (10), each with a 20 x 20 patch of the last
one closed or opened, and, right after the first of them, every request at once from one
client (reliable, keep all). It reports how many requests are answered within the window,
how many with a path, the latency of each from the burst's start to its answer (p50, p99,
largest), and how many of the new maps the node abstracted within the window.
"""

import argparse
import os
from pathlib import Path
import sys
import time

from geometry_msgs.msg import PoseStamped
from ib_abstraction_ros.maps import load_map
from ib_abstraction_ros.planning import blocked_cells
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.ros.qos import SERVICE_QOS
from ib_abstraction_ros.testing.clients import node_session, SoakClient
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import markdown_table
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
from nav_msgs.msg import MapMetaData
from nav_msgs.srv import GetPlan
import numpy as np
from std_msgs.msg import Header

ROOT = Path(__file__).resolve().parent.parent
MAP = Path('/work/shared/maps/warehouse.yaml')
MAX_LEAVES = 20000
PATCH = 20
NAMESPACE = '/plan_burst'


def map_message(map_data, occupancy: np.ndarray, sec: int):
    """Return warehouse's placement with this occupancy, stamped ``sec``."""
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0],
                       resolution=map_data.resolution)
    info.origin.position.x, info.origin.position.y = map_data.origin[:2]
    header = Header(frame_id='map')
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


def pose(x: float, y: float) -> PoseStamped:
    """Return a pose in frame map."""
    msg = PoseStamped(header=Header(frame_id='map'))
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation.w = 1.0
    return msg


def burst(client: SoakClient, map_data, requests: int, seed: int, window: float) -> dict:
    """Publish a map every second for a while, the burst right after the first one."""
    occupancy = map_data.occupancy.copy()
    free = np.argwhere(~blocked_cells(occupancy))
    rng = np.random.default_rng(seed)
    cells = free[rng.integers(len(free), size=(requests, 2))][:, :, ::-1] + 0.5
    points = cells * map_data.resolution + np.asarray(map_data.origin[:2])
    patch = free[rng.integers(len(free))]
    rows, cols = slice(patch[0], patch[0] + PATCH), slice(patch[1], patch[1] + PATCH)
    planner = client.node.create_client(GetPlan, 'get_plan', qos_profile=SERVICE_QOS)
    if not planner.wait_for_service(timeout_sec=30.0):
        raise RuntimeError('get_plan did not appear')
    sec, next_map = 2, time.monotonic()
    answered: dict[int, float] = {}
    started, futures = None, []
    while started is None or time.monotonic() < started + window:
        if time.monotonic() >= next_map:
            occupancy[rows, cols] = np.where(occupancy[rows, cols] == 100, 0, 100)
            client.publisher.publish(map_message(map_data, occupancy, sec))
            sec, next_map = sec + 1, next_map + 1.0
        if started is None:
            started = time.monotonic()
            for index, (start, goal) in enumerate(points):
                future = planner.call_async(GetPlan.Request(start=pose(*start),
                                                            goal=pose(*goal)))
                future.add_done_callback(
                    lambda _, index=index: answered.setdefault(index, time.monotonic()))
                futures.append(future)
        client.executor.spin_once(timeout_sec=0.005)
    latency = np.array(sorted(answered.values())) - started
    return {'answered': len(answered), 'paths': sum(bool(future.result().plan.poses)
                                                    for future in futures if future.done()),
            'latency': latency, 'maps': sum(grid.header.stamp.sec >= 2
                                            for _, grid in client.grids),
            'published': sec - 2}


def main(argv=None) -> int:
    """Run the burst against a node process and write the doc page."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--requests', type=int, default=200)
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--window', type=float, default=10.0,
                        help='seconds of new maps, from the burst on; its answers count within')
    parser.add_argument('--doc', type=Path, default=ROOT / 'docs' / 'results' / 'plan_burst.md')
    args = parser.parse_args(argv)
    measured = stamp(ROOT)
    domain_id = 50 + os.getpid() % 50
    map_data = load_map(MAP)
    parameters = {'budget_mode': 'leaves', 'max_leaves': MAX_LEAVES}
    with node_session(NAMESPACE, domain_id, parameters) as (node, client):
        client.publisher.publish(map_message(map_data, map_data.occupancy, 1))
        if not client.spin_until(lambda: client.grid_for(1), 120.0):
            raise RuntimeError(f'no abstraction of the first map:\n{node.output()}')
        result = burst(client, map_data, args.requests, args.seed, args.window)
    latency = result['latency']
    # Latency p50, p99 and largest, in ms; '-' when nothing was answered.
    latencies = [f'{1e3 * value:.0f}' for value in (np.percentile(latency, 50),
                                                    np.percentile(latency, 99),
                                                    latency.max())] if latency.size else ['-'] * 3
    row = [f'{result["answered"]} of {args.requests}', str(result['paths']), *latencies,
           f'{result["maps"]} of {result["published"]}']
    print(row)
    write_page(args.doc, 'A burst of get_plan requests', command_line(
        'python benchmarks/plan_burst.py', argv), measured, [
        __doc__.split('\n\n', 1)[1].strip().replace('``', '`'),
        '',
        *markdown_table(['answered', 'with a path', 'latency p50 ms', 'p99 ms', 'largest ms',
                         'new maps abstracted in the window'], [row]),
    ])
    print(f'wrote {args.doc}')
    return 0 if result['answered'] == args.requests else 1


if __name__ == '__main__':
    sys.exit(main())
