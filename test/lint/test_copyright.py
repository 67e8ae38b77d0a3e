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
Run ament_copyright on the package's files where ament_copyright is installed.

ament_copyright comes with a ROS 2 installation (``colcon test``); it has no wheel on the
package index, so a plain ``pip install '.[test]'`` skips this test.
"""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHECKED = [str(ROOT / name)
           for name in ('ib_abstraction_ros', 'test', 'benchmarks', 'tools', 'setup.py')]


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright():
    main = pytest.importorskip('ament_copyright.main').main
    rc = main(argv=CHECKED)
    assert rc == 0, 'Found errors'
