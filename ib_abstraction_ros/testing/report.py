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
The stamp and the page of every benchmark and soak tool: figures are written, never pasted.

A tool takes :func:`stamp` when it starts measuring, and at the end :func:`write_page` writes
its Markdown page, headed by the line "Measured by `<command>`: <stamp>."
"""

import os
from pathlib import Path
import platform
import shlex
import subprocess
import sys
import time

import ib_abstraction_ros

__all__ = ['command_line', 'cpu_model', 'markdown_table', 'page', 'stamp', 'write_page']

# The code whose figures a page holds: a change here marks the commit as not the measured one.
MEASURED = ('ib_abstraction_ros', 'benchmarks', 'tools')


def cpu_model() -> str:
    """Return the CPU model, from the "model name" of ``/proc/cpuinfo`` where there is one."""
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or 'unknown CPU'


def _commit(checkout: Path) -> str:
    """Return the checkout's short commit, noting changes to the measured code."""
    def git(*args: str) -> str:
        return subprocess.run(['git', '-C', str(checkout), *args], capture_output=True,
                              text=True, check=True).stdout.strip()

    try:
        commit = git('rev-parse', '--short', 'HEAD')
        if git('status', '--porcelain', '--', *MEASURED):
            commit += ' with uncommitted changes'
    except (OSError, subprocess.CalledProcessError):
        commit = 'unknown'
    package = Path(ib_abstraction_ros.__file__).resolve().parent
    if not package.is_relative_to(checkout.resolve()):
        commit += f' (ib_abstraction_ros imported from {package})'
    return commit


def stamp(checkout: Path) -> str:
    """
    Return what figures are measured on: commit, date, CPU model, cores and load.

    Parameters
    ----------
    checkout : Path
        The git checkout the tool runs from.

    Returns
    -------
    str
        For example ``commit 1f55333, 2026-12-17 14:38 UTC, AMD EPYC, 2 cores, load average
        2.31``, the load average being that of the last minute, when the stamp is taken.

    """
    return (f'commit {_commit(checkout)}, {time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}'
            f', {cpu_model()}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}')


def command_line(prog: str, argv: list[str] | None) -> str:
    """
    Return the command a tool was run with, as a shell would read it.

    Parameters
    ----------
    prog : str
        How the tool is started, e.g. ``python benchmarks/solve.py``.
    argv : list of str or None
        Its arguments; ``sys.argv[1:]`` when None.

    Returns
    -------
    str
        The command line.

    """
    return shlex.join([*prog.split(), *(sys.argv[1:] if argv is None else argv)])


def markdown_table(header: list[str], rows: list[list[object]]) -> list[str]:
    """
    Return the lines of a Markdown table.

    Parameters
    ----------
    header : list of str
        The column names.
    rows : list of list
        The cells of each row, written with ``str``; a ``|`` in a cell is escaped and a line
        break becomes a space.

    Returns
    -------
    list of str
        The header line, the rule and one line per row.

    """
    def line(cells: list[object]) -> str:
        return '| ' + ' | '.join(str(cell).replace('|', '\\|').replace('\n', ' ')
                                 for cell in cells) + ' |'

    for row in rows:
        if len(row) != len(header):
            raise ValueError(f'the row {row} has {len(row)} cells, the header {header} has '
                             f'{len(header)}')
    return [line(header), '|' + ' --- |' * len(header), *map(line, rows)]


def page(title: str, command: str, measured: str, body: list[str]) -> str:
    """
    Return a tool's Markdown page: its title, the measured-by line, then its body.

    Parameters
    ----------
    title : str
        The page's heading.
    command : str
        The command that measured the figures (:func:`command_line`).
    measured : str
        The :func:`stamp` taken when the measuring began.
    body : list of str
        The lines of the page after the measured-by line.

    Returns
    -------
    str
        The page, ending in one newline.

    """
    return '\n'.join([f'# {title}', '', f'Measured by `{command}`: {measured}.', '',
                      *body]).rstrip('\n') + '\n'


def write_page(path: Path, title: str, command: str, measured: str, body: list[str]) -> None:
    """
    Write :func:`page` to ``path``, making its folder if need be.

    Parameters
    ----------
    path : Path
        The page.
    title, command, measured, body
        As for :func:`page`.

    """
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page(title, command, measured, body))
