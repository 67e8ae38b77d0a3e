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
Soak and stress test of ``abstraction_node``: attack a node process over DDS, print figures.

``python tools/soak.py`` starts the node as a process of its own (``python -m
ib_abstraction_ros.node``, on its own ROS domain id and namespace) and, from a client node,
sends it in turn: a seeded corpus of malformed ``OccupancyGrid`` messages interleaved with
good maps, each good map's abstraction checked cell by cell against the core library; a
flood of malformed maps; bad parameters through the ``SetParameters`` services, as
``ros2 param`` does; solver failures (a relevance floor above I(X;Y), a solver process
killed by SIGSEGV); maps on short time limits; 1024 x 1024 maps at 10 Hz for 60 s; parameter
calls during a long solve; and at last SIGINT during a solve. It samples the node's VmRSS
from ``/proc`` throughout, prints a table of figures and exits 1 if any check failed. The
page of its figures and checks, stamped with commit, date and CPU, is written to ``--out``
(``docs/results/soak.md`` by default). ``--quick`` runs a small version of every phase in
about a minute.
"""
import argparse
import copy
from dataclasses import asdict
from dataclasses import dataclass
from dataclasses import field
import json
import math
import os
from pathlib import Path
import signal
import statistics
import sys
import time
import uuid

from diagnostic_msgs.msg import DiagnosticStatus
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
from ib_abstraction_ros.testing.clients import node_session
from ib_abstraction_ros.testing.clients import SoakClient
from ib_abstraction_ros.testing.clients import status_values
from ib_abstraction_ros.testing.clients import TIMEOUT
from ib_abstraction_ros.testing.faults import bad_map
from ib_abstraction_ros.testing.faults import BAD_PARAMETERS
from ib_abstraction_ros.testing.faults import expected_grid
from ib_abstraction_ros.testing.faults import FAULTS
from ib_abstraction_ros.testing.faults import good_map
from ib_abstraction_ros.testing.faults import malformed_corpus
from ib_abstraction_ros.testing.faults import same_grid
from ib_abstraction_ros.testing.faults import SOAK_D
from ib_abstraction_ros.testing.processes import NodeProcess
from ib_abstraction_ros.testing.processes import process_tree
from ib_abstraction_ros.testing.processes import rss_kib
from ib_abstraction_ros.testing.report import command_line
from ib_abstraction_ros.testing.report import markdown_table
from ib_abstraction_ros.testing.report import stamp
from ib_abstraction_ros.testing.report import write_page
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
import numpy as np
from std_msgs.msg import Header

ROOT = Path(__file__).resolve().parent.parent
PHASES = ' '.join([
    'The node runs as a process of its own (`python -m ib_abstraction_ros.node`, on its own',
    'ROS domain id and namespace), attacked from a client node over DDS in turn by: a seeded',
    'corpus of malformed maps interleaved with good maps, each good abstraction checked cell',
    'by cell against the core library; a flood of malformed maps; bad parameters through the',
    '`SetParameters` services; solver failures (a relevance floor above I(X;Y), a solver',
    'process killed by SIGSEGV); maps under short time limits; large maps at 10 Hz while solves',
    'outlast the period; parameter calls during a long solve; and SIGINT during a solve. The',
    "node's VmRSS is sampled from `/proc` throughout.",
])


@dataclass(frozen=True)
class Check:
    """One check of a soak run: what it asserts, whether it passed, and what was seen."""

    name: str
    passed: bool
    detail: str


@dataclass
class SoakReport:
    """
    The figures and checks of a soak run.

    Attributes
    ----------
    figures : dict
        Measured figures by name, in the order measured.
    checks : list of Check
        Every check, in the order made.

    """

    figures: dict[str, object] = field(default_factory=dict)
    checks: list[Check] = field(default_factory=list)

    def check(self, name: str, passed: bool, detail: str = '') -> bool:
        """Record a check."""
        self.checks.append(Check(name, bool(passed), detail))
        print(f'  [{"ok" if passed else "FAIL"}] {name}' + (f': {detail}' if detail else ''),
              flush=True)
        return bool(passed)

    @property
    def passed(self) -> bool:
        """Whether every check passed."""
        return all(check.passed for check in self.checks)

    def page_body(self) -> list[str]:
        """Return the lines of the soak's page after its stamp: phases, figures, checks."""
        passed = sum(check.passed for check in self.checks)
        return [PHASES, '', f'**{passed} of {len(self.checks)} checks passed.**', '',
                '## Figures', '',
                *markdown_table(['figure', 'value'],
                                [[name, '-' if value is None else value]
                                 for name, value in self.figures.items()]),
                '', '## Checks', '',
                *markdown_table(['check', 'result', 'detail'],
                                [[check.name, 'pass' if check.passed else '**FAIL**',
                                  check.detail or '-'] for check in self.checks])]


def _corpus(client: SoakClient, node: NodeProcess, report: SoakReport, count: int,
            seed: int) -> int:
    """Send the malformed corpus in lock step; return the last stamp used."""
    start, rss_before = time.monotonic(), node.rss()
    bad = good = rejected = with_reason = correct = 0
    failures: list[str] = []
    sec = 0
    for msg, faults in malformed_corpus(count, seed):
        sec = msg.header.stamp.sec
        client.publisher.publish(msg)
        if faults:
            bad += 1
            found = client.spin_until(lambda: client.status_for(sec, error=True), 10.0)
            if found:
                rejected += 1
                message = client.status_for(sec, error=True)[1].message
                words = [word for name in faults for word in FAULTS[name][1]]
                if message.startswith('map rejected: ') and any(w in message for w in words):
                    with_reason += 1
                elif len(failures) < 5:
                    failures.append(f'{faults}: {message}')
            elif len(failures) < 5:
                failures.append(f'no rejection of {faults} (stamp {sec})')
        else:
            good += 1
            if client.spin_until(lambda: client.grid_for(sec), TIMEOUT):
                if same_grid(client.grid_for(sec)[1], expected_grid(msg)):
                    correct += 1
                elif len(failures) < 5:
                    client.spin_until(lambda: client.status_for(sec), 5.0)
                    found = client.status_for(sec)
                    failures.append(f'the abstraction of good map {sec} differs from the '
                                    f'core: {status_values(found[1]) if found else "no status"}')
            elif len(failures) < 5:
                failures.append(f'no abstraction of good map {sec}')
        if not node.alive():
            break
    peak = node.peak_since(start).node
    report.figures.update({
        'corpus: malformed maps sent': bad, 'corpus: good maps sent': good,
        'corpus: rejections with a reason': with_reason,
        'corpus: good abstractions equal to the core': correct,
        'corpus: seconds': round(time.monotonic() - start, 1),
        'corpus: RSS growth (MiB)': round((node.rss() - rss_before) / 1024, 1),
        'corpus: RSS peak over start (MiB)': round((peak - rss_before) / 1024, 1),
    })
    report.check('the node survived the corpus', node.alive())
    report.check('every malformed map was rejected with a reason', with_reason == bad == count,
                 f'{with_reason} of {bad}' + (f'; {failures}' if failures else ''))
    report.check('every good map got its correct abstraction', correct == good,
                 f'{correct} of {good}')
    return sec


def _flood(client: SoakClient, node: NodeProcess, report: SoakReport, count: int,
           seed: int, sec: int) -> int:
    """Send malformed maps back to back, then a good map; return the last stamp."""
    rng = np.random.default_rng(seed + 1)
    start = time.monotonic()
    for _ in range(count):
        sec += 1
        client.publisher.publish(bad_map(rng, sec)[0])
        client.executor.spin_once(timeout_sec=0)
    sec += 1
    msg = good_map(rng, sec)
    client.publisher.publish(msg)
    served = client.spin_until(lambda: client.grid_for(sec), TIMEOUT)
    client.spin_for(0.5)
    seen = len(client.errors_since(start))
    report.figures.update({'flood: malformed maps sent back to back': count,
                           'flood: rejections received': seen})
    report.check('after the flood the node serves a good map correctly',
                 node.alive() and served
                 and same_grid(client.grid_for(sec)[1], expected_grid(msg)))
    return sec


def _bad_parameters(client: SoakClient, node: NodeProcess, report: SoakReport) -> None:
    """Set every bad parameter; nothing may change."""
    names = ['D', 'D_hat', 'budget_mode', 'unknown_policy', 'unknown_probability',
             'time_limit', 'mip_rel_gap', 'max_cells', 'publish_borders', 'default_map',
             'default_map_delay']
    before, _ = client.get(*names)
    grids, statuses = len(client.grids), len(client.statuses)
    refused, times = 0, []
    for name, value in BAD_PARAMETERS:
        (result,), seconds = client.set_each(**{name: value})
        times.append(seconds)
        if not result.successful and result.reason:
            refused += 1
        else:
            print(f'    accepted {name} = {value!r}: {result.reason!r}')
    atomic, _ = client.set_atomically(D=5.0, time_limit=-1.0)
    after, _ = client.get(*names)
    client.spin_for(0.5)
    report.figures.update({'bad parameters refused': f'{refused} of {len(BAD_PARAMETERS)}',
                           'bad parameters: slowest answer (ms)': round(1e3 * max(times), 1)})
    report.check('every bad parameter is refused with a reason',
                 refused == len(BAD_PARAMETERS))
    report.check('a set of one good and one bad parameter is refused whole',
                 not atomic.successful and bool(atomic.reason), atomic.reason)
    report.check('after the bad parameters nothing changed',
                 after == before and len(client.grids) == grids
                 and len(client.statuses) == statuses and node.alive())


def _solver_failures(client: SoakClient, node: NodeProcess, report: SoakReport, sec: int,
                     long_map: OccupancyGrid) -> int:
    """Set a floor above I(X;Y), then crash solver processes; return the last stamp."""
    grids = len(client.grids)
    start = time.monotonic()
    result, _ = client.set_atomically(budget_mode='relevance', D_hat=1e3)
    floor = client.spin_until(lambda: client.errors_since(start), TIMEOUT)
    message = client.errors_since(start)[0].message if floor else ''
    client.spin_for(0.3)
    report.check('a floor above I(X;Y) is reported as such',
                 result.successful and 'exceeds' in message and 'information' in message,
                 message)
    report.check('the last good abstraction stays (no new one)', len(client.grids) == grids)
    client.set_atomically(budget_mode='rate', time_limit=30.0)
    client.spin_until(lambda: len(client.grids) > grids, TIMEOUT)
    sec += 1
    # Turned half round, so that no solver process keeps the long map's own tree for later.
    turned = OccupancyGrid(header=copy.deepcopy(long_map.header),
                           info=copy.deepcopy(long_map.info), data=long_map.data[::-1])
    _restamp(turned, sec)
    client.publisher.publish(turned)
    once = _kill_solvers(client, node, ())
    retried = bool(client.spin_until(lambda: client.grid_for(sec), 60.0))
    report.check('a solver process that dies is retried and its map abstracted',
                 bool(once) and retried and not client.status_for(sec, error=True)
                 and node.alive(), f'{len(once)} killed, then abstracted: {retried}')
    sec += 1
    _restamp(long_map, sec)
    grids = len(client.grids)
    client.publisher.publish(long_map)
    first = _kill_solvers(client, node, ())
    second = _kill_solvers(client, node, first)
    crashed = client.spin_until(lambda: client.status_for(sec, error=True), 10.0)
    message = client.status_for(sec, error=True)[1].message if crashed else ''
    client.spin_for(0.3)
    report.check('a solver process that dies twice is reported and the node goes on',
                 bool(first) and bool(second) and 'ended without a result twice' in message
                 and node.alive() and len(client.grids) == grids,
                 f'{len(first) + len(second)} killed: {message}')
    sec += 1
    msg = good_map(np.random.default_rng(sec), sec)
    client.publisher.publish(msg)
    report.check('after a solver crash the next map is abstracted correctly',
                 client.spin_until(lambda: client.grid_for(sec), TIMEOUT)
                 and same_grid(client.grid_for(sec)[1], expected_grid(msg)))
    return sec


def _kill_solvers(client: SoakClient, node: NodeProcess, spared) -> list[int]:
    """Kill the node's solver processes but the spared ones, once they run; return them."""
    client.spin_until(lambda: set(node.solver_processes()) - set(spared), 10.0)
    client.spin_for(0.5)
    victims = [pid for pid in node.solver_processes() if pid not in spared]
    for pid in victims:
        os.kill(pid, signal.SIGSEGV)
    return victims


def _restamp(msg: OccupancyGrid, sec: int) -> None:
    """Give a map a new stamp, and a new origin so that the node sees a new map."""
    msg.header.stamp.sec = sec
    msg.info.origin.position.x += 1.0


def _settle(client: SoakClient, sec: int, **parameters: object) -> int:
    """Make a small map the current one, then set parameters; return the last stamp."""
    sec += 1
    client.publisher.publish(good_map(np.random.default_rng(sec), sec, 16))
    client.spin_until(lambda: client.grid_for(sec), TIMEOUT)
    grids = len(client.grids)
    result, _ = client.set_atomically(**parameters)
    if result.successful:
        client.spin_until(lambda: len(client.grids) > grids, TIMEOUT)
    return sec


def _time_limits(client: SoakClient, report: SoakReport, sec: int, long_map: OccupancyGrid,
                 limits: list[float]) -> int:
    """Publish the long map under short time limits; return the last stamp."""
    overshoots = []
    for limit in limits:
        sec = _settle(client, sec, time_limit=limit) + 1
        _restamp(long_map, sec)
        start = time.monotonic()
        client.publisher.publish(long_map)
        if not client.spin_until(lambda: client.grid_for(sec), limit + TIMEOUT):
            report.check(f'time_limit {limit} s: an abstraction', False)
            continue
        received = client.grid_for(sec)[0]
        client.spin_until(lambda: client.status_for(sec), 5.0)
        values = status_values(client.status_for(sec)[1])
        overshoot = received - start - limit
        overshoots.append(overshoot)
        feasible = float(values['I_X']) <= SOAK_D
        report.check(f'time_limit {limit} s: published within T + 0.5 s, feasible, with '
                     'status and gap',
                     overshoot <= 0.5 and feasible and values['status'] in ('time_limit',
                                                                            'optimal')
                     and (values['status'] == 'optimal' or values['gap'] != ''),
                     f'after {received - start:.3f} s, status {values["status"]}, gap '
                     f'{values["gap"]}, I_X {values["I_X"]}, fallback {values["fallback"]}')
    report.figures['time limit: largest overshoot over T (s)'] = (
        round(max(overshoots), 3) if overshoots else None)
    return sec


def _load(client: SoakClient, node: NodeProcess, report: SoakReport, sec: int, size: int,
          rate: float, seconds: float) -> int:
    """Publish size x size maps at a rate while solves outlast the period; return the stamp."""
    report.figures['load: time_limit (s)'] = client.get('time_limit')[0][0]
    bases = [make_scenario('terrain', size, seed) for seed in range(4)]
    info = MapMetaData(width=size, height=size, resolution=0.05)
    info.origin.orientation.w = 1.0
    grids, start = len(client.grids), time.monotonic()
    rss_before, fds_before = node.rss(), node.fds()
    period, sent, last_msg, sent_at = 1.0 / rate, 0, None, 0.0
    answers, most_solvers, next_get = [], 0, start + 1.0
    while time.monotonic() - start < seconds:
        due = start + sent * period
        if time.monotonic() >= due:
            sec += 1
            occupancy = np.roll(bases[sent % 4], sent, axis=1)
            last_msg = conversions.array_to_occupancy_grid(occupancy, Header(frame_id='map'),
                                                           info)
            last_msg.header.stamp.sec = sec
            sent_at = time.monotonic()
            client.publisher.publish(last_msg)
            sent += 1
            most_solvers = max(most_solvers, len(node.solver_processes()))
        if time.monotonic() >= next_get:
            answers.append(client.get('D')[1])
            next_get += 1.0
        client.executor.spin_once(timeout_sec=max(0.0, min(due + period,
                                                           next_get) - time.monotonic()))
    last = sec
    served = client.spin_until(lambda: client.grid_for(last), 4 * TIMEOUT)
    latency = client.grid_for(last)[0] - sent_at if served else math.inf
    client.spin_until(lambda: client.status_for(last), 5.0)
    results = client.grids[grids:]
    stamps = [grid.header.stamp.sec for _, grid in results]
    solve_times = [float(status_values(status)['solve_seconds'])
                   for when, status in client.statuses
                   if when >= start and status.level != DiagnosticStatus.ERROR
                   and 'solve_seconds' in status_values(status)]
    last_solve = (float(status_values(client.status_for(last)[1])['solve_seconds'])
                  if client.status_for(last) else math.nan)
    peak, peak_tree, _ = node.peak_since(start)
    report.figures.update({
        'load: maps sent': f'{sent} of {size} x {size} at {rate:g} Hz for {seconds:g} s',
        'load: abstractions published': len(results),
        'load: median solve (s)': round(statistics.median(solve_times), 3) if solve_times
        else None,
        'load: latency of the last map (s)': round(latency, 3),
        'load: solve time of the last map (s)': round(last_solve, 3),
        'load: RSS growth of the node (MiB)': round((node.rss() - rss_before) / 1024, 1),
        'load: RSS peak of the node over start (MiB)': round((peak - rss_before) / 1024, 1),
        'load: RSS peak of node + solvers (MiB)': round(peak_tree / 1024, 1),
        'load: most solver processes at once': most_solvers,
        'load: file descriptors before / after': f'{fds_before} / {node.fds()}',
        'load: parameter get, median / slowest (ms)':
        f'{1e3 * statistics.median(answers):.1f} / {1e3 * max(answers):.1f}' if answers
        else None,
    })
    report.check('load: solves outlast the publishing period',
                 bool(solve_times) and statistics.median(solve_times) > period)
    report.check('load: the newest map is solved next (results in order, last one served)',
                 served and stamps == sorted(set(stamps)) and stamps[-1] == last)
    report.check('load: latency of the last map <= its solve time + 0.1 s',
                 latency <= last_solve + 0.1, f'{latency:.3f} s vs {last_solve:.3f} s')
    values = status_values(client.status_for(last)[1]) if client.status_for(last) else {}
    if values.get('status') == 'optimal':
        report.check("load: the last abstraction equals the core's",
                     same_grid(client.grid_for(last)[1], expected_grid(last_msg)))
    else:
        report.check('load: the last abstraction is within the budget',
                     served and float(values.get('I_X', math.inf)) <= SOAK_D,
                     f'status {values.get("status")}, I_X {values.get("I_X")}')
    report.check('load: bounded memory and solver processes',
                 peak - rss_before < 50 * 1024 and most_solvers <= 2)
    return sec


def _responsiveness(client: SoakClient, node: NodeProcess, report: SoakReport, sec: int,
                    long_map: OccupancyGrid, calls: int) -> int:
    """Get and set parameters during a long solve; return the stamp of its map."""
    sec = _settle(client, sec, time_limit=60.0) + 1
    _restamp(long_map, sec)
    client.publisher.publish(long_map)
    client.spin_until(lambda: node.solver_processes(), 10.0)
    client.spin_for(1.0)
    times, borders = [], False
    for index in range(calls):
        times.append(client.get('D', 'time_limit')[1])
        if index % 4 == 3:
            borders = not borders
            results, seconds = client.set_each(publish_borders=borders)
            times.append(seconds)
        client.spin_for(0.05)
    solving = client.grid_for(sec) is None and bool(node.solver_processes())
    report.figures.update({'responsiveness: parameter calls during a long solve': len(times),
                           'responsiveness: slowest answer (ms)': round(1e3 * max(times), 1),
                           'responsiveness: median answer (ms)':
                           round(1e3 * statistics.median(times), 1)})
    report.check('parameter get/set answers in under 100 ms during a long solve',
                 max(times) < 0.1 and solving, f'still solving: {solving}')
    return sec


def _shutdown(node: NodeProcess, report: SoakReport) -> None:
    """Interrupt the node during its solve and time the exit."""
    tree = process_tree(node.pid)
    solving = bool(node.solver_processes())
    code, seconds, output = node.interrupt()
    deadline = time.monotonic() + 2.0
    while any(rss_kib(pid) is not None for pid in tree[1:]) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [pid for pid in tree[1:] if rss_kib(pid) is not None]
    report.figures['shutdown: SIGINT to exit (s)'] = round(seconds, 3)
    report.check('SIGINT during a solve exits 0 within 2 s, no traceback, no process left',
                 solving and code == 0 and seconds < 2.0 and 'Traceback' not in output
                 and not left, f'exit code {code}, {len(left)} left, solving: {solving}')


def _long_map(candidates: list[tuple[str, int, float]], seconds: float) -> OccupancyGrid:
    """Return the first candidate map whose MILP needs more than ``seconds``, else the slowest."""
    slowest = (-1.0, None)
    for name, size, D in candidates:
        occupancy = make_scenario(name, size)
        tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
        abstraction = solve(tree, D=D, method='milp', time_limit=seconds)
        print(f'  {name} {size} x {size}, D = {D}: {abstraction.status} in '
              f'{abstraction.seconds:.2f} s', flush=True)
        slowest = max(slowest, (abstraction.seconds, occupancy), key=lambda pair: pair[0])
        if abstraction.status != 'optimal':
            break
    return _map_message(slowest[1])


def _map_message(occupancy: np.ndarray) -> OccupancyGrid:
    """Return a map message of a grid: 0.05 m cells in frame map, origin at (0, 0)."""
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0], resolution=0.05)
    info.origin.orientation.w = 1.0
    return conversions.array_to_occupancy_grid(occupancy, Header(frame_id='map'), info)


def run(domain_id: int, seed: int = 0, quick: bool = False,
        command: list[str] | None = None, load_time_limit: float = 10.0) -> SoakReport:
    """
    Run every phase against a node process and return the report.

    Parameters
    ----------
    domain_id : int
        The ROS domain id of the node and the client.
    seed : int
        Seed of the malformed corpus.
    quick : bool
        Run a small version of every phase.
    command : list of str, optional
        How to start the node.
    load_time_limit : float
        The node's ``time_limit`` during the load, in seconds.

    Returns
    -------
    SoakReport
        Figures and checks.

    """
    report = SoakReport()
    print('Calibrating a long solve:', flush=True)
    long_map = _long_map([('floorplan', 512 if quick else 1024, SOAK_D),
                          ('terrain', 2048, SOAK_D), ('floorplan', 2048, SOAK_D)], 3.0)
    report.figures['long solve map'] = f'{long_map.info.width} x {long_map.info.height}'
    namespace = '/soak_' + uuid.uuid4().hex[:10]
    with node_session(namespace, domain_id, {'D': SOAK_D}, command=command) as (node, client):
        if not client.parameters.wait_for_services(timeout_sec=TIMEOUT):
            report.check('the node starts', False, node.output())
            return report
        print('Warm-up', flush=True)
        warm = good_map(np.random.default_rng(seed), 10**6)
        client.publisher.publish(warm)
        report.check('warm-up map abstracted',
                     client.spin_until(lambda: client.grid_for(10**6), TIMEOUT))
        baseline = node.rss()
        report.figures['RSS after warm-up (MiB)'] = round(baseline / 1024, 1)
        print('Malformed corpus', flush=True)
        sec = _corpus(client, node, report, 200 if quick else 1000, seed)
        print('Flood', flush=True)
        sec = _flood(client, node, report, 100 if quick else 500, seed, sec)
        print('Bad parameters', flush=True)
        _bad_parameters(client, node, report)
        print('Solver failures', flush=True)
        sec = _solver_failures(client, node, report, sec, long_map)
        print('Time limits', flush=True)
        # A dense 1024 x 1024 map: its tree takes 0.2 s, so every limit can be kept.
        dense = _map_message(make_scenario('terrain', 512 if quick else 1024))
        sec = _time_limits(client, report, sec, dense, [1.0] if quick else [0.5, 1.0, 2.0])
        sec = _settle(client, sec, time_limit=load_time_limit)
        print('Load', flush=True)
        sec = _load(client, node, report, sec, 512 if quick else 1024, 10.0,
                    10.0 if quick else 60.0)
        peak = node.peak_since(0.0).node
        report.figures.update({
            'RSS at the end (MiB)': round(node.rss() / 1024, 1),
            'RSS growth over the run (MiB)': round((node.rss() - baseline) / 1024, 1),
            'RSS peak over warm-up (MiB)': round((peak - baseline) / 1024, 1)})
        report.check('RSS growth over the run under 50 MB', node.rss() - baseline < 48_828)
        print('Responsiveness', flush=True)
        sec = _responsiveness(client, node, report, sec, long_map, 12 if quick else 40)
        print('Shutdown', flush=True)
        _shutdown(node, report)
    return report


def main(argv: list[str] | None = None) -> int:
    """
    Run the soak from the command line and print its figures.

    Parameters
    ----------
    argv : list of str, optional
        Arguments, ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        0 if every check passed, 1 otherwise.

    """
    parser = argparse.ArgumentParser(prog='python tools/soak.py',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--domain-id', type=int,
                        default=int(os.environ.get('ROS_DOMAIN_ID', 64) or 64),
                        help='ROS domain id of the node and the client (default: '
                        '$ROS_DOMAIN_ID or 64)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the malformed corpus')
    parser.add_argument('--quick', action='store_true',
                        help='a small version of every phase, about a minute')
    parser.add_argument('--load-time-limit', type=float, default=10.0,
                        help="the node's time_limit during the load, in seconds (default 10)")
    parser.add_argument('--json', type=Path, help='also write the figures to this file')
    parser.add_argument('--out', type=Path, default=ROOT / 'docs' / 'results' / 'soak.md',
                        help='the Markdown page of the figures and checks (default '
                        'docs/results/soak.md)')
    parser.add_argument('--command', nargs='+',
                        help='start the node with this command instead of python -m '
                        'ib_abstraction_ros.node, e.g. abstraction_node')
    args = parser.parse_args(argv)
    start, measured = time.monotonic(), stamp(ROOT)
    report = run(args.domain_id, args.seed, args.quick, args.command, args.load_time_limit)
    report.figures['soak duration (s)'] = round(time.monotonic() - start, 1)
    width = max(len(name) for name in report.figures)
    print('\nFigures')
    for name, value in report.figures.items():
        print(f'  {name:<{width}}  {value}')
    failed = [check.name for check in report.checks if not check.passed]
    print(f'\n{len(report.checks) - len(failed)} of {len(report.checks)} checks passed'
          + ''.join(f'\n  FAILED: {name}' for name in failed))
    if args.json:
        args.json.write_text(json.dumps({
            'figures': report.figures,
            'checks': [asdict(check) for check in report.checks]}, indent=2))
    write_page(args.out, 'Soak of abstraction_node', command_line(parser.prog, argv), measured,
               report.page_body())
    print(f'wrote {args.out}')
    return 0 if report.passed else 1


if __name__ == '__main__':
    sys.exit(main())
