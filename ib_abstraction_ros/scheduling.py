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
The node's solve scheduling without ROS: what is solved when, which solves finish, and where.

:class:`Requests` is what the node's callbacks ask of its worker thread, under one condition:
the map waiting (a newer map replaces one still waiting), the settings (a change has the
current map solved again, stopping the running solves), the focus poses (a focus that moved
has the current map solved again like a new map) and a stop. :func:`serve` is the worker's
loop on them.

:class:`Solves` holds the running solves, oldest first, and the solver process that waits
for the next map. At most ``limit`` solves run (:data:`MAX_SOLVES` in the node): a new solve
takes the place of the newest, so the oldest always finishes and abstractions keep coming
under a stream of maps, while a newer map replaces the newer solve. Finished solves are
handed on in the order they were started, and the process of the last one finished stays
idle, with its tree, for the next solve. A solve is anything with the small interface of
:class:`Job`, as :class:`~ib_abstraction_ros.ros.solver_process.SolveJob` has. This module
uses no ROS.
"""

from dataclasses import dataclass
import threading
import time
from typing import Callable
from typing import Generic
from typing import Protocol
from typing import TypeVar

from .focus_tracking import FocusPose
from .focus_tracking import FocusTracker
from .pipeline import Settings

__all__ = ['Job', 'MAX_SOLVES', 'Process', 'Requests', 'Solves', 'Wake', 'serve']

# Solves that may run at once in the node: the oldest always finishes, the newest gives way.
MAX_SOLVES = 2

# A map as the node hands it to the worker.
Map = TypeVar('Map')


class Process(Protocol):
    """A solver process that can be stopped."""

    def stop(self) -> None:
        """Kill the process, if it still runs, and release its resources."""


class Job(Protocol):
    """One map's solve, as :class:`Solves` schedules it."""

    @property
    def done(self) -> bool:
        """Whether the solve has its outcomes."""

    def poll(self, now: float) -> None:
        """Take what the solve has sent by ``now`` (a ``time.monotonic`` reading)."""

    def stop(self) -> None:
        """Stop the solve and its process."""

    def release(self) -> Process | None:
        """Return the process if it waits for another map, else stop it and return None."""


class Solves:
    """
    The running solves of a node, oldest first, and the solver process idle for the next.

    Parameters
    ----------
    limit : int
        The most solves that run at once, >= 1.

    """

    def __init__(self, limit: int = MAX_SOLVES) -> None:
        if limit < 1:
            raise ValueError(f'limit must be at least 1, got {limit}')
        self.limit = limit
        self._running: list[Job] = []
        self._idle: Process | None = None

    @property
    def running(self) -> tuple[Job, ...]:
        """Return the solves not handed on yet, oldest first."""
        return tuple(self._running)

    @property
    def idle(self) -> Process | None:
        """Return the process waiting for the next solve, None if there is none."""
        return self._idle

    def start(self, launch: Callable[[Process | None], Job]) -> None:
        """
        Start a solve, in place of the newest if ``limit`` solves run.

        Parameters
        ----------
        launch : callable
            ``launch(process)`` starts the solve in the idle process given, or in a new one
            when it is None, and returns it. The process is the solve's from then on, also
            when ``launch`` raises, which leaves no solve started.

        """
        if len(self._running) >= self.limit:
            self._running.pop().stop()
        process, self._idle = self._idle, None
        self._running.append(launch(process))

    def collect(self, now: float, publish: Callable[[Job], None]) -> None:
        """
        Poll every solve and hand the finished ones on, in the order they were started.

        A finished solve waits while an older one runs. The process of each solve handed on
        becomes the idle one, stopping the one before, even when ``publish`` raises.

        Parameters
        ----------
        now : float
            The ``time.monotonic`` reading the solves are polled at.
        publish : callable
            ``publish(job)`` for each finished solve, oldest first.

        """
        for job in self._running:
            job.poll(now)
        while self._running and self._running[0].done:
            job = self._running.pop(0)
            try:
                publish(job)
            finally:
                process = job.release()
                if process is not None:
                    self._replace_idle(process)

    def stop(self) -> None:
        """Stop every running solve; the idle process stays."""
        while self._running:
            self._running.pop().stop()

    def close(self) -> None:
        """Stop every running solve and the idle process."""
        self.stop()
        self._replace_idle(None)

    def _replace_idle(self, process: Process | None) -> None:
        """Stop the idle process, if any, and keep ``process`` idle instead."""
        if self._idle is not None:
            self._idle.stop()
        self._idle = process


@dataclass(frozen=True)
class Wake(Generic[Map]):
    """What the worker takes from :class:`Requests` when it wakes."""

    # A new map, or None.
    pending: Map | None
    # The settings changed: stop every solve and solve the current map again.
    resolve: bool
    # The focus moved: solve the current map again, the older solve finishing.
    refocus: bool
    # The settings and the focus of a solve started now.
    settings: Settings
    focus: FocusPose | None

    @property
    def solve_again(self) -> bool:
        """Whether to start a solve of the current map."""
        return self.pending is not None or self.resolve or self.refocus


class Requests(Generic[Map]):
    """
    What the node's callbacks ask of the worker, under one condition.

    Parameters
    ----------
    settings : Settings
        The node's settings at the start.

    """

    def __init__(self, settings: Settings) -> None:
        self._condition = threading.Condition()
        self._pending: Map | None = None
        self._resolve = self._refocus = self._stopping = False
        self.settings = settings
        # The map's frame, the last focus pose and the focus of the last solve asked for.
        self.poses = FocusTracker()

    @property
    def stopping(self) -> bool:
        """Whether the worker is asked to stop."""
        return self._stopping

    def offer(self, pending: Map, frame: str) -> FocusPose | None:
        """Have a new map solved; return the focus pose dropped for being in another frame."""
        with self._condition:
            dropped = self.poses.take_map(frame)
            self._pending = pending
            self._condition.notify()
        return dropped

    def change(self, settings: Settings) -> None:
        """Take the settings; if they differ, have the current map solved again under them."""
        with self._condition:
            if settings == self.settings:
                return
            if settings.prior == 'focus' and self.settings.prior != 'focus':
                self.poses.focus_latest()
            self.settings = settings
            self._resolve = True
            self._condition.notify()

    def take_pose(self, frame: str, position: tuple[float, float, float],
                  distance: float) -> str | None:
        """
        Take a focus pose, having the current map solved again if it becomes the focus.

        Parameters
        ----------
        frame : str
            The pose's frame.
        position : tuple of float
            (x, y, z) in that frame.
        distance : float
            ``focus_resolve_distance``, metres.

        Returns
        -------
        str or None
            Why the pose was rejected (:meth:`FocusTracker.rejection`), or None.

        """
        with self._condition:
            reason = self.poses.rejection(frame, position)
            if reason is None and self.poses.take_pose(
                    FocusPose(frame, position[0], position[1]), self.settings.prior == 'focus',
                    distance):
                self._refocus = True
                self._condition.notify()
        return reason

    def wait(self, timeout: float | None) -> Wake[Map] | None:
        """Wait for a request, at most ``timeout`` seconds (None: no limit); None on a stop."""
        with self._condition:
            self._condition.wait_for(
                lambda: (self._stopping or self._pending is not None or self._resolve
                         or self._refocus), timeout=timeout)
            if self._stopping:
                return None
            wake = Wake(self._pending, self._resolve, self._refocus, self.settings,
                        self.poses.focus)
            self._pending, self._resolve, self._refocus = None, False, False
        return wake

    def stop(self) -> None:
        """Ask the worker to stop."""
        with self._condition:
            self._stopping = True
            self._condition.notify_all()

    def resume(self) -> None:
        """Let a worker run again after a stop."""
        with self._condition:
            self._stopping = False

    def put_back(self, current: Map | None) -> None:
        """Keep the worker's current map waiting for its next start, unless a newer waits."""
        with self._condition:
            if self._pending is None:
                self._pending = current

    def clear(self) -> None:
        """Forget the map waiting, the requests and the focus poses."""
        with self._condition:
            self._pending, self._resolve, self._refocus = None, False, False
            self.poses = FocusTracker()


def serve(requests: Requests[Map], solves: Solves,
          start: Callable[[Map, Settings, FocusPose | None], None],
          publish: Callable[[Job], None],
          on_error: Callable[[Exception, Map | None, Settings], None],
          poll_period: float) -> None:
    """
    Run the worker's loop: start, watch and hand on solves as requests come, until a stop.

    Parameters
    ----------
    requests : Requests
        The requests of the node's callbacks.
    solves : Solves
        The running solves, which ``start`` starts.
    start : callable
        ``start(map, settings, focus)`` starts solving a map (with ``solves.start``).
    publish : callable
        ``publish(job)`` for each finished solve, oldest first.
    on_error : callable
        ``on_error(error, map, settings)`` for an exception of any of these; the loop goes on.
    poll_period : float
        How often running solves are polled, in seconds.

    """
    current: Map | None = None
    try:
        while (wake := requests.wait(poll_period if solves.running else None)) is not None:
            try:
                if wake.resolve:
                    solves.stop()
                if wake.pending is not None:
                    current = wake.pending
                if wake.solve_again and current is not None:
                    start(current, wake.settings, wake.focus)
                solves.collect(time.monotonic(), publish)
            except Exception as error:  # the worker must outlive a bug, too
                on_error(error, current, wake.settings)
    finally:
        requests.put_back(current)
