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

"""The README and docs/ stay true: the Python example runs as printed, every link resolves."""

import contextlib
import io
from pathlib import Path
import re

import pytest

ROOT = next(path for path in Path(__file__).resolve().parents if (path / 'setup.py').exists())
README = ROOT / 'README.md'
PAGES = [README, *sorted((ROOT / 'docs').rglob('*.md'))]
# The pages of measured figures and the tool that writes each.
GENERATED = {
    'docs/results/solve.md': 'benchmarks/solve.py',
    'docs/results/sweep.md': 'benchmarks/sweep.py',
    'docs/results/fleet_benchmark.md': 'benchmarks/fleet.py',
    'docs/results/planning.md': 'benchmarks/planning.py',
    'docs/results/plan_burst.md': 'benchmarks/plan_burst.py',
    'docs/results/soak.md': 'tools/soak.py',
}
FRONT_DOOR_LINES = 250
FENCE = re.compile(r'^```(\w*)\n(.*?)^```$', re.MULTILINE | re.DOTALL)
LINK = re.compile(r'\]\(([^)\s]+)\)')
HEADING = re.compile(r'^#+ (.*)$', re.MULTILINE)


def fenced_blocks(text):
    """Return the (language, body) of every fenced block, in order."""
    return [(match.group(1), match.group(2)) for match in FENCE.finditer(text)]


def anchor(heading):
    """Return GitHub's anchor of a heading: lower case, punctuation dropped, '-' for spaces."""
    return re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')


def anchors(page):
    """Return the anchors of every heading of a Markdown page outside its code blocks."""
    prose = FENCE.sub('', page.read_text())
    return {anchor(heading) for heading in HEADING.findall(prose)}


def test_front_door_is_short():
    lines = README.read_text().count('\n')
    assert lines <= FRONT_DOOR_LINES, f'README.md has {lines} lines, more than {FRONT_DOOR_LINES}'


def test_python_example_prints_what_the_readme_says():
    blocks = fenced_blocks(README.read_text())
    python = [index for index, (language, _) in enumerate(blocks) if language == 'python']
    assert len(python) == 1, f'README.md has {len(python)} python blocks, expected 1'
    code = blocks[python[0]][1]
    language, expected = blocks[python[0] + 1]
    assert language == 'text', 'the python block must be followed by the text block it prints'
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, str(README), 'exec'), {'__name__': 'readme_example'})
    assert printed.getvalue() == expected
    assert 'QuadTree.from_grid' in code and 'solve(' in code and '.leaves' in code


@pytest.mark.parametrize('page', PAGES, ids=lambda page: page.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves(page):
    broken = []
    for target in LINK.findall(FENCE.sub('', page.read_text())):
        if re.match(r'\w+://', target):
            continue
        path, _, fragment = target.partition('#')
        resolved = (page.parent / path).resolve() if path else page
        name = resolved.relative_to(ROOT).as_posix() if resolved.is_relative_to(ROOT) else path
        if not resolved.exists():
            if name in GENERATED and not (ROOT / GENERATED[name]).exists():
                continue  # its tool is not in this checkout yet
            broken.append(f'{target}: no file {name}')
        elif fragment and resolved.suffix == '.md' and fragment not in anchors(resolved):
            broken.append(f'{target}: no heading #{fragment} in {name}')
    assert not broken, f'{page.name}: ' + '; '.join(broken)


@pytest.mark.parametrize('name', sorted(GENERATED))
def test_figures_are_stamped_by_their_tool(name):
    page, tool = ROOT / name, GENERATED[name]
    if not page.exists():
        assert not (ROOT / tool).exists(), f'{tool} exists but {name} was never written'
        pytest.skip(f'{tool} is not in this checkout yet')
    head = '\n'.join(page.read_text().splitlines()[:5])
    assert tool in head, f'{name} does not name {tool} at its top'
    assert re.search(r'commit [0-9a-f]{7}', head), f'{name} has no commit stamp at its top'


def test_readme_sweep_table_is_the_one_of_docs_sweep():
    # benchmarks/sweep.py --readme writes it from the same run as docs/results/sweep.md.
    readme = README.read_text()
    begin = '<!-- sweep: begin (written by benchmarks/sweep.py --readme; do not edit) -->'
    block = readme[readme.index(begin) + len(begin):readme.index('<!-- sweep: end -->')]
    block_lines = block.strip('\n').splitlines()
    sweep = (ROOT / 'docs' / 'results' / 'sweep.md').read_text().splitlines()
    stamp = sweep[2]
    table = sweep[4:sweep.index('', 4)]
    assert block_lines[0].split(': ', 1)[1] == stamp.split(': ', 1)[1]
    assert block_lines[2:] == table
    assert table[0].startswith('| instance |') and 'p50 s' in table[0] and 'unproven' in table[0]
