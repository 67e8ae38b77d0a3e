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

"""The tree knapsack's worker processes: their tasks, their ends, and solves that use them."""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.solvers import informative_core, solve
from ib_abstraction_ros.solvers.tree_knapsack import search, TreeKnapsack, Tuning
from ib_abstraction_ros.solvers.tree_knapsack.workers import left_out, Workers
import numpy as np
import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith('linux'),
                                reason='workers are forked on Linux only')


def children(pid='self'):
    """Return the process ids of the children of a process, by /proc."""
    found = set()
    for task in Path(f'/proc/{pid}/task').iterdir():
        found.update(int(child) for child in (task / 'children').read_text().split())
    return found


def alive(pid):
    """Whether a process exists and is not a zombie."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except FileNotFoundError:
        return False
    return '\nState:\tZ' not in status


def results_of(workers, seconds=30.0):
    """Wait for every task of workers; return their results by key."""
    results = {}
    deadline = time.monotonic() + seconds
    while workers.running:
        finished = workers.wait(deadline)
        assert finished, 'a task did not finish in time'
        results.update((done.argument, done.result) for done in finished)
    return results


def call(function_and_argument):
    """Run a task of the tests' workers: a function of the module and its argument."""
    function, argument = function_and_argument
    return function(argument)


def worker_pid(_):
    """Return the process id of the worker that runs it."""
    return os.getpid()


def test_a_task_sends_back_what_it_returns_or_raises():
    with Workers(call) as workers:
        workers.start((sum, range(10)))
        workers.start((np.arange, 5))
        workers.start((math.sqrt, -1.0))
        results = results_of(workers)
    assert results[sum, range(10)] == 45
    assert results[np.arange, 5].tolist() == [0, 1, 2, 3, 4]
    assert isinstance(results[math.sqrt, -1.0], ValueError)


def test_a_worker_is_kept_for_the_next_task_and_one_that_dies_is_reported():
    with Workers(call) as workers:
        workers.start((worker_pid, 'first'))
        first = results_of(workers)[worker_pid, 'first']
        workers.start((worker_pid, 'second'))
        assert results_of(workers)[worker_pid, 'second'] == first != os.getpid()
        workers.start((os._exit, 3))
        assert isinstance(results_of(workers)[os._exit, 3], ChildProcessError)
        workers.start((worker_pid, 'after'))
        assert results_of(workers)[worker_pid, 'after'] not in (first, os.getpid())


def mapped(address):
    """Return whether an address lies in a mapping of the process that runs it."""
    for line in Path('/proc/self/maps').read_text().splitlines():
        low, high = (int(end, 16) for end in line.split()[0].split('-'))
        if low <= address < high:
            return True
    return False


def test_arrays_left_out_are_not_in_the_workers_memory():
    large, small = np.ones(5 << 20), np.ones(1000)        # 40 MiB, and 8 kB
    middle = [large.ctypes.data + large.nbytes // 2, small.ctypes.data]
    with left_out([large, small, large[::2]]):
        with Workers(call) as workers:
            workers.start((mapped, middle[0]))
            workers.start((mapped, middle[1]))
            workers.start((float, small.sum()))
            results = results_of(workers)
    assert results == {(mapped, middle[0]): False, (mapped, middle[1]): True,
                       (float, 1000.0): 1000.0}
    # Outside the context, and in this process all along, the array is whole.
    with Workers(call) as workers:
        workers.start((mapped, middle[0]))
        assert results_of(workers) == {(mapped, middle[0]): True}
    assert large.sum() == 5 << 20


def test_waiting_ends_at_the_deadline_and_leaving_kills_every_worker():
    before = children()
    with Workers(call) as workers:
        workers.start((time.sleep, 60))
        workers.start((time.sleep, 61))
        workers.start((abs, -1))
        started = children() - before
        assert len(started) == 3 and len(workers.running) == 3
        [idle] = workers.wait(time.monotonic() + 30)
        assert idle.argument == (abs, -1) and idle.result == 1
        assert workers.running == [(time.sleep, 60), (time.sleep, 61)]
        assert workers.wait(time.monotonic() + 0.05) == []
        workers.stop((time.sleep, 60))
        assert workers.running == [(time.sleep, 61)]
    assert not any(alive(pid) for pid in started)
    assert children() == before


def test_workers_die_with_the_process_that_forked_them():
    script = ('import time\n'
              'from ib_abstraction_ros.solvers.tree_knapsack.workers import Workers\n'
              'workers = Workers(time.sleep)\n'
              'workers.start(60)\n'
              'workers.start(61)\n'
              "print('started', flush=True)\n"
              'time.sleep(60)\n')
    process = subprocess.Popen([sys.executable, '-c', script], stdout=subprocess.PIPE,
                               text=True)
    try:
        assert process.stdout.readline().strip() == 'started'
        started = children(process.pid)
        assert len(started) == 2
        process.send_signal(signal.SIGKILL)
        process.wait(10)
        deadline = time.monotonic() + 10
        while any(alive(pid) for pid in started) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not any(alive(pid) for pid in started)
    finally:
        process.kill()
        process.wait(10)
        process.stdout.close()


def noise_core(seed, size):
    """Return the informative core of a quantised-noise map: slow proofs at its budgets."""
    occupancy = np.random.default_rng(seed).choice(np.array([0, 50, 100], np.int8),
                                                   size=(size, size))
    return informative_core(QuadTree.from_grid(*occupancy_to_probability(occupancy)))


# Every step of the ladder in two workers, whatever the tree (and the cores: see forked).
FORKED = Tuning(small_tree=0, near_gap=0.0, fork_seconds=0.0)


@pytest.fixture
def forked(monkeypatch):
    """Let the solver fork two workers, whatever the cores."""
    monkeypatch.setattr(search, 'available_cores', lambda: 2)


@pytest.mark.parametrize('seed', range(2))
def test_solves_in_workers_find_the_optimum_of_one_process(forked, seed):
    core = noise_core(seed, 32)
    before = children()
    forked_steps = 0
    for form in ('rate', 'relevance'):
        total = core.cost.sum() if form == 'rate' else math.fsum(core.gain)
        for share in (0.2, 0.45, 0.75, 0.9):
            alone = TreeKnapsack(core.cost, core.gain, core.parent).solve(form, share * total)
            solver = TreeKnapsack(core.cost, core.gain, core.parent, FORKED)
            paired = solver.solve(form, share * total, workers=2)
            assert alone.optimal and paired.optimal
            assert paired.value == alone.value == paired.bound
            forked_steps += solver.stats.forked_steps
    assert forked_steps >= 8
    assert children() == before


def test_a_deadline_stops_the_workers_and_keeps_the_incumbent(forked):
    core = noise_core(0, 256)
    # The sweep's noise-256 at 48% of the core's cost: proven in 2.2 s, 7x the deadline (at
    # 45%, proven in 0.45 s, a 0.5 s deadline let the proof through now and then).
    bound = 0.48 * core.cost.sum()
    before = children()
    solver = TreeKnapsack(core.cost, core.gain, core.parent, FORKED)
    started = time.monotonic()
    result = solver.solve('rate', bound, deadline=started + 0.3, workers=2)
    assert solver.stats.forked_steps and children() == before
    assert not result.optimal
    chosen = result.chosen
    assert all(not chosen[i] or chosen[core.parent[i]] for i in range(1, chosen.size))
    assert math.fsum(core.cost[chosen]) <= bound
    assert result.value == math.fsum(core.gain[chosen]) <= result.bound


@pytest.mark.parametrize('workers', [0, -1, 1.0, True, '2', None])
def test_bad_worker_counts_are_named(workers):
    core = noise_core(0, 8)
    with pytest.raises(InputError, match='workers must be an integer >= 1'):
        TreeKnapsack(core.cost, core.gain, core.parent).solve('rate', 0.1, workers=workers)
    tree = QuadTree.from_grid(np.full((8, 8), 0.3))
    for method in ('milp', 'greedy', 'qtree'):
        with pytest.raises(InputError, match='workers must be an integer >= 1'):
            solve(tree, D=0.1, method=method, workers=workers)


def test_more_workers_than_cores_run_on_the_cores_there_are():
    core = noise_core(1, 32)
    bound = 0.45 * core.cost.sum()
    alone = TreeKnapsack(core.cost, core.gain, core.parent).solve('rate', bound)
    many = TreeKnapsack(core.cost, core.gain, core.parent).solve('rate', bound, workers=64)
    assert many.optimal and many.value == alone.value
