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
Tasks in forked worker processes: the threshold runs of the ladder, on more than one core.

A worker is forked with the solver's state as it is, runs one task and sends back its result
on a pipe. It dies with the process that forked it (Linux's parent-death signal), so a solve
that is killed, as the node kills a solve past its time limit, leaves no worker behind.
"""

import ctypes
from multiprocessing.connection import Connection, Pipe, wait
import os
import signal
import sys
import time
from typing import Callable, Hashable, NamedTuple
import warnings

# prctl's option that signals a process when the thread that forked it ends.
_PR_SET_PDEATHSIG = 1


def available_cores() -> int:
    """Return the cores this process may run on: 1 where workers cannot be forked."""
    if not (sys.platform.startswith('linux') and hasattr(os, 'fork')):
        return 1
    return len(os.sched_getaffinity(0))


class Finished(NamedTuple):
    """The end of a task: its key, its result and the seconds it ran (from its fork)."""

    key: Hashable
    result: object
    seconds: float


class _Worker(NamedTuple):
    pid: int
    reader: Connection
    started: float


class Workers:
    """
    Worker processes, one task each, forked as they are started.

    Use as a context manager: on leaving it every worker still running is killed and reaped.
    """

    def __init__(self) -> None:
        self._running: dict[Hashable, _Worker] = {}

    def __enter__(self) -> 'Workers':
        return self

    def __exit__(self, *_) -> None:
        for key in list(self._running):
            self.stop(key)

    def __len__(self) -> int:
        return len(self._running)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._running

    def keys(self) -> list[Hashable]:
        """Return the keys of the tasks still running."""
        return list(self._running)

    def start(self, key: Hashable, task: Callable[[], object]) -> None:
        """Fork a worker that runs task() and sends back what it returns or raises."""
        reader, writer = Pipe(duplex=False)
        parent = os.getpid()
        with warnings.catch_warnings():
            # Python 3.12 warns of forking a process with threads. The worker only computes on
            # its own copy of the arrays and leaves with os._exit, taking no lock of theirs.
            warnings.simplefilter('ignore', DeprecationWarning)
            pid = os.fork()
        if pid == 0:
            _serve(reader, writer, parent, task)
        writer.close()
        self._running[key] = _Worker(pid, reader, time.monotonic())

    def wait(self, deadline: float | None) -> list[Finished]:
        """
        Return the tasks that finish first, waiting for one until the deadline.

        A task that raised has the exception as its result; one whose worker died without a
        result has a ChildProcessError. Returns an empty list at the deadline.
        """
        timeout = None if deadline is None else max(deadline - time.monotonic(), 0.0)
        by_reader = {worker.reader: key for key, worker in self._running.items()}
        finished = []
        for reader in wait(list(by_reader), timeout):
            key = by_reader[reader]
            worker = self._running.pop(key)
            try:
                result = reader.recv()
            except (EOFError, OSError):
                result = ChildProcessError('a worker of the tree knapsack ended without a '
                                           'result')
            seconds = time.monotonic() - worker.started
            reader.close()
            os.waitpid(worker.pid, 0)
            finished.append(Finished(key, result, seconds))
        return finished

    def stop(self, key: Hashable) -> None:
        """Kill the worker of a task and reap it."""
        worker = self._running.pop(key)
        try:
            os.kill(worker.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.waitpid(worker.pid, 0)
        worker.reader.close()


def _serve(reader: Connection, writer: Connection, parent: int,
           task: Callable[[], object]) -> None:
    """Run task in the forked worker, send its result and leave, whatever happens."""
    code = 0
    try:
        reader.close()
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:       # the parent ended before the signal was set
            os._exit(0)
        try:
            result = task()
        except BaseException as error:   # the parent raises it
            result = error
        writer.send(result)
    except BaseException:
        code = 1
    finally:
        os._exit(code)


__all__ = ['available_cores', 'Finished', 'Workers']
