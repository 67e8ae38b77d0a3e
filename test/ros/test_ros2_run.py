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
The ``ros2 run`` contract: colcon builds the package and its executable runs from the install.

The package is built from a copy of the repository with colcon (as an ament_python package),
the install's ``setup.bash`` is sourced, and ``abstraction_node`` is found with
ament_index_python as ``ros2 run`` finds it, then run as a process on its own domain id.
"""

import importlib.util
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
import uuid

from ament_index_python.packages import get_package_prefix
from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.ros.qos import MAP_QOS
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_harness import domain_id
from std_msgs.msg import Header

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec('colcon_core') is None
    or importlib.util.find_spec('colcon_ros') is None,
    reason='colcon is not installed: pip install colcon-common-extensions')

REPO = Path(__file__).resolve().parents[2]
PACKAGE = 'ib_abstraction_ros'
DOMAIN_ID = domain_id()
TIMEOUT = 30.0
COLCON = [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
          'sys.exit(main())']


def colcon(*args, cwd):
    """Run colcon with this interpreter and return its output; fail with its log."""
    result = subprocess.run([*COLCON, '--log-base', str(cwd / 'log'), *args], cwd=cwd,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


@pytest.fixture(scope='module')
def install(tmp_path_factory):
    """Build the package with colcon; return the install base and the sourced environment."""
    work = tmp_path_factory.mktemp('colcon')
    source = work / 'src' / PACKAGE
    shutil.copytree(REPO, source, ignore=shutil.ignore_patterns(
        '.git', 'build', 'install', 'log', '*.egg-info', '__pycache__', '.pytest_cache'))
    listed = colcon('list', '--base-paths', str(source), cwd=work)
    assert listed.split() == [PACKAGE, str(source), '(ros.ament_python)']
    colcon('build', '--base-paths', str(source), '--build-base', str(work / 'build'),
           '--install-base', str(work / 'install'), cwd=work)
    sourced = subprocess.run(['bash', '-c', 'source "$1/setup.bash" && env -0', 'bash',
                              str(work / 'install')], capture_output=True, check=True)
    env = dict(item.split('=', 1) for item in sourced.stdout.decode().split('\0') if item)
    env.update(ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return work / 'install', env


def executable(install, monkeypatch):
    """Find abstraction_node the way ``ros2 run`` does."""
    base, env = install
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    prefix = get_package_prefix(PACKAGE)
    assert Path(prefix) == base / PACKAGE
    path = Path(prefix) / 'lib' / PACKAGE / 'abstraction_node'
    assert os.access(path, os.X_OK)
    return path


def run_node(path, env, tmp_path, *arguments):
    """Start the node as a process; return it with the paths of its output files."""
    out, err = tmp_path / 'stdout.txt', tmp_path / 'stderr.txt'
    with open(out, 'w') as stdout, open(err, 'w') as stderr:
        process = subprocess.Popen([str(path), '--ros-args', *arguments], env=env,
                                   cwd=tmp_path, stdout=stdout, stderr=stderr)
    return process, out, err


def grid_msg(occupancy, sec):
    """Return a map message holding ``occupancy``."""
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0], resolution=0.05)
    info.origin.orientation.w = 1.0
    header = Header(frame_id='map')
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


@pytest.fixture
def ros(monkeypatch):
    """Give a tester node on the module's domain id, with an executor."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    executor = SingleThreadedExecutor(context=context)
    node = Node('ros2_run_tester', context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)


def spin_until(executor, predicate, process, timeout=TIMEOUT):
    """Spin until ``predicate()`` holds or the process dies; return whether it holds."""
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline and process.poll() is None:
        executor.spin_once(timeout_sec=0.05)
    return predicate()


def stop(process, err):
    """Interrupt the node as Ctrl-C does; return its exit code and standard error."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
    return process.returncode, err.read_text()


def test_installed_package_is_imported_from_the_install(install, tmp_path):
    base, env = install
    result = subprocess.run([sys.executable, '-c', 'import ib_abstraction_ros.node as m; '
                             'print(m.__file__)'], env=env, cwd=tmp_path, capture_output=True,
                            text=True, check=True)
    assert Path(result.stdout.strip()).is_relative_to(base)


def installed_parameters_file(install):
    """Return the parameters file colcon installed to the package's share directory."""
    path = install[0] / PACKAGE / 'share' / PACKAGE / 'config' / 'abstraction_node.yaml'
    assert path.is_file()
    return path


@pytest.mark.parametrize('parameters, D', [
    (['-p', 'D:=2.0'], 2.0),
    (['--params-file', 'installed'], 3.0),
], ids=['D-on-the-command-line', 'installed-parameters-file'])
def test_ros2_run_abstracts_a_published_map(install, ros, monkeypatch, tmp_path, parameters, D):
    path = executable(install, monkeypatch)
    parameters = [str(installed_parameters_file(install)) if argument == 'installed'
                  else argument for argument in parameters]
    node, executor = ros
    namespace = '/ros2_run_' + uuid.uuid4().hex[:12]
    occupancy = make_scenario('terrain', 32, seed=4)
    publisher = node.create_publisher(OccupancyGrid, f'{namespace}/grid', MAP_QOS)
    publisher.publish(grid_msg(occupancy, sec=3))
    grids, diagnostics = [], []
    node.create_subscription(OccupancyGrid, f'{namespace}/abstract_map', grids.append, MAP_QOS)
    node.create_subscription(DiagnosticArray, '/diagnostics', diagnostics.append, MAP_QOS)
    process, _, err = run_node(path, install[1], tmp_path, *parameters,
                               '-r', f'__ns:={namespace}', '-r', f'map:={namespace}/grid')

    def answered():
        return [grid for grid in grids if grid.header.stamp.sec == 3], [
            d for d in diagnostics if {kv.key: kv.value for kv in d.status[0].values}.get(
                'map_stamp') == '3.000000000']
    try:
        assert spin_until(executor, lambda: all(answered()), process), err.read_text()
    finally:
        code, stderr = stop(process, err)
    assert code == 0, stderr
    assert 'Traceback' not in stderr and 'terminate' not in stderr, stderr
    (grid,), (diagnostic,) = answered()
    (status,) = diagnostic.status
    assert status.level == DiagnosticStatus.OK
    assert status.name == 'ib_abstraction: map abstraction'
    values = {kv.key: kv.value for kv in status.values}
    assert float(values['D']) == D
    abstraction = solve(QuadTree.from_grid(*occupancy_to_probability(occupancy)), D=D)
    assert math.isclose(float(values['I_Y']), abstraction.I_Y, rel_tol=1e-8)
    assert list(grid.data) == abstraction.leaves.paint(
        [round(100 * p) for p in abstraction.leaves.p_occupied]).ravel().tolist()
    assert 'Abstracted the 32 x 32 map' in stderr


def test_ctrl_c_during_a_long_solve_exits_promptly(install, ros, monkeypatch, tmp_path):
    path = executable(install, monkeypatch)
    node, executor = ros
    namespace = '/ros2_run_' + uuid.uuid4().hex[:12]
    publisher = node.create_publisher(OccupancyGrid, f'{namespace}/map', MAP_QOS)
    publisher.publish(grid_msg(make_scenario('terrain', 32), sec=1))
    grids = []
    node.create_subscription(OccupancyGrid, f'{namespace}/abstract_map', grids.append, MAP_QOS)
    process, _, err = run_node(path, install[1], tmp_path, '-p', 'D:=6.0',
                               '-p', 'time_limit:=20.0',
                               '-r', f'__ns:={namespace}')
    try:
        assert spin_until(executor, lambda: grids, process), err.read_text()
        publisher.publish(grid_msg(make_scenario('floorplan', 256), sec=2))
        spin_until(executor, lambda: False, process, timeout=1.0)
    finally:
        code, stderr = stop(process, err)
    # stop kills a node still running after 10 s: exit status -9.
    assert code == 0, stderr
    assert 'Traceback' not in stderr and 'terminate' not in stderr, stderr
    assert 'Abstracted the 256' in stderr or 'abandoned' in stderr, stderr


@pytest.mark.parametrize('argument, reason', [
    ('D:=-1.0', 'D must be a finite number >= 0'),
    ('D:=3', 'D'),
    ('budget_mode:=both', 'budget_mode must be one of rate, relevance'),
])
def test_bad_startup_parameter_exits_with_a_message(install, monkeypatch, tmp_path, argument,
                                                    reason):
    path = executable(install, monkeypatch)
    process, _, err = run_node(path, install[1], tmp_path, '-p', argument)
    code = process.wait(timeout=TIMEOUT)
    stderr = err.read_text()
    assert code == 1, stderr
    assert reason in stderr and 'Traceback' not in stderr, stderr


def test_lifecycle_node_runs_from_the_install(install, ros, monkeypatch, tmp_path):
    path = executable(install, monkeypatch).with_name('abstraction_lifecycle_node')
    assert os.access(path, os.X_OK)
    node, executor = ros
    namespace = '/ros2_run_' + uuid.uuid4().hex[:12]
    publisher = node.create_publisher(OccupancyGrid, f'{namespace}/map', MAP_QOS)
    publisher.publish(grid_msg(make_scenario('terrain', 32), sec=5))
    grids = []
    node.create_subscription(OccupancyGrid, f'{namespace}/abstract_map', grids.append, MAP_QOS)
    change = node.create_client(ChangeState, f'{namespace}/ib_abstraction/change_state')
    process, _, err = run_node(path, install[1], tmp_path, '-p', 'D:=2.0',
                               '-r', f'__ns:={namespace}')
    try:
        assert change.wait_for_service(timeout_sec=TIMEOUT), err.read_text()
        spin_until(executor, lambda: False, process, timeout=0.5)
        assert not grids
        for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
            future = change.call_async(ChangeState.Request(transition=Transition(id=transition)))
            executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
            assert future.done() and future.result().success, err.read_text()
        assert spin_until(executor, lambda: grids, process), err.read_text()
    finally:
        code, stderr = stop(process, err)
    assert code == 0, stderr
    assert 'Traceback' not in stderr, stderr
    assert grids[0].header.stamp.sec == 5
