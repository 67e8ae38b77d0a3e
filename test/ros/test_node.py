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
Tests of the abstraction node with real rclpy: no launch, no mocks.

Each test has its own context, executor and namespace, and the module its own domain id, so
tests cannot hear each other. The node's ``/diagnostics`` is remapped into the namespace.
"""

import array
import math
import os
import threading

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.ros.qos import MAP_QOS
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
from ib_abstraction_ros.testing import processes
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter
from reference import expected_values
from ros_harness import domain_id
from ros_harness import harnessed
from ros_harness import NodeHarness
from ros_harness import RESULT_QOS
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

DOMAIN_ID = domain_id()
TIMEOUT = 10.0


def grid_msg(occupancy, sec, frame='map', resolution=0.25):
    """Return a map message holding ``occupancy`` with stamp ``sec``."""
    occupancy = np.asarray(occupancy, dtype=np.int8)
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0],
                       resolution=resolution)
    info.origin.position.x, info.origin.position.y = -3.0, 1.25
    info.origin.orientation.z, info.origin.orientation.w = math.sin(0.2), math.cos(0.2)
    header = Header(frame_id=frame)
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


def small_map(seed=0):
    """Return a 32 x 32 terrain with an unknown 8 x 8 block: it solves in milliseconds."""
    occupancy = make_scenario('terrain', 32, seed)
    occupancy[:8, 24:] = -1
    return occupancy


def core(occupancy, policy='probability', **budget):
    """Return the tree and the core's abstraction of a map."""
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy, policy))
    return tree, solve(tree, **budget)


def status_of(diagnostics):
    """Return the one status of a diagnostic array and its values as a dict."""
    (status,) = diagnostics.status
    return status, {kv.key: kv.value for kv in status.values}


class Harness(NodeHarness):
    """A tester node that publishes maps and records what the node under test publishes."""

    def __init__(self, context):
        super().__init__(context, 'ib_test')
        self.grids, self.markers, self.diagnostics = [], [], []
        self.tester.create_subscription(OccupancyGrid, 'abstract_map', self.grids.append,
                                        RESULT_QOS)
        self.tester.create_subscription(MarkerArray, 'abstract_map_markers',
                                        self.markers.append, RESULT_QOS)
        self.tester.create_subscription(DiagnosticArray, 'diagnostics',
                                        self.diagnostics.append, RESULT_QOS)
        self.map_publisher = self.tester.create_publisher(OccupancyGrid, 'map', MAP_QOS)

    def publish(self, occupancy, sec, **kwargs):
        """Publish a map and return it."""
        msg = grid_msg(occupancy, sec, **kwargs)
        self.map_publisher.publish(msg)
        return msg

    def wait_result(self, count):
        """Wait for the count-th abstraction, its markers and its status; return them."""
        def solved():
            return [d for d in self.diagnostics
                    if status_of(d)[0].level != DiagnosticStatus.ERROR]
        assert self.spin_until(lambda: len(self.grids) >= count and len(self.markers) >= count
                               and len(solved()) >= count), \
            f'expected {count} abstractions, got {len(self.grids)}: {self.last_status()}'
        return self.grids[count - 1], self.markers[count - 1], solved()[count - 1]

    def wait_error(self, count):
        """Wait for the count-th ERROR status and return it with its values."""
        def errors():
            return [d for d in self.diagnostics
                    if status_of(d)[0].level == DiagnosticStatus.ERROR]
        assert self.spin_until(lambda: len(errors()) >= count), self.last_status()
        return status_of(errors()[count - 1])

    def last_status(self):
        """Describe the last diagnostic status, for failure messages."""
        if not self.diagnostics:
            return 'no diagnostics'
        status, values = status_of(self.diagnostics[-1])
        return f'{status.level!r} {status.message} {values}'


@pytest.fixture
def ros(monkeypatch):
    with harnessed(monkeypatch, DOMAIN_ID, Harness) as harness:
        yield harness


def check_against_core(grid, markers, diagnostics, source, abstraction, tree):
    """Check a published abstraction against the core's, status and all."""
    occupancy = conversions.occupancy_grid_to_array(source)
    assert grid.header == source.header and grid.info == source.info
    painted = conversions.occupancy_grid_to_array(grid)
    np.testing.assert_array_equal(
        painted, abstraction.leaves.paint(expected_values(abstraction, occupancy)))
    resolution = source.info.resolution
    drawn = set()
    for marker in markers.markers[1:]:
        size = round(marker.scale.x / resolution)
        drawn.update((marker.id, round(p.y / resolution - size / 2),
                      round(p.x / resolution - size / 2), size) for p in marker.points)
    leaves = abstraction.leaves
    assert drawn == set(zip(leaves.level.tolist(), leaves.row.tolist(), leaves.col.tolist(),
                            leaves.size.tolist()))
    status, values = status_of(diagnostics)
    assert status.level == DiagnosticStatus.OK, status.message
    for key, expected in [('I_X', abstraction.I_X), ('I_Y', abstraction.I_Y),
                          ('I_XY', tree.I_XY), ('H_X', tree.H_X)]:
        assert math.isclose(float(values[key]), expected, rel_tol=1e-8, abs_tol=1e-12), key
    assert int(values['leaves']) == len(leaves)
    assert values['status'] == abstraction.status
    stamp = source.header.stamp
    assert values['map_stamp'] == f'{stamp.sec}.{stamp.nanosec:09d}'
    assert {'gap', 'solve_seconds', 'budget_mode', 'D', 'D_hat'} <= set(values)


def test_latched_map_published_before_the_node_is_abstracted(ros):
    occupancy = small_map()
    source = ros.publish(occupancy, sec=11)
    ros.spin_for(0.2)
    ros.start(D=2.5)
    grid, markers, diagnostics = ros.wait_result(1)
    tree, abstraction = core(occupancy, D=2.5)
    check_against_core(grid, markers, diagnostics, source, abstraction, tree)


def test_changing_D_republishes_a_different_abstraction(ros):
    occupancy = small_map(1)
    source = ros.publish(occupancy, sec=1)
    ros.start(D=2.0)
    first, _, _ = ros.wait_result(1)
    assert all(result.successful for result in ros.set_parameters(D=4.0))
    assert ros.get_parameters('D') == [4.0]
    second, markers, diagnostics = ros.wait_result(2)
    assert list(second.data) != list(first.data)
    tree, abstraction = core(occupancy, D=4.0)
    check_against_core(second, markers, diagnostics, source, abstraction, tree)


BAD_PARAMETERS = [
    ('D', -1.0), ('D', math.nan), ('D', math.inf), ('D', 'three'), ('D_hat', -0.5),
    ('D_hat', math.nan), ('budget_mode', 'both'), ('unknown_policy', 'zero'),
    ('unknown_probability', 1.5), ('unknown_probability', -0.1), ('time_limit', 0.0),
    ('time_limit', -1.0), ('time_limit', math.inf), ('mip_rel_gap', -1e-3),
    ('mip_rel_gap', math.nan), ('max_cells', 0), ('default_map', 'terrain'),
    ('default_map_delay', 1.0), ('method', 'simplex'),
]


def test_rejected_parameters_leave_the_node_unchanged(ros):
    ros.publish(small_map(), sec=1)
    ros.start()
    ros.wait_result(1)
    names = sorted({name for name, _ in BAD_PARAMETERS})
    before = ros.get_parameters(*names)
    for name, value in BAD_PARAMETERS:
        (result,) = ros.set_parameters(**{name: value})
        assert not result.successful, (name, value)
        assert result.reason, (name, value)
    assert ros.get_parameters(*names) == before
    ros.spin_for(0.5)
    assert len(ros.grids) == 1 and len(ros.diagnostics) == 1


def test_a_parameter_the_node_does_not_have_is_named(ros, capfd):
    ros.start(D=2.5, nosuch=1)
    # Given at startup, it is ignored with a warning; D is the node's own.
    logged = capfd.readouterr().err
    assert "Ignored the parameter 'nosuch' given at startup: the node has no such " \
        'parameter' in logged, logged
    assert "parameter 'D'" not in logged
    # Set at runtime (ros2 param set), the answer names it, one by one or all at once.
    (result,) = ros.set_parameters(nosuch=2)
    assert not result.successful
    assert result.reason == "Invalid access to undeclared parameter(s): ['nosuch']"
    (result,) = ros.set_parameters(atomically=True, D=3.5, other=1, nosuch=2)
    assert not result.successful
    assert result.reason == "Invalid access to undeclared parameter(s): ['other', 'nosuch']"
    assert ros.get_parameters('D') == [2.5]
    with pytest.raises(ParameterNotDeclaredException, match=r"\['nosuch'\]"):
        ros.node.set_parameters([Parameter('D', value=4.5), Parameter('nosuch', value=2)])
    # As in rclpy, the parameters before the undeclared one are set.
    assert ros.node.get_parameter('D').value == 4.5


def _width_zero(msg):
    msg.info.width = 0


def _length_mismatch(msg):
    msg.data = array.array('b', bytes(len(msg.data) + 3))


def _value(value):
    def change(msg):
        msg.data[17] = value
    return change


def _resolution(value):
    def change(msg):
        msg.info.resolution = value
    return change


def _empty_frame(msg):
    msg.header.frame_id = ''


def _quaternion(msg):
    msg.info.origin.orientation.w = 0.5


def _too_big(msg):
    msg.info.width, msg.info.height = 40, 33
    msg.data = array.array('b', bytes(40 * 33))


@pytest.mark.parametrize('change, reason', [
    (_width_zero, 'at least 1'),
    (_length_mismatch, 'data values'),
    (_value(101), '-1..100'),
    (_value(-7), '-1..100'),
    (_resolution(0.0), 'resolution'),
    (_resolution(math.nan), 'resolution'),
    (_empty_frame, 'frame_id'),
    (_quaternion, 'unit quaternion'),
    (_too_big, 'max_cells'),
], ids=['width0', 'length', 'value101', 'value-7', 'resolution0', 'resolution-nan', 'frame',
        'quaternion', 'max_cells'])
def test_bad_map_is_reported_and_the_node_goes_on(ros, change, reason):
    ros.publish(small_map(0), sec=1)
    ros.start(D=2.0, max_cells=32 * 32)
    ros.wait_result(1)
    bad = grid_msg(small_map(0), sec=2)
    change(bad)
    ros.map_publisher.publish(bad)
    status, values = ros.wait_error(1)
    assert reason in status.message
    assert values['map_stamp'] == '2.000000000'
    ros.spin_for(0.2)
    assert len(ros.grids) == 1
    occupancy = small_map(2)
    source = ros.publish(occupancy, sec=3)
    grid, markers, diagnostics = ros.wait_result(2)
    tree, abstraction = core(occupancy, D=2.0)
    check_against_core(grid, markers, diagnostics, source, abstraction, tree)


def test_identical_republication_is_not_solved_again(ros):
    occupancy = small_map(3)
    ros.publish(occupancy, sec=1)
    ros.start()
    ros.wait_result(1)
    ros.publish(occupancy, sec=2)
    ros.publish(occupancy, sec=3)
    ros.spin_for(0.6)
    assert len(ros.grids) == 1 and len(ros.diagnostics) == 1
    ros.publish(occupancy, sec=4, resolution=0.5)
    grid, _, _ = ros.wait_result(2)
    assert grid.header.stamp.sec == 4 and grid.info.resolution == 0.5


@pytest.mark.parametrize('budget', [{'D': 2.5}, {'budget_mode': 'relevance', 'D_hat': 0.15}])
def test_a_local_change_is_solved_in_the_same_process_from_the_last_tree(ros, budget):
    # The solver process of the first map waits for the next with its tree: the gains are
    # updated above the changed cells only, and the MILP starts from the last tree.
    first = make_scenario('terrain', 64, 5)
    ros.publish(first, sec=1)
    ros.start(mip_rel_gap=0.0, **budget)
    ros.wait_result(1)
    (solver,) = processes.solver_processes(os.getpid())
    second = first.copy()
    second[40:48, 8:20] = 100                     # an obstacle appears
    source = ros.publish(second, sec=2)
    grid, markers, diagnostics = ros.wait_result(2)
    assert processes.solver_processes(os.getpid()) == [solver]
    values = status_of(diagnostics)[1]
    assert values['gains_updated'] == 'True' and values['started_from_last'] == 'True'
    form = {key: value for key, value in budget.items() if key != 'budget_mode'}
    tree = QuadTree.from_grid(*occupancy_to_probability(second))
    abstraction = solve(tree, mip_rel_gap=0.0, **form)
    check_against_core(grid, markers, diagnostics, source, abstraction, tree)
    # A map of another shape is built anew, in the same process.
    ros.publish(first[:48], sec=3)
    _, _, diagnostics = ros.wait_result(3)
    values = status_of(diagnostics)[1]
    assert values['gains_updated'] == 'False' and values['started_from_last'] == 'False'
    assert processes.solver_processes(os.getpid()) == [solver]


def test_a_stability_keeps_the_last_tree_and_the_diagnostics_say_so(ros):
    # A block flipped between two maps: within a loss of one half, the last tree is kept;
    # the grid published is its painting on the new map.
    first = make_scenario('floorplan', 64, 2)
    ros.publish(first, sec=1)
    ros.start(D=2.5, stability=0.5)
    _, _, diagnostics = ros.wait_result(1)
    assert 'stability_outcome' not in status_of(diagnostics)[1]
    second = first.copy()
    second[30:36, 30:36] = np.where(second[30:36, 30:36] == 0, 100, 0)
    source = ros.publish(second, sec=2)
    grid, markers, diagnostics = ros.wait_result(2)
    status, values = status_of(diagnostics)
    assert values['stability_outcome'] == 'kept' and values['started_from_last'] == 'True'
    assert float(values['stability_loss']) <= 0.5
    assert status.level == DiagnosticStatus.OK and 'the last tree kept' in status.message
    tree = QuadTree.from_grid(*occupancy_to_probability(second))
    last = solve(QuadTree.from_grid(*occupancy_to_probability(first)), D=2.5)
    kept = solve(tree, D=2.5, previous=last, stability=0.5)
    assert kept.stability.outcome == 'kept'
    check_against_core(grid, markers, diagnostics, source, kept, tree)


def test_relevance_mode(ros):
    occupancy = small_map(1)
    source = ros.publish(occupancy, sec=5)
    ros.start(budget_mode='relevance', D_hat=0.12, unknown_policy='ignore')
    grid, markers, diagnostics = ros.wait_result(1)
    tree, abstraction = core(occupancy, 'ignore', D_hat=0.12)
    assert abstraction.I_Y >= 0.12
    check_against_core(grid, markers, diagnostics, source, abstraction, tree)
    assert status_of(diagnostics)[1]['budget_mode'] == 'relevance'


@pytest.mark.parametrize('method', ['greedy', 'qtree', 'milp-full'])
def test_method_picks_the_solver_and_the_diagnostics_name_it(ros, method):
    occupancy = small_map(3)
    source = ros.publish(occupancy, sec=4)
    ros.start(D=2.5, method=method)
    grid, _, diagnostics = ros.wait_result(1)
    tree, abstraction = core(occupancy, D=2.5, method=method)
    np.testing.assert_array_equal(
        conversions.occupancy_grid_to_array(grid),
        abstraction.leaves.paint(expected_values(abstraction, occupancy)))
    assert grid.info == source.info
    status, values = status_of(diagnostics)
    assert values['method'] == method and values['status'] == abstraction.status
    assert values['fallback'] == 'False'
    assert math.isclose(float(values['I_Y']), abstraction.I_Y, rel_tol=1e-8, abs_tol=1e-12)
    assert status.level == (DiagnosticStatus.OK if abstraction.status == 'optimal'
                            else DiagnosticStatus.WARN)


def test_leaves_mode(ros):
    occupancy = small_map(1)
    source = ros.publish(occupancy, sec=5)
    ros.start(budget_mode='leaves', max_leaves=40)
    grid, markers, diagnostics = ros.wait_result(1)
    tree, abstraction = core(occupancy, max_leaves=40)
    assert len(abstraction.leaves) <= 40
    check_against_core(grid, markers, diagnostics, source, abstraction, tree)
    assert status_of(diagnostics)[1]['max_leaves'] == '40'
    assert not all(result.successful for result in ros.set_parameters(max_leaves=0))


def test_markers_max_leaves_leaves_out_the_markers_and_says_so(ros):
    occupancy = small_map(1)
    ros.publish(occupancy, sec=5)
    ros.start(budget_mode='leaves', max_leaves=40, markers_max_leaves=39)
    _, abstraction = core(occupancy, max_leaves=40)
    assert len(abstraction.leaves) == 40

    def warned():
        return [status_of(d) for d in ros.diagnostics
                if status_of(d)[0].level == DiagnosticStatus.WARN]
    assert ros.spin_until(lambda: ros.grids and warned())
    status, values = warned()[0]
    assert 'no markers published' in status.message and 'markers_max_leaves = 39' in \
        status.message and values['leaves'] == '40', status.message
    np.testing.assert_array_equal(conversions.occupancy_grid_to_array(ros.grids[0]),
                                  abstraction.leaves.paint(expected_values(abstraction,
                                                                           occupancy)))
    ros.spin_for(0.3)
    assert not ros.markers and len(warned()) == 1
    assert all(result.successful for result in ros.set_parameters(markers_max_leaves=40))
    assert ros.spin_until(lambda: ros.markers)
    assert len(ros.markers[0].markers) > 1


def test_relevance_floor_above_the_information_is_reported(ros):
    occupancy = small_map(2)
    ros.publish(occupancy, sec=1)
    ros.start(budget_mode='relevance', D_hat=0.6)
    status, _ = ros.wait_error(1)
    assert 'exceeds' in status.message and 'I(X;Y)' in status.message
    ros.spin_for(0.2)
    assert not ros.grids
    assert all(result.successful for result in ros.set_parameters(D_hat=0.05))
    grid, _, diagnostics = ros.wait_result(1)
    assert float(status_of(diagnostics)[1]['I_Y']) >= 0.05


def test_time_limit_is_a_warning(ros):
    ros.publish(make_scenario('floorplan', 128), sec=1)
    ros.start(D=6.0, time_limit=1e-3)
    _, _, diagnostics = ros.wait_result(1)
    status, values = status_of(diagnostics)
    assert values['status'] == 'time_limit'
    assert status.level == DiagnosticStatus.WARN


def test_long_solve_keeps_parameters_answered_and_coalesces_maps(ros):
    ros.publish(small_map(), sec=1)
    ros.start(D=6.0, time_limit=4.0)
    ros.wait_result(1)
    ros.publish(make_scenario('floorplan', 128), sec=2)
    ros.spin_for(0.2)
    assert ros.get_parameters('D') == [6.0]
    # The answer came before the abstraction of map 2: it did not wait for the solve.
    still_solving = len(ros.grids) == 1
    for sec in (3, 4, 5):
        ros.publish(small_map(sec), sec=sec)
    ros.wait_result(3)
    _, values = status_of(next(d for d in ros.diagnostics
                               if status_of(d)[1]['map_stamp'] == '2.000000000'))
    if float(values['solve_seconds']) > 0.5:
        assert still_solving
        assert not ros.spin_until(lambda: len(ros.grids) > 3, timeout=0.5)
        assert [grid.header.stamp.sec for grid in ros.grids] == [1, 2, 5]
    assert ros.grids[-1].header.stamp.sec == 5


def test_destroy_node_does_not_wait_for_a_long_solve(ros):
    ros.publish(small_map(), sec=1)
    node = ros.start(D=6.0, time_limit=2.6)
    ros.wait_result(1)
    ros.publish(make_scenario('floorplan', 256), sec=2)
    ros.spin_for(0.3)
    ros.executor.remove_node(node)
    workers = [thread for thread in threading.enumerate()
               if thread.name == 'ib_abstraction_solver']
    assert workers
    node.destroy_node()
    ros.node = None
    # destroy_node waits up to 2 s for the worker, which would still wait for a solve of 2.6 s:
    # the worker has ended.
    assert not any(thread.is_alive() for thread in workers)


def test_default_map_is_served_without_a_publisher(ros):
    ros.tester.destroy_publisher(ros.map_publisher)
    ros.start(D=1.5, default_map='floorplan', default_map_delay=0.2)
    grid, markers, diagnostics = ros.wait_result(1)
    assert (grid.info.width, grid.info.height) == (128, 128)
    assert grid.header.frame_id == 'map'
    assert math.isclose(grid.info.resolution, 0.05, rel_tol=1e-6)
    assert status_of(diagnostics)[0].level == DiagnosticStatus.OK
    assert ros.get_parameters('default_map') == ['floorplan']


def test_no_built_in_map_by_default(ros):
    # default_map is 'none': without a map publisher nothing is ever published.
    ros.tester.destroy_publisher(ros.map_publisher)
    ros.start(default_map_delay=0.1)
    ros.spin_for(0.8)
    assert not ros.grids and not ros.markers and not ros.diagnostics
    assert ros.get_parameters('default_map') == ['none']
    descriptor = ros.node.describe_parameter('default_map')
    assert descriptor.read_only and "'none'" in descriptor.additional_constraints
    assert "'none'" in descriptor.description


@pytest.mark.parametrize('value', ['', 'None', 'off', 'lab'])
def test_default_map_refuses_other_values_naming_none(ros, value):
    with pytest.raises(InvalidParameterValueException, match="'none'"):
        ros.start(default_map=value)


def test_default_map_waits_for_a_publisher(ros):
    ros.start(default_map='floorplan', default_map_delay=0.2)
    ros.spin_for(0.6)
    assert not ros.grids
    ros.publish(small_map(), sec=9)
    grid, _, _ = ros.wait_result(1)
    assert grid.header.stamp.sec == 9
