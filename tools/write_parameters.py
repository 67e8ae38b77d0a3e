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
Write the node's parameters, from their one table, into the README and the parameters file.

``python tools/write_parameters.py`` regenerates the README's parameters table (between its
``parameters`` markers) and ``config/abstraction_node.yaml`` from
:data:`ib_abstraction_ros.ros.parameters.PARAMETERS`; ``--check`` only says whether they are
current, and exits 1 when they are not. The tests run the check.
"""

import argparse
from pathlib import Path
import sys

from ib_abstraction_ros.ros.parameters import markdown_table
from ib_abstraction_ros.ros.parameters import parameter_text
from ib_abstraction_ros.ros.parameters import PARAMETERS

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / 'README.md'
PARAMETERS_FILE = ROOT / 'config' / 'abstraction_node.yaml'
BEGIN = ('<!-- parameters: begin (generated from ib_abstraction_ros/ros/parameters.py; '
         'do not edit) -->')
END = '<!-- parameters: end -->'
NODE_NAME = 'ib_abstraction'


def readme_text(readme: str) -> str:
    """Return the README with its parameters table regenerated."""
    start, end = readme.index(BEGIN) + len(BEGIN), readme.index(END)
    return readme[:start] + '\n' + markdown_table() + readme[end:]


def parameters_file_text() -> str:
    """Return ``config/abstraction_node.yaml``: every parameter at its default."""
    lines = ['# Every parameter of abstraction_node at its default; written by',
             '# tools/write_parameters.py from ib_abstraction_ros/ros/parameters.py.',
             '# ros2 run ib_abstraction_ros abstraction_node --ros-args --params-file <this file>',
             f'{NODE_NAME}:', '  ros__parameters:']
    for name, spec in PARAMETERS.items():
        lines.append(f'    # {spec.constraints or "true or false"}')
        value = parameter_text(spec.default)
        lines.append(f'    {name}: {repr(value) if isinstance(spec.default, str) else value}')
    return '\n'.join(lines) + '\n'


def main(args: list[str] | None = None) -> int:
    """Write (or with ``--check``, check) the README table and the parameters file."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='exit 1 if a file is not current, writing nothing')
    options = parser.parse_args(args)
    stale = []
    for path, text in ((README, readme_text(README.read_text())),
                       (PARAMETERS_FILE, parameters_file_text())):
        if path.exists() and path.read_text() == text:
            continue
        stale.append(path.relative_to(ROOT))
        if not options.check:
            path.write_text(text)
    if options.check and stale:
        print(f'not current: {", ".join(map(str, stale))}; run python tools/write_parameters.py',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
