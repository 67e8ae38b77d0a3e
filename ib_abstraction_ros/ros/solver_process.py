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
Solver processes: each solve of the node runs in a process forked from a fork server.

A :class:`SolverProcess` solves the maps it is sent one after another
(:func:`~ib_abstraction_ros.pipeline.solve_map`), keeping the last map's tree, so that a map
that changes only locally has its gains recomputed only above the changed cells. A
:class:`SolveJob` is one map's solve in such a process: it takes the outcomes as they come and
settles for the greedy fallback trees when the solve overruns its time limit; when its
process dies without a result (killed for memory, a crash), it solves the map once more in a
fresh process. The node keeps serving parameter calls while a process solves, a solver crash
cannot take the node down, and a solve can be stopped at once.
"""

import math
import multiprocessing
from multiprocessing import forkserver
from multiprocessing.connection import Connection
import os
import signal
import threading
import time
from typing import Callable

from nav_msgs.msg import OccupancyGrid
import numpy as np

from .diagnostics import stamp_text
from ..pipeline import budget_settings
from ..pipeline import Memory
from ..pipeline import Outcome
from ..pipeline import preferred
from ..pipeline import Settings
from ..pipeline import solve_map

__all__ = ['SolveJob', 'SolverProcess', 'start_fork_server']

# A solve still running this long after its time limit is stopped and its fallback tree
# published, in seconds.
_DEADLINE_SLACK = 0.15
# A solve that has not even a fallback tree this long after its time limit is stopped.
_OVERRUN_GRACE = 2.0
# How long to wait for a killed solver process to be reaped, in seconds.
_REAP_TIMEOUT = 1.0

# Solver processes are forked from a fork server that has this module loaded.
_PROCESSES = multiprocessing.get_context('forkserver')


def _send(connection: Connection, final: bool, outcome: Outcome) -> None:
    """Send an outcome to the node; it may have stopped listening."""
    try:
        connection.send((final, outcome))
    except OSError:
        pass


def _exit_with_node(life: Connection) -> None:
    """Exit this solver process as soon as the node's end of the life pipe closes."""
    try:
        life.poll(None)  # the node never sends: this returns when its end closes
    except OSError:
        pass
    os._exit(0)


def _serve(connection: Connection, life: Connection, occupancy: np.ndarray,
           settings: Settings, started: float) -> None:
    """
    Solve maps in a solver process, one after another, sending the outcomes to the node.

    The first map comes with the process; the next come on the connection, each once the
    node has taken the outcomes of the one before. The last map's tree is kept, so that a
    map that changes only locally has its gains recomputed only above the changed cells, and
    each budget's last tree is the next solve's start.
    """
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    # However the node ends, even killed, its solves end with it.
    threading.Thread(target=_exit_with_node, args=(life,), daemon=True).start()
    memory = Memory()
    while True:
        solve_map(occupancy, settings, started,
                  lambda final, outcome: _send(connection, final, outcome), memory)
        try:
            occupancy, settings, started = connection.recv()
        except (EOFError, OSError):
            os._exit(0)


def start_fork_server() -> None:
    """Start the solver processes' fork server, with this module loaded and SIGINT blocked."""
    _PROCESSES.set_forkserver_preload([__name__])
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


class SolverProcess:
    """A solver process, which solves the maps it is sent one after another."""

    def __init__(self, occupancy: np.ndarray, settings: Settings, started: float) -> None:
        """Start the process on its first map."""
        # The node sends maps and receives outcomes on the connection; it never writes to
        # the life pipe, whose end closing (the node ending, even killed) ends the process.
        self.connection, child = _PROCESSES.Pipe(duplex=True)
        life, self._life = _PROCESSES.Pipe(duplex=False)
        self._process = _PROCESSES.Process(
            target=_serve, args=(child, life, occupancy, settings, started),
            name='ib_abstraction_solve', daemon=True)
        try:
            self._process.start()
        except BaseException:
            self.connection.close()
            self._life.close()
            raise
        finally:
            child.close()
            life.close()

    @property
    def pid(self) -> int | None:
        """Return the process id, None before the process starts."""
        return self._process.pid

    @property
    def exitcode(self) -> int | None:
        """Return the exit code, None while the process runs."""
        return self._process.exitcode

    def reap(self) -> None:
        """Wait a moment for an ended process to be reaped, so that its exit code is known."""
        self._process.join(_REAP_TIMEOUT)

    def send(self, occupancy: np.ndarray, settings: Settings, started: float) -> None:
        """Give the idle process its next map."""
        self.connection.send((occupancy, settings, started))

    def stop(self) -> None:
        """Kill the process, if it still runs, and release its resources."""
        if self.connection.closed:
            return
        self.connection.close()
        self._life.close()
        if self._process.exitcode is None:
            self._process.kill()
            self._process.join(_REAP_TIMEOUT)
        if self._process.exitcode is not None:
            self._process.close()


class SolveJob:
    """One map's solve, of one budget or several, in a :class:`SolverProcess`."""

    def __init__(self, msg: OccupancyGrid, occupancy: np.ndarray, settings: Settings,
                 process: SolverProcess | None = None,
                 on_retry: Callable[[str], None] = lambda reason: None) -> None:
        """Solve the map in the idle process given, or in a new one."""
        self.msg, self.settings = msg, settings
        self.budgets = budget_settings(settings)
        self.started = time.monotonic()
        # The map is kept for one retry; the time limit runs from the attempt's start.
        self._occupancy, self._on_retry = occupancy, on_retry
        self._attempt_started, self._exit_codes = self.started, []
        self.seconds = math.nan
        self.outcomes: list[Outcome | None] = [None] * len(self.budgets)
        self.plane: np.ndarray | None = None
        self._fallbacks: list[Outcome | None] = [None] * len(self.budgets)
        self._idle = False
        if process is not None:
            try:
                process.send(occupancy, settings, self.started)
            except (OSError, ValueError):    # the idle process has gone: start another
                process.stop()
                process = None
        self.process = process or SolverProcess(occupancy, settings, self.started)

    @property
    def done(self) -> bool:
        """Whether every budget has its outcome."""
        return all(outcome is not None for outcome in self.outcomes)

    def poll(self, now: float) -> None:
        """Take the outcomes that have come; past the deadline, settle for the fallbacks."""
        while not self.done and self.process.connection.poll():
            try:
                final, outcome = self.process.connection.recv()
            except (EOFError, OSError):
                self.process.reap()
                self._exit_codes.append(self.process.exitcode)
                reason = self._retry() if len(self._exit_codes) == 1 else self._died()
                if reason:
                    self._settle(now, lambda index: Outcome(error=reason))
                return
            if self.plane is None:
                self.plane = outcome.plane
            index = outcome.budget
            if final:
                self.outcomes[index] = preferred(outcome, self._fallbacks[index],
                                                 self.budgets[index])
            else:
                self._fallbacks[index] = outcome
        if self.done:
            # Every outcome came from the process: it waits for its next map.
            self._idle = True
            self.seconds = now - self.started
            return
        overrun = now - self._attempt_started - self.settings.time_limit
        if overrun > _DEADLINE_SLACK:
            for index, fallback in enumerate(self._fallbacks):
                if self.outcomes[index] is None and fallback is not None:
                    self.outcomes[index] = fallback
            if self.done:
                self._settle(now, None)
            elif overrun > _OVERRUN_GRACE:
                self._settle(now, lambda index: Outcome(
                    error=f'the solve found no tree within time_limit = '
                          f'{self.settings.time_limit} s and was stopped'))

    def _retry(self) -> str:
        """Solve the map again in a fresh process, the one before having died; '' or why not."""
        self.process.stop()
        self._on_retry(f'the solver process of {self.describe()} ended without a result '
                       f'(exit code {self._exit_codes[0]}): solving it again in a new process')
        self._attempt_started = time.monotonic()
        try:
            self.process = SolverProcess(self._occupancy, self.settings, self._attempt_started)
        except OSError as error:
            return f'could not start a solver process to solve the map again: {error}'
        return ''

    def _died(self) -> str:
        """Say that both attempts' processes died, and what most often kills them."""
        height, width = self._occupancy.shape
        codes = ' and '.join(str(code) for code in self._exit_codes)
        # The kernel's out-of-memory killer sends SIGKILL.
        cause = ('killed, most likely for memory' if -signal.SIGKILL in self._exit_codes
                 else 'it crashed, or was killed')
        return (f'the solver process ended without a result twice (exit codes {codes}: '
                f'{cause}); the map is {width} x {height} = {height * width} cells, with '
                f'max_cells = {self.settings.max_cells}')

    def _settle(self, now: float, missing: Callable[[int], Outcome] | None) -> None:
        """Give the budgets without an outcome ``missing(index)`` and stop the process."""
        for index, outcome in enumerate(self.outcomes):
            if outcome is None:
                self.outcomes[index] = missing(index)
        self.seconds = now - self.started
        self.stop()

    def stop(self) -> None:
        """Kill the solver process, if it still runs, and release its resources."""
        self.process.stop()

    def release(self) -> SolverProcess | None:
        """Return the solver process if it finished the map and waits for another, else stop it."""
        if self._idle and self.process.exitcode is None:
            return self.process
        self.stop()
        return None

    def describe(self) -> str:
        """Describe the solve's map, e.g. 'the 256 x 256 map of stamp 2.000000000'."""
        info = self.msg.info
        return f'the {info.width} x {info.height} map of stamp {stamp_text(self.msg.header)}'
