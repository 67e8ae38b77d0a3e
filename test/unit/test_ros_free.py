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

"""The numerical core imports without ROS: no rclpy, no message packages."""

import subprocess
import sys

import pytest

CORE = ['quadtree', 'solvers', 'maps', 'information', 'scenarios', 'focus', 'plane',
        'pipeline', 'planning', 'render', 'cli', 'errors', 'scheduling', 'focus_tracking']


@pytest.mark.parametrize('module', CORE)
def test_core_module_imports_without_ros(module):
    code = ('import sys; import ib_abstraction_ros.' + module + '; '
            'print(sorted(name for name in sys.modules if name.split(".")[0] in '
            '{"rclpy", "rosidl_runtime_py", "nav_msgs", "std_msgs", "builtin_interfaces"}))')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '[]', done.stdout
