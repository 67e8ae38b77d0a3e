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

"""A node in a process of its own, and what ``/proc`` says of it: its tree, memory, solvers."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import NamedTuple


def _stat(pid: int) -> list[str] | None:
    """Return the fields of /proc/<pid>/stat after the command name, or None."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    return text.rsplit(')', 1)[1].split()


def process_tree(pid: int) -> list[int]:
    """
    Return a process and its descendants, from ``/proc``.

    Parameters
    ----------
    pid : int
        The root process.

    Returns
    -------
    list of int
        ``pid`` first, then its descendants, parents before children.

    """
    children: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            fields_ = _stat(int(entry.name))
            if fields_:
                children.setdefault(int(fields_[1]), []).append(int(entry.name))
    tree, index = [pid], 0
    while index < len(tree):
        tree.extend(sorted(children.get(tree[index], [])))
        index += 1
    return tree


def rss_kib(pid: int) -> int | None:
    """
    Return a process's resident set size (VmRSS) in KiB, or None if it is gone.

    Parameters
    ----------
    pid : int
        The process.

    Returns
    -------
    int or None
        VmRSS from ``/proc/<pid>/status``.

    """
    return _kib_field(pid, 'status', 'VmRSS:')


def pss_kib(pid: int) -> int | None:
    """
    Return a process's proportional set size in KiB, or None if it is gone.

    Each page it shares counts a share: summed over processes that fork from one another, PSS
    counts a shared page once, and RSS once a process.

    Parameters
    ----------
    pid : int
        The process.

    Returns
    -------
    int or None
        Pss from ``/proc/<pid>/smaps_rollup``.

    """
    return _kib_field(pid, 'smaps_rollup', 'Pss:')


def _kib_field(pid: int, name: str, key: str) -> int | None:
    """Return the KiB of a ``key`` line of ``/proc/<pid>/<name>``, None if it is gone."""
    try:
        for line in Path(f'/proc/{pid}/{name}').read_text().splitlines():
            if line.startswith(key):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def solver_processes(pid: int) -> list[int]:
    """
    Return the solver processes of a node's process: the children of its fork server.

    Parameters
    ----------
    pid : int
        The process that runs the node.

    Returns
    -------
    list of int
        Their process ids.

    """
    parents = {child: (_stat(child) or ['', '-1'])[1] for child in process_tree(pid)}
    servers = {str(child) for child, parent in parents.items() if parent == str(pid)
               and 'multiprocessing.forkserver' in _cmdline(child)}
    return [child for child, parent in parents.items() if parent in servers]


def _cmdline(pid: int) -> str:
    """Return a process's command line, '' if it is gone."""
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def _fd_count(pid: int) -> int | None:
    """Return how many file descriptors a process holds, or None."""
    try:
        return len(os.listdir(f'/proc/{pid}/fd'))
    except OSError:
        return None


def _yaml(value: object) -> str:
    """Write a parameter value as ``--ros-args -p`` wants it."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    return repr(value)


class Peak(NamedTuple):
    """Memory of a node process, in KiB: its RSS, its process tree's RSS and PSS summed."""

    node: int
    processes: int
    processes_pss: int | None


class NodeProcess:
    """
    ``abstraction_node`` as a process of its own, sampled for memory.

    Parameters
    ----------
    namespace : str
        The node's namespace; ``/diagnostics`` is remapped into it.
    domain_id : int
        Its ROS domain id.
    parameters : dict
        ``-p`` parameters.
    command : list of str, optional
        How to start it; ``python -m ib_abstraction_ros.node`` by default.
    session : bool
        Start it in a session (and process group) of its own, as a terminal would.
    proportional : bool
        Also sample the PSS of its processes, which costs the kernel a walk of their pages.

    """

    def __init__(self, namespace: str, domain_id: int, parameters: dict[str, object],
                 command: list[str] | None = None, session: bool = False,
                 proportional: bool = False) -> None:
        self.namespace = namespace
        self._log = tempfile.TemporaryFile(mode='w+')
        arguments = ['--ros-args', '-r', f'__ns:={namespace}',
                     '-r', f'/diagnostics:={namespace}/diagnostics']
        for name, value in parameters.items():
            arguments += ['-p', f'{name}:={_yaml(value)}']
        environment = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
                           ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                           PYTHONUNBUFFERED='1')
        command = command or [sys.executable, '-m', 'ib_abstraction_ros.node']
        self.process = subprocess.Popen(command + arguments, env=environment,
                                        stdout=self._log, stderr=subprocess.STDOUT,
                                        start_new_session=session)
        self.pid = self.process.pid
        self._proportional = proportional
        self.samples: list[tuple[float, Peak]] = []
        self._sampling = threading.Event()
        self._sampler = threading.Thread(target=self._sample, daemon=True)
        self._sampler.start()

    def _sample(self) -> None:
        """Record the time and the :class:`Peak` fields every 0.2 s."""
        while not self._sampling.wait(0.2):
            node = rss_kib(self.pid)
            if node is None:
                return
            tree = process_tree(self.pid)
            total = sum(rss_kib(pid) or 0 for pid in tree)
            proportional = sum(pss_kib(pid) or 0 for pid in tree) if self._proportional \
                else None
            self.samples.append((time.monotonic(), Peak(node, total, proportional)))

    def rss(self) -> int:
        """Return the node's VmRSS now, in KiB (0 once it is gone)."""
        return rss_kib(self.pid) or 0

    def peak_since(self, start: float) -> 'Peak':
        """Return the largest memory of each kind sampled since a time, in KiB."""
        recent = [sample for when, sample in self.samples if when >= start]
        if not recent:
            return Peak(self.rss(), self.rss(), None)
        proportional = [sample.processes_pss for sample in recent
                        if sample.processes_pss is not None]
        return Peak(max(sample.node for sample in recent),
                    max(sample.processes for sample in recent),
                    max(proportional) if proportional else None)

    def fds(self) -> int | None:
        """Return how many file descriptors the node holds."""
        return _fd_count(self.pid)

    def solver_processes(self) -> list[int]:
        """Return the node's solver processes."""
        return solver_processes(self.pid)

    def alive(self) -> bool:
        """Return whether the node still runs."""
        return self.process.poll() is None

    def interrupt(self, timeout: float = 10.0, group: bool = False,
                  times: int = 1) -> tuple[int | None, float, str]:
        """
        Send SIGINT, as Ctrl-C does, and wait for the node to exit.

        Parameters
        ----------
        timeout : float
            Seconds to wait before killing it.
        group : bool
            Signal its whole process group, as Ctrl-C in a terminal does (start it with
            ``session``).
        times : int
            How many SIGINTs to send, 50 ms apart.

        Returns
        -------
        tuple
            The exit code (None if it had to be killed), the seconds it took and its output.

        """
        start = time.monotonic()
        for index in range(times):
            if index:
                time.sleep(0.05)
            if group:
                try:
                    os.killpg(self.pid, signal.SIGINT)
                except ProcessLookupError:
                    break
            elif self.alive():
                self.process.send_signal(signal.SIGINT)
        try:
            code = self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            code = None
        return code, time.monotonic() - start, self.output()

    def output(self) -> str:
        """Return what the node wrote to stdout and stderr so far."""
        self._log.flush()
        self._log.seek(0)
        return self._log.read()

    def close(self) -> None:
        """Kill the node if it still runs and stop sampling."""
        self._sampling.set()
        if self.alive():
            self.process.kill()
            self.process.wait()
        self._log.close()
