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
The node's ``get_plan`` services (``nav_msgs/srv/GetPlan``) on its published abstractions.

``get_plan`` plans on the abstraction last published on ``abstract_map``, ``get_plan/<name>``
on budget ``<name>``'s. Each abstraction's :class:`~ib_abstraction_ros.planning.LeafGraph` is
built at its first request and kept with it, until a newer abstraction of the budget
replaces it or the planning parameters change.
"""

from dataclasses import dataclass, field
import functools
import math
import threading
from typing import Callable

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetPlan
from rclpy.node import Node
from rclpy.service import Service
from std_msgs.msg import Header

from . import conversions
from .qos import SERVICE_QOS
from ..errors import AbstractionError
from ..planning import LeafGraph, warm_up
from ..quadtree import Leaves

__all__ = ['PlanServer']


@dataclass(eq=False)
class _Source:
    """A published abstraction, its map, and its graph once built (with its parameters)."""

    msg: OccupancyGrid
    leaves: Leaves
    graph: LeafGraph | None = None
    options: tuple | None = None
    lock: threading.Lock = field(default_factory=threading.Lock)

    def graph_for(self, lethal: int, allow_unknown: bool, weight: float) -> LeafGraph:
        """Return the graph under these parameters, building it if they are new."""
        with self.lock:
            options = (lethal, allow_unknown, weight)
            if self.graph is None or self.options != options:
                info = self.msg.info
                orientation = info.origin.orientation
                yaw = 2.0 * math.atan2(orientation.z, orientation.w)
                self.graph = LeafGraph.build(
                    self.leaves, conversions.occupancy_grid_to_array(self.msg),
                    resolution=info.resolution,
                    origin=(info.origin.position.x, info.origin.position.y, yaw),
                    lethal=lethal, allow_unknown=allow_unknown, occupancy_weight=weight)
                self.options = options
            return self.graph


class PlanServer:
    """
    The get_plan services of a node.

    Parameters
    ----------
    node : rclpy.node.Node
        The node; it declares ``plan_lethal``, ``plan_allow_unknown`` and
        ``plan_occupancy_weight``.
    report : callable
        ``report(level, message, values, budget)`` publishes a diagnostic status.

    """

    def __init__(self, node: Node,
                 report: Callable[[bytes, str, dict[str, object], str], None]) -> None:
        self._node = node
        self._report = report
        self._lock = threading.Lock()
        self._sources: dict[str, _Source] = {}
        self._services: dict[str, Service] = {'': self._create('')}
        threading.Thread(target=warm_up, name='plan_warm_up', daemon=True).start()

    def _create(self, name: str) -> Service:
        """Create the service of a budget, get_plan for ''; it keeps every request."""
        return self._node.create_service(GetPlan, f'get_plan/{name}' if name else 'get_plan',
                                         functools.partial(self._serve, name),
                                         qos_profile=SERVICE_QOS)

    def track(self, names: list[str]) -> None:
        """Have one get_plan/<name> service per budget name, and no others."""
        with self._lock:
            for name in [name for name in self._services if name and name not in names]:
                self._node.destroy_service(self._services.pop(name))
                self._sources.pop(name, None)
            for name in names:
                if name not in self._services:
                    self._services[name] = self._create(name)

    def close(self) -> None:
        """Destroy every get_plan service and forget the abstractions."""
        with self._lock:
            for service in self._services.values():
                self._node.destroy_service(service)
            self._services, self._sources = {}, {}

    def offer(self, name: str, msg: OccupancyGrid, leaves: Leaves) -> None:
        """Plan on a newly published abstraction of a budget ('' for abstract_map)."""
        with self._lock:
            self._sources[name] = _Source(msg, leaves)

    def _serve(self, name: str, request: GetPlan.Request,
               response: GetPlan.Response) -> GetPlan.Response:
        """Answer a request: a path in the map's frame, or an empty one and a diagnostic."""
        with self._lock:
            source = self._sources.get(name)
        service = self._services[name].srv_name
        header = Header(stamp=self._node.get_clock().now().to_msg())
        start, goal = request.start, request.goal
        values = {'start_x': start.pose.position.x, 'start_y': start.pose.position.y,
                  'goal_x': goal.pose.position.x, 'goal_y': goal.pose.position.y,
                  'tolerance': request.tolerance, 'service': service}
        if source is None:
            return self._refuse(response, header, name, values,
                                f'{service}: no abstraction has been published yet')
        header.frame_id = frame = source.msg.header.frame_id
        for role, pose in (('start', start), ('goal', goal)):
            if pose.header.frame_id != frame:
                return self._refuse(response, header, name, values,
                                    f'{service}: the {role} is in frame '
                                    f"'{pose.header.frame_id}', the map in '{frame}': give "
                                    "start and goal in the map's frame")
        get = self._node.get_parameter
        try:
            graph = source.graph_for(get('plan_lethal').value, get('plan_allow_unknown').value,
                                     get('plan_occupancy_weight').value)
            plan = graph.plan((start.pose.position.x, start.pose.position.y),
                              (goal.pose.position.x, goal.pose.position.y), request.tolerance)
        except AbstractionError as error:
            return self._refuse(response, header, name, values, f'{service}: {error}')
        if not plan.found:
            values.update({'vertices': graph.num_vertices})
            return self._refuse(response, header, name, values, f'{service}: {plan.reason}')
        response.plan = conversions.plan_to_path(
            plan.poses, header, start.pose.orientation,
            goal.pose.orientation if plan.reached_goal else None)
        return response

    def _refuse(self, response: GetPlan.Response, header: Header, name: str,
                values: dict[str, object], reason: str) -> GetPlan.Response:
        """Return an empty path and say why in the log and on /diagnostics."""
        self._node.get_logger().warning(reason)
        self._report(DiagnosticStatus.WARN, reason, values, name)
        response.plan.header = header
        return response
