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
Tests of the fleet features: the focus prior, many budgets, get_abstract_map, the plane.

The node runs with real rclpy, in process: a context, an executor and a namespace per test,
and ``/diagnostics`` remapped into the namespace, on the domain of
:func:`ros_harness.domain_id`.
"""

import math
import time
import warnings

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from ib_abstraction_ros import pipeline
from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.focus import focus_tree
from ib_abstraction_ros.focus import focus_weights
from ib_abstraction_ros.focus import grid_point
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.pipeline import PLANE_POINTS
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.ros.qos import MAP_QOS
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetMap
import numpy as np
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from reference import expected_values
from ros_harness import domain_id
from ros_harness import harnessed
from ros_harness import NodeHarness
from ros_harness import RESULT_QOS
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

DOMAIN_ID = domain_id()
TIMEOUT = 10.0
RESOLUTION = 0.25
ORIGIN = (-3.0, 1.25, 0.4)  # x, y and yaw of the grid origin: a rotated map


def grid_msg(occupancy, sec, frame='map'):
    """Return a map message holding ``occupancy`` with stamp ``sec``, origin ORIGIN."""
    occupancy = np.asarray(occupancy, dtype=np.int8)
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0],
                       resolution=RESOLUTION)
    info.origin.position.x, info.origin.position.y = ORIGIN[:2]
    info.origin.orientation.z = math.sin(ORIGIN[2] / 2)
    info.origin.orientation.w = math.cos(ORIGIN[2] / 2)
    header = Header(frame_id=frame)
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


def world(u, v):
    """Return the map-frame point of grid-local (u, v) metres under ORIGIN."""
    x0, y0, yaw = ORIGIN
    return (x0 + math.cos(yaw) * u - math.sin(yaw) * v,
            y0 + math.sin(yaw) * u + math.cos(yaw) * v)


def small_map(seed=0):
    """Return a 32 x 32 terrain with an unknown 8 x 8 block: it solves in milliseconds."""
    occupancy = make_scenario('terrain', 32, seed)
    occupancy[:8, 24:] = -1
    return occupancy


def near_value(text, value):
    """Return whether a diagnostic value (9 significant digits) is ``value``."""
    return math.isclose(float(text), value, rel_tol=1e-8, abs_tol=1e-12)


def status_of(diagnostics):
    """Return the one status of a diagnostic array and its values as a dict."""
    (status,) = diagnostics.status
    return status, {kv.key: kv.value for kv in status.values}


def expected_grid(abstraction, occupancy):
    """Return the grid an abstraction paints: round(100 p(y=1|t)), -1 where all unknown."""
    return abstraction.leaves.paint(expected_values(abstraction, occupancy))


def drawn_leaves(markers, resolution=RESOLUTION):
    """Return (level, row, col, size) of every cube of a marker array."""
    drawn = set()
    for marker in markers.markers[1:]:
        size = round(marker.scale.x / resolution)
        drawn.update((marker.id, round(p.y / resolution - size / 2),
                      round(p.x / resolution - size / 2), size) for p in marker.points)
    return drawn


def leaf_information(leaves, p_occupied):
    """Return (I_X, I_Y) of leaves (level, row, col, size) of a map under the uniform p(x)."""
    cells = p_occupied.size
    mass, occupied = [], []
    for _, row, col, size in leaves:
        block = p_occupied[row:row + size, col:col + size]
        mass.append(block.size / cells)
        occupied.append(block.sum() / cells)
    mass, occupied = np.array(mass), np.array(occupied)
    p_y = occupied.sum()

    def entropy(values):
        values = values[values > 0]
        return -float((values * np.log(values)).sum())

    h_y = entropy(np.array([p_y, 1 - p_y]))
    return entropy(mass), h_y - (entropy(np.concatenate([occupied, mass - occupied]))
                                 - entropy(mass))


def check_against(grid, markers, diagnostics, source, abstraction, tree):
    """Check a published abstraction against the core's."""
    occupancy = conversions.occupancy_grid_to_array(source)
    assert grid.header == source.header and grid.info == source.info
    np.testing.assert_array_equal(conversions.occupancy_grid_to_array(grid),
                                  expected_grid(abstraction, occupancy))
    leaves = abstraction.leaves
    assert drawn_leaves(markers) == set(zip(leaves.level.tolist(), leaves.row.tolist(),
                                            leaves.col.tolist(), leaves.size.tolist()))
    status, values = status_of(diagnostics)
    assert status.level == DiagnosticStatus.OK, status.message
    for key, expected in [('I_X', abstraction.I_X), ('I_Y', abstraction.I_Y),
                          ('I_XY', tree.I_XY), ('H_X', tree.H_X)]:
        assert math.isclose(float(values[key]), expected, rel_tol=1e-8, abs_tol=1e-12), key
    assert int(values['leaves']) == len(leaves) and values['status'] == 'optimal'


class Harness(NodeHarness):
    """A tester node that publishes maps and poses and records what the node publishes."""

    def __init__(self, context):
        super().__init__(context, 'ib_fleet')
        self.received = {}
        self.diagnostics = self.listen(DiagnosticArray, 'diagnostics')
        self.grids = self.listen(OccupancyGrid, 'abstract_map')
        self.markers = self.listen(MarkerArray, 'abstract_map_markers')
        self.planes = self.listen(Float64MultiArray, 'information_plane')
        self.map_publisher = self.tester.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        self.pose_publisher = self.tester.create_publisher(PoseStamped, 'focus_pose', 10)
        self.map_client = self.tester.create_client(GetMap, 'get_abstract_map')

    def listen(self, kind, topic):
        """Record the messages of a topic of the node under test; return their list."""
        messages = self.received.setdefault(topic, [])
        self.tester.create_subscription(kind, topic, messages.append, RESULT_QOS)
        return messages

    def publish(self, occupancy, sec, **kwargs):
        """Publish a map and return it."""
        msg = grid_msg(occupancy, sec, **kwargs)
        self.map_publisher.publish(msg)
        return msg

    def publish_pose(self, x, y, frame='map'):
        """Publish a focus pose once the node subscribes."""
        assert self.spin_until(lambda: self.pose_publisher.get_subscription_count() > 0)
        msg = PoseStamped()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation.w = 1.0
        self.pose_publisher.publish(msg)

    def solved(self, budget=None):
        """Return the non-ERROR statuses, of one budget if named."""
        found = []
        for array_msg in self.diagnostics:
            status, values = status_of(array_msg)
            if status.level != DiagnosticStatus.ERROR and values.get('budget') == budget:
                found.append(array_msg)
        return found

    def errors(self, suffix=''):
        """Return the ERROR statuses whose name ends with ``suffix``."""
        return [status_of(d) for d in self.diagnostics if status_of(d)[0].level ==
                DiagnosticStatus.ERROR and status_of(d)[0].name.endswith(suffix)]

    def wait_result(self, count):
        """Wait for the count-th single-budget abstraction with markers and status."""
        assert self.spin_until(lambda: len(self.grids) >= count and len(self.markers) >= count
                               and len(self.solved()) >= count), \
            f'expected {count} abstractions, got {len(self.grids)}: {self.last_status()}'
        return self.grids[count - 1], self.markers[count - 1], self.solved()[count - 1]

    def last_status(self):
        """Describe the last diagnostic status, for failure messages."""
        if not self.diagnostics:
            return 'no diagnostics'
        status, values = status_of(self.diagnostics[-1])
        return f'{status.level!r} {status.message} {values}'

    def get_map(self):
        """Call get_abstract_map and return the map of the response."""
        assert self.map_client.wait_for_service(timeout_sec=TIMEOUT)
        future = self.map_client.call_async(GetMap.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done()
        return future.result().map


@pytest.fixture
def ros(monkeypatch):
    with harnessed(monkeypatch, DOMAIN_ID, Harness) as harness:
        yield harness


# The focus: a prior that follows the robot.

def focus_core(occupancy, focus, sigma, floor=0.01, **budget):
    """Return the core's focus tree of a map and its abstraction."""
    weights = focus_weights(occupancy.shape, RESOLUTION, focus, sigma, floor)
    tree = focus_tree(*occupancy_to_probability(occupancy), weights)
    return tree, solve(tree, **budget)


def near_and_far(leaves, focus, radius):
    """Return the mean side of the leaves centred within ``radius`` of the focus and beyond."""
    centre_u = (leaves.col + leaves.size / 2) * RESOLUTION
    centre_v = (leaves.row + leaves.size / 2) * RESOLUTION
    distance = np.hypot(centre_u - focus[0], centre_v - focus[1])
    return leaves.size[distance < radius].mean(), leaves.size[distance > 2 * radius].mean()


def test_focus_makes_the_leaves_near_the_pose_finer_than_far_from_it(ros):
    occupancy = make_scenario('terrain', 64)
    source = ros.publish(occupancy, sec=1)
    ros.start(D=3.0, prior='focus', focus_sigma=2.0)
    # No pose yet: the uniform prior, and diagnostics say so.
    grid, _, diagnostics = ros.wait_result(1)
    status, values = status_of(diagnostics)
    assert values['prior'] == 'focus' and values['focus_x'] == ''
    assert 'no focus_pose yet' in status.message
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    np.testing.assert_array_equal(conversions.occupancy_grid_to_array(grid),
                                  expected_grid(solve(tree, D=3.0), occupancy))
    x, y = world(1.6, 1.6)  # near the grid's (0, 0) corner
    origin = source.info.origin
    focus = grid_point((x, y), (origin.position.x, origin.position.y, origin.position.z),
                       (origin.orientation.x, origin.orientation.y, origin.orientation.z,
                        origin.orientation.w))
    assert np.allclose(focus, (1.6, 1.6))
    ros.publish_pose(x, y)
    grid, markers, diagnostics = ros.wait_result(2)
    _, values = status_of(diagnostics)
    assert near_value(values['focus_x'], x) and near_value(values['focus_y'], y)
    tree, abstraction = focus_core(occupancy, focus, 2.0, D=3.0)
    check_against(grid, markers, diagnostics, source, abstraction, tree)
    near, far = near_and_far(abstraction.leaves, focus, 4.0)
    assert near * 4 < far, (near, far)
    # The same budget under the uniform prior is not finer near the corner.
    uniform_near, uniform_far = near_and_far(solve(QuadTree.from_grid(
        *occupancy_to_probability(occupancy)), D=3.0).leaves, focus, 4.0)
    assert uniform_near > uniform_far


def test_focus_floor_zero_abstracts_a_large_map(ros):
    # focus_floor 0 and a narrow focus on 128 x 128 cells, 32 sigmas across: the weights of
    # far cells underflow, and the map was "not abstracted: gain must be finite".
    occupancy = make_scenario('terrain', 128)
    source = ros.publish(occupancy, sec=1)
    ros.start(D=3.0, prior='focus', focus_sigma=1.0, focus_floor=0.0)
    ros.wait_result(1)
    ros.publish_pose(*world(2.0, 2.0))
    grid, markers, diagnostics = ros.wait_result(2)
    status, values = status_of(diagnostics)
    assert status.level == DiagnosticStatus.OK, status.message
    origin = source.info.origin
    focus = grid_point(world(2.0, 2.0), (origin.position.x, origin.position.y, 0.0),
                       (origin.orientation.x, origin.orientation.y,
                        origin.orientation.z, origin.orientation.w))
    tree, abstraction = focus_core(occupancy, focus, 1.0, floor=0.0, D=3.0)
    assert math.isfinite(tree.I_XY)
    check_against(grid, markers, diagnostics, source, abstraction, tree)


def test_focus_poses_of_extreme_coordinates_warn_of_nothing(ros):
    occupancy = small_map(2)
    ros.publish(occupancy, sec=1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        ros.start(D=3.0, prior='focus', focus_sigma=1.0, focus_floor=0.0)
        ros.wait_result(1)
        # 1e308 m away, floor 0: the focus weights are seen from the nearest cell.
        ros.publish_pose(1e308, 1e308)
        _, _, diagnostics = ros.wait_result(2)
        assert status_of(diagnostics)[0].level == DiagnosticStatus.OK
        # Beyond the doubles in the grid's axes: reported, and the uniform prior solves.
        ros.publish_pose(1.7e308, 1.7e308)
        _, _, diagnostics = ros.wait_result(3)
        assert ros.spin_until(lambda: ros.errors('focus pose'))
        (status, _), = ros.errors('focus pose')
        assert 'focus pose not used' in status.message and 'uniform' in status.message
    assert not [warning for warning in caught if issubclass(warning.category, RuntimeWarning)]
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    assert math.isclose(float(status_of(diagnostics)[1]['I_Y']), solve(tree, D=3.0).I_Y,
                        rel_tol=1e-9)


def test_focus_pose_frames_and_resolve_distance(ros):
    occupancy = small_map(1)
    ros.publish(occupancy, sec=1)
    ros.start(D=3.0, prior='focus', focus_sigma=1.5, focus_resolve_distance=1.0)
    ros.wait_result(1)
    ros.publish_pose(*world(2.0, 2.0))
    _, _, diagnostics = ros.wait_result(2)
    assert near_value(status_of(diagnostics)[1]['focus_x'], world(2.0, 2.0)[0])
    # Another frame: rejected and reported, naming both frames, and nothing solved.
    ros.publish_pose(*world(5.0, 5.0), frame='odom')
    assert ros.spin_until(lambda: ros.errors('focus pose'))
    (status, values), = ros.errors('focus pose')
    assert "'odom'" in status.message and "'map'" in status.message, status.message
    assert (values['pose_frame'], values['map_frame']) == ('odom', 'map')
    # Moves up to focus_resolve_distance from the last solve's focus: no solve.
    ros.publish_pose(*world(2.6, 2.0))
    ros.spin_for(0.6)
    assert len(ros.grids) == 2 and len(ros.solved()) == 2
    # Beyond it, counted from the last solve's focus, not from the last pose: a solve.
    ros.publish_pose(*world(3.2, 2.0))
    _, _, diagnostics = ros.wait_result(3)
    assert near_value(status_of(diagnostics)[1]['focus_x'], world(3.2, 2.0)[0])
    # Under the uniform prior poses solve nothing; back to focus, the latest pose counts.
    assert ros.set_parameters(prior='uniform')[0].successful
    ros.wait_result(4)
    ros.publish_pose(*world(6.0, 6.0))
    ros.spin_for(0.5)
    assert len(ros.grids) == 4
    assert ros.set_parameters(prior='focus')[0].successful
    _, _, diagnostics = ros.wait_result(5)
    assert near_value(status_of(diagnostics)[1]['focus_x'], world(6.0, 6.0)[0])
    assert len(ros.errors()) == 1


def test_focus_pose_before_a_map_of_another_frame_is_dropped(ros):
    ros.start(D=3.0, prior='focus')
    ros.publish_pose(1.0, 1.0, frame='odom')
    ros.spin_for(0.3)
    ros.publish(small_map(), sec=1)
    _, _, diagnostics = ros.wait_result(1)
    assert status_of(diagnostics)[1]['focus_x'] == ''
    (status, _), = ros.errors('focus pose')
    assert 'dropped' in status.message and "'odom'" in status.message


# Many budgets from one map.

BUDGETS = [1.5, 3.0, 4.5]
NAMES = ['radio', 'planner', 'mapper']


def budget_results(ros, names):
    """Wait for one abstraction per budget; return {name: (grid, markers, status)}."""
    for name in names:
        ros.listen(OccupancyGrid, f'abstract_map/{name}')
        ros.listen(MarkerArray, f'abstract_map_markers/{name}')
    assert ros.spin_until(lambda: all(
        ros.received[f'abstract_map/{name}'] and ros.received[f'abstract_map_markers/{name}']
        and ros.solved(name) for name in names)), ros.last_status()
    return {name: (ros.received[f'abstract_map/{name}'][-1],
                   ros.received[f'abstract_map_markers/{name}'][-1], ros.solved(name)[-1])
            for name in names}


def test_budgets_publish_distinct_individually_optimal_abstractions(ros):
    occupancy = small_map(2)
    source = ros.publish(occupancy, sec=3)
    ros.start(budgets=BUDGETS, budget_names=NAMES)
    results = budget_results(ros, NAMES)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    painted = []
    for name, budget in zip(NAMES, BUDGETS):
        grid, markers, diagnostics = results[name]
        check_against(grid, markers, diagnostics, source, solve(tree, D=budget), tree)
        status, values = status_of(diagnostics)
        assert status.name == f'ib_abstraction: map abstraction {name}'
        assert values['budget'] == name and float(values['D']) == budget
        painted.append(bytes(grid.data))
    assert len(set(painted)) == len(BUDGETS)
    # abstract_map carries the first budget, and get_abstract_map returns it.
    assert ros.spin_until(lambda: ros.grids and ros.markers)
    assert bytes(ros.grids[-1].data) == painted[0]
    assert drawn_leaves(ros.markers[-1]) == drawn_leaves(results['radio'][1])
    assert ros.get_map() == ros.grids[-1]
    # The list in relevance mode gives D_hat values.
    floors = [0.05, 0.15, 0.25]
    assert ros.set_parameters(True, budget_mode='relevance', budgets=floors)[0].successful
    assert ros.spin_until(lambda: all(len(ros.solved(name)) == 2 for name in NAMES))
    assert ros.spin_until(lambda: all(
        len(ros.received[f'abstract_map_markers/{name}']) == 2 for name in NAMES))
    p_occupied, _ = occupancy_to_probability(occupancy)
    for name, floor in zip(NAMES, floors):
        _, values = status_of(ros.solved(name)[-1])
        # Trees of equal I_X abound in this form: check the optimum and the tree drawn.
        expected = solve(tree, D_hat=floor)
        assert math.isclose(float(values['I_X']), expected.I_X, rel_tol=1e-8, abs_tol=1e-12)
        assert float(values['I_Y']) >= floor and float(values['D_hat']) == floor
        leaves = drawn_leaves(ros.received[f'abstract_map_markers/{name}'][-1])
        i_x, i_y = leaf_information(leaves, p_occupied)
        assert math.isclose(i_x, float(values['I_X']), rel_tol=1e-8, abs_tol=1e-12)
        assert math.isclose(i_y, float(values['I_Y']), rel_tol=1e-8, abs_tol=1e-12)
        grid = conversions.occupancy_grid_to_array(ros.received[f'abstract_map/{name}'][-1])
        for _, row, col, size in leaves:
            block = occupancy[row:row + size, col:col + size]
            assert (grid[row:row + size, col:col + size] == grid[row, col]).all()
            assert grid[row, col] == (-1 if (block == -1).all() else
                                      round(100 * p_occupied[row:row + size,
                                                             col:col + size].mean()))


def test_one_time_limit_covers_every_budget(ros):
    ros.publish(make_scenario('floorplan', 128), sec=1)
    ros.start(budgets=[4.0, 6.0], budget_names=['low', 'high'], time_limit=1e-3)
    results = budget_results(ros, ['low', 'high'])
    for name, budget in (('low', 4.0), ('high', 6.0)):
        status, values = status_of(results[name][2])
        assert values['status'] == 'time_limit' and status.level == DiagnosticStatus.WARN
        assert float(values['I_X']) <= budget


def test_a_budget_that_cannot_be_met_is_reported_alone(ros):
    occupancy = small_map(2)
    ros.publish(occupancy, sec=1)
    ros.start(budget_mode='relevance', budgets=[0.1, 50.0], budget_names=['fine', 'greedy'])
    greedy = ros.listen(OccupancyGrid, 'abstract_map/greedy')
    budget_results(ros, ['fine'])
    assert ros.spin_until(lambda: ros.errors('greedy'))
    (status, values), = ros.errors('greedy')
    assert 'exceeds' in status.message and values['budget'] == 'greedy'
    assert ros.spin_until(lambda: ros.planes)
    ros.spin_for(0.2)
    assert not greedy and len(ros.grids) == 1


def test_gains_are_computed_once_for_all_budgets(monkeypatch):
    built = []
    from_grid = QuadTree.from_grid

    def counting(*args, **kwargs):
        built.append(1)
        return from_grid(*args, **kwargs)

    monkeypatch.setattr(QuadTree, 'from_grid', counting)
    settings = pipeline.Settings(budgets=tuple(BUDGETS))
    sent = []
    pipeline.solve_map(small_map(), settings, time.monotonic(),
                       lambda final, outcome: sent.append((final, outcome)))
    assert len(built) == 1
    assert [(final, outcome.budget) for final, outcome in sent] == \
        [(False, 0), (False, 1), (False, 2), (True, 0), (True, 1), (True, 2)]
    # The curve is made once, after the fallbacks, and rides on every MILP outcome.
    assert all(outcome.plane is None for _, outcome in sent[:3])
    assert sent[3][1].plane is not None
    assert all(outcome.plane is sent[3][1].plane for _, outcome in sent[3:])
    for (_, outcome), budget in zip(sent[3:], BUDGETS):
        assert outcome.error is None and outcome.I_X <= budget


BAD_FLEET_PARAMETERS = [
    {'budget_names': ['a', 'b', 'c']},
    {'budget_names': ['1radio', 'b']}, {'budget_names': ['radio/x', 'b']},
    {'budget_names': ['a__b', 'b']}, {'budget_names': ['', 'b']},
    {'budget_names': ['a b', 'b']}, {'budget_names': ['~a', 'b']},
    {'budget_names': ['same', 'same']},
    {'budgets': [1.0, 2.0, 3.0]}, {'budgets': [1.0, -1.0]}, {'budgets': [math.nan, 1.0]},
    {'budgets': [1.0, math.inf]}, {'budgets': [1, 2]}, {'budgets': 'many'},
    {'budget_names': 'radio'},
    {'prior': 'gaussian'}, {'prior': 1.0},
    {'focus_sigma': 0.0}, {'focus_sigma': -1.0}, {'focus_sigma': math.nan},
    {'focus_floor': -0.1}, {'focus_floor': math.inf},
    {'focus_resolve_distance': -1.0}, {'focus_resolve_distance': math.nan},
]


def test_bad_fleet_parameters_are_refused_with_a_reason(ros):
    ros.publish(small_map(), sec=1)
    ros.start(budgets=[2.0, 4.0], budget_names=['a', 'b'])
    budget_results(ros, ['a', 'b'])
    names = ['budgets', 'budget_names', 'prior', 'focus_sigma', 'focus_floor',
             'focus_resolve_distance']
    before = ros.get_parameters(*names)
    statuses = len(ros.diagnostics)
    for values in BAD_FLEET_PARAMETERS:
        (result,) = ros.set_parameters(**values)
        assert not result.successful and result.reason, values
    reason = ros.set_parameters(budget_names=['a', 'b', 'c'])[0].reason
    assert 'budget_names' in reason and 'at once' in reason, reason
    assert ros.get_parameters(*names) == before
    ros.spin_for(0.3)
    assert len(ros.diagnostics) == statuses
    # Both at once: new publishers for new names, none for names gone.
    assert ros.set_parameters(True, budgets=[1.5, 3.0, 4.5],
                              budget_names=['a', 'x', 'y'])[0].successful
    budget_results(ros, ['x', 'y'])
    ros.spin_until(lambda: not ros.tester.count_publishers(f'{ros.namespace}/abstract_map/b'))
    assert [ros.tester.count_publishers(f'{ros.namespace}/abstract_map/{name}')
            for name in ('a', 'b', 'x', 'y')] == [1, 0, 1, 1]
    # No names: b0, b1, ...; no budgets: the single budget D again.
    empty = Parameter('budget_names', Parameter.Type.STRING_ARRAY, [])
    assert ros.set_parameters(True, budget_names=empty, budgets=[1.5, 3.0])[0].successful
    budget_results(ros, ['b0', 'b1'])
    single = len(ros.solved())
    assert ros.set_parameters(budgets=Parameter('budgets', Parameter.Type.DOUBLE_ARRAY,
                                                []))[0].successful
    assert ros.spin_until(lambda: len(ros.solved()) > single)
    status, values = status_of(ros.solved()[-1])
    assert status.name == 'ib_abstraction: map abstraction' and float(values['D']) == 3.0


def test_budget_names_that_do_not_fit_refuse_to_start(ros):
    with pytest.raises(InvalidParameterValueException):
        ros.start(budgets=[1.0, 2.0], budget_names=['one'])


# On-demand queries.

def test_get_abstract_map_returns_the_published_grid(ros):
    ros.start(D=2.5)
    empty = ros.get_map()
    assert (empty.info.width, empty.info.height, len(empty.data)) == (0, 0, 0)
    source = ros.publish(small_map(3), sec=7)
    grid, _, _ = ros.wait_result(1)
    served = ros.get_map()
    assert served == grid and served.header == source.header


def test_get_abstract_map_answers_a_burst_of_a_hundred_callers(ros):
    # A fleet calling at once: 100 clients, default QoS, one call each; every one is answered.
    ros.start(D=2.5)
    ros.publish(small_map(3), sec=8)
    grid, _, _ = ros.wait_result(1)
    clients = [ros.tester.create_client(GetMap, 'get_abstract_map') for _ in range(100)]
    assert ros.spin_until(lambda: all(client.service_is_ready() for client in clients), 30.0)
    futures = [client.call_async(GetMap.Request()) for client in clients]
    assert ros.spin_until(lambda: all(future.done() for future in futures), 30.0), \
        f'{sum(future.done() for future in futures)} of 100 calls answered'
    assert all(future.result().map == grid for future in futures)


def test_information_plane_is_the_exact_tradeoff_curve(ros):
    occupancy = small_map(4)
    ros.publish(occupancy, sec=2)
    ros.start(D=3.0)
    assert ros.spin_until(lambda: ros.planes)
    msg = ros.planes[-1]
    dims = [(dim.label, dim.size, dim.stride) for dim in msg.layout.dim]
    count = dims[0][1]
    assert dims == [('point', count, 3 * count), ('I_X,I_Y,leaves', 3, 3)]
    assert msg.layout.data_offset == 0 and len(msg.data) == 3 * count
    points = conversions.multiarray_to_tradeoff(msg)
    assert 3 <= count <= PLANE_POINTS
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    assert tuple(points[0]) == (0.0, 0.0, 1.0)
    assert math.isclose(points[-1, 0], tree.H_X, rel_tol=1e-9)
    assert math.isclose(points[-1, 1], tree.I_XY, rel_tol=1e-9)
    assert points[-1, 2] == occupancy.size
    assert (np.diff(points[:, 0]) >= 0).all() and (np.diff(points[:, 1]) >= 0).all()
    # The vertices of a concave curve: the slopes fall.
    slopes = np.diff(points[:-1, 1]) / np.diff(points[:-1, 0])
    assert (np.diff(slopes) <= 1e-12).all()
    # Every point is what the MILP keeps at D = its I_X.
    for i_x, i_y, leaves in points[np.linspace(1, count - 2, 10).astype(int)]:
        abstraction = solve(tree, D=i_x)
        assert math.isclose(abstraction.I_Y, i_y, rel_tol=1e-9), (i_x, i_y)
        assert abstraction.I_X <= i_x and leaves >= 1


# The pure parts.

def test_tradeoff_message_round_trip_and_checks():
    points = np.array([[0.0, 0.0, 1.0], [1.5, 0.2, 4.0], [3.0, 0.3, 16.0]])
    msg = conversions.tradeoff_to_multiarray(points)
    np.testing.assert_array_equal(conversions.multiarray_to_tradeoff(msg), points)
    with pytest.raises(InputError):
        conversions.tradeoff_to_multiarray(np.zeros((3, 2)))
    with pytest.raises(InputError):
        conversions.tradeoff_to_multiarray(np.array([[0.0, math.nan, 1.0]]))
    msg.layout.dim[1].label = 'x,y'
    with pytest.raises(InputError):
        conversions.multiarray_to_tradeoff(msg)
