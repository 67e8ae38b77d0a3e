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
Reliability of the abstraction node: bad input, faults, load, time limits and shutdown.

The quick tests run a node in this process, or as a process of its own for the signals,
and attack it through the client of :mod:`ib_abstraction_ros.testing.clients`. The tests
marked ``soak`` run the soak script itself (minutes):
``python -m pytest test/ros/test_reliability.py --soak``.
"""

import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

from diagnostic_msgs.msg import DiagnosticStatus
from ib_abstraction_ros import pipeline
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.ros.node import AbstractionNode
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.testing import clients
from ib_abstraction_ros.testing import faults as corpus
from ib_abstraction_ros.testing import processes
from nav_msgs.msg import MapMetaData
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import domain_id
from ros_harness import harnessed
from ros_harness import quiet
from std_msgs.msg import Header

DOMAIN_ID = domain_id()
D = corpus.SOAK_D
TIMEOUT = 20.0


class Harness:
    """The soak client, with the node under test in the same process and executor."""

    def __init__(self, context):
        self.context = context
        self.namespace = '/reliability_' + uuid.uuid4().hex[:12]
        self.client = clients.SoakClient(context, self.namespace)
        self.node = None

    def start(self, **parameters):
        """Create the node with parameter overrides and return the client."""
        overrides = {'D': D, **parameters}
        self.node = quiet(AbstractionNode(
            context=self.context, namespace=self.namespace,
            parameter_overrides=[Parameter(name, value=value)
                                 for name, value in overrides.items()],
            cli_args=['--ros-args', '-r', f'/diagnostics:={self.namespace}/diagnostics']))
        self.client.executor.add_node(self.node)
        assert self.client.parameters.wait_for_services(timeout_sec=TIMEOUT)
        return self.client

    def close(self):
        """Destroy the node and the client."""
        if self.node is not None:
            self.node.destroy_node()
        self.client.close()


@pytest.fixture
def ros(monkeypatch):
    with harnessed(monkeypatch, DOMAIN_ID, Harness) as harness:
        yield harness


def map_msg(occupancy, sec):
    """Return a map message holding ``occupancy`` with stamp ``sec``."""
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0], resolution=0.05)
    info.origin.orientation.w = 1.0
    header = Header(frame_id='map')
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


def long_map(sec, size=1024):
    """Return a dense terrain whose solve takes a while: seconds of MILP, or of tree at 2048."""
    return map_msg(make_scenario('terrain', size, 1), sec)


def solving(client, sec):
    """Return whether the map of stamp ``sec`` is still being solved in this process."""
    return client.grid_for(sec) is None and bool(processes.solver_processes(os.getpid()))


def small(sec, size=24):
    """Return a small random valid map, solved in milliseconds."""
    return corpus.good_map(np.random.default_rng(sec), sec, size)


def values(status):
    """Return a diagnostic status's values as a dict."""
    return {kv.key: kv.value for kv in status.values}


def serve(client, msg):
    """Publish a map and return its abstraction once it is received."""
    client.publisher.publish(msg)
    sec = msg.header.stamp.sec
    assert client.spin_until(lambda: client.grid_for(sec), TIMEOUT), sec
    return client.grid_for(sec)[1]


def settings(**changes):
    """Return node settings: the defaults with ``changes``."""
    return pipeline.Settings(**{'D': D, **changes})


def test_malformed_corpus_interleaved_with_good_maps(ros):
    client = ros.start()
    bad = good = 0
    for msg, faults in corpus.malformed_corpus(240, seed=7, good_every=12):
        sec = msg.header.stamp.sec
        client.publisher.publish(msg)
        if faults:
            bad += 1
            assert client.spin_until(lambda: client.status_for(sec, error=True), TIMEOUT), \
                (sec, faults)
            message = client.status_for(sec, error=True)[1].message
            words = [word for name in faults for word in corpus.FAULTS[name][1]]
            assert message.startswith('map rejected: '), message
            assert any(word in message for word in words), (faults, message)
        else:
            good += 1
            assert client.spin_until(lambda: client.grid_for(sec), TIMEOUT), sec
            assert corpus.same_grid(client.grid_for(sec)[1], corpus.expected_grid(msg)), sec
    assert (bad, good) == (240, 20)
    assert client.get('D')[0] == [D]


def test_malformed_corpus_covers_every_fault_and_is_seeded():
    first = [(msg.header.stamp.sec, faults) for msg, faults in corpus.malformed_corpus(120, 3)]
    again = [(msg.header.stamp.sec, faults) for msg, faults in corpus.malformed_corpus(120, 3)]
    assert first == again
    assert {name for _, faults in first for name in faults} == set(corpus.FAULTS)
    for msg, faults in corpus.malformed_corpus(120, 3):
        if faults:
            with pytest.raises(ValueError):
                conversions.occupancy_grid_to_array(msg)


def test_bad_parameters_are_refused_and_nothing_changes(ros):
    client = ros.start()
    serve(client, small(1))
    names = sorted({name for name, _ in corpus.BAD_PARAMETERS} - {'no_such_parameter'})
    before = client.get(*names)[0]
    grids, statuses = len(client.grids), len(client.statuses)
    for name, value in corpus.BAD_PARAMETERS:
        # Each is answered (set_each raises after 20 s without an answer), and refused.
        (result,), _ = client.set_each(**{name: value})
        assert not result.successful and result.reason, (name, value)
    result, _ = client.set_atomically(D=5.0, unknown_probability=2.0)
    assert not result.successful and 'unknown_probability' in result.reason
    client.spin_for(0.5)
    assert client.get(*names)[0] == before
    assert (len(client.grids), len(client.statuses)) == (grids, statuses)


def test_setting_a_parameter_to_its_value_does_not_solve_again(ros):
    client = ros.start()
    serve(client, small(1))
    (result,), _ = client.set_each(D=D)
    assert result.successful
    client.spin_for(0.5)
    assert len(client.grids) == 1


def test_a_floor_above_the_information_is_reported_and_the_last_tree_stays(ros):
    client = ros.start()
    serve(client, small(2))
    start = time.monotonic()
    result, _ = client.set_atomically(budget_mode='relevance', D_hat=50.0)
    assert result.successful
    assert client.spin_until(lambda: client.errors_since(start), TIMEOUT)
    (status,) = client.errors_since(start)
    assert 'exceeds the information of the map' in status.message, status.message
    client.spin_for(0.3)
    assert len(client.grids) == 1
    late = clients.SoakClient(ros.context, ros.namespace)
    try:
        assert late.spin_until(lambda: late.grids, TIMEOUT)
        assert [grid.header.stamp.sec for _, grid in late.grids] == [2]
    finally:
        late.close()


def kill_solvers(client, sig, spared=()):
    """Wait for solver processes other than ``spared``, kill them; return their ids."""
    def victims():
        return [pid for pid in processes.solver_processes(os.getpid()) if pid not in spared]
    assert client.spin_until(victims, TIMEOUT)
    client.spin_for(0.1)
    killed = victims()
    for pid in killed:
        os.kill(pid, sig)
    return killed


def test_a_solver_process_that_dies_is_retried_and_the_map_abstracted(ros):
    # A latched map, published once: a death must not leave it without an abstraction.
    client = ros.start(time_limit=30.0)
    serve(client, small(1))
    client.publisher.publish(long_map(2))
    kill_solvers(client, signal.SIGKILL)
    assert client.spin_until(lambda: client.grid_for(2), 60.0), client.statuses[-1:]
    assert not client.errors_since(0.0)
    msg = small(3)
    assert corpus.same_grid(serve(client, msg), corpus.expected_grid(msg))


def test_a_solver_process_that_dies_twice_is_reported_with_the_likely_cause(ros):
    client = ros.start(time_limit=30.0)
    serve(client, small(1))
    client.publisher.publish(long_map(2, 2048))
    first = kill_solvers(client, signal.SIGSEGV)
    kill_solvers(client, signal.SIGKILL, spared=first)
    assert client.spin_until(lambda: client.status_for(2, error=True), TIMEOUT)
    message = client.status_for(2, error=True)[1].message
    assert 'ended without a result twice (exit codes -11 and -9: killed, most likely for ' \
        'memory)' in message and 'the map is 2048 x 2048 = 4194304 cells' in message \
        and 'max_cells = 67108864' in message, message
    assert len(client.grids) == 1
    msg = small(3)
    assert corpus.same_grid(serve(client, msg), corpus.expected_grid(msg))


def test_time_limit_publishes_the_best_feasible_tree_in_time(ros):
    limit = 0.5
    client = ros.start(time_limit=limit)
    serve(client, small(1))
    msg = long_map(2)
    client.publisher.publish(msg)
    assert client.spin_until(lambda: client.grid_for(2), TIMEOUT)
    assert client.spin_until(lambda: client.status_for(2), TIMEOUT)
    status = client.status_for(2)[1]
    found = values(status)
    # In time as the node measures it, from the solve's start to its result: within the
    # deadline's slack (0.15 s) and the grace of a solve without a tree (2 s).
    assert float(found['solve_seconds']) <= limit + 2.0, found
    assert float(found['I_X']) <= D
    if found['status'] != 'optimal':
        assert found['status'] == 'time_limit' and status.level == DiagnosticStatus.WARN
        assert math.isfinite(float(found['gap'])), found
    occupancy = conversions.occupancy_grid_to_array(msg)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    greedy = pipeline.fallback_tree(tree, settings())
    assert float(found['I_Y']) >= greedy.I_Y * (1 - 1e-9)


def test_parameters_are_answered_during_a_long_solve(ros):
    client = ros.start(time_limit=60.0, D=8.0)
    serve(client, small(1))
    client.publisher.publish(long_map(2, 2048))
    assert client.spin_until(lambda: processes.solver_processes(os.getpid()), TIMEOUT)
    answered = 0
    # Each call is answered (or raises after 20 s) while the solve of map 2 still runs: the
    # answers do not wait for the solve.
    while answered < 12:
        assert client.get('D', 'time_limit')[0] == [8.0, 60.0]
        if answered % 4 == 3:
            (result,), _ = client.set_each(publish_borders=answered % 8 == 3)
            assert result.successful
        if not solving(client, 2):
            break
        answered += 1
    assert answered >= 3, 'the solve ended too soon to see answers during it'


def test_maps_during_a_long_solve_are_coalesced_and_the_newest_is_solved(ros):
    client = ros.start(time_limit=2.0)
    serve(client, small(1))
    client.publisher.publish(long_map(2))
    assert client.spin_until(lambda: processes.solver_processes(os.getpid()), TIMEOUT)
    client.spin_for(0.5)     # the solver process of map 1 waits for the next map: map 2
    most = 0
    for sec in range(3, 33):
        client.publisher.publish(small(sec, 16))
        client.spin_for(0.02)
        most = max(most, len(processes.solver_processes(os.getpid())))
    published = time.monotonic()
    assert client.spin_until(lambda: client.grid_for(32), TIMEOUT)
    client.spin_for(0.3)
    stamps = [grid.header.stamp.sec for _, grid in client.grids]
    assert stamps[:2] == [1, 2] and stamps[-1] == 32 and stamps == sorted(set(stamps))
    assert most <= 2
    # Maps 3..31 all came during the solve of map 2 (a loaded machine may publish them slower
    # than it solves): each replaced the one before, and only the newest was published.
    if client.grid_for(2)[0] > published + 0.2:
        assert stamps == [1, 2, 32]


def alive(pids):
    """Return the processes of ``pids`` that still run."""
    return [pid for pid in pids if processes.rss_kib(pid) is not None]


def until(predicate, timeout=TIMEOUT):
    """Wait until ``predicate()`` holds, at most ``timeout`` seconds; return whether it does."""
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.05)
    return predicate()


def node_process(namespace, session=False, **parameters):
    """Start the node as a process of its own, on this module's domain id."""
    return processes.NodeProcess(namespace, DOMAIN_ID, {'D': D, **parameters},
                                 session=session)


@pytest.mark.parametrize('group, times', [(False, 1), (True, 2)],
                         ids=['sigint', 'terminal-ctrl-c-twice'])
def test_sigint_during_a_solve_exits_cleanly(ros, group, times):
    node = node_process(ros.namespace, session=group, time_limit=60.0)
    try:
        client = ros.client
        assert client.parameters.wait_for_services(timeout_sec=TIMEOUT), node.output()
        client.publisher.publish(long_map(1, 2048))
        assert client.spin_until(lambda: node.solver_processes(), TIMEOUT), node.output()
        client.spin_for(0.1)
        tree = processes.process_tree(node.pid)
        assert node.solver_processes() and client.grid_for(1) is None
        # A node still running 10 s after the signal is killed: exit code None.
        code, _, output = node.interrupt(group=group, times=times)
    finally:
        node.close()
    assert code == 0, output
    assert 'Traceback' not in output and 'terminate' not in output, output
    assert 'abandoned the solve of the 2048 x 2048 map' in output, output
    assert until(lambda: not alive(tree[1:])), alive(tree[1:])


def test_the_solver_processes_end_with_a_killed_node(ros):
    node = node_process(ros.namespace, time_limit=60.0)
    try:
        client = ros.client
        assert client.parameters.wait_for_services(timeout_sec=TIMEOUT), node.output()
        client.publisher.publish(long_map(1, 2048))
        assert client.spin_until(lambda: node.solver_processes(), TIMEOUT), node.output()
        client.spin_for(0.1)
        tree = processes.process_tree(node.pid)
        os.kill(node.pid, signal.SIGKILL)
        assert until(lambda: not alive(tree[1:])), alive(tree[1:])
    finally:
        node.close()
    assert len(tree) >= 4  # the node, its resource tracker, fork server and solver


def test_python_m_runs_the_node_and_a_bad_parameter_exits_1():
    result = subprocess.run([sys.executable, '-m', 'ib_abstraction_ros.node', '--ros-args',
                             '-p', 'time_limit:=0.0'], capture_output=True, text=True,
                            timeout=TIMEOUT, env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID)))
    assert result.returncode == 1, result.stderr
    assert 'time_limit must be a finite number > 0' in result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.soak
def test_soak_script_passes_every_check(tmp_path):
    figures, page = tmp_path / 'figures.json', tmp_path / 'soak.md'
    root = Path(__file__).resolve().parents[2]
    result = subprocess.run([sys.executable, str(root / 'tools' / 'soak.py'), '--json',
                             str(figures), '--out', str(page), '--domain-id', str(DOMAIN_ID)],
                            capture_output=True, text=True, timeout=1800, cwd=root)
    assert result.returncode == 0, result.stdout[-5000:] + result.stderr[-5000:]
    checks = json.loads(figures.read_text())['checks']
    text = page.read_text()
    assert text.splitlines()[2].startswith('Measured by `python tools/soak.py --json ')
    assert f'**{len(checks)} of {len(checks)} checks passed.**' in text
    assert all(f'\n| {check["name"]} | pass | ' in text for check in checks)
