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
transient local, keep last 1) and publishes, transient local with depth 1,
``abstract_map`` (the abstraction painted on the map's grid), ``abstract_map_markers``
(RViz markers of the leaves) and ``/diagnostics`` (one status per solve or error).

A map is solved when its data, geometry or frame change, and the current map is solved
again whenever one of the node's parameters is set. Solves run on a worker thread, so the
node keeps serving parameter calls; maps that arrive meanwhile are coalesced and only the
newest is solved next. A malformed map is reported and dropped; a map the settings cannot
abstract (over ``max_cells``, or a relevance floor above its information) is reported and
kept, to be solved again when the parameters change. Either way the last abstraction stays
published.
"""

from dataclasses import dataclass
from dataclasses import fields
import hashlib
import math
import os
import struct
import sys
import threading
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from . import conversions
from .errors import AbstractionError
from .errors import InputError
from .maps import occupancy_to_probability
from .maps import UNKNOWN_POLICIES
from .quadtree import padded_depth
from .quadtree import QuadTree
from .scenarios import make_scenario
from .scenarios import SCENARIO_RESOLUTION
from .scenarios import SCENARIOS
from .solvers import Abstraction
from .solvers import solve

__all__ = [
    'AbstractionNode',
    'BUDGET_MODES',
    'DEFAULT_MAP_FRAME',
    'DEFAULT_MAP_RESOLUTION',
    'DEFAULT_MAP_SIZE',
    'MAP_QOS',
    'main',
]

BUDGET_MODES = ('rate', 'relevance')

# The QoS of nav2's map_server: a late subscriber still gets the last map.
MAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The built-in map served when no map publisher appears.
DEFAULT_MAP_SIZE = 128
DEFAULT_MAP_RESOLUTION = SCENARIO_RESOLUTION
DEFAULT_MAP_FRAME = 'map'

# How long destroy_node waits for a running solve, in seconds.
_JOIN_TIMEOUT = 2.0


def _finite_at_least_zero(name: str, value: float) -> str | None:
    """Return why a value is not a finite number >= 0, or None."""
    if not math.isfinite(value) or value < 0.0:
        return f'{name} must be a finite number >= 0, got {value!r}'
    return None


def _finite_positive(name: str, value: float) -> str | None:
    """Return why a value is not a finite number > 0, or None."""
    if not math.isfinite(value) or value <= 0.0:
        return f'{name} must be a finite number > 0, got {value!r}'
    return None


def _one_of(*choices: str) -> Callable[[str, str], str | None]:
    """Return a check that a value is one of ``choices``."""
    def check(name: str, value: str) -> str | None:
        if value not in choices:
            return f'{name} must be one of {", ".join(choices)}, got {value!r}'
        return None
    return check


def _probability(name: str, value: float) -> str | None:
    """Return why a value is not in [0, 1], or None."""
    if not 0.0 <= value <= 1.0:
        return f'{name} must lie in [0, 1], got {value!r}'
    return None


def _at_least_one(name: str, value: int) -> str | None:
    """Return why a value is not >= 1, or None."""
    if value < 1:
        return f'{name} must be at least 1, got {value!r}'
    return None


def _scenario_or_empty(name: str, value: str) -> str | None:
    """Return why a value is neither '' nor a scenario name, or None."""
    if value and value not in SCENARIOS:
        return (f'{name} must be empty or one of {", ".join(sorted(SCENARIOS))}, '
                f'got {value!r}')
    return None


@dataclass(frozen=True)
class _Spec:
    """One parameter: default, description, constraints and check."""

    default: object
    description: str
    constraints: str
    check: Callable[[str, object], str | None] | None = None
    unit_range: bool = False
    read_only: bool = False


_PARAMETERS = {
    'D': _Spec(3.0, 'Rate budget in nats (budget_mode rate): maximise I(T;Y) subject to '
               'I(T;X) <= D.', 'finite, >= 0', _finite_at_least_zero),
    'budget_mode': _Spec('rate', "'rate' maximises I(T;Y) subject to I(T;X) <= D; "
                         "'relevance' minimises I(T;X) subject to I(T;Y) >= D_hat.",
                         'one of: rate, relevance', _one_of(*BUDGET_MODES)),
    'D_hat': _Spec(0.1, 'Relevance floor in nats (budget_mode relevance); at most the '
                   "map's I(X;Y).", 'finite, >= 0', _finite_at_least_zero),
    'unknown_policy': _Spec('probability', "How unknown cells (-1) count: 'probability' "
                            'makes each occupied with unknown_probability, '
                            "'ignore' gives them no weight.",
                            'one of: ' + ', '.join(UNKNOWN_POLICIES),
                            _one_of(*UNKNOWN_POLICIES)),
    'unknown_probability': _Spec(0.5, 'Occupancy probability of an unknown cell under '
                                 'unknown_policy probability.', 'in [0, 1]', _probability,
                                 unit_range=True),
    'time_limit': _Spec(10.0, 'Seconds the MILP may take; on expiry the best tree found is '
                        'published with status time_limit (diagnostics WARN).',
                        'finite, > 0', _finite_positive),
    'mip_rel_gap': _Spec(1e-6, 'Relative optimality gap at which the MILP stops.',
                         'finite, >= 0', _finite_at_least_zero),
    'max_cells': _Spec(16_777_216, "Largest map accepted, in cells of the quadtree's "
                       'padded 2^L x 2^L square; larger maps are rejected.', '>= 1',
                       _at_least_one),
    'publish_borders': _Spec(False, 'Add the leaf outlines (namespace borders) to '
                             'abstract_map_markers.', ''),
    'default_map': _Spec('floorplan', f'Built-in map ({", ".join(sorted(SCENARIOS))}; '
                         f'{DEFAULT_MAP_SIZE} x {DEFAULT_MAP_SIZE} cells of '
                         f'{DEFAULT_MAP_RESOLUTION} m in frame {DEFAULT_MAP_FRAME}) abstracted '
                         'when no map publisher appears within default_map_delay; empty to '
                         'disable.', "'' or one of: " + ', '.join(sorted(SCENARIOS)),
                         _scenario_or_empty, read_only=True),
    'default_map_delay': _Spec(2.0, 'Seconds to wait for a map publisher before serving '
                               'default_map.', 'finite, >= 0', _finite_at_least_zero,
                               read_only=True),
}


@dataclass(frozen=True)
class _Settings:
    """The parameters a solve depends on, as one snapshot."""

    D: float
    budget_mode: str
    D_hat: float
    unknown_policy: str
    unknown_probability: float
    time_limit: float
    mip_rel_gap: float
    max_cells: int
    publish_borders: bool


_SETTINGS = frozenset(field.name for field in fields(_Settings))


def _digest(msg: OccupancyGrid) -> bytes:
    """Return a digest of a map's frame, geometry and data; the stamps are left out."""
    info = msg.info
    position, orientation = info.origin.position, info.origin.orientation
    frame = msg.header.frame_id.encode()
    digest = hashlib.blake2b(digest_size=16)
    digest.update(struct.pack('<I', len(frame)) + frame)
    digest.update(struct.pack('<2I8d', info.width, info.height, info.resolution, position.x,
                              position.y, position.z, orientation.x, orientation.y,
                              orientation.z, orientation.w))
    digest.update(memoryview(msg.data))
    return digest.digest()


def _stamp(header: Header) -> str:
    """Return a header stamp as seconds, e.g. '12.500000000'."""
    return f'{header.stamp.sec}.{header.stamp.nanosec:09d}'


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
        self._condition = threading.Condition()
        self._pending: OccupancyGrid | None = None
        self._resolve = False
        self._stopping = False
        self._map: OccupancyGrid | None = None
        self._occupancy: np.ndarray | None = None
        self._digest: bytes | None = None
        self._map_received = False

        self.add_on_set_parameters_callback(self._check_parameters)
        for name, spec in _PARAMETERS.items():
            descriptor = ParameterDescriptor(description=spec.description,
                                             additional_constraints=spec.constraints,
                                             read_only=spec.read_only)
            if spec.unit_range:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)]
            self.declare_parameter(name, spec.default, descriptor)
        self._settings = self._read_settings()
        self.add_post_set_parameters_callback(self._parameters_set)

        self._grid_publisher = self.create_publisher(OccupancyGrid, 'abstract_map', MAP_QOS)
        self._marker_publisher = self.create_publisher(MarkerArray, 'abstract_map_markers',
                                                       MAP_QOS)
        self._diagnostic_publisher = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                           MAP_QOS)
        self._map_subscription = self.create_subscription(OccupancyGrid, 'map', self._on_map,
                                                          MAP_QOS)
        self._default_timer = None
        if self.get_parameter('default_map').value:
            self._default_timer = self.create_timer(
                self.get_parameter('default_map_delay').value, self._serve_default_map)

        self._worker = threading.Thread(target=self._work, name='ib_abstraction_solver',
                                        daemon=True)
        self._worker.start()
        self.get_logger().info(
            f'Abstracting maps on {self._map_subscription.topic_name} into '
            f'{self._grid_publisher.topic_name} and {self._marker_publisher.topic_name} '
            f'({self._budget_text(self._settings)}, time limit {self._settings.time_limit} s)')

    def destroy_node(self) -> None:
        """
        Stop the worker, waiting at most ~2 s for a running solve, and destroy the node.

        A solve still running then is abandoned: it goes on in its daemon thread until its
        time limit and publishes nothing. The interpreter must not exit before it ends (the
        solver's extension aborts the process), which :func:`main` ensures with ``os._exit``.
        """
        with self._condition:
            self._stopping = True
            self._condition.notify_all()
        self._worker.join(_JOIN_TIMEOUT)
        if self._worker.is_alive():
            self.get_logger().warning('A solve is still running; it is abandoned')
        super().destroy_node()

    # Parameters (executor thread).

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Reject values out of their domain; the node then keeps its previous state."""
        for parameter in parameters:
            spec = _PARAMETERS.get(parameter.name)
            reason = spec.check(parameter.name, parameter.value) if spec and spec.check else None
            if reason:
                self.get_logger().warning(f'Rejected a parameter: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _read_settings(self) -> _Settings:
        """Return the current values of the solve parameters."""
        return _Settings(**{name: self.get_parameter(name).value for name in _SETTINGS})

    def _parameters_set(self, parameters: list[Parameter]) -> None:
        """Take the new values and have the current map solved again."""
        if not any(parameter.name in _SETTINGS for parameter in parameters):
            return
        settings = self._read_settings()
        with self._condition:
            self._settings = settings
            self._resolve = True
            self._condition.notify()

    # Maps (executor thread).

    def _on_map(self, msg: OccupancyGrid) -> None:
        """Hand a map to the worker; a newer map replaces one still waiting."""
        self._map_received = True
        with self._condition:
            self._pending = msg
            self._condition.notify()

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
            "set default_map:='' to turn this off")
        with self._condition:
            self._pending = msg
            self._condition.notify()

    # The worker thread.

    def _work(self) -> None:
        """Solve maps and settings as they come, until the node is destroyed."""
        while True:
            with self._condition:
                self._condition.wait_for(
                    lambda: self._stopping or self._pending is not None or self._resolve)
                if self._stopping:
                    return
                msg, self._pending = self._pending, None
                resolve, self._resolve = self._resolve, False
                settings = self._settings
            try:
                changed = msg is not None and self._accept(msg, settings)
                if (changed or resolve) and self._map is not None:
                    self._solve(settings)
            except Exception as error:  # the worker must outlive a bug, too
                self._report_error(f'unexpected {type(error).__name__}: {error}',
                                   msg if msg is not None else self._map, settings)

    def _accept(self, msg: OccupancyGrid, settings: _Settings) -> bool:
        """Make a map the current one; return False if it is unchanged or malformed."""
        digest = _digest(msg)
        if digest == self._digest:
            self.get_logger().debug('The map is unchanged; not solving it again')
            return False
        try:
            occupancy = conversions.occupancy_grid_to_array(msg)
        except InputError as error:
            self._report_error(f'map rejected: {error}', msg, settings)
            return False
        self._map, self._occupancy, self._digest = msg, occupancy, digest
        return True

    def _solve(self, settings: _Settings) -> None:
        """Abstract the current map and publish the result, or report why not."""
        msg, occupancy = self._map, self._occupancy
        height, width = occupancy.shape
        side = 1 << padded_depth((height, width))
        try:
            if side * side > settings.max_cells:
                raise InputError(f'the {width} x {height} map pads to a {side} x {side} '
                                 f'quadtree of {side * side} cells, over max_cells = '
                                 f'{settings.max_cells}')
            tree = QuadTree.from_grid(*occupancy_to_probability(
                occupancy, settings.unknown_policy, settings.unknown_probability))
            budget = ({'D': settings.D} if settings.budget_mode == 'rate'
                      else {'D_hat': settings.D_hat})
            abstraction = solve(tree, **budget, method='milp', time_limit=settings.time_limit,
                                mip_rel_gap=settings.mip_rel_gap)
        except AbstractionError as error:
            self._report_error(f'map not abstracted: {error}', msg, settings)
            return
        if self._stopping:
            return
        grid = conversions.abstraction_to_occupancy_grid(abstraction, msg)
        markers = conversions.abstraction_to_markers(abstraction, msg, settings.publish_borders)
        self._publish_result(abstraction, msg, settings, grid, markers)

    def _publish_result(self, abstraction: Abstraction, msg: OccupancyGrid,
                        settings: _Settings, grid: OccupancyGrid, markers: MarkerArray) -> None:
        """Publish an abstraction, its diagnostics and its log line."""
        tree = abstraction.tree
        share = abstraction.I_Y / tree.I_XY if tree.I_XY > 0 else 1.0
        values = self._map_values(msg, settings)
        values.update({
            'I_X': abstraction.I_X, 'I_Y': abstraction.I_Y, 'I_XY': tree.I_XY,
            'H_X': tree.H_X, 'I_Y_share': share, 'leaves': len(abstraction.leaves),
            'status': abstraction.status, 'gap': abstraction.gap,
            'solve_seconds': abstraction.seconds,
        })
        summary = (f'{msg.info.width} x {msg.info.height} map: {len(abstraction.leaves)} '
                   f'leaves, I_X {abstraction.I_X:.4g} nats, I_Y {abstraction.I_Y:.4g} nats = '
                   f'{100 * share:.1f} % of I(X;Y) {tree.I_XY:.4g}, {abstraction.status} in '
                   f'{abstraction.seconds:.2f} s')
        optimal = abstraction.status == 'optimal'
        level = DiagnosticStatus.OK if optimal else DiagnosticStatus.WARN
        with self._condition:
            if self._stopping:
                return
            self._grid_publisher.publish(grid)
            self._marker_publisher.publish(markers)
            self._diagnostic_publisher.publish(self._diagnostics(level, summary, values))
            log = self.get_logger().info if optimal else self.get_logger().warning
            log(f'Abstracted the {summary}')

    def _report_error(self, reason: str, msg: OccupancyGrid | None, settings: _Settings) -> None:
        """Log an error and publish it as an ERROR status."""
        values = self._map_values(msg, settings) if msg is not None else {}
        with self._condition:
            if self._stopping:
                return
            self._diagnostic_publisher.publish(
                self._diagnostics(DiagnosticStatus.ERROR, reason, values))
            self.get_logger().error(reason)

    # Reporting helpers.

    def _map_values(self, msg: OccupancyGrid, settings: _Settings) -> dict[str, object]:
        """Return the diagnostic values that describe a map and the budget."""
        return {
            'map_stamp': _stamp(msg.header), 'map_frame': msg.header.frame_id,
            'map_width': msg.info.width, 'map_height': msg.info.height,
            'budget_mode': settings.budget_mode, 'D': settings.D, 'D_hat': settings.D_hat,
            'unknown_policy': settings.unknown_policy, 'time_limit': settings.time_limit,
        }

    def _diagnostics(self, level: bytes, message: str,
                     values: dict[str, object]) -> DiagnosticArray:
        """Return a diagnostic array with the node's one status."""
        return conversions.diagnostics(f'{self.get_name()}: map abstraction', level, message,
                                       values, stamp=self.get_clock().now().to_msg())

    @staticmethod
    def _budget_text(settings: _Settings) -> str:
        """Describe the budget, e.g. 'rate budget D = 3 nats'."""
        if settings.budget_mode == 'rate':
            return f'rate budget D = {settings.D:g} nats'
        return f'relevance floor D_hat = {settings.D_hat:g} nats'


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
    rclpy.init(args=args)
    node = None
    try:
        node = AbstractionNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except InvalidParameterTypeException as error:
        print(f'abstraction_node: {error} (write a double with a point, e.g. 3.0)',
              file=sys.stderr)
        return 1
    except InvalidParameterValueException as error:
        print(f'abstraction_node: {error}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if node is not None and node._worker.is_alive():
        # A thread inside HiGHS aborts the interpreter's exit; leave without it.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
    return 0
