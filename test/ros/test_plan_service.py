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

"""The node's get_plan services, through real rclpy executors, against the core planner."""

import math

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.planning import LeafGraph
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.ros.qos import MAP_QOS
from ib_abstraction_ros.ros.qos import SERVICE_QOS
from ib_abstraction_ros.scenarios import floorplan
from ib_abstraction_ros.solvers import solve
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetPlan
import numpy as np
import pytest
from reference import path_clear
from ros_harness import domain_id
from ros_harness import harnessed
from ros_harness import NodeHarness
from ros_harness import RESULT_QOS
from ros_harness import TIMEOUT
from std_msgs.msg import Header

DOMAIN_ID = domain_id()
RESOLUTION = 0.25
ORIGIN = (-3.0, 1.25, 0.4)


def map_msg(occupancy, sec):
    """Return a map message in frame map, rotated and shifted."""
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0],
                       resolution=RESOLUTION)
    info.origin.position.x, info.origin.position.y = ORIGIN[:2]
    info.origin.orientation.z, info.origin.orientation.w = \
        math.sin(ORIGIN[2] / 2), math.cos(ORIGIN[2] / 2)
    header = Header(frame_id='map')
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


def pose(x, y, frame='map'):
    """Return a pose stamped in a frame."""
    msg = PoseStamped(header=Header(frame_id=frame))
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation.w = 1.0
    return msg


class Harness(NodeHarness):
    """A tester that publishes a map, watches the abstractions and asks for plans."""

    def __init__(self, context):
        super().__init__(context, 'ib_plan')
        self.grids, self.diagnostics = [], []
        self.tester.create_subscription(OccupancyGrid, 'abstract_map', self.grids.append,
                                        RESULT_QOS)
        self.tester.create_subscription(DiagnosticArray, 'diagnostics',
                                        self.diagnostics.append, RESULT_QOS)
        self.map_publisher = self.tester.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        self.clients = {}

    def plan(self, start, goal, tolerance=0.0, name=''):
        """Return the path that get_plan, or get_plan/<name>, answers."""
        service = f'get_plan/{name}' if name else 'get_plan'
        if service not in self.clients:
            self.clients[service] = self.tester.create_client(GetPlan, service)
        client = self.clients[service]
        assert client.wait_for_service(timeout_sec=TIMEOUT)
        future = client.call_async(GetPlan.Request(start=start, goal=goal,
                                                   tolerance=float(tolerance)))
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done()
        return future.result().plan

    def serve(self, occupancy, **budget):
        """Publish a map, start the node on it; return the core's graph of its abstraction."""
        self.map_publisher.publish(map_msg(occupancy, 7))
        self.start(**budget)
        assert self.spin_until(lambda: self.grids)
        return reference_graph(occupancy, **budget)

    def plan_warnings(self):
        """Return the messages of the plan diagnostics so far."""
        self.spin_for(0.1)
        return [status.message for array in self.diagnostics for status in array.status
                if ': plan' in status.name and status.level == DiagnosticStatus.WARN]


@pytest.fixture
def ros(monkeypatch):
    with harnessed(monkeypatch, DOMAIN_ID, Harness) as harness:
        yield harness


def reference_graph(occupancy, **budget):
    """Return the core's leaf graph of a map, in the test map's placement."""
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    return LeafGraph.build(solve(tree, **budget).leaves, occupancy, resolution=RESOLUTION,
                           origin=ORIGIN)


def poses_of(path):
    """Return the (x, y) of a path's poses."""
    return np.array([(p.pose.position.x, p.pose.position.y) for p in path.poses]).reshape(-1, 2)


def test_get_plan_plans_on_the_published_abstraction(ros):
    occupancy = floorplan(64, seed=3)
    ros.start(D=2.0)
    empty = ros.plan(pose(0, 3), pose(1, 4))
    assert not empty.poses and any('no abstraction' in text for text in ros.plan_warnings())
    ros.map_publisher.publish(map_msg(occupancy, 7))
    assert ros.spin_until(lambda: ros.grids)
    reference = reference_graph(occupancy, D=2.0)
    free = np.argwhere(~reference.blocked)
    rng = np.random.default_rng(1)
    found = 0
    for _ in range(12):
        cells = free[rng.integers(len(free), size=2)][:, ::-1] + 0.5
        start, goal = reference.to_metres(cells)
        path = ros.plan(pose(*start), pose(*goal))
        expected = reference.plan(start, goal)
        assert path.header.frame_id == 'map' and path.header.stamp.sec > 0
        assert all(p.header.frame_id == 'map' for p in path.poses)
        np.testing.assert_allclose(poses_of(path), expected.poses, atol=1e-9)
        if expected.found:
            found += 1
            assert np.allclose(poses_of(path)[[0, -1]], [start, goal])
            assert path_clear(reference.blocked, reference.to_cells(poses_of(path)))
            last = path.poses[-1].pose.orientation
            assert (last.z, last.w) == (0.0, 1.0)
    assert found >= 6


def test_refusals_come_with_an_empty_path_and_a_reason(ros):
    occupancy = floorplan(64, seed=3)
    reference = ros.serve(occupancy, D=2.0)
    free = reference.to_metres(np.argwhere(~reference.blocked)[:2, ::-1] + 0.5)
    path = ros.plan(pose(*free[0], frame='odom'), pose(*free[1]))
    assert not path.poses and path.header.frame_id == 'map'
    assert any("the start is in frame 'odom'" in text for text in ros.plan_warnings())
    wall = reference.to_metres(np.argwhere(reference.blocked & (occupancy == 100))[:1, ::-1]
                               + 0.5)[0]
    assert not ros.plan(pose(*free[0]), pose(*wall)).poses
    assert any('in a blocked cell' in text for text in ros.plan_warnings())
    unknown = reference.to_metres(np.argwhere(occupancy == -1)[:1, ::-1] + 0.5)[0]
    assert not ros.plan(pose(*unknown), pose(*free[1])).poses
    assert any('the start' in text and 'in an unknown cell' in text
               and 'plan_allow_unknown' in text for text in ros.plan_warnings())
    near = ros.plan(pose(*free[0]), pose(*wall), tolerance=2.0)
    expected = reference.plan(free[0], wall, tolerance=2.0)
    assert expected.found and not expected.reached_goal
    np.testing.assert_allclose(poses_of(near), expected.poses, atol=1e-9)
    # A stricter lethal threshold is a new graph; an impossible one is refused.
    assert all(r.successful for r in ros.set_parameters(plan_lethal=100, plan_allow_unknown=True))
    assert ros.plan(pose(*free[0]), pose(*free[1])).poses
    assert not ros.set_parameters(plan_lethal=0)[0].successful


def test_a_burst_of_200_requests_from_one_client_is_answered_whole(ros):
    reference = ros.serve(floorplan(64, seed=3), D=2.0)
    free = np.argwhere(~reference.blocked)
    rng = np.random.default_rng(2)
    pairs = [reference.to_metres(free[rng.integers(len(free), size=2)][:, ::-1] + 0.5)
             for _ in range(200)]
    client = ros.tester.create_client(GetPlan, 'get_plan', qos_profile=SERVICE_QOS)
    assert client.wait_for_service(timeout_sec=TIMEOUT)
    futures = [client.call_async(GetPlan.Request(start=pose(*start), goal=pose(*goal)))
               for start, goal in pairs]
    assert ros.spin_until(lambda: all(future.done() for future in futures), 60.0), \
        f'{sum(future.done() for future in futures)} of 200 requests answered'
    for (start, goal), future in zip(pairs, futures):
        np.testing.assert_allclose(poses_of(future.result().plan),
                                   reference.plan(start, goal).poses, atol=1e-9)


def test_get_plan_per_named_leaf_budget(ros):
    occupancy = floorplan(64, seed=4)
    ros.map_publisher.publish(map_msg(occupancy, 7))
    ros.start(budget_mode='leaves', budgets=[40.0, 400.0], budget_names=['coarse', 'fine'])
    # Each budget's status goes out once get_plan/<name> plans on it.
    assert ros.spin_until(lambda: any(status.name.endswith('map abstraction fine')
                                      for array in ros.diagnostics for status in array.status))
    free = np.argwhere(occupancy == 0)
    graphs = {name: reference_graph(occupancy, max_leaves=count)
              for name, count in (('coarse', 40), ('fine', 400))}
    assert graphs['coarse'].num_vertices < graphs['fine'].num_vertices
    for name, reference in graphs.items():
        start, goal = reference.to_metres(free[[0, -1]][:, ::-1] + 0.5)
        path = ros.plan(pose(*start), pose(*goal), name=name)
        np.testing.assert_allclose(poses_of(path), reference.plan(start, goal).poses, atol=1e-9)
    start, goal = graphs['coarse'].to_metres(free[[0, -1]][:, ::-1] + 0.5)
    np.testing.assert_allclose(poses_of(ros.plan(pose(*start), pose(*goal))),
                               graphs['coarse'].plan(start, goal).poses, atol=1e-9)
