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
and attack it through ``ib_abstraction_ros.soak``'s client. The tests marked ``soak`` run
the soak script itself (minutes): ``python -m pytest test/test_reliability.py --soak``.
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

from diagnostic_msgs.msg import DiagnosticStatus
from ib_abstraction_ros import conversions
from ib_abstraction_ros import node as node_module
from ib_abstraction_ros import soak
from ib_abstraction_ros.errors import SolverError
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.node import AbstractionNode
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
from nav_msgs.msg import MapMetaData
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import harnessed
from std_msgs.msg import Header

DOMAIN_ID = 60 + os.getpid() % 10
D = soak.SOAK_D
TIMEOUT = 20.0


class Harness:
    """The soak client, with the node under test in the same process and executor."""

    def __init__(self, context):
        self.context = context
        self.namespace = '/reliability_' + uuid.uuid4().hex[:12]
        self.client = soak.SoakClient(context, self.namespace)
        self.node = None

    def start(self, **parameters):
        """Create the node with parameter overrides and return the client."""
        overrides = {'D': D, **parameters}
        self.node = AbstractionNode(
            context=self.context, namespace=self.namespace,
            parameter_overrides=[Parameter(name, value=value)
                                 for name, value in overrides.items()],
            cli_args=['--ros-args', '-r', f'/diagnostics:={self.namespace}/diagnostics'])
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
    return client.grid_for(sec) is None and bool(soak.solver_processes(os.getpid()))


def small(sec, size=24):
    """Return a small random valid map, solved in milliseconds."""
    return soak.good_map(np.random.default_rng(sec), sec, size)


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
    defaults = {name: spec.default for name, spec in node_module._PARAMETERS.items()
                if name in node_module._SETTINGS}
    return node_module._Settings(**{**defaults, 'D': D, **changes})


def test_malformed_corpus_interleaved_with_good_maps(ros):
    client = ros.start()
    bad = good = 0
    for msg, faults in soak.malformed_corpus(240, seed=7, good_every=12):
        sec = msg.header.stamp.sec
        client.publisher.publish(msg)
        if faults:
            bad += 1
            assert client.spin_until(lambda: client.status_for(sec, error=True), TIMEOUT), \
                (sec, faults)
            message = client.status_for(sec, error=True)[1].message
            words = [word for name in faults for word in soak.FAULTS[name][1]]
            assert message.startswith('map rejected: '), message
            assert any(word in message for word in words), (faults, message)
        else:
            good += 1
            assert client.spin_until(lambda: client.grid_for(sec), TIMEOUT), sec
            assert soak.same_grid(client.grid_for(sec)[1], soak.expected_grid(msg)), sec
    assert (bad, good) == (240, 20)
    assert client.get('D')[0] == [D]


def test_malformed_corpus_covers_every_fault_and_is_seeded():
    first = [(msg.header.stamp.sec, faults) for msg, faults in soak.malformed_corpus(120, 3)]
    again = [(msg.header.stamp.sec, faults) for msg, faults in soak.malformed_corpus(120, 3)]
    assert first == again
    assert {name for _, faults in first for name in faults} == set(soak.FAULTS)
    for msg, faults in soak.malformed_corpus(120, 3):
        if faults:
            with pytest.raises(ValueError):
                conversions.occupancy_grid_to_array(msg)


def test_bad_parameters_are_refused_and_nothing_changes(ros):
    client = ros.start()
    serve(client, small(1))
    names = sorted({name for name, _ in soak.BAD_PARAMETERS} - {'no_such_parameter'})
    before = client.get(*names)[0]
    grids, statuses = len(client.grids), len(client.statuses)
    for name, value in soak.BAD_PARAMETERS:
        (result,), seconds = client.set_each(**{name: value})
        assert not result.successful and result.reason, (name, value)
        assert seconds < 1.0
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
    late = soak.SoakClient(ros.context, ros.namespace)
    try:
        assert late.spin_until(lambda: late.grids, TIMEOUT)
        assert [grid.header.stamp.sec for _, grid in late.grids] == [2]
    finally:
        late.close()


def test_a_crashed_solver_process_is_reported_and_the_node_goes_on(ros):
    client = ros.start(time_limit=30.0)
    serve(client, small(1))
    client.publisher.publish(long_map(2, 2048))
    assert client.spin_until(lambda: soak.solver_processes(os.getpid()), TIMEOUT)
    client.spin_for(0.1)
    assert solving(client, 2)
    for pid in soak.solver_processes(os.getpid()):
        os.kill(pid, signal.SIGSEGV)
    assert client.spin_until(lambda: client.status_for(2, error=True), TIMEOUT)
    message = client.status_for(2, error=True)[1].message
    assert 'ended without a result' in message and '-11' in message, message
    assert len(client.grids) == 1
    msg = small(3)
    assert soak.same_grid(serve(client, msg), soak.expected_grid(msg))


def test_a_solver_error_is_reported_not_the_fallback(monkeypatch):
    def failing(*args, **kwargs):
        raise SolverError('HiGHS rejected the model')
    monkeypatch.setattr(node_module, 'solve', failing)
    sent = []
    occupancy = make_scenario('terrain', 32)
    node_module._solve_outcomes(occupancy, settings(), time.monotonic(),
                                lambda final, outcome: sent.append((final, outcome)))
    (first, fallback), (last, outcome) = sent
    assert not first and fallback.leaves is not None and fallback.I_X <= D
    assert last and outcome.error == 'HiGHS rejected the model'
    assert node_module._preferred(outcome, fallback, settings()) is outcome


def test_time_limit_publishes_the_best_feasible_tree_in_time(ros):
    limit = 0.5
    client = ros.start(time_limit=limit)
    serve(client, small(1))
    msg = long_map(2)
    start = time.monotonic()
    client.publisher.publish(msg)
    assert client.spin_until(lambda: client.grid_for(2), TIMEOUT)
    elapsed = client.grid_for(2)[0] - start
    assert client.spin_until(lambda: client.status_for(2), TIMEOUT)
    status = client.status_for(2)[1]
    found = values(status)
    assert elapsed <= limit + 0.5, elapsed
    assert float(found['I_X']) <= D
    if found['status'] != 'optimal':
        assert found['status'] == 'time_limit' and status.level == DiagnosticStatus.WARN
        assert math.isfinite(float(found['gap'])), found
    occupancy = conversions.occupancy_grid_to_array(msg)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    greedy = node_module._fallback_tree(tree, settings())
    assert float(found['I_Y']) >= greedy.I_Y * (1 - 1e-9)


@pytest.mark.parametrize('occupancy', [
    make_scenario('terrain', 64), make_scenario('floorplan', 128), make_scenario('terrain', 7),
    np.where(make_scenario('floorplan', (40, 90), 2) == 100, 100, -1).astype(np.int8),
], ids=['terrain64', 'floorplan128', 'terrain7', 'walls-and-unknown'])
def test_fallback_tree_meets_its_budget_and_its_bound_holds(occupancy):
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    for mode, bound in [('rate', 0.0), ('rate', 1.0), ('rate', 3.0), ('rate', 6.0),
                        ('rate', 1e9), ('relevance', 0.0), ('relevance', 0.5 * tree.I_XY),
                        ('relevance', tree.I_XY)]:
        case = settings(budget_mode=mode, **({'D': bound} if mode == 'rate' else
                                             {'D_hat': bound}))
        fallback = node_module._fallback_tree(tree, case)
        assert node_module._infeasibility(fallback, case) is None, (mode, bound)
        assert math.isclose(sum(fallback.leaves.information()), fallback.I_X + fallback.I_Y,
                            rel_tol=1e-9, abs_tol=1e-12)
        exact = solve(tree, **({'D': bound} if mode == 'rate' else {'D_hat': bound}))
        assert exact.status == 'optimal'
        if mode == 'rate':
            assert fallback.I_Y <= exact.I_Y * (1 + 1e-9) + 1e-15
            assert exact.I_Y <= fallback.bound * (1 + 1e-9) + 1e-15
        else:
            assert fallback.I_X >= exact.I_X * (1 - 1e-9) - 1e-15
            assert exact.I_X >= fallback.bound * (1 - 1e-9) - 1e-15


def test_preferred_tree_is_the_better_one_with_the_tighter_bound():
    Outcome = node_module._Outcome
    rate = settings()
    milp = Outcome(I_X=2.9, I_Y=0.20, status='time_limit', bound=0.30, gap=0.5)
    greedy = Outcome(I_X=3.0, I_Y=0.25, status='time_limit', bound=0.40, fallback=True)
    best = node_module._preferred(milp, greedy, rate)
    assert best.fallback and best.I_Y == 0.25 and best.status == 'time_limit'
    assert math.isclose(best.gap, (0.30 - 0.25) / 0.25)
    assert node_module._preferred(milp, None, rate) is milp
    optimal = Outcome(I_X=2.9, I_Y=0.2, status='optimal', bound=0.2, gap=0.0)
    assert node_module._preferred(optimal, greedy, rate) is optimal
    relevance = settings(budget_mode='relevance', D_hat=0.1)
    milp = Outcome(I_X=5.0, I_Y=0.1, status='time_limit', bound=2.0)
    greedy = Outcome(I_X=4.0, I_Y=0.1, status='time_limit', bound=1.0, fallback=True)
    best = node_module._preferred(milp, greedy, relevance)
    assert best.I_X == 4.0 and math.isclose(best.gap, (4.0 - 2.0) / 4.0)


def test_an_infeasible_tree_is_never_published():
    Outcome = node_module._Outcome
    assert node_module._infeasibility(Outcome(I_X=3.0 + 1e-6, I_Y=1.0), settings())
    assert node_module._infeasibility(Outcome(I_X=3.0, I_Y=1.0), settings()) is None
    floor = settings(budget_mode='relevance', D_hat=0.2)
    assert node_module._infeasibility(Outcome(I_X=1.0, I_Y=0.19), floor)
    assert node_module._infeasibility(Outcome(I_X=1.0, I_Y=0.2, status='infeasible'), floor)


def test_index_grid_and_painting_match_the_quadtree():
    rng = np.random.default_rng(4)
    for shape in [(1, 1), (1, 2), (3, 5), (7, 1), (33, 17), (64, 64), (100, 37), (1, 300)]:
        occupancy = rng.choice(np.array([-1, 0, 30, 100], dtype=np.int8), shape)
        tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
        for budget in [0.0, 1.0, 3.0, 1e9]:
            leaves = solve(tree, D=budget).leaves
            index = leaves.index_grid()
            np.testing.assert_array_equal(conversions._index_grid(leaves), index)
            values, painted = conversions.paint_leaves(leaves, occupancy)
            np.testing.assert_array_equal(values, conversions.leaf_occupancy(leaves,
                                                                             occupancy))
            np.testing.assert_array_equal(painted, values[index])


def test_parameters_answer_fast_during_a_long_solve(ros):
    client = ros.start(time_limit=60.0, D=8.0)
    serve(client, small(1))
    client.publisher.publish(long_map(2, 2048))
    assert client.spin_until(lambda: soak.solver_processes(os.getpid()), TIMEOUT)
    times = []
    while solving(client, 2) and len(times) < 12:
        times.append(client.get('D', 'time_limit')[1])
        if len(times) % 4 == 3:
            (result,), seconds = client.set_each(publish_borders=len(times) % 8 == 3)
            assert result.successful
            times.append(seconds)
        client.spin_for(0.02)
    assert len(times) >= 3, 'the solve ended too soon to measure'
    assert max(times) < 0.1, times


def test_maps_during_a_long_solve_are_coalesced_and_the_newest_is_solved(ros):
    client = ros.start(time_limit=2.0)
    serve(client, small(1))
    client.publisher.publish(long_map(2))
    assert client.spin_until(lambda: soak.solver_processes(os.getpid()), TIMEOUT)
    client.spin_for(0.5)     # the solver process of map 1 waits for the next map: map 2
    most = 0
    for sec in range(3, 33):
        client.publisher.publish(small(sec, 16))
        client.spin_for(0.02)
        most = max(most, len(soak.solver_processes(os.getpid())))
    assert client.spin_until(lambda: client.grid_for(32), TIMEOUT)
    client.spin_for(0.3)
    stamps = [grid.header.stamp.sec for _, grid in client.grids]
    assert stamps[:2] == [1, 2] and stamps[-1] == 32 and stamps == sorted(set(stamps))
    assert most <= 2
    if float(values(client.status_for(2)[1])['solve_seconds']) > 1.0:
        assert stamps == [1, 2, 32]


def node_process(namespace, session=False, **parameters):
    """Start the node as a process of its own, on this module's domain id."""
    return soak.NodeProcess(namespace, DOMAIN_ID, {'D': D, **parameters},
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
        tree = soak.process_tree(node.pid)
        assert node.solver_processes() and client.grid_for(1) is None
        code, seconds, output = node.interrupt(group=group, times=times)
    finally:
        node.close()
    assert code == 0, output
    assert seconds < 2.0, seconds
    assert 'Traceback' not in output and 'terminate' not in output, output
    assert 'abandoned the solve of the 2048 x 2048 map' in output, output
    time.sleep(0.5)
    assert [pid for pid in tree[1:] if soak.rss_kib(pid) is not None] == []


def test_the_solver_processes_end_with_a_killed_node(ros):
    node = node_process(ros.namespace, time_limit=60.0)
    try:
        client = ros.client
        assert client.parameters.wait_for_services(timeout_sec=TIMEOUT), node.output()
        client.publisher.publish(long_map(1, 2048))
        assert client.spin_until(lambda: node.solver_processes(), TIMEOUT), node.output()
        client.spin_for(0.1)
        tree = soak.process_tree(node.pid)
        os.kill(node.pid, signal.SIGKILL)
        deadline = time.monotonic() + 2.0
        while (any(soak.rss_kib(pid) is not None for pid in tree[1:])
               and time.monotonic() < deadline):
            time.sleep(0.05)
    finally:
        node.close()
    assert len(tree) >= 4  # the node, its resource tracker, fork server and solver
    assert [pid for pid in tree[1:] if soak.rss_kib(pid) is not None] == []


def test_python_m_runs_the_node_and_a_bad_parameter_exits_1():
    result = subprocess.run([sys.executable, '-m', 'ib_abstraction_ros.node', '--ros-args',
                             '-p', 'time_limit:=0.0'], capture_output=True, text=True,
                            timeout=TIMEOUT, env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID)))
    assert result.returncode == 1, result.stderr
    assert 'time_limit must be a finite number > 0' in result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.soak
def test_soak_script_passes_every_check(tmp_path):
    figures = tmp_path / 'figures.json'
    result = subprocess.run([sys.executable, '-m', 'ib_abstraction_ros.soak', '--json',
                             str(figures), '--domain-id', str(DOMAIN_ID)],
                            capture_output=True, text=True, timeout=1800,
                            cwd=Path(__file__).resolve().parents[1])
    assert result.returncode == 0, result.stdout[-5000:] + result.stderr[-5000:]
