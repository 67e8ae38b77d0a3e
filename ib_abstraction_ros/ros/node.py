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
solves run: the older always finishes, so abstractions keep coming under a stream of maps,
while a newer map replaces the newer solve; results are published oldest first, and a
parameter change stops both. The ``method`` parameter picks the solver, ``milp`` by default.
On a time limit the better of the solver's tree and the greedy ratio tree is published, and a
solver that overruns its limit is stopped and the greedy tree published. A map the settings
cannot abstract (over ``max_cells``, or a relevance floor above its information) is reported
and kept, to be solved again when the parameters change. The last good abstraction stays
published whatever fails.
"""

import dataclasses
import enum
import math
import signal
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetMap
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from . import conversions
from .diagnostics import budget_text
from .diagnostics import frame_text
from .diagnostics import map_values
from .diagnostics import solve_report
from .diagnostics import stamp_text
from .parameters import declare_parameters
from .parameters import DEFAULT_MAP_FRAME
from .parameters import DEFAULT_MAP_RESOLUTION
from .parameters import DEFAULT_MAP_SIZE
from .parameters import NO_DEFAULT_MAP
from .parameters import parameter_problem
from .parameters import read_settings
from .plan_service import PlanServer
from .qos import DIAGNOSTICS_QOS
from .qos import FOCUS_QOS
from .qos import MAP_QOS
from .qos import SERVICE_QOS
from .runner import run
from .solver_process import SolveJob
from .solver_process import SolverProcess
from .solver_process import start_fork_server
from ..errors import InputError
from ..focus import grid_point
from ..pipeline import budget_names
from ..pipeline import Focus
from ..pipeline import infeasibility
from ..pipeline import Settings
from ..quadtree import padded_depth
from ..scenarios import make_scenario

__all__ = ['AbstractionNode', 'main', 'run']

# How long destroy_node waits for the worker thread, in seconds.
_JOIN_TIMEOUT = 2.0
# Solves that may run at once: the oldest always finishes, the newest gives way to newer maps.
_MAX_SOLVES = 2
# How often the worker looks at running solves, in seconds.
_POLL_PERIOD = 0.005
# The same focus pose rejection is reported at most this often, in seconds.
_FOCUS_REPORT_PERIOD = 1.0


def _scenario_map(name: str, header: Header) -> OccupancyGrid:
    """Return a built-in scenario as a map message with its origin at (0, 0)."""
    occupancy = make_scenario(name, DEFAULT_MAP_SIZE)
    info = MapMetaData(map_load_time=header.stamp, resolution=DEFAULT_MAP_RESOLUTION,
                       width=occupancy.shape[1], height=occupancy.shape[0])
    info.origin.orientation.w = 1.0
    return conversions.array_to_occupancy_grid(occupancy, header, info)


class _Kind(enum.Enum):
    """Which publisher of a budget: the painted grid or the markers."""

    GRID = enum.auto()
    MARKERS = enum.auto()


@dataclasses.dataclass(frozen=True)
class _Output:
    """A publisher of a budget, by name ('' for abstract_map and abstract_map_markers)."""

    budget: str
    kind: _Kind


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
        self._condition = threading.Condition()
        self._pending: tuple[OccupancyGrid, np.ndarray] | None = None
        # The solver process of the last finished solve, waiting for the next map; only the
        # worker thread touches it.
        self._idle_process: SolverProcess | None = None
        self._work_thread: threading.Thread | None = None
        self._resolve = False
        self._refocus = False
        self._stopping = False
        self._parameters_declared = False
        self._latest_digest: bytes | None = None
        self._map_received = False
        # The frame of the last map taken, the last focus pose taken and the focus of the
        # last solve asked for, poses as (frame, x, y); set on the executor under the
        # condition, the focus read by the worker.
        self._map_frame: str | None = None
        self._latest_pose: tuple[str, float, float] | None = None
        self._focus: tuple[str, float, float] | None = None
        self._focus_reports: dict[str, float] = {}
        # The publishers of the budgets by name, replaced when the budgets change, and the
        # grid last published on abstract_map, which get_abstract_map returns.
        self._outputs_lock = threading.Lock()
        self._outputs: dict[str, tuple[Publisher, Publisher]] = {}
        self._served: OccupancyGrid | None = None
        # The node's topics, service and timer, None while they are not open.
        self._grid_publisher = self._marker_publisher = None
        self._plane_publisher = self._diagnostic_publisher = None
        self._map_subscription = self._pose_subscription = None
        self._map_service = self._default_timer = None
        self._plans: PlanServer | None = None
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
        self._settings = read_settings(self)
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
        self._grid_publisher = self._create_output(OccupancyGrid, 'abstract_map', MAP_QOS)
        self._marker_publisher = self._create_output(MarkerArray, 'abstract_map_markers',
                                                     MAP_QOS)
        self._plane_publisher = self._create_output(Float64MultiArray, 'information_plane',
                                                    MAP_QOS)
        self._diagnostic_publisher = self._create_output(DiagnosticArray, '/diagnostics',
                                                         DIAGNOSTICS_QOS)
        self._plans = PlanServer(self, self._report_plan)
        self._update_outputs(self._settings)
        self._map_subscription = self.create_subscription(OccupancyGrid, 'map', self._on_map,
                                                          MAP_QOS)
        self._pose_subscription = self.create_subscription(PoseStamped, 'focus_pose',
                                                           self._on_pose, FOCUS_QOS)
        self._map_service = self.create_service(GetMap, 'get_abstract_map',
                                                self._get_abstract_map, qos_profile=SERVICE_QOS)
        if self.get_parameter('default_map').value != NO_DEFAULT_MAP:
            self._default_timer = self.create_timer(
                self.get_parameter('default_map_delay').value, self._serve_default_map)
        outputs = [self._grid_publisher.topic_name, self._marker_publisher.topic_name]
        with self._outputs_lock:
            for grid, markers in self._outputs.values():
                outputs += [grid.topic_name, markers.topic_name]
        focus = (f', focus on {self._pose_subscription.topic_name}'
                 if self._settings.prior == 'focus' else '')
        self.get_logger().info(
            f'Abstracting maps on {self._map_subscription.topic_name} into '
            f'{", ".join(outputs)} and {self._plane_publisher.topic_name} '
            f'({budget_text(self._settings)}{focus}, time limit '
            f'{self._settings.time_limit} s)')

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
        with self._outputs_lock:
            publishers = [publisher for pair in self._outputs.values() for publisher in pair]
            publishers += [self._grid_publisher, self._marker_publisher, self._plane_publisher,
                           self._diagnostic_publisher]
            self._outputs = {}
            self._grid_publisher = self._marker_publisher = None
            self._plane_publisher = self._diagnostic_publisher = None
        for publisher in publishers:
            if publisher is not None:
                self._destroy_output(publisher)
        self._map_subscription = self._pose_subscription = None
        self._map_service = self._default_timer = None
        with self._condition:
            self._pending, self._resolve, self._refocus = None, False, False
            self._map_frame = self._latest_pose = self._focus = None
        self._latest_digest, self._map_received, self._served = None, False, None

    def _start_worker(self) -> None:
        """Start the worker thread, which solves the maps and publishes the abstractions."""
        with self._condition:
            self._stopping = False
        self._work_thread = threading.Thread(target=self._work, name='ib_abstraction_solver',
                                             daemon=True)
        self._work_thread.start()

    def _stop_worker(self) -> None:
        """Stop the running solves, the solver processes and the worker thread."""
        with self._condition:
            self._stopping = True
            self._condition.notify_all()
        if self._work_thread is not None:
            self._work_thread.join(_JOIN_TIMEOUT)
            self._work_thread = None

    # Parameters (executor thread).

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
        if self._grid_publisher is not None:
            self._update_outputs(settings)
        with self._condition:
            if settings == self._settings:
                return
            if settings.prior == 'focus' and self._settings.prior != 'focus':
                self._focus = self._latest_pose
            self._settings = settings
            self._resolve = True
            self._condition.notify()

    def _update_outputs(self, settings: Settings) -> None:
        """Have one grid and one marker publisher per budget, and no others."""
        names = budget_names(settings) if settings.budgets else []
        self._plans.track(names)
        with self._outputs_lock:
            if list(self._outputs) == names:
                return
            old, outputs = dict(self._outputs), {}
            for name in names:
                outputs[name] = old.pop(name, None) or (
                    self._create_output(OccupancyGrid, f'abstract_map/{name}', MAP_QOS),
                    self._create_output(MarkerArray, f'abstract_map_markers/{name}', MAP_QOS))
            self._outputs = outputs
            for publishers in old.values():
                for publisher in publishers:
                    self._destroy_output(publisher)

    # Maps, poses and requests (executor thread).

    def _on_map(self, msg: OccupancyGrid) -> None:
        """Check a map and hand it to the worker; a newer map replaces one still waiting."""
        self._map_received = True
        try:
            self._offer(msg)
        except Exception as error:  # a subscription callback must not end the node
            self._report(f'unexpected {type(error).__name__} on a map: {error}', msg)

    def _offer(self, msg: OccupancyGrid) -> None:
        """Hand a map to the worker unless it is malformed or unchanged."""
        try:
            occupancy = conversions.occupancy_grid_to_array(msg)
        except InputError as error:
            self._report(f'map rejected: {error}', msg)
            return
        digest = conversions.map_digest(msg)
        if digest == self._latest_digest:
            self.get_logger().debug('The map is unchanged; not solving it again')
            return
        self._latest_digest = digest
        frame, dropped = msg.header.frame_id, None
        with self._condition:
            self._map_frame = frame
            if self._latest_pose is not None and self._latest_pose[0] != frame:
                dropped, self._latest_pose = self._latest_pose, None
            if self._focus is not None and self._focus[0] != frame:
                dropped, self._focus = dropped or self._focus, None
            self._pending = (msg, occupancy)
            self._condition.notify()
        if dropped is not None:
            self._report_focus(f"focus pose dropped: it is in frame '{frame_text(dropped[0])}', "
                               f"the new map in '{frame_text(frame)}'; the map is solved with "
                               'the uniform prior until a focus_pose comes in its frame',
                               dropped[0])

    def _on_pose(self, msg: PoseStamped) -> None:
        """Take a focus pose; a move beyond focus_resolve_distance has the map solved again."""
        try:
            self._take_pose(msg)
        except Exception as error:  # a subscription callback must not end the node
            self._report(f'unexpected {type(error).__name__} on a focus pose: {error}',
                         None)

    def _take_pose(self, msg: PoseStamped) -> None:
        """Check a focus pose and keep it; ask for a solve if the focus moved far enough."""
        frame, position = msg.header.frame_id, msg.pose.position
        x, y, z = float(position.x), float(position.y), float(position.z)
        with self._condition:
            map_frame = self._map_frame
        if not all(math.isfinite(value) for value in (x, y, z)):
            self._report_focus(f'focus pose rejected: its position ({x}, {y}, {z}) is not '
                               'finite', frame, msg)
            return
        if not frame:
            self._report_focus('focus pose rejected: its header.frame_id is empty; give it '
                               "in the map's frame", frame, msg)
            return
        if map_frame is not None and frame != map_frame:
            self._report_focus(f"focus pose rejected: its frame '{frame_text(frame)}' is not "
                               f"the map's frame '{frame_text(map_frame)}', and the node "
                               'transforms no poses (no TF): publish focus_pose in '
                               f"'{frame_text(map_frame)}'", frame, msg)
            return
        distance = self.get_parameter('focus_resolve_distance').value
        with self._condition:
            self._latest_pose = (frame, x, y)
            if self._settings.prior != 'focus':
                return
            focus = self._focus
            if focus is not None and focus[0] == frame and \
                    math.hypot(x - focus[1], y - focus[2]) <= distance:
                return
            self._focus = self._latest_pose
            self._refocus = True
            self._condition.notify()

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
        """Start, watch and publish solves as maps and settings come, until destroyed."""
        # Solver processes inherit the mask: Ctrl-C in a terminal reaches only the node.
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        solves: list[SolveJob] = []
        current: tuple[OccupancyGrid, np.ndarray] | None = None
        try:
            try:
                start_fork_server()
            except OSError as error:
                self._report(f'could not start the solver fork server: {error}', None)
            while True:
                with self._condition:
                    self._condition.wait_for(
                        lambda: (self._stopping or self._pending is not None or self._resolve
                                 or self._refocus),
                        timeout=_POLL_PERIOD if solves else None)
                    if self._stopping:
                        return
                    pending, self._pending = self._pending, None
                    resolve, self._resolve = self._resolve, False
                    refocus, self._refocus = self._refocus, False
                    settings, focus = self._settings, self._focus
                try:
                    if resolve:
                        self._stop_all(solves)
                    current = pending or current
                    # A focus that moved is solved like a new map: the older solve finishes.
                    if (pending or resolve or refocus) and current is not None:
                        self._start(solves, *current, settings, focus)
                    self._collect(solves)
                except Exception as error:  # the worker must outlive a bug, too
                    self._report(f'unexpected {type(error).__name__}: {error}',
                                 current[0] if current else None, settings)
        finally:
            running = [solve_.describe() for solve_ in solves if not solve_.done]
            self._stop_all(solves)
            if self._idle_process is not None:
                self._idle_process.stop()
                self._idle_process = None
            # The last map waits for the next start of the worker (a lifecycle activation).
            with self._condition:
                self._pending = self._pending or current
            if running:
                # After Ctrl-C the context is shut down: log without /rosout.
                logger = (self.get_logger() if self.context.ok()
                          else get_logger(f'{self.get_name()}.shutdown'))
                logger.info(f'Stopping: abandoned the solve of {", ".join(running)}')

    def _start(self, solves: list[SolveJob], msg: OccupancyGrid, occupancy: np.ndarray,
               settings: Settings, focus: tuple[str, float, float] | None) -> None:
        """Start solving a map, in place of the newer running solve if two run."""
        height, width = occupancy.shape
        side = 1 << padded_depth((height, width))
        if side * side > settings.max_cells:
            self._report(f'map not abstracted: the {width} x {height} map pads to a '
                         f'{side} x {side} quadtree of {side * side} cells, over '
                         f'max_cells = {settings.max_cells}', msg, settings)
            return
        if settings.prior == 'focus' and focus is not None \
                and focus[0] == msg.header.frame_id:
            origin = msg.info.origin
            try:
                u, v = grid_point(focus[1:], (origin.position.x, origin.position.y,
                                              origin.position.z),
                                  (origin.orientation.x, origin.orientation.y,
                                   origin.orientation.z, origin.orientation.w))
            except InputError as error:
                self._report_focus(f'focus pose not used: {error}; the map is solved with the '
                                   'uniform prior', focus[0])
            else:
                settings = dataclasses.replace(settings, focus=Focus(
                    x=focus[1], y=focus[2], u=u, v=v, resolution=float(msg.info.resolution)))
        if len(solves) >= _MAX_SOLVES:
            solves.pop().stop()
        worker, self._idle_process = self._idle_process, None
        try:
            solves.append(SolveJob(msg, occupancy, settings, worker,
                                   self.get_logger().warning))
        except OSError as error:
            self._report(f'map not abstracted: could not start a solver process: '
                         f'{error}', msg, settings)

    def _collect(self, solves: list[SolveJob]) -> None:
        """Take finished outcomes and publish them in the order the solves were started."""
        now = time.monotonic()
        for solve_ in solves:
            solve_.poll(now)
        while solves and solves[0].done:
            solve_ = solves.pop(0)
            try:
                self._publish(solve_)
            finally:
                # The newest finished solver process waits for the next map, with its tree.
                worker = solve_.release()
                if worker is not None:
                    if self._idle_process is not None:
                        self._idle_process.stop()
                    self._idle_process = worker

    @staticmethod
    def _stop_all(solves: list[SolveJob]) -> None:
        """Stop every solve."""
        while solves:
            solves.pop().stop()

    def _publish(self, solve_: SolveJob) -> None:
        """Publish a finished solve's abstractions and curve, or report why there are none."""
        msg = solve_.msg
        published = []
        for index, (name, settings, outcome) in enumerate(
                zip(budget_names(solve_.settings), solve_.budgets, solve_.outcomes)):
            reason = outcome.error or infeasibility(outcome, settings)
            if reason:
                self._report(f'map not abstracted: {reason}', msg, settings, name)
                continue
            grid = conversions.array_to_occupancy_grid(outcome.painted, msg.header, msg.info)
            report = solve_report(msg, settings, name, outcome, solve_.seconds)
            # The grids first: markers of many leaves take a while to build and to publish.
            budgets = [name] + ([''] if name and index == 0 else [])
            # get_plan plans on an abstraction from the moment its grid is out.
            for budget in budgets:
                self._plans.offer(budget, msg, outcome.leaves)
            if not self._emit([(_Output(budget, _Kind.GRID), grid) for budget in budgets] + [
                    (self._diagnostic_publisher,
                     self._diagnostics(report.level, report.summary, report.values, name))]):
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
                self._report(f'no markers published: the abstraction has '
                             f'{len(outcome.leaves)} leaves, more than markers_max_leaves '
                             f'= {settings.markers_max_leaves}; the grid is published',
                             msg, settings, name, DiagnosticStatus.WARN,
                             leaves=len(outcome.leaves))
                continue
            markers = conversions.leaves_to_markers(outcome.leaves, msg,
                                                    settings.publish_borders, outcome.values)
            budgets = [name] + ([''] if name and index == 0 else [])
            if not self._emit([(_Output(budget, _Kind.MARKERS), markers) for budget in budgets]):
                return
        if solve_.plane is not None:
            self._emit([(self._plane_publisher,
                         conversions.tradeoff_to_multiarray(solve_.plane))])

    def _report(self, reason: str, msg: OccupancyGrid | None,
                settings: Settings | None = None, budget: str = '',
                level: bytes = DiagnosticStatus.ERROR, **values: object) -> None:
        """Log an error (or a warning) and publish it as an ERROR (WARN) status."""
        with self._condition:
            settings = settings or self._settings
        values = dict(map_values(msg, settings, budget), **values) if msg is not None else {}
        if self._emit([(self._diagnostic_publisher,
                        self._diagnostics(level, reason, values, budget))]):
            text = f'{reason} (budget {budget})' if budget else reason
            # rclpy's logger wants one severity per call site.
            if level == DiagnosticStatus.ERROR:
                self.get_logger().error(text)
            else:
                self.get_logger().warning(text)

    def _report_plan(self, level: bytes, reason: str, values: dict[str, object],
                     budget: str) -> None:
        """Publish why a get_plan request has no path."""
        name = f'{self.get_name()}: plan' + (f' {budget}' if budget else '')
        self._emit([(self._diagnostic_publisher, conversions.diagnostics(
            name, level, reason, values, stamp=self.get_clock().now().to_msg()))])

    def _report_focus(self, reason: str, frame: str, msg: PoseStamped | None = None) -> None:
        """Log and publish a focus pose problem as an ERROR status, at most once a second."""
        now = time.monotonic()
        if now - self._focus_reports.get(reason, -math.inf) < _FOCUS_REPORT_PERIOD:
            return
        if len(self._focus_reports) > 100:
            self._focus_reports.clear()
        self._focus_reports[reason] = now
        values = {'pose_frame': frame_text(frame), 'map_frame':
                  frame_text(self._map_frame or '')}
        if msg is not None:
            values['pose_stamp'] = stamp_text(msg.header)
        array_msg = conversions.diagnostics(f'{self.get_name()}: focus pose',
                                            DiagnosticStatus.ERROR, reason, values,
                                            stamp=self.get_clock().now().to_msg())
        if self._emit([(self._diagnostic_publisher, array_msg)]):
            self.get_logger().warning(reason)

    def _emit(self, messages: list[tuple[Publisher | _Output, object]]) -> bool:
        """
        Publish messages unless the node is stopping or shut down; return whether it did.

        A target is a publisher, or an :class:`_Output` of a budget; a budget whose
        publishers the parameters have removed meanwhile is skipped.
        """
        # Not under the condition: a large message may take a while, and maps must not wait.
        if self._stopping or not self.context.ok():
            return False
        try:
            with self._outputs_lock:
                for target, message in messages:
                    publisher = self._publisher_of(target)
                    if publisher is not None:
                        publisher.publish(message)
        except Exception:  # the context was shut down meanwhile, by Ctrl-C
            if self.context.ok() and not self._stopping:
                raise
            return False
        return True

    def _publisher_of(self, target: Publisher | _Output) -> Publisher | None:
        """Return the publisher of a target of :meth:`_emit`, None if it is gone."""
        if not isinstance(target, _Output):
            return target
        if target.budget:
            publishers = self._outputs.get(target.budget)
            if publishers is None:
                return None
        else:
            publishers = (self._grid_publisher, self._marker_publisher)
        return publishers[0] if target.kind is _Kind.GRID else publishers[1]

    # Reporting helpers.

    def _diagnostics(self, level: bytes, message: str, values: dict[str, object],
                     budget: str = '') -> DiagnosticArray:
        """Return a diagnostic array with the node's one status (of a budget, if named)."""
        name = f'{self.get_name()}: map abstraction' + (f' {budget}' if budget else '')
        return conversions.diagnostics(name, level, message, values,
                                       stamp=self.get_clock().now().to_msg())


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
