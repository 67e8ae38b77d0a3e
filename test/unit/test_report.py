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

"""Tests of the stamp and the page that every benchmark and soak tool writes."""

import os
from pathlib import Path
import re
import subprocess

from ib_abstraction_ros.testing import report
import pytest


def git(checkout, *args):
    """Run git in a checkout as a throwaway author; return its output."""
    return subprocess.run(['git', '-C', str(checkout), '-c', 'user.name=test', '-c',
                           'user.email=test@example.com', *args], capture_output=True,
                          text=True, check=True).stdout.strip()


@pytest.fixture
def checkout(tmp_path):
    """Return a git checkout of one committed file in ib_abstraction_ros/."""
    (tmp_path / 'ib_abstraction_ros').mkdir()
    (tmp_path / 'ib_abstraction_ros' / 'core.py').write_text('x = 1\n')
    git(tmp_path, 'init', '-q')
    git(tmp_path, 'add', '.')
    git(tmp_path, 'commit', '-q', '-m', 'one')
    return tmp_path


def test_stamp_names_commit_date_cpu_cores_and_load(checkout):
    commit = git(checkout, 'rev-parse', '--short', 'HEAD')
    model = re.search(r'^model name\s*:\s*(.+)$', Path('/proc/cpuinfo').read_text(), re.M)
    stamp = report.stamp(checkout)
    # The package imported is the repository's, not this throwaway checkout's.
    assert stamp.startswith(f'commit {commit} (ib_abstraction_ros imported from ')
    assert re.search(r', \d{4}-\d\d-\d\d \d\d:\d\d UTC, ', stamp)
    assert f', {model.group(1).strip()}, {os.cpu_count()} cores, load average ' in stamp
    assert report.cpu_model() == model.group(1).strip()


def test_stamp_marks_changes_to_the_measured_code_only(checkout):
    commit = git(checkout, 'rev-parse', '--short', 'HEAD')
    (checkout / 'docs' / 'results').mkdir(parents=True)
    (checkout / 'docs' / 'results' / 'solve.md').write_text('a page being rewritten\n')
    assert report.stamp(checkout).startswith(f'commit {commit} (')
    (checkout / 'ib_abstraction_ros' / 'core.py').write_text('x = 2\n')
    assert report.stamp(checkout).startswith(f'commit {commit} with uncommitted changes (')


def test_stamp_outside_a_checkout_says_unknown(tmp_path):
    assert report.stamp(tmp_path).startswith('commit unknown')


def test_page_has_title_measured_by_line_and_body(tmp_path):
    path = tmp_path / 'docs' / 'results' / 'solve.md'
    report.write_page(path, 'The five benchmark budgets', 'python benchmarks/solve.py',
                      'commit abc1234, 2026-12-17 16:00 UTC, AMD EPYC, 2 cores, load average 1.00',
                      ['text', '', ''])
    assert path.read_text() == (
        '# The five benchmark budgets\n\nMeasured by `python benchmarks/solve.py`: commit '
        'abc1234, 2026-12-17 16:00 UTC, AMD EPYC, 2 cores, load average 1.00.\n\ntext\n')


def test_command_line_quotes_as_a_shell_reads_it():
    assert report.command_line('python tools/soak.py', ['--out', '/tmp/a b.md']) == \
        "python tools/soak.py --out '/tmp/a b.md'"


def test_markdown_table_escapes_cells_and_names_a_short_row():
    assert report.markdown_table(['check', 'detail'], [['a|b', 'one\ntwo'], [1, None]]) == [
        '| check | detail |', '| --- | --- |', '| a\\|b | one two |', '| 1 | None |']
    with pytest.raises(ValueError, match=r"the row \['x'\] has 1 cells, the header"):
        report.markdown_table(['check', 'detail'], [['x']])
