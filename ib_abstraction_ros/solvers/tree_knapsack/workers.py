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
Forked worker processes: the threshold runs of the ladder, on more than one core.

A worker is forked with the solver's state as it is, and runs the tasks it is sent, one at a
time, sending back each result on its pipe; it is kept for the next task, as its first pages
written cost it a copy each. It dies with the process that forked it (Linux's parent-death
signal), so a solve that is killed, as the node kills a solve past its time limit, leaves no
worker behind.

A caller that holds large arrays a worker never reads, such as the map and its quadtree around
the informative core, names them with :func:`left_out`: the workers forked meanwhile do not
map their memory at all (``MADV_DONTFORK``), so it counts in no worker's resident memory.
"""

import contextlib
import ctypes
from multiprocessing.connection import Connection, Pipe, wait
import os
import signal
import sys
import time
from typing import Callable, Hashable, Iterable, Iterator, NamedTuple
import warnings

import numpy as np

# prctl's option that signals a process when the thread that forked it ends.
_PR_SET_PDEATHSIG = 1
_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith('linux') else None
# madvise's advice to leave a range out of the children forked from now on, and to undo it.
_MADV_DONTFORK, _MADV_DOFORK = 10, 11
# The least buffer left out: glibc's largest mmap threshold, so that the buffer is a mapping
# of its own, which nothing else shares.
_LEFT_OUT_LEAST = 32 << 20
_PAGE = os.sysconf('SC_PAGE_SIZE') if hasattr(os, 'sysconf') else 4096
# The arrays left out of the workers forked now, with their page ranges (start, length):
# held, so that no buffer is freed and its pages given to an array a worker reads.
_left_out: list[tuple[np.ndarray, int, int]] = []


def _page_range(array: np.ndarray) -> tuple[int, int] | None:
    """Return the whole pages of an array's own large buffer, (start, length), or None."""
    if not (array.flags.owndata and array.flags.c_contiguous
            and array.nbytes >= _LEFT_OUT_LEAST):
        return None
    start = -(-array.ctypes.data // _PAGE) * _PAGE
    end = (array.ctypes.data + array.nbytes) // _PAGE * _PAGE
    return (start, end - start) if end > start else None


@contextlib.contextmanager
def left_out(arrays: Iterable[np.ndarray]) -> Iterator[None]:
    """
    Leave the arrays' memory out of the workers forked within the context.

    Only arrays of at least 32 MiB that own their buffer are left out; a worker must not read
    any of them (it would fault). Nested contexts add to each other.
    """
    held = [(array, *span) for array in arrays
            if (span := _page_range(array)) is not None]
    _left_out.extend(held)
    try:
        yield
    finally:
        del _left_out[len(_left_out) - len(held):]


def _advise(advice: int) -> None:
    """Give every range left out the madvise advice."""
    for _, start, length in _left_out:
        _LIBC.madvise(ctypes.c_void_p(start), ctypes.c_size_t(length), advice)


def available_cores() -> int:
    """Return the cores this process may run on: 1 where workers cannot be forked."""
    if _LIBC is None or not hasattr(os, 'fork'):
        return 1
    return len(os.sched_getaffinity(0))


class Finished(NamedTuple):
    """The end of a task: its argument, its result and the seconds from its start."""

    argument: Hashable
    result: object
    seconds: float


class _Worker(NamedTuple):
    pid: int
    connection: Connection
    started: float


class Workers:
    """
    Worker processes that run ``run(argument)`` for the tasks they are started on.

    A task, named by its argument, goes to an idle worker, or to one forked for it; a worker
    is killed when its task is stopped. Use as a context manager: on leaving it every worker is
    killed and reaped.

    Parameters
    ----------
    run : callable
        Called in a worker with each task's argument; its return value, or the exception it
        raises, is the task's result. Both, and the argument, must pickle; the arguments of
        the tasks running at once must be distinct and hashable.

    """

    def __init__(self, run: Callable[[object], object]) -> None:
        self._run = run
        self._idle: list[_Worker] = []
        self._running: dict[Hashable, _Worker] = {}

    def __enter__(self) -> 'Workers':
        return self

    def __exit__(self, *_) -> None:
        for argument in self.running:
            self.stop(argument)
        while self._idle:
            _end(self._idle.pop())

    @property
    def running(self) -> list[Hashable]:
        """Return the arguments of the tasks still running, in the order they started."""
        return list(self._running)

    def start(self, argument: Hashable) -> None:
        """Start a task: run(argument) in an idle worker, or in one forked now."""
        worker = self._idle.pop() if self._idle else self._fork()
        try:
            worker.connection.send(argument)
        except OSError:             # the idle worker has gone: fork another
            _end(worker)
            worker = self._fork()
            worker.connection.send(argument)
        self._running[argument] = worker._replace(started=time.monotonic())

    def wait(self, deadline: float | None) -> list[Finished]:
        """
        Return the tasks that finish first, waiting for one until the deadline.

        A task that raised has the exception as its result; one whose worker died without a
        result has a ChildProcessError. Returns an empty list at the deadline.
        """
        timeout = None if deadline is None else max(deadline - time.monotonic(), 0.0)
        by_connection = {worker.connection: argument
                         for argument, worker in self._running.items()}
        finished = []
        for connection in wait(list(by_connection), timeout):
            argument = by_connection[connection]
            worker = self._running.pop(argument)
            try:
                result = connection.recv()
                self._idle.append(worker)
            except (EOFError, OSError):
                result = ChildProcessError('a worker of the tree knapsack ended without a '
                                           'result')
                _end(worker)
            finished.append(Finished(argument, result, time.monotonic() - worker.started))
        return finished

    def stop(self, argument: Hashable) -> None:
        """Stop a task: kill its worker and reap it."""
        _end(self._running.pop(argument))

    def _fork(self) -> _Worker:
        """Fork a worker from this process as it is now."""
        parent_end, worker_end = Pipe(duplex=True)
        parent = os.getpid()
        # The heap's free pages go back to the system first: a worker reusing them would copy
        # each one on its first write (a worker's first run took 2x as long, 1.35x after it).
        if hasattr(_LIBC, 'malloc_trim'):
            _LIBC.malloc_trim(0)
        with warnings.catch_warnings():
            # Python 3.12 warns of forking a process with threads. The worker only computes on
            # its own copy of the arrays and leaves with os._exit, taking no lock of theirs.
            warnings.simplefilter('ignore', DeprecationWarning)
            _advise(_MADV_DONTFORK)
            try:
                pid = os.fork()
            finally:
                _advise(_MADV_DOFORK)       # in the worker, of ranges it does not have
        if pid == 0:
            parent_end.close()
            _serve(worker_end, parent, self._run)
        worker_end.close()
        return _Worker(pid, parent_end, time.monotonic())


def _end(worker: _Worker) -> None:
    """Kill a worker, reap it and close its pipe."""
    try:
        os.kill(worker.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    os.waitpid(worker.pid, 0)
    worker.connection.close()


def _serve(connection: Connection, parent: int, run: Callable[[object], object]) -> None:
    """Run the tasks sent to this worker until its pipe closes, then leave, whatever happens."""
    code = 0
    try:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:       # the parent ended before the signal was set
            os._exit(0)
        while True:
            try:
                argument = connection.recv()
            except EOFError:
                break
            try:
                result = run(argument)
            except BaseException as error:   # the parent raises it
                result = error
            connection.send(result)
    except BaseException:
        code = 1
    finally:
        os._exit(code)
