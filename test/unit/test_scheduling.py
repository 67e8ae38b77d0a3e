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
The node's solve scheduling without ROS: at most two solves, the oldest finishes, idle reuse.

The solves are deliberately simple: each finishes when the test says so, and its process is
a record of whether it was stopped; the policy is what is tested.
"""

import threading

from ib_abstraction_ros.focus_tracking import FocusPose
from ib_abstraction_ros.pipeline import Settings
from ib_abstraction_ros.scheduling import MAX_SOLVES
from ib_abstraction_ros.scheduling import Requests
from ib_abstraction_ros.scheduling import serve
from ib_abstraction_ros.scheduling import Solves
import pytest

TIMEOUT = 10.0


class Process:
    """A solver process: it only records whether it was stopped."""

    def __init__(self, name):
        self.name = name
        self.stopped = False

    def stop(self):
        self.stopped = True


class Job:
    """A solve of one map that finishes when told to, in the process it was given or a new one."""

    def __init__(self, name, process=None, settings=None):
        self.name, self.settings = name, settings
        self.process = process or Process(name)
        self.finished = threading.Event()
        self.done = False
        self.stopped = False

    def poll(self, now):
        self.done = self.finished.is_set()

    def stop(self):
        self.stopped = True
        self.process.stop()

    def release(self):
        if self.done and not self.stopped:
            return self.process
        self.stop()
        return None


def started(solves, name):
    """Start a job named ``name`` in ``solves``; return it."""
    solves.start(lambda process: Job(name, process))
    return solves.running[-1]


def names(jobs):
    return [job.name for job in jobs]


def test_the_newest_solve_gives_way_and_the_oldest_finishes():
    solves = Solves()
    assert solves.limit == MAX_SOLVES == 2
    first, second = started(solves, 'first'), started(solves, 'second')
    third = started(solves, 'third')
    assert second.stopped and not first.stopped and not third.stopped
    assert names(solves.running) == ['first', 'third']
    started(solves, 'fourth')
    assert third.stopped and names(solves.running) == ['first', 'fourth']
    with pytest.raises(ValueError):
        Solves(0)


def test_finished_solves_are_handed_on_in_the_order_they_were_started():
    solves, published = Solves(), []
    first, second = started(solves, 'first'), started(solves, 'second')
    second.finished.set()
    solves.collect(0.0, published.append)
    # The newer has finished, but waits for the older.
    assert published == [] and names(solves.running) == ['first', 'second']
    first.finished.set()
    solves.collect(0.0, published.append)
    assert published == [first, second] and solves.running == ()


def test_the_process_of_the_last_solve_finished_waits_for_the_next():
    solves = Solves()
    first, second = started(solves, 'first'), started(solves, 'second')
    first.finished.set()
    second.finished.set()
    solves.collect(0.0, lambda job: None)
    # Both processes waited; the newer one is kept, the older stopped.
    assert solves.idle is second.process
    assert first.process.stopped and not second.process.stopped
    third = started(solves, 'third')
    assert third.process is second.process and solves.idle is None
    # Without an idle process the next solve gets a new one.
    assert started(solves, 'fourth').process.name == 'fourth'


def test_a_solve_settled_without_its_process_leaves_the_idle_one():
    solves, published = Solves(), []
    first, second = started(solves, 'first'), started(solves, 'second')
    first.finished.set()
    # The second settles for its fallback at its deadline, stopping its process.
    second.stopped = True
    second.finished.set()
    solves.collect(0.0, published.append)
    assert published == [first, second]
    assert solves.idle is first.process and not first.process.stopped
    assert second.process.stopped


def test_a_failing_publish_still_keeps_the_process():
    solves = Solves()
    first = started(solves, 'first')
    first.finished.set()

    def publish(job):
        raise RuntimeError('publishing failed')

    with pytest.raises(RuntimeError):
        solves.collect(0.0, publish)
    assert solves.running == () and solves.idle is first.process


def test_a_launch_that_fails_starts_nothing():
    solves = Solves()
    first = started(solves, 'first')
    first.finished.set()
    solves.collect(0.0, lambda job: None)
    given = []

    def launch(process):
        given.append(process)
        raise OSError('no more processes')

    with pytest.raises(OSError):
        solves.start(launch)
    # The idle process went to the launch, which owns it now.
    assert given == [first.process] and solves.running == () and solves.idle is None


def test_stop_keeps_the_idle_process_and_close_stops_it():
    solves = Solves()
    first = started(solves, 'first')
    first.finished.set()
    solves.collect(0.0, lambda job: None)
    second, third = started(solves, 'second'), started(solves, 'third')
    solves.stop()
    assert second.stopped and third.stopped and solves.running == ()
    fourth = started(solves, 'fourth')
    solves.close()
    assert fourth.stopped and solves.idle is None and solves.running == ()


def test_a_newer_map_replaces_one_still_waiting():
    requests = Requests(Settings())
    assert requests.offer('map 1', 'map') is None
    assert requests.offer('map 2', 'map') is None
    wake = requests.wait(TIMEOUT)
    assert wake.pending == 'map 2' and wake.solve_again
    assert not wake.resolve and not wake.refocus and wake.settings == Settings()
    # Nothing asked: the wait times out with nothing to start.
    wake = requests.wait(0.0)
    assert wake.pending is None and not wake.solve_again


def test_new_settings_have_the_map_solved_again_and_the_same_do_not():
    requests = Requests(Settings())
    requests.change(Settings())
    assert not requests.wait(0.0).solve_again
    requests.change(Settings(D=5.0))
    wake = requests.wait(TIMEOUT)
    assert wake.resolve and wake.settings == Settings(D=5.0)
    assert requests.settings == Settings(D=5.0)


def test_a_focus_that_moves_has_the_map_solved_again():
    requests = Requests(Settings())
    requests.offer('map 1', 'map')
    requests.wait(0.0)
    # Under the uniform prior a pose is kept, and becomes the focus when the prior is on.
    assert requests.take_pose('map', (1.0, 2.0, 0.0), 1.0) is None
    assert not requests.wait(0.0).solve_again
    requests.change(Settings(prior='focus'))
    wake = requests.wait(TIMEOUT)
    assert wake.resolve and wake.focus == FocusPose('map', 1.0, 2.0)
    assert requests.take_pose('map', (1.5, 2.0, 0.0), 1.0) is None
    assert not requests.wait(0.0).solve_again
    assert requests.take_pose('map', (3.0, 2.0, 0.0), 1.0) is None
    wake = requests.wait(TIMEOUT)
    assert wake.refocus and not wake.resolve and wake.focus == FocusPose('map', 3.0, 2.0)
    assert requests.take_pose('odom', (9.0, 9.0, 0.0), 1.0).startswith(
        "focus pose rejected: its frame 'odom' is not the map's frame 'map'")
    assert not requests.wait(0.0).solve_again
    # A map in another frame drops the focus.
    assert requests.offer('map 2', 'odom') == FocusPose('map', 3.0, 2.0)
    assert requests.wait(TIMEOUT).focus is None


def test_a_stop_ends_the_wait_and_the_map_waits_for_the_next_start():
    requests = Requests(Settings())
    requests.stop()
    assert requests.stopping and requests.wait(None) is None
    requests.resume()
    requests.put_back('map 1')
    assert requests.wait(TIMEOUT).pending == 'map 1'
    # A map that came meanwhile is newer than the one put back.
    requests.offer('map 3', 'map')
    requests.put_back('map 2')
    assert requests.wait(TIMEOUT).pending == 'map 3'
    requests.offer('map 4', 'map')
    requests.clear()
    assert requests.wait(0.0).pending is None and requests.poses.map_frame is None


class Worker:
    """:func:`serve` in a thread, with jobs the test finishes and what it published."""

    def __init__(self):
        self.requests, self.solves = Requests(Settings()), Solves()
        self.jobs, self.published, self.errors = {}, [], []
        self.changed = threading.Condition()
        self.thread = threading.Thread(target=serve, args=(
            self.requests, self.solves, self.start, self.publish, self.on_error, 0.001))
        self.thread.start()

    def start(self, current, settings, focus):
        name = f'{current} D={settings.D:g}'
        self.solves.start(lambda process: Job(name, process, settings))
        with self.changed:
            self.jobs[name] = self.solves.running[-1]
            self.changed.notify_all()

    def publish(self, job):
        if job.name == 'broken D=3':
            raise RuntimeError('no publisher')
        with self.changed:
            self.published.append(job.name)
            self.changed.notify_all()

    def on_error(self, error, current, settings):
        with self.changed:
            self.errors.append((str(error), current, settings.D))
            self.changed.notify_all()

    def until(self, predicate):
        """Wait until ``predicate()`` holds, as the worker changes what it started and sent."""
        with self.changed:
            assert self.changed.wait_for(predicate, TIMEOUT)

    def job(self, name):
        self.until(lambda: name in self.jobs)
        return self.jobs[name]

    def stop(self):
        self.requests.stop()
        self.thread.join(TIMEOUT)
        assert not self.thread.is_alive()


def test_the_worker_publishes_the_oldest_first_under_a_stream_of_maps():
    worker = Worker()
    try:
        worker.requests.offer('map 1', 'map')
        first = worker.job('map 1 D=3')
        worker.requests.offer('map 2', 'map')
        second = worker.job('map 2 D=3')
        worker.requests.offer('map 3', 'map')
        third = worker.job('map 3 D=3')
        assert second.stopped and names(worker.solves.running) == ['map 1 D=3', 'map 3 D=3']
        third.finished.set()
        first.finished.set()
        worker.until(lambda: len(worker.published) == 2)
        assert worker.published == ['map 1 D=3', 'map 3 D=3']
        # New settings stop the solves and solve the last map again, in the idle process.
        worker.requests.offer('map 4', 'map')
        fourth = worker.job('map 4 D=3')
        worker.requests.change(Settings(D=5.0))
        again = worker.job('map 4 D=5')
        # The fourth took the idle process, and stopping it stopped the process too.
        assert fourth.process is third.process and fourth.stopped and third.process.stopped
        assert again.process.name == 'map 4 D=5' and again.settings == Settings(D=5.0)
    finally:
        worker.stop()
    # Stopped, the worker leaves its map waiting for the next start.
    assert worker.requests.wait(0.0) is None
    worker.requests.resume()
    assert worker.requests.wait(0.0).pending == 'map 4'


def test_the_worker_outlives_an_error():
    worker = Worker()
    try:
        worker.requests.offer('broken', 'map')
        worker.job('broken D=3').finished.set()
        worker.until(lambda: worker.errors)
        assert worker.errors == [('no publisher', 'broken', 3.0)]
        worker.requests.offer('map 2', 'map')
        worker.job('map 2 D=3').finished.set()
        worker.until(lambda: worker.published == ['map 2 D=3'])
    finally:
        worker.stop()
