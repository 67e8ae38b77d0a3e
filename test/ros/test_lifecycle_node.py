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
Tests of the lifecycle node, driven through the standard lifecycle_msgs services.

The transitions are asked for as nav2's lifecycle manager asks: ``change_state`` and
``get_state`` on the node's own services, from a tester node in the same executor.
"""

import math
import os
from pathlib import Path
import threading

from diagnostic_msgs.msg import DiagnosticArray
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.ros.lifecycle_node import AbstractionLifecycleNode
from ib_abstraction_ros.ros.qos import MAP_QOS
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
from ib_abstraction_ros.testing.processes import solver_processes
from lifecycle_msgs.msg import State
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from lifecycle_msgs.srv import GetState
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetMap
import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from ros_harness import domain_id
from ros_harness import harnessed
from ros_harness import NodeHarness
from ros_harness import quiet
from ros_harness import RESULT_QOS
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

DOMAIN_ID = domain_id()
TIMEOUT = 10.0
NAME = 'ib_abstraction'
OUTPUTS = ('abstract_map', 'abstract_map_markers', 'information_plane')


def grid_msg(sec, seed=0):
    """Return a 32 x 32 terrain map with stamp ``sec``: it solves in milliseconds."""
    occupancy = make_scenario('terrain', 32, seed)
    info = MapMetaData(width=32, height=32, resolution=0.25)
    info.origin.orientation.w = 1.0
    header = Header(frame_id='map')
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


class Harness(NodeHarness):
    """The lifecycle node under test, a map publisher, recorders and lifecycle clients."""

    def __init__(self, context):
        super().__init__(context, 'ib_lifecycle')
        self.grids, self.markers, self.diagnostics = [], [], []
        self.tester.create_subscription(OccupancyGrid, 'abstract_map', self.grids.append,
                                        RESULT_QOS)
        self.tester.create_subscription(MarkerArray, 'abstract_map_markers',
                                        self.markers.append, RESULT_QOS)
        self.tester.create_subscription(DiagnosticArray, 'diagnostics',
                                        self.diagnostics.append, RESULT_QOS)
        self.map_publisher = self.tester.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        self.change_client = self.tester.create_client(ChangeState, f'{NAME}/change_state')
        self.state_client = self.tester.create_client(GetState, f'{NAME}/get_state')
        self.map_client = self.tester.create_client(GetMap, 'get_abstract_map')

    def start(self, **parameters):
        """Create the lifecycle node, unconfigured, with parameter overrides."""
        self.node = quiet(AbstractionLifecycleNode(
            context=self.context, namespace=self.namespace,
            parameter_overrides=[Parameter(name, value=value)
                                 for name, value in parameters.items()],
            cli_args=['--ros-args', '-r', f'/diagnostics:={self.namespace}/diagnostics']))
        self.executor.add_node(self.node)
        assert self.change_client.wait_for_service(timeout_sec=TIMEOUT)
        assert self.state_client.wait_for_service(timeout_sec=TIMEOUT)
        return self.node

    def call(self, client, request):
        """Call a service and return its response."""
        future = client.call_async(request)
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done()
        return future.result()

    def change(self, transition):
        """Ask for a transition through change_state; return whether it succeeded."""
        return self.call(self.change_client,
                         ChangeState.Request(transition=Transition(id=transition))).success

    def state(self):
        """Return the node's state, as get_state gives it: (id, label)."""
        state = self.call(self.state_client, GetState.Request()).current_state
        return state.id, state.label

    def publishers(self):
        """Return how many publishers each output topic has."""
        return [self.tester.count_publishers(f'{self.namespace}/{topic}') for topic in OUTPUTS]

    def wait_grid(self, sec):
        """Wait for an abstraction of the map of stamp ``sec`` and return it."""
        def found():
            return [grid for grid in self.grids if grid.header.stamp.sec == sec]
        assert self.spin_until(found), [grid.header.stamp.sec for grid in self.grids]
        return found()[-1]

    def solver_pid(self):
        """Return the process id of the node's idle solver process."""
        assert self.spin_until(lambda: len(solver_processes(os.getpid())) == 1)
        return solver_processes(os.getpid())[0]


@pytest.fixture
def ros(monkeypatch):
    with harnessed(monkeypatch, DOMAIN_ID, Harness) as harness:
        yield harness


def expected_grid_data(msg, D):
    """Return the cells of the core's abstraction of a map at rate budget D."""
    occupancy = conversions.occupancy_grid_to_array(msg)
    abstraction = solve(QuadTree.from_grid(*occupancy_to_probability(occupancy)), D=D)
    return abstraction.leaves.paint(
        [round(100 * p) for p in abstraction.leaves.p_occupied]).ravel().tolist()


def process_gone(pid):
    """Tell whether a process has ended and been reaped."""
    return not Path(f'/proc/{pid}').exists()


def test_transitions_through_the_lifecycle_services(ros):
    source = grid_msg(sec=1)
    ros.map_publisher.publish(source)
    node = ros.start(D=2.0)
    assert ros.state() == (State.PRIMARY_STATE_UNCONFIGURED, 'unconfigured')
    assert not node.has_parameter('D') and ros.publishers() == [0, 0, 0]

    # Configured: parameters, publishers and the service exist, but nothing is published.
    assert ros.change(Transition.TRANSITION_CONFIGURE)
    assert ros.state() == (State.PRIMARY_STATE_INACTIVE, 'inactive')
    assert node.get_parameter('D').value == 2.0
    assert node.get_parameter('default_map').value == 'none'
    assert ros.publishers() == [1, 1, 1]
    ros.spin_for(1.0)
    assert not ros.grids and not ros.markers and not ros.diagnostics
    empty = ros.call(ros.map_client, GetMap.Request()).map
    assert (empty.info.width, len(empty.data)) == (0, 0)

    # Active: the map that came while inactive is abstracted, exactly as the core does.
    assert ros.change(Transition.TRANSITION_ACTIVATE)
    assert ros.state() == (State.PRIMARY_STATE_ACTIVE, 'active')
    grid = ros.wait_grid(1)
    assert list(grid.data) == expected_grid_data(source, 2.0)
    assert ros.spin_until(lambda: ros.markers and ros.diagnostics)
    assert ros.call(ros.map_client, GetMap.Request()).map == grid

    # Inactive again: a new map is kept but not published, until the next activate.
    assert ros.change(Transition.TRANSITION_DEACTIVATE)
    assert ros.state() == (State.PRIMARY_STATE_INACTIVE, 'inactive')
    published = len(ros.grids), len(ros.markers), len(ros.diagnostics)
    newer = grid_msg(sec=2, seed=5)
    ros.map_publisher.publish(newer)
    ros.spin_for(1.0)
    assert (len(ros.grids), len(ros.markers), len(ros.diagnostics)) == published
    assert ros.change(Transition.TRANSITION_ACTIVATE)
    assert list(ros.wait_grid(2).data) == expected_grid_data(newer, 2.0)

    # Deactivated and activated with no new map: the last map is solved again.
    assert ros.change(Transition.TRANSITION_DEACTIVATE)
    count = len(ros.grids)
    assert ros.change(Transition.TRANSITION_ACTIVATE)
    assert ros.spin_until(lambda: len(ros.grids) > count)
    assert ros.grids[-1].header.stamp.sec == 2

    # Cleanup: the solver process is released and the topics are gone.
    pid = ros.solver_pid()
    assert ros.change(Transition.TRANSITION_DEACTIVATE)
    assert ros.change(Transition.TRANSITION_CLEANUP)
    assert ros.state() == (State.PRIMARY_STATE_UNCONFIGURED, 'unconfigured')
    assert process_gone(pid)
    assert ros.spin_until(lambda: ros.publishers() == [0, 0, 0])

    # Configured and activated again: the latched map comes again and is abstracted.
    count = len(ros.grids)
    assert ros.change(Transition.TRANSITION_CONFIGURE)
    assert ros.change(Transition.TRANSITION_ACTIVATE)
    assert ros.spin_until(lambda: len(ros.grids) > count)
    assert ros.grids[-1].header.stamp.sec == 2


def test_shutdown_from_active_releases_the_solver(ros):
    ros.map_publisher.publish(grid_msg(sec=3))
    ros.start(D=1.5)
    assert ros.change(Transition.TRANSITION_CONFIGURE)
    assert ros.change(Transition.TRANSITION_ACTIVATE)
    ros.wait_grid(3)
    pid = ros.solver_pid()
    assert ros.change(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert ros.state() == (State.PRIMARY_STATE_FINALIZED, 'finalized')
    assert process_gone(pid)
    assert 'ib_abstraction_solver' not in [thread.name for thread in threading.enumerate()]


@pytest.mark.parametrize('transition', [Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                                        Transition.TRANSITION_INACTIVE_SHUTDOWN])
def test_shutdown_before_activate_publishes_nothing(ros, transition):
    ros.map_publisher.publish(grid_msg(sec=4))
    ros.start()
    if transition == Transition.TRANSITION_INACTIVE_SHUTDOWN:
        assert ros.change(Transition.TRANSITION_CONFIGURE)
    assert ros.change(transition)
    assert ros.state() == (State.PRIMARY_STATE_FINALIZED, 'finalized')
    ros.spin_for(0.5)
    assert not ros.grids and not ros.diagnostics


def test_bad_parameter_fails_configure(ros):
    ros.start(D=-1.0)
    assert not ros.change(Transition.TRANSITION_CONFIGURE)
    assert ros.state() == (State.PRIMARY_STATE_UNCONFIGURED, 'unconfigured')
    assert ros.publishers() == [0, 0, 0]


def test_parameters_set_while_active_solve_again(ros):
    source = grid_msg(sec=6)
    ros.map_publisher.publish(source)
    ros.start(D=1.5)
    assert ros.change(Transition.TRANSITION_CONFIGURE)
    assert ros.change(Transition.TRANSITION_ACTIVATE)
    ros.wait_grid(6)
    count = len(ros.grids)
    ros.client = AsyncParameterClient(ros.tester, ros.node.get_fully_qualified_name())
    assert ros.client.wait_for_services(timeout_sec=TIMEOUT)
    (result,) = ros.set_parameters(D=3.0)
    assert result.successful
    assert ros.spin_until(lambda: len(ros.grids) > count)
    assert list(ros.grids[-1].data) == expected_grid_data(source, 3.0)
    assert math.isclose(ros.node.get_parameter('D').value, 3.0)
