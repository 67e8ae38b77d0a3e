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
Stop signals during start-up: the executables exit 0, without a traceback, whenever one comes.

Each executable of the environment is started as a process, and SIGINT or SIGTERM is sent
at a delay counted from the moment its entry point has taken the signals over (the process
then catches SIGTERM, which /proc shows): within the imports, rclpy's initialisation, the
building of the node or its first spins.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest
from ros_harness import domain_id

BIN = Path(sys.executable).parent
DOMAIN_ID = domain_id()
TIMEOUT = 20.0

pytestmark = pytest.mark.skipif(not (BIN / 'abstraction_node').exists(),
                                reason=f'the executables are not installed in {BIN}')


def catches_sigterm(pid):
    """Tell whether a process has a handler for SIGTERM, from its SigCgt mask in /proc."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return False
    caught = next(line for line in status.splitlines() if line.startswith('SigCgt:'))
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


def interrupted(executable, number, delay, tmp_path, times=1):
    """Start an executable; signal it ``times``, 50 ms apart, ``delay`` s after it took over."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    err = tmp_path / 'stderr.txt'
    with open(err, 'w') as stderr:
        process = subprocess.Popen([str(BIN / executable), '--ros-args', '-p', 'D:=2.0'],
                                   env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                   stderr=stderr)
    try:
        deadline = time.monotonic() + TIMEOUT
        while not catches_sigterm(process.pid) and process.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.002)
        assert process.poll() is None, err.read_text()
        time.sleep(delay)
        for index in range(times):
            if index:
                time.sleep(0.05)
            if process.poll() is None:
                process.send_signal(number)
        code = process.wait(timeout=TIMEOUT)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return code, err.read_text()


@pytest.mark.parametrize('number, delay', [
    (signal.SIGINT, 0.0), (signal.SIGINT, 0.4), (signal.SIGINT, 0.9), (signal.SIGINT, 1.4),
    (signal.SIGINT, 2.0), (signal.SIGINT, 3.0),
    (signal.SIGTERM, 0.0), (signal.SIGTERM, 0.7), (signal.SIGTERM, 1.4), (signal.SIGTERM, 2.5),
])
def test_abstraction_node_stops_cleanly_whenever_signalled(tmp_path, number, delay):
    code, stderr = interrupted('abstraction_node', number, delay, tmp_path)
    assert code == 0, stderr
    assert 'Traceback' not in stderr and 'Error' not in stderr, stderr


@pytest.mark.parametrize('number, delay', [
    (signal.SIGINT, 0.5), (signal.SIGINT, 1.5), (signal.SIGTERM, 1.0),
])
def test_lifecycle_node_stops_cleanly_whenever_signalled(tmp_path, number, delay):
    code, stderr = interrupted('abstraction_lifecycle_node', number, delay, tmp_path)
    assert code == 0, stderr
    assert 'Traceback' not in stderr and 'Error' not in stderr, stderr


@pytest.mark.parametrize('delay', [0.3, 1.2, 2.5])
def test_ctrl_c_twice_stops_cleanly(tmp_path, delay):
    # The second Ctrl-C may come while the node is stopping, or as Python exits.
    code, stderr = interrupted('abstraction_node', signal.SIGINT, delay, tmp_path, times=2)
    assert code == 0, stderr
    assert 'Traceback' not in stderr and 'Error' not in stderr, stderr
