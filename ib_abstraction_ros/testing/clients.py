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

"""A client of a node over DDS: it publishes maps, sets parameters and keeps what comes back."""

from collections.abc import Callable, Iterator
import contextlib
import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from .processes import NodeProcess
from ..ros.qos import MAP_QOS
from ..ros.qos import result_qos

# What the client keeps of the node's output.
RESULT_QOS = result_qos(100)
# Seconds the client waits for an answer.
TIMEOUT = 30.0


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """Return a status's values as a dict."""
    return {kv.key: kv.value for kv in status.values}


class SoakClient:
    """
    The attacking client: a node that publishes maps and calls the node's parameter services.

    Parameters
    ----------
    context : rclpy.context.Context
        An initialised context on the node's domain id.
    namespace : str
        The node's namespace.
    node_name : str
        The node's name.

    """

    def __init__(self, context: Context, namespace: str,
                 node_name: str = 'ib_abstraction') -> None:
        self.node = Node('soak_client', context=context, namespace=namespace)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.grids: list[tuple[float, OccupancyGrid]] = []
        self.statuses: list[tuple[float, DiagnosticStatus]] = []
        self.node.create_subscription(OccupancyGrid, 'abstract_map', self._on_grid, RESULT_QOS)
        self.node.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics,
                                      result_qos(5000))
        self.publisher = self.node.create_publisher(OccupancyGrid, 'map', MAP_QOS)
        self.parameters = AsyncParameterClient(self.node, f'{namespace}/{node_name}')

    def _on_grid(self, msg: OccupancyGrid) -> None:
        self.grids.append((time.monotonic(), msg))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        self.statuses.extend((now, status) for status in msg.status)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = TIMEOUT) -> bool:
        """Spin until ``predicate()`` holds; return whether it does."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        """Spin for a while."""
        self.spin_until(lambda: False, seconds)

    def grid_for(self, sec: int) -> tuple[float, OccupancyGrid] | None:
        """Return the first abstraction received of the map of stamp ``sec``."""
        return next(((t, grid) for t, grid in self.grids if grid.header.stamp.sec == sec), None)

    def status_for(self, sec: int, error: bool | None = None,
                   after: float = -math.inf) -> tuple[float, DiagnosticStatus] | None:
        """Return the first status about the map of stamp ``sec``, received after a time."""
        stamp = f'{sec}.000000000'
        for when, status in self.statuses:
            if when < after or status_values(status).get('map_stamp') != stamp:
                continue
            if error is None or error == (status.level == DiagnosticStatus.ERROR):
                return when, status
        return None

    def errors_since(self, start: float) -> list[DiagnosticStatus]:
        """Return the ERROR statuses received since a time."""
        return [status for when, status in self.statuses
                if when >= start and status.level == DiagnosticStatus.ERROR]

    def call(self, future_of: Callable[[], object]) -> tuple[object, float]:
        """Call a parameter service; return its response and the seconds it took."""
        start = time.monotonic()
        future = future_of()
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        seconds = time.monotonic() - start
        if not future.done():
            raise TimeoutError('the parameter service did not answer')
        return future.result(), seconds

    def get(self, *names: str) -> tuple[list[object], float]:
        """Get parameter values; return them and the seconds the call took."""
        response, seconds = self.call(lambda: self.parameters.get_parameters(list(names)))
        return [parameter_value_to_python(value) for value in response.values], seconds

    def set_each(self, **values: object) -> tuple[list[object], float]:
        """Set parameters one by one; return the results and the seconds the call took."""
        parameters = [Parameter(name, value=value) for name, value in values.items()]
        response, seconds = self.call(lambda: self.parameters.set_parameters(parameters))
        return response.results, seconds

    def set_atomically(self, **values: object) -> tuple[object, float]:
        """Set parameters all or none; return the result and the seconds the call took."""
        parameters = [Parameter(name, value=value) for name, value in values.items()]
        response, seconds = self.call(
            lambda: self.parameters.set_parameters_atomically(parameters))
        return response.result, seconds

    def close(self) -> None:
        """Destroy the client node."""
        self.node.destroy_node()
        self.executor.shutdown()


@contextlib.contextmanager
def node_session(namespace: str, domain_id: int, parameters: dict[str, object],
                 **process) -> Iterator[tuple[NodeProcess, SoakClient]]:
    """
    Run ``abstraction_node`` as a process of its own, and a client of it, on a domain id.

    ``process`` goes to :class:`.processes.NodeProcess`. On leaving, the client, the node's
    process and the client's context end.
    """
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = NodeProcess(namespace, domain_id, parameters, **process)
    client = SoakClient(context, namespace)
    try:
        yield node, client
    finally:
        client.close()
        node.close()
        rclpy.try_shutdown(context=context)
