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

"""The tests' one domain id: ROS_DOMAIN_ID when set, else distinct for concurrent processes."""

import os
from pathlib import Path
import subprocess
import sys

from ros_harness import domain_id
from ros_harness import DOMAIN_IDS

HERE = Path(__file__).resolve().parent
TIMEOUT = 60.0


def test_ros_domain_id_is_used_when_set(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '77')
    assert domain_id() == 77


def test_test_processes_running_at_once_get_distinct_domain_ids():
    env = {name: value for name, value in os.environ.items() if name != 'ROS_DOMAIN_ID'}
    # Each process claims its id, says it and holds it until its standard input closes.
    code = (f'import sys; sys.path.insert(0, {str(HERE)!r}); import ros_harness; '
            'print(ros_harness.domain_id(), ros_harness.domain_id(), flush=True); '
            'sys.stdin.read()')
    runs = [subprocess.Popen([sys.executable, '-c', code], env=env, text=True,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE)
            for _ in range(3)]
    try:
        said = [run.stdout.readline().split() for run in runs]
    finally:
        for run in runs:
            run.stdin.close()
            run.wait(TIMEOUT)
    assert all(len(ids) == 2 and ids[0] == ids[1] for ids in said), said
    ids = [int(first) for first, _ in said]
    assert len(set(ids)) == 3 and all(value in DOMAIN_IDS for value in ids), ids
