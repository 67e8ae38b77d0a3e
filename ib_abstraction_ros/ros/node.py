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
The ``abstraction_node``: information-bottleneck abstractions of occupancy grid maps.

It subscribes ``map`` (``nav_msgs/OccupancyGrid``, the nav2 map QoS: reliable,
transient local) and publishes, transient local, ``abstract_map`` (the abstraction painted
on the map's grid), ``abstract_map_markers`` (RViz markers of the leaves),
``information_plane`` (the map's tradeoff curve, a ``std_msgs/Float64MultiArray``) and
``/diagnostics`` (one status per solve or error). The ``get_abstract_map`` service
(``nav_msgs/srv/GetMap``) returns the abstraction last published on ``abstract_map``; the
``get_plan`` and ``get_plan/<name>`` services (``nav_msgs/srv/GetPlan``) plan on it and on
each budget's (:mod:`ib_abstraction_ros.ros.plan_service`).

For a fleet, the ``budgets`` parameter gives several budgets at once: each is solved on the
one tree of the map, whose gains are computed once, and published on
``abstract_map/<name>`` and ``abstract_map_markers/<name>``; ``abstract_map`` carries the
first. With ``prior`` focus, the relevant information is weighted by a Gaussian around the
last pose on ``focus_pose`` (``geometry_msgs/PoseStamped`` in the map's frame), so that the
leaves are fine near the robot and coarse far from it; the map is solved again when the
robot has moved more than ``focus_resolve_distance``.

A map is checked as it arrives: a malformed one is reported and dropped, and one identical
to the last (data, geometry and frame) is ignored. A new map is solved, and the current map
is solved again whenever one of the node's parameters is set. Each solve runs in a solver
process of its own, forked from a fork server, so the node keeps serving parameter calls, a
solver crash cannot take the node down, and a solve can be stopped at once. At most two
solves run (:mod:`ib_abstraction_ros.scheduling`, the focus poses
:mod:`ib_abstraction_ros.focus_tracking`'s): the older always finishes, so abstractions keep
coming under a stream of maps, while a newer map replaces the newer solve; results are
published oldest first, and a parameter change stops both. The ``method`` parameter picks
the solver, ``milp`` by default. On a time limit the better of the solver's tree and the
greedy ratio tree is published, and a solver that overruns its limit is stopped and the greedy
tree published. A map the settings cannot abstract (over ``max_cells``, or a relevance floor
above its information) is reported and kept, to be solved again when the parameters change.
The last good abstraction stays published whatever fails.
"""

import signal
import threading

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetMap
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from std_msgs.msg import Header

from . import conversions
from .diagnostics import budget_text
from .diagnostics import solve_report
from .outputs import Kind
from .outputs import Output
from .outputs import Outputs
from .parameters import declare_parameters
from .parameters import DEFAULT_MAP_FRAME
from .parameters import DEFAULT_MAP_RESOLUTION
from .parameters import DEFAULT_MAP_SIZE
from .parameters import NO_DEFAULT_MAP
from .parameters import parameter_problem
from .parameters import PARAMETERS
from .parameters import read_settings
from .plan_service import PlanServer
from .qos import FOCUS_QOS
from .qos import MAP_QOS
from .qos import SERVICE_QOS
from .reporter import Reporter
from .runner import run
from .solver_process import SolveJob
from .solver_process import start_fork_server
from ..errors import InputError
from ..focus_tracking import drop_reason
from ..focus_tracking import focused_settings
from ..focus_tracking import FocusPose
from ..pipeline import budget_names
from ..pipeline import infeasibility
from ..pipeline import Settings
from ..scenarios import make_scenario
from ..scheduling import MAX_SOLVES
from ..scheduling import Requests
from ..scheduling import serve
from ..scheduling import Solves

__all__ = ['AbstractionNode', 'main', 'run']

# How long destroy_node waits for the worker thread, in seconds.
_JOIN_TIMEOUT = 2.0
# How often the worker looks at running solves, in seconds.
_POLL_PERIOD = 0.005
_DIAGNOSTICS, _PLANE = Output(Kind.DIAGNOSTICS), Output(Kind.PLANE)


def _scenario_map(name: str, header: Header) -> OccupancyGrid:
    """Return a built-in scenario as a map message with its origin at (0, 0)."""
    occupancy = make_scenario(name, DEFAULT_MAP_SIZE)
    info = MapMetaData(map_load_time=header.stamp, resolution=DEFAULT_MAP_RESOLUTION,
                       width=occupancy.shape[1], height=occupancy.shape[0])
    info.origin.orientation.w = 1.0
    return conversions.array_to_occupancy_grid(occupancy, header, info)


class AbstractionNode(Node):
    """
    Abstract every new occupancy grid map and publish the result.

    Parameters
    ----------
    node_name : str
        The node's name.
    **kwargs
        Passed to :class:`rclpy.node.Node`: ``context``, ``namespace``, ``cli_args``,
        ``parameter_overrides`` and so on.

    """

    def __init__(self, node_name: str = 'ib_abstraction', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        # What the callbacks ask of the worker thread, and the solves it runs (it alone).
        self._requests: Requests[tuple[OccupancyGrid, np.ndarray]] = Requests(Settings())
        self._solves = Solves(MAX_SOLVES)
        self._work_thread: threading.Thread | None = None
        self._parameters_declared = False
        self._latest_digest: bytes | None = None
        self._map_received = False
        # The publishers, and the grid last published on abstract_map (get_abstract_map's).
        self._outputs = Outputs(self._create_output, self._destroy_output)
        self._served: OccupancyGrid | None = None
        self._reporter = Reporter(self, self._emit, lambda: self._requests.settings)
        # The node's subscriptions, services and timer, None while they are not open.
        self._map_subscription = self._pose_subscription = None
        self._map_service = self._default_timer = None
        self._plans: PlanServer | None = None
        self._warn_unknown_overrides()
        self._bring_up()

    def _bring_up(self) -> None:
        """Declare the parameters, open the topics and start abstracting."""
        self._declare_parameters()
        self._open()
        self._start_worker()

    def destroy_node(self) -> None:
        """Stop the running solves and the worker, and destroy the node."""
        self._stop_worker()
        super().destroy_node()

    # The stages of the node's life, which the lifecycle node takes one by one.

    def _declare_parameters(self) -> None:
        """Declare the parameters not declared yet, checking their values, and read them."""
        if not self._parameters_declared:
            self.add_on_set_parameters_callback(self._check_parameters)
        declare_parameters(self)
        self._requests.settings = read_settings(self)
        if not self._parameters_declared:
            self.add_post_set_parameters_callback(self._parameters_set)
            self._parameters_declared = True

    def _create_output(self, msg_type: type, topic: str, qos: QoSProfile) -> Publisher:
        """Create one of the node's publishers."""
        return self.create_publisher(msg_type, topic, qos)

    def _destroy_output(self, publisher: Publisher) -> None:
        """Destroy one of the node's publishers."""
        self.destroy_publisher(publisher)

    def _open(self) -> None:
        """Create the publishers, subscriptions, service and default map timer."""
        self._outputs.create()
        self._plans = PlanServer(self, self._reporter.report_plan)
        settings = self._requests.settings
        self._update_outputs(settings)
        self._map_subscription = self.create_subscription(OccupancyGrid, 'map', self._on_map,
                                                          MAP_QOS)
        self._pose_subscription = self.create_subscription(PoseStamped, 'focus_pose',
                                                           self._on_pose, FOCUS_QOS)
        self._map_service = self.create_service(GetMap, 'get_abstract_map',
                                                self._get_abstract_map, qos_profile=SERVICE_QOS)
        if self.get_parameter('default_map').value != NO_DEFAULT_MAP:
            self._default_timer = self.create_timer(
                self.get_parameter('default_map_delay').value, self._serve_default_map)
        focus = (f', focus on {self._pose_subscription.topic_name}'
                 if settings.prior == 'focus' else '')
        self.get_logger().info(
            f'Abstracting maps on {self._map_subscription.topic_name} into '
            f'{", ".join(self._outputs.map_topics())} and {self._outputs.topic(Kind.PLANE)} '
            f'({budget_text(settings)}{focus}, time limit {settings.time_limit} s)')

    def _close(self) -> None:
        """Destroy what :meth:`_open` created and forget the maps; the worker must be stopped."""
        if self._default_timer is not None:
            self.destroy_timer(self._default_timer)
        if self._map_service is not None:
            self.destroy_service(self._map_service)
        if self._plans is not None:
            self._plans.close()
            self._plans = None
        for subscription in (self._map_subscription, self._pose_subscription):
            if subscription is not None:
                self.destroy_subscription(subscription)
        self._outputs.close()
        self._map_subscription = self._pose_subscription = None
        self._map_service = self._default_timer = None
        self._requests.clear()
        self._latest_digest, self._map_received, self._served = None, False, None

    def _start_worker(self) -> None:
        """Start the worker thread, which solves the maps and publishes the abstractions."""
        self._requests.resume()
        self._work_thread = threading.Thread(target=self._work, name='ib_abstraction_solver',
                                             daemon=True)
        self._work_thread.start()

    def _stop_worker(self) -> None:
        """Stop the running solves, the solver processes and the worker thread."""
        self._requests.stop()
        if self._work_thread is not None:
            self._work_thread.join(_JOIN_TIMEOUT)
            self._work_thread = None

    # Parameters (executor thread).

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """Set parameters one at a time, as rclpy does; an undeclared one raises, named."""
        try:
            return super().set_parameters(parameter_list)
        except ParameterNotDeclaredException:
            raise self._undeclared(parameter_list) from None

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """Set parameters all at once, as rclpy does; undeclared ones raise, named."""
        try:
            return super().set_parameters_atomically(parameter_list)
        except ParameterNotDeclaredException:
            raise self._undeclared(parameter_list) from None

    def _undeclared(self, parameter_list: list[Parameter]) -> ParameterNotDeclaredException:
        """Return the exception of undeclared parameters, naming them (rclpy's names none)."""
        return ParameterNotDeclaredException(
            [parameter.name for parameter in parameter_list
             if not self.has_parameter(parameter.name)])

    def _warn_unknown_overrides(self) -> None:
        """Warn of each parameter given at startup that the node does not have."""
        # rclpy keeps the overrides, of the command line and of the constructor, only here.
        for name in sorted(self._parameter_overrides):
            if name not in PARAMETERS and not self.has_parameter(name):
                self.get_logger().warning(f'Ignored the parameter {name!r} given at startup: '
                                          'the node has no such parameter')

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Reject values out of their domain; the node then keeps its previous state."""
        reason = parameter_problem(parameters, self)
        if reason:
            self.get_logger().warning(f'Rejected a parameter: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _parameters_set(self, parameters: list[Parameter]) -> None:
        """Take the new values and have the current map solved again, if they differ."""
        settings = read_settings(self)
        if self._plans is not None:
            self._update_outputs(settings)
        self._requests.change(settings)

    def _update_outputs(self, settings: Settings) -> None:
        """Have one grid and one marker publisher per budget, and get_plan/<name> for each."""
        names = budget_names(settings) if settings.budgets else []
        self._plans.track(names)
        self._outputs.update(names)

    # Maps, poses and requests (executor thread).

    def _on_map(self, msg: OccupancyGrid) -> None:
        """Check a map and hand it to the worker; a newer map replaces one still waiting."""
        self._map_received = True
        try:
            self._offer(msg)
        except Exception as error:  # a subscription callback must not end the node
            self._reporter.report(f'unexpected {type(error).__name__} on a map: {error}', msg)

    def _offer(self, msg: OccupancyGrid) -> None:
        """Hand a map to the worker unless it is malformed or unchanged."""
        try:
            occupancy = conversions.occupancy_grid_to_array(msg)
        except InputError as error:
            self._reporter.report(f'map rejected: {error}', msg)
            return
        digest = conversions.map_digest(msg)
        if digest == self._latest_digest:
            self.get_logger().debug('The map is unchanged; not solving it again')
            return
        self._latest_digest = digest
        dropped = self._requests.offer((msg, occupancy), msg.header.frame_id)
        if dropped is not None:
            self._reporter.report_focus(drop_reason(dropped, msg.header.frame_id),
                                        dropped.frame, msg.header.frame_id)

    def _on_pose(self, msg: PoseStamped) -> None:
        """Take a focus pose; a move beyond focus_resolve_distance has the map solved again."""
        try:
            self._take_pose(msg)
        except Exception as error:  # a subscription callback must not end the node
            self._reporter.report(f'unexpected {type(error).__name__} on a focus pose: {error}',
                                  None)

    def _take_pose(self, msg: PoseStamped) -> None:
        """Check a focus pose and keep it; ask for a solve if the focus moved far enough."""
        frame, position = msg.header.frame_id, msg.pose.position
        x, y, z = float(position.x), float(position.y), float(position.z)
        reason = self._requests.take_pose(
            frame, (x, y, z), self.get_parameter('focus_resolve_distance').value)
        if reason is not None:
            self._reporter.report_focus(reason, frame, self._requests.poses.map_frame, msg)

    def _get_abstract_map(self, request: GetMap.Request,
                          response: GetMap.Response) -> GetMap.Response:
        """Return the abstraction last published on abstract_map; an empty map before one."""
        served = self._served
        if served is None:
            self.get_logger().warning(
                f'{self._map_service.srv_name}: no abstraction has been published yet; '
                'returning an empty map')
            return response
        response.map = served
        return response

    def _serve_default_map(self) -> None:
        """Abstract the built-in map if no map publisher has appeared."""
        self._default_timer.cancel()
        topic = self._map_subscription.topic_name
        name = self.get_parameter('default_map').value
        if self._map_received:
            return
        if self.count_publishers(topic):
            self.get_logger().info(f'{topic} has a publisher: waiting for its map instead of '
                                   f'serving the built-in {name!r} map')
            return
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=DEFAULT_MAP_FRAME)
        msg = _scenario_map(name, header)
        self.get_logger().info(
            f'No publisher on {topic} after {self.get_parameter("default_map_delay").value} s: '
            f'abstracting the built-in {name!r} map ({msg.info.width} x {msg.info.height} '
            f'cells of {DEFAULT_MAP_RESOLUTION} m, frame {DEFAULT_MAP_FRAME!r}); '
            f'set default_map:={NO_DEFAULT_MAP} to turn this off')
        self._offer(msg)

    # The worker thread.

    def _work(self) -> None:
        """Start, watch and publish solves as maps and settings come, until stopped."""
        # Solver processes inherit the mask: Ctrl-C in a terminal reaches only the node.
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            try:
                start_fork_server()
            except OSError as error:
                self._reporter.report(f'could not start the solver fork server: {error}', None)
            serve(self._requests, self._solves, self._start, self._publish,
                  lambda error, current, settings: self._reporter.report(
                               f'unexpected {type(error).__name__}: {error}',
                               current[0] if current else None, settings), _POLL_PERIOD)
        finally:
            running = [solve_.describe() for solve_ in self._solves.running if not solve_.done]
            self._solves.close()
            if running:
                # After Ctrl-C the context is shut down: log without /rosout.
                logger = (self.get_logger() if self.context.ok()
                          else get_logger(f'{self.get_name()}.shutdown'))
                logger.info(f'Stopping: abandoned the solve of {", ".join(running)}')

    def _start(self, current: tuple[OccupancyGrid, np.ndarray], settings: Settings,
               focus: FocusPose | None) -> None:
        """Start solving a map, in place of the newer running solve if two run."""
        msg, occupancy = current
        height, width = occupancy.shape
        if height * width > settings.max_cells:
            self._reporter.report(f'map not abstracted: the {width} x {height} map has '
                                  f'{height * width} cells, over max_cells = '
                                  f'{settings.max_cells}', msg, settings)
            return
        origin = msg.info.origin
        settings, reason = focused_settings(
            settings, focus, msg.header.frame_id,
            (origin.position.x, origin.position.y, origin.position.z),
            (origin.orientation.x, origin.orientation.y, origin.orientation.z,
             origin.orientation.w), msg.info.resolution)
        if reason is not None:
            self._reporter.report_focus(reason, focus.frame, self._requests.poses.map_frame)
        try:
            self._solves.start(lambda process: SolveJob(msg, occupancy, settings, process,
                                                        self.get_logger().warning))
        except OSError as error:
            self._reporter.report(f'map not abstracted: could not start a solver process: '
                                  f'{error}', msg, settings)

    def _publish(self, solve_: SolveJob) -> None:
        """Publish a finished solve's abstractions and curve, or report why there are none."""
        msg = solve_.msg
        published = []
        for index, (name, settings, outcome) in enumerate(
                zip(budget_names(solve_.settings), solve_.budgets, solve_.outcomes)):
            reason = outcome.error or infeasibility(outcome, settings)
            if reason:
                self._reporter.report(f'map not abstracted: {reason}', msg, settings, name)
                continue
            grid = conversions.array_to_occupancy_grid(outcome.painted, msg.header, msg.info)
            report = solve_report(msg, settings, name, outcome, solve_.seconds)
            # The grids first: markers of many leaves take a while to build and to publish.
            budgets = [name] + ([''] if name and index == 0 else [])
            # get_plan plans on an abstraction from the moment its grid is out.
            for budget in budgets:
                self._plans.offer(budget, msg, outcome.leaves)
            if not self._emit([(Output(Kind.GRID, budget), grid) for budget in budgets] + [
                    (_DIAGNOSTICS,
                     self._reporter.status(report.level, report.summary, report.values, name))]):
                return
            if index == 0:
                self._served = grid
            # rclpy's logger wants one severity per call site.
            if report.optimal:
                self.get_logger().info(f'Abstracted the {report.summary}')
            else:
                self.get_logger().warning(f'Abstracted the {report.summary}')
            published.append((index, name, settings, outcome))
        for index, name, settings, outcome in published:
            if len(outcome.leaves) > settings.markers_max_leaves:
                self._reporter.report(
                    f'no markers published: the abstraction has {len(outcome.leaves)} leaves, '
                    f'more than markers_max_leaves = {settings.markers_max_leaves}; the grid is '
                    'published', msg, settings, name, DiagnosticStatus.WARN,
                    leaves=len(outcome.leaves))
                continue
            markers = conversions.leaves_to_markers(outcome.leaves, msg,
                                                    settings.publish_borders, outcome.values)
            budgets = [name] + ([''] if name and index == 0 else [])
            if not self._emit([(Output(Kind.MARKERS, budget), markers) for budget in budgets]):
                return
        if solve_.plane is not None:
            self._emit([(_PLANE, conversions.tradeoff_to_multiarray(solve_.plane))])

    def _emit(self, messages: list[tuple[Output, object]]) -> bool:
        """
        Publish messages unless the node is stopping or shut down; return whether it did.

        A budget whose publishers the parameters have removed meanwhile is skipped.
        """
        # Not under the condition: a large message may take a while, and maps must not wait.
        if self._requests.stopping or not self.context.ok():
            return False
        try:
            self._outputs.publish(messages)
        except Exception:  # the context was shut down meanwhile, by Ctrl-C
            if self.context.ok() and not self._requests.stopping:
                raise
            return False
        return True


def main(args: list[str] | None = None) -> int:
    """
    Run the node until Ctrl-C or an external shutdown.

    Parameters
    ----------
    args : list of str, optional
        Command line arguments, ``sys.argv`` by default.

    Returns
    -------
    int
        0, or 1 when a parameter given at startup is invalid.

    """
    return run(AbstractionNode, 'abstraction_node', args)
