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
on the map's grid), ``abstract_map_markers`` (RViz markers of the leaves) and
``/diagnostics`` (one status per solve or error).

A map is checked as it arrives: a malformed one is reported and dropped, and one identical
to the last (data, geometry and frame) is ignored. A new map is solved, and the current map
is solved again whenever one of the node's parameters is set. Each solve runs in a solver
process of its own, forked from a fork server, so the node keeps serving parameter calls, a
solver crash cannot take the node down, and a solve can be stopped at once. At most two
solves run: the older always finishes, so abstractions keep coming under a stream of maps,
while a newer map replaces the newer solve; results are published oldest first, and a
parameter change stops both. On a time limit the better of the MILP's tree and a greedy
fallback tree is published, and a solver that overruns its limit is stopped and its
fallback published. A map the settings cannot abstract (over ``max_cells``, or a relevance
floor above its information) is reported and kept, to be solved again when the parameters
change. The last good abstraction stays published whatever fails.
"""

import dataclasses
from dataclasses import dataclass
from dataclasses import fields
import hashlib
import heapq
import math
import multiprocessing
from multiprocessing import forkserver
from multiprocessing.connection import Connection
import os
import signal
import struct
import sys
import threading
import time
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
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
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
from .quadtree import Leaves
from .quadtree import padded_depth
from .quadtree import QuadTree
from .scenarios import make_scenario
from .scenarios import SCENARIO_RESOLUTION
from .scenarios import SCENARIOS
from .solvers import informative_core
from .solvers import solve

__all__ = [
    'AbstractionNode',
    'BUDGET_MODES',
    'DEFAULT_MAP_FRAME',
    'DEFAULT_MAP_RESOLUTION',
    'DEFAULT_MAP_SIZE',
    'DIAGNOSTICS_QOS',
    'MAP_QOS',
    'main',
]

BUDGET_MODES = ('rate', 'relevance')

# The QoS of nav2's map_server: a late subscriber still gets the last map.
MAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /diagnostics keeps a backlog, so a burst of rejections reaches a slow subscriber whole.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)

# The built-in map served when no map publisher appears.
DEFAULT_MAP_SIZE = 128
DEFAULT_MAP_RESOLUTION = SCENARIO_RESOLUTION
DEFAULT_MAP_FRAME = 'map'

# How long destroy_node waits for the worker thread, in seconds.
_JOIN_TIMEOUT = 2.0
# Solves that may run at once: the oldest always finishes, the newest gives way to newer maps.
_MAX_SOLVES = 2
# How often the worker looks at running solves, in seconds.
_POLL_PERIOD = 0.005
# The MILP gets what building the tree and the fallback leave of time_limit, less this
# reserve for the solver's own work after the MILP, in seconds.
_MILP_RESERVE = 0.1
# A solve still running this long after its time limit is stopped and its fallback tree
# published, in seconds.
_DEADLINE_SLACK = 0.15
# Candidates the fallback tree's greedy looks at, at most.
_FALLBACK_STEPS = 200_000
# A solve that has not even a fallback tree this long after its time limit is stopped.
_OVERRUN_GRACE = 2.0
# The smallest time limit handed to the MILP, in seconds.
_MIN_TIME_LIMIT = 1e-3
# Relative slack of the node's own check that a tree meets its budget.
_FEASIBILITY_TOLERANCE = 1e-9
# How long to wait for a killed solver process to be reaped, in seconds.
_REAP_TIMEOUT = 1.0
# Longest frame id quoted in diagnostics, in characters.
_MAX_FRAME_TEXT = 64

# Solver processes are forked from a fork server that has this module loaded.
_PROCESSES = multiprocessing.get_context('forkserver')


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
    'time_limit': _Spec(10.0, 'Seconds a solve may take, from the start of the solve to '
                        'its result; the MILP gets what building the tree leaves. On expiry '
                        'the best tree found is published with status time_limit '
                        '(diagnostics WARN).', 'finite, > 0', _finite_positive),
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


@dataclass(frozen=True)
class _Outcome:
    """What a solver process sends back: the tree's leaves and figures, or why it failed."""

    error: str | None = None
    leaves: Leaves | None = None
    values: np.ndarray | None = None
    painted: np.ndarray | None = None
    I_X: float = math.nan
    I_Y: float = math.nan
    I_XY: float = math.nan
    H_X: float = math.nan
    status: str = ''
    bound: float | None = None
    gap: float | None = None
    milp_seconds: float = math.nan
    fallback: bool = False


def _gap(bound: float | None, objective: float) -> float | None:
    """Return the relative gap of an objective to a bound, None without a bound."""
    if bound is None:
        return None
    if objective:
        return abs(bound - objective) / abs(objective)
    return math.inf if bound else 0.0


def _fallback_tree(tree: QuadTree, settings: _Settings) -> _Outcome:
    """
    Return a quick tree that meets the budget, for a MILP that overruns its time limit.

    Greedy: of the core nodes whose parent is expanded, expand the one of the highest dIy / dIx
    that still fits in D (rate), or until the tree reaches D_hat (relevance). After
    :data:`_FALLBACK_STEPS` candidates it stops (rate) or expands the whole core (relevance).
    The gap is against the fractional knapsack without the tree constraints, a relaxation.
    """
    core = informative_core(tree)
    cost, gain, parent = core.cost, core.gain, core.parent
    rate = settings.budget_mode == 'rate'
    # As in the MILP, a floor a few ulps above the core's gain is the whole core's gain.
    floor, total = settings.D_hat, math.fsum(gain)
    if not rate and floor > total * (1.0 + _FEASIBILITY_TOLERANCE):
        raise InputError('the relevance floor exceeds the information of the map')
    floor = min(floor, total)
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(cost > 0, gain / cost, np.inf)
    children = np.flatnonzero(parent >= 0)
    children = children[np.argsort(parent[children], kind='stable')]
    starts = np.searchsorted(parent[children], np.arange(cost.size + 1)).tolist()
    children, priority = children.tolist(), (-ratio).tolist()
    weights = (cost if rate else gain).tolist()
    # Stop short of the bound by a margin that covers the rounding of the running sum.
    limit = settings.D * (1.0 - 1e-12) if rate else floor * (1.0 + 1e-12)
    chosen = np.zeros(cost.size, dtype=bool)
    frontier = [(priority[node], node) for node in np.flatnonzero(parent < 0).tolist()]
    heapq.heapify(frontier)
    used, steps = 0.0, 0
    while frontier and (rate or used < limit) and steps < _FALLBACK_STEPS:
        steps += 1
        node = heapq.heappop(frontier)[1]
        if rate and used + weights[node] > limit:
            continue
        used += weights[node]
        chosen[node] = True
        for child in children[starts[node]:starts[node + 1]]:
            heapq.heappush(frontier, (priority[child], child))
    if rate and math.fsum(cost[chosen]) > settings.D:
        chosen[:] = False
    elif not rate and math.fsum(gain[chosen]) < floor:
        chosen[:] = True
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    expanded[core.ids[chosen]] = True
    i_x, i_y = tree.information(expanded)
    order = np.argsort(-ratio, kind='stable')
    if rate:
        budget, weight, value, objective = settings.D, cost[order], gain[order], i_y
    else:
        budget, weight, value, objective = floor, gain[order], cost[order], i_x
    filled = np.cumsum(weight)
    whole = int(np.searchsorted(filled, budget, side='right' if rate else 'left'))
    bound = math.fsum(value[:whole])
    if whole < weight.size and weight[whole] > 0:
        room = budget - (filled[whole - 1] if whole else 0.0)
        bound += value[whole] * min(max(room / weight[whole], 0.0), 1.0)
    return _Outcome(leaves=tree.leaves(expanded), I_X=i_x, I_Y=i_y, I_XY=tree.I_XY,
                    H_X=tree.H_X, status='time_limit', bound=bound, gap=_gap(bound, objective),
                    fallback=True)


def _painted(outcome: _Outcome, occupancy: np.ndarray) -> _Outcome:
    """Return an outcome with its leaves painted, ready for the node's messages."""
    if outcome.leaves is None:
        return outcome
    values, painted = conversions.paint_leaves(outcome.leaves, occupancy)
    return dataclasses.replace(outcome, values=values, painted=painted)


def _milp_tree(tree: QuadTree, settings: _Settings, time_limit: float) -> _Outcome:
    """Return the MILP's tree, or why there is none."""
    budget = {'D': settings.D} if settings.budget_mode == 'rate' else {'D_hat': settings.D_hat}
    try:
        abstraction = solve(tree, **budget, method='milp', time_limit=time_limit,
                            mip_rel_gap=settings.mip_rel_gap)
    except AbstractionError as error:
        return _Outcome(error=str(error))
    except Exception as error:  # a solver bug is reported like any failed solve
        return _Outcome(error=f'unexpected {type(error).__name__}: {error}')
    return _Outcome(leaves=abstraction.leaves, I_X=abstraction.I_X, I_Y=abstraction.I_Y,
                    I_XY=tree.I_XY, H_X=tree.H_X, status=abstraction.status,
                    bound=abstraction.dual_bound, gap=abstraction.gap,
                    milp_seconds=abstraction.seconds)


def _preferred(milp: _Outcome, fallback: _Outcome | None, settings: _Settings) -> _Outcome:
    """
    Return the better tree of a MILP stopped short of optimality and the fallback.

    Its gap is against the tighter of the two bounds. An optimal MILP or a failed solve is
    returned as it is.
    """
    if fallback is None or milp.error or milp.status == 'optimal':
        return milp
    rate = settings.budget_mode == 'rate'
    better = fallback if (fallback.I_Y > milp.I_Y if rate else fallback.I_X < milp.I_X) else milp
    bounds = [outcome.bound for outcome in (milp, fallback) if outcome.bound is not None]
    bound = (min(bounds) if rate else max(bounds)) if bounds else None
    return dataclasses.replace(better, status=milp.status, bound=bound,
                               gap=_gap(bound, better.I_Y if rate else better.I_X))


def _send(connection: Connection, final: bool, outcome: _Outcome) -> None:
    """Send an outcome to the node; it may have stopped listening."""
    try:
        connection.send((final, outcome))
    except OSError:
        pass


def _exit_with_node(connection: Connection) -> None:
    """Exit this solver process as soon as the node's end of the pipe closes."""
    try:
        connection.poll(None)  # the node never sends: this returns when its end closes
    except OSError:
        pass
    os._exit(0)


def _solve_map(connection: Connection, occupancy: np.ndarray, settings: _Settings,
               started: float) -> None:
    """Run :func:`_solve_outcomes` in a solver process, sending the outcomes to the node."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    # However the node ends, even killed, its solves end with it.
    threading.Thread(target=_exit_with_node, args=(connection,), daemon=True).start()
    _solve_outcomes(occupancy, settings, started,
                    lambda final, outcome: _send(connection, final, outcome))


def _solve_outcomes(occupancy: np.ndarray, settings: _Settings, started: float,
                    send: Callable[[bool, _Outcome], None]) -> None:
    """
    Abstract one map: send a fallback tree (``final`` False), then the MILP's outcome.

    The MILP gets what is left of ``settings.time_limit``, counted from ``started``
    (``time.monotonic()`` in the node when the solve was started), less a reserve.
    """
    try:
        tree = QuadTree.from_grid(*occupancy_to_probability(
            occupancy, settings.unknown_policy, settings.unknown_probability))
        try:
            send(False, _painted(_fallback_tree(tree, settings), occupancy))
        except Exception:  # no fallback (no tree meets the budget): the MILP's outcome says why
            pass
        time_limit = settings.time_limit - (time.monotonic() - started) - _MILP_RESERVE
        outcome = _painted(_milp_tree(tree, settings, max(time_limit, _MIN_TIME_LIMIT)),
                           occupancy)
    except AbstractionError as error:
        outcome = _Outcome(error=str(error))
    except Exception as error:  # e.g. MemoryError: reported like any failed solve
        outcome = _Outcome(error=f'unexpected {type(error).__name__}: {error}')
    send(True, outcome)


def _start_fork_server() -> None:
    """Start the solver processes' fork server, with this module loaded and SIGINT blocked."""
    _PROCESSES.set_forkserver_preload([__name__])
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


class _Solve:
    """One map's solve, running in a solver process of its own."""

    def __init__(self, msg: OccupancyGrid, occupancy: np.ndarray, settings: _Settings) -> None:
        self.msg, self.settings = msg, settings
        self.started = time.monotonic()
        self.seconds = math.nan
        self.outcome: _Outcome | None = None
        self._fallback: _Outcome | None = None
        # Duplex (a socket pair): the solver process sees the node's end close.
        self._receiver, sender = _PROCESSES.Pipe(duplex=True)
        self._process = _PROCESSES.Process(
            target=_solve_map, args=(sender, occupancy, settings, self.started),
            name='ib_abstraction_solve', daemon=True)
        try:
            self._process.start()
        except BaseException:
            self._receiver.close()
            raise
        finally:
            sender.close()

    def poll(self, now: float) -> None:
        """Take the outcome if it has come; past the deadline, settle for the fallback."""
        while self.outcome is None and self._receiver.poll():
            try:
                final, outcome = self._receiver.recv()
            except (EOFError, OSError):
                self._process.join(_REAP_TIMEOUT)
                self._finish(now, _Outcome(error='the solver process ended without a result '
                                           f'(exit code {self._process.exitcode})'))
                return
            if final:
                self._finish(now, _preferred(outcome, self._fallback, self.settings))
            else:
                self._fallback = outcome
        overrun = now - self.started - self.settings.time_limit
        if self.outcome is not None:
            return
        if overrun > _DEADLINE_SLACK and self._fallback is not None:
            self._finish(now, self._fallback)
        elif overrun > _OVERRUN_GRACE:
            self._finish(now, _Outcome(error=f'the solve found no tree within time_limit = '
                                       f'{self.settings.time_limit} s and was stopped'))

    def _finish(self, now: float, outcome: _Outcome) -> None:
        """Keep the outcome and stop the process."""
        self.outcome, self.seconds = outcome, now - self.started
        self.stop()

    def stop(self) -> None:
        """Kill the solver process, if it still runs, and release its resources."""
        if self._receiver.closed:
            return
        self._receiver.close()
        if self._process.exitcode is None:
            self._process.kill()
            self._process.join(_REAP_TIMEOUT)
        if self._process.exitcode is not None:
            self._process.close()

    def describe(self) -> str:
        """Describe the solve's map, e.g. 'the 256 x 256 map of stamp 2.000000000'."""
        info = self.msg.info
        return f'the {info.width} x {info.height} map of stamp {_stamp(self.msg.header)}'


def _digest(msg: OccupancyGrid) -> bytes:
    """Return a digest of a map's frame, geometry and data; the stamps are left out."""
    info = msg.info
    position, orientation = info.origin.position, info.origin.orientation
    frame = msg.header.frame_id.encode(errors='surrogatepass')
    digest = hashlib.blake2b(digest_size=16)
    digest.update(struct.pack('<Q', len(frame)) + frame)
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


def _infeasibility(outcome: _Outcome, settings: _Settings) -> str | None:
    """Return why a solved tree must not be published, or None."""
    if outcome.status == 'infeasible':
        return 'the solver found no feasible tree'
    if settings.budget_mode == 'rate':
        if not outcome.I_X <= settings.D * (1.0 + _FEASIBILITY_TOLERANCE):
            return (f'the solver returned a tree of I_X = {outcome.I_X!r} nats, over the budget '
                    f'D = {settings.D!r}')
    elif not outcome.I_Y >= settings.D_hat * (1.0 - _FEASIBILITY_TOLERANCE):
        return (f'the solver returned a tree of I_Y = {outcome.I_Y!r} nats, under the floor '
                f'D_hat = {settings.D_hat!r}')
    return None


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
        self._resolve = False
        self._stopping = False
        self._latest_digest: bytes | None = None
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
                                                           DIAGNOSTICS_QOS)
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
        """Stop the running solves and the worker, and destroy the node."""
        with self._condition:
            self._stopping = True
            self._condition.notify_all()
        self._worker.join(_JOIN_TIMEOUT)
        super().destroy_node()

    # Parameters (executor thread).

    def _check_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Reject values out of their domain; the node then keeps its previous state."""
        for parameter in parameters:
            spec = _PARAMETERS.get(parameter.name)
            try:
                reason = (spec.check(parameter.name, parameter.value)
                          if spec and spec.check else None)
            except (TypeError, ValueError) as error:
                reason = f'{parameter.name} has an unusable value {parameter.value!r}: {error}'
            if reason:
                self.get_logger().warning(f'Rejected a parameter: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _read_settings(self) -> _Settings:
        """Return the current values of the solve parameters."""
        return _Settings(**{name: self.get_parameter(name).value for name in _SETTINGS})

    def _parameters_set(self, parameters: list[Parameter]) -> None:
        """Take the new values and have the current map solved again, if they differ."""
        settings = self._read_settings()
        with self._condition:
            if settings == self._settings:
                return
            self._settings = settings
            self._resolve = True
            self._condition.notify()

    # Maps (executor thread).

    def _on_map(self, msg: OccupancyGrid) -> None:
        """Check a map and hand it to the worker; a newer map replaces one still waiting."""
        self._map_received = True
        try:
            self._offer(msg)
        except Exception as error:  # a subscription callback must not end the node
            self._report_error(f'unexpected {type(error).__name__} on a map: {error}', msg)

    def _offer(self, msg: OccupancyGrid) -> None:
        """Hand a map to the worker unless it is malformed or unchanged."""
        try:
            occupancy = conversions.occupancy_grid_to_array(msg)
        except InputError as error:
            self._report_error(f'map rejected: {error}', msg)
            return
        digest = _digest(msg)
        if digest == self._latest_digest:
            self.get_logger().debug('The map is unchanged; not solving it again')
            return
        self._latest_digest = digest
        with self._condition:
            self._pending = (msg, occupancy)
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
        self._offer(msg)

    # The worker thread.

    def _work(self) -> None:
        """Start, watch and publish solves as maps and settings come, until destroyed."""
        # Solver processes inherit the mask: Ctrl-C in a terminal reaches only the node.
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        solves: list[_Solve] = []
        current: tuple[OccupancyGrid, np.ndarray] | None = None
        try:
            try:
                _start_fork_server()
            except OSError as error:
                self._report_error(f'could not start the solver fork server: {error}', None)
            while True:
                with self._condition:
                    self._condition.wait_for(
                        lambda: self._stopping or self._pending is not None or self._resolve,
                        timeout=_POLL_PERIOD if solves else None)
                    if self._stopping:
                        return
                    pending, self._pending = self._pending, None
                    resolve, self._resolve = self._resolve, False
                    settings = self._settings
                try:
                    if resolve:
                        self._stop_all(solves)
                    current = pending or current
                    if (pending or resolve) and current is not None:
                        self._start(solves, *current, settings)
                    self._collect(solves)
                except Exception as error:  # the worker must outlive a bug, too
                    self._report_error(f'unexpected {type(error).__name__}: {error}',
                                       current[0] if current else None, settings)
        finally:
            running = [solve_.describe() for solve_ in solves if solve_.outcome is None]
            self._stop_all(solves)
            if running:
                # After Ctrl-C the context is shut down: log without /rosout.
                logger = (self.get_logger() if self.context.ok()
                          else get_logger(f'{self.get_name()}.shutdown'))
                logger.info(f'Stopping: abandoned the solve of {", ".join(running)}')

    def _start(self, solves: list[_Solve], msg: OccupancyGrid, occupancy: np.ndarray,
               settings: _Settings) -> None:
        """Start solving a map, in place of the newer running solve if two run."""
        height, width = occupancy.shape
        side = 1 << padded_depth((height, width))
        if side * side > settings.max_cells:
            self._report_error(f'map not abstracted: the {width} x {height} map pads to a '
                               f'{side} x {side} quadtree of {side * side} cells, over '
                               f'max_cells = {settings.max_cells}', msg, settings)
            return
        if len(solves) >= _MAX_SOLVES:
            solves.pop().stop()
        try:
            solves.append(_Solve(msg, occupancy, settings))
        except OSError as error:
            self._report_error(f'map not abstracted: could not start a solver process: '
                               f'{error}', msg, settings)

    def _collect(self, solves: list[_Solve]) -> None:
        """Take finished outcomes and publish them in the order the solves were started."""
        now = time.monotonic()
        for solve_ in solves:
            solve_.poll(now)
        while solves and solves[0].outcome is not None:
            self._publish(solves.pop(0))

    @staticmethod
    def _stop_all(solves: list[_Solve]) -> None:
        """Stop every solve."""
        while solves:
            solves.pop().stop()

    def _publish(self, solve_: _Solve) -> None:
        """Publish a finished solve's abstraction, or report why there is none."""
        outcome, msg, settings = solve_.outcome, solve_.msg, solve_.settings
        reason = outcome.error or _infeasibility(outcome, settings)
        if reason:
            self._report_error(f'map not abstracted: {reason}', msg, settings)
            return
        grid = conversions.array_to_occupancy_grid(outcome.painted, msg.header, msg.info)
        share = outcome.I_Y / outcome.I_XY if outcome.I_XY > 0 else 1.0
        leaves = len(outcome.leaves)
        values = self._map_values(msg, settings)
        values.update({
            'I_X': outcome.I_X, 'I_Y': outcome.I_Y, 'I_XY': outcome.I_XY, 'H_X': outcome.H_X,
            'I_Y_share': share, 'leaves': leaves, 'status': outcome.status, 'gap': outcome.gap,
            'solve_seconds': solve_.seconds, 'milp_seconds': outcome.milp_seconds,
            'fallback': outcome.fallback,
        })
        summary = (f'{msg.info.width} x {msg.info.height} map: {leaves} leaves, I_X '
                   f'{outcome.I_X:.4g} nats, I_Y {outcome.I_Y:.4g} nats = {100 * share:.1f} % '
                   f'of I(X;Y) {outcome.I_XY:.4g}, {outcome.status} in {solve_.seconds:.2f} s')
        if outcome.fallback:
            summary += ' (the greedy fallback tree: the MILP stopped at its time limit)'
        optimal = outcome.status == 'optimal'
        level = DiagnosticStatus.OK if optimal else DiagnosticStatus.WARN
        # The grid first: markers of many leaves take a while to build and to publish.
        if not self._emit([(self._grid_publisher, grid),
                           (self._diagnostic_publisher,
                            self._diagnostics(level, summary, values))]):
            return
        # rclpy's logger wants one severity per call site.
        if optimal:
            self.get_logger().info(f'Abstracted the {summary}')
        else:
            self.get_logger().warning(f'Abstracted the {summary}')
        self._emit([(self._marker_publisher, conversions.leaves_to_markers(
            outcome.leaves, msg, settings.publish_borders, outcome.values))])

    def _report_error(self, reason: str, msg: OccupancyGrid | None,
                      settings: _Settings | None = None) -> None:
        """Log an error and publish it as an ERROR status."""
        with self._condition:
            settings = settings or self._settings
        values = self._map_values(msg, settings) if msg is not None else {}
        if self._emit([(self._diagnostic_publisher,
                        self._diagnostics(DiagnosticStatus.ERROR, reason, values))]):
            self.get_logger().error(reason)

    def _emit(self, messages: list[tuple[Publisher, object]]) -> bool:
        """Publish messages unless the node is stopping or shut down; return whether it did."""
        # Not under the lock: a large message may take a while, and maps must not wait.
        if self._stopping or not self.context.ok():
            return False
        try:
            for publisher, message in messages:
                publisher.publish(message)
        except Exception:  # the context was shut down meanwhile, by Ctrl-C
            if self.context.ok() and not self._stopping:
                raise
            return False
        return True

    # Reporting helpers.

    def _map_values(self, msg: OccupancyGrid, settings: _Settings) -> dict[str, object]:
        """Return the diagnostic values that describe a map and the budget."""
        frame = msg.header.frame_id
        if len(frame) > _MAX_FRAME_TEXT:
            frame = f'{frame[:_MAX_FRAME_TEXT]}... ({len(frame)} characters)'
        return {
            'map_stamp': _stamp(msg.header), 'map_frame': frame,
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


def _spin(node: AbstractionNode) -> None:
    """Run the node's callbacks until shutdown; a callback's exception is logged, not fatal."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok():
            try:
                executor.spin_once()
            except ExternalShutdownException:
                raise
            except Exception as error:  # e.g. a malformed service request inside rclpy
                node.get_logger().error(f'A callback failed: {type(error).__name__}: {error}',
                                        throttle_duration_sec=1.0)
    finally:
        executor.shutdown(timeout_sec=0.0)


def _ignore_interrupts() -> None:
    """Ignore further Ctrl-C, so that a second one cannot break the clean-up."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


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
    _start_fork_server()
    rclpy.init(args=args)
    node = None
    try:
        node = AbstractionNode()
        _spin(node)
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
        _ignore_interrupts()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        _ignore_interrupts()  # rclpy's shutdown puts the Python handler back
    return 0


if __name__ == '__main__':
    # Run the importable module, whose functions solver processes find by name, and keep
    # multiprocessing from running this file again as the solver processes' main module.
    sys.modules[__name__].__spec__ = None
    del sys.modules[__name__].__file__
    from ib_abstraction_ros.node import main as _main
    sys.exit(_main())
