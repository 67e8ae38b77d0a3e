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
each budget's (:mod:`ib_abstraction_ros.plan_service`).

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
from dataclasses import dataclass
from dataclasses import fields
import hashlib
import math
import multiprocessing
from multiprocessing import forkserver
from multiprocessing.connection import Connection
import os
import re
import signal
import struct
import sys
import threading
import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetMap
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
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from . import conversions
from .errors import AbstractionError
from .errors import InputError
from .fleet import focus_tree
from .fleet import focus_weights
from .fleet import grid_point
from .fleet import tradeoff_curve
from .maps import occupancy_to_probability
from .maps import UNKNOWN_POLICIES
from .plan_service import PlanServer
from .quadtree import Leaves
from .quadtree import padded_depth
from .quadtree import QuadTree
from .scenarios import make_scenario
from .scenarios import SCENARIO_RESOLUTION
from .scenarios import SCENARIOS
from .solvers import greedy_tree
from .solvers import METHODS
from .solvers import solve
from .startup import defer_stop_signals
from .startup import ignore_stop_signals
from .startup import stop_requested

__all__ = [
    'AbstractionNode',
    'BUDGET_MODES',
    'DEFAULT_MAP_FRAME',
    'DEFAULT_MAP_RESOLUTION',
    'DEFAULT_MAP_SIZE',
    'DIAGNOSTICS_QOS',
    'FOCUS_QOS',
    'MAP_QOS',
    'NO_DEFAULT_MAP',
    'PLANE_POINTS',
    'PRIORS',
    'SERVICE_QOS',
    'main',
    'run',
]

BUDGET_MODES = ('rate', 'relevance', 'leaves')
# The parameter that holds each budget mode's budget.
_BUDGET_KEYS = {'rate': 'D', 'relevance': 'D_hat', 'leaves': 'max_leaves'}
PRIORS = ('uniform', 'focus')

# The QoS of nav2's map_server: a late subscriber still gets the last map.
MAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# /diagnostics keeps a backlog, so a burst of rejections reaches a slow subscriber whole.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
# get_abstract_map keeps every request and response: a fleet calling at once is served
# whole, where the default keep-last-10 drops all but ten callers of a burst.
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# Poses: only the latest matters; best effort and volatile match every publisher.
FOCUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)

# The most points of a map's tradeoff curve on information_plane.
PLANE_POINTS = 128

# The built-in map served when no map publisher appears, if default_map names one.
NO_DEFAULT_MAP = 'none'
DEFAULT_MAP_SIZE = 128
DEFAULT_MAP_RESOLUTION = SCENARIO_RESOLUTION
DEFAULT_MAP_FRAME = 'map'

# How long destroy_node waits for the worker thread, in seconds.
_JOIN_TIMEOUT = 2.0
# Solves that may run at once: the oldest always finishes, the newest gives way to newer maps.
_MAX_SOLVES = 2
# The main loop looks at the context at least this often, so that no shutdown is missed.
_SPIN_PERIOD = 0.1
# How often the worker looks at running solves, in seconds.
_POLL_PERIOD = 0.005
# The MILP gets what building the tree and the fallback leave of time_limit, less this
# reserve for the solver's own work after the MILP, in seconds.
_MILP_RESERVE = 0.1
# A solve still running this long after its time limit is stopped and its fallback tree
# published, in seconds.
_DEADLINE_SLACK = 0.15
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
# The share of time_limit the tradeoff curve may take, from the start of the solve.
_PLANE_SHARE = 0.1
# The same focus pose rejection is reported at most this often, in seconds.
_FOCUS_REPORT_PERIOD = 1.0
# A budget name: one ROS name token, without the double underscore ROS reserves.
_BUDGET_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')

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


def _percent(name: str, value: int) -> str | None:
    """Return why a value is not in 1..100, or None."""
    if not 1 <= value <= 100:
        return f'{name} must lie in 1..100, got {value!r}'
    return None


def _budget_values(name: str, value) -> str | None:
    """Return why a list of budgets holds a value that is not a finite number >= 0, or None."""
    for index, budget in enumerate(value or ()):
        if not math.isfinite(budget) or budget < 0.0:
            return (f'{name}[{index}] must be a finite number of nats >= 0, got {budget!r}')
    return None


def _budget_tokens(name: str, value) -> str | None:
    """Return why a list of budget names is not of distinct ROS name tokens, or None."""
    seen = set()
    for index, token in enumerate(value or ()):
        if not _BUDGET_NAME.fullmatch(token) or '__' in token:
            return (f'{name}[{index}] must be a ROS topic name token: a letter or _, then '
                    f'letters, digits and single underscores, got {token!r}')
        if token in seen:
            return f'{name} must be distinct, but {token!r} appears twice'
        seen.add(token)
    return None


def _budget_lists(budgets, names) -> str | None:
    """Return why budget_names does not fit budgets, or None."""
    budgets, names = tuple(budgets or ()), tuple(names or ())
    if names and len(names) != len(budgets):
        return (f'budget_names must name every budget: {len(budgets)} budget(s) but '
                f'{len(names)} name(s) {list(names)}; set both at once, or leave budget_names '
                'empty for b0, b1, ...')
    return None


def _scenario_or_none(name: str, value: str) -> str | None:
    """Return why a value is neither 'none' nor a scenario name, or None."""
    if value != NO_DEFAULT_MAP and value not in SCENARIOS:
        return (f"{name} must be '{NO_DEFAULT_MAP}' (no built-in map) or one of "
                f'{", ".join(sorted(SCENARIOS))}, got {value!r}')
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
    array: Parameter.Type | None = None


_PARAMETERS = {
    'D': _Spec(3.0, 'Rate budget in nats (budget_mode rate): maximise I(T;Y) subject to '
               'I(T;X) <= D.', 'finite, >= 0', _finite_at_least_zero),
    'budget_mode': _Spec('rate', "'rate' maximises I(T;Y) subject to I(T;X) <= D; "
                         "'relevance' minimises I(T;X) subject to I(T;Y) >= D_hat; 'leaves' "
                         'maximises I(T;Y) with at most max_leaves leaves over the map.',
                         'one of: ' + ', '.join(BUDGET_MODES), _one_of(*BUDGET_MODES)),
    'max_leaves': _Spec(1000, 'Leaf budget (budget_mode leaves): the most leaves over the '
                        'map, the vertices a planner on the abstraction has.', '>= 1',
                        _at_least_one),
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
    'method': _Spec('milp', "The solver: 'milp' the exact tree knapsack of the informative "
                    "core (HiGHS on small cores when it runs out of time), 'milp-full' the "
                    "paper's whole-tree MILP in HiGHS, 'qtree' the best Q-tree search tree "
                    "within the budget, 'relaxation' the paper's LP relaxation rounded at 0.5 "
                    "(a tree over the budget is reported, not published), 'greedy' the greedy "
                    'ratio tree.', 'one of: ' + ', '.join(METHODS), _one_of(*METHODS)),
    'max_cells': _Spec(16_777_216, "Largest map accepted, in cells of the quadtree's "
                       'padded 2^L x 2^L square; larger maps are rejected.', '>= 1',
                       _at_least_one),
    'publish_borders': _Spec(False, 'Add the leaf outlines (namespace borders) to '
                             'abstract_map_markers.', ''),
    'budgets': _Spec((), 'Budgets in nats, one abstraction each on abstract_map/<name> and '
                     'abstract_map_markers/<name>, all solved on the one tree of the map: rate '
                     'budgets D (budget_mode rate), relevance floors D_hat (relevance) or '
                     'leaf counts max_leaves (leaves, whole numbers). '
                     'abstract_map carries the first. Empty: the single budget D or D_hat.',
                     'each finite, >= 0', _budget_values, array=Parameter.Type.DOUBLE_ARRAY),
    'budget_names': _Spec((), 'The names of the budgets in the topics abstract_map/<name>; '
                          'empty for b0, b1, ...', 'empty, or one distinct ROS name token per '
                          'budget', _budget_tokens, array=Parameter.Type.STRING_ARRAY),
    'prior': _Spec('uniform', "'uniform' weighs the occupancy of every cell alike; 'focus' "
                   'weighs it by exp(-d^2 / (2 focus_sigma^2)) + focus_floor, d the distance '
                   'in metres to the last focus_pose, while the rate stays that of the map.',
                   'one of: ' + ', '.join(PRIORS), _one_of(*PRIORS)),
    'focus_sigma': _Spec(5.0, 'Radius of the focus in metres (prior focus).', 'finite, > 0',
                         _finite_positive),
    'focus_floor': _Spec(0.01, 'Weight of a cell far from the focus, relative to the peak of '
                         '1 (prior focus).', 'finite, >= 0', _finite_at_least_zero),
    'focus_resolve_distance': _Spec(1.0, 'Metres the focus_pose must move from the focus of '
                                    'the last solve to have the map solved again (prior '
                                    'focus).', 'finite, >= 0', _finite_at_least_zero),
    'plan_lethal': _Spec(65, 'get_plan: occupancy from which a cell of the map is blocked; '
                         'no path touches a blocked cell.', 'in 1..100', _percent),
    'plan_allow_unknown': _Spec(False, 'get_plan: whether paths may cross unknown cells.', ''),
    'plan_occupancy_weight': _Spec(1.0, 'get_plan: lambda of the edge cost, metres times '
                                   '(1 + lambda mean occupancy / 100) of the leaves crossed.',
                                   'finite, >= 0', _finite_at_least_zero),
    'default_map': _Spec(NO_DEFAULT_MAP, f'Built-in map ({", ".join(sorted(SCENARIOS))}; '
                         f'{DEFAULT_MAP_SIZE} x {DEFAULT_MAP_SIZE} cells of '
                         f'{DEFAULT_MAP_RESOLUTION} m in frame {DEFAULT_MAP_FRAME}) abstracted '
                         'when no map publisher appears within default_map_delay; '
                         f"'{NO_DEFAULT_MAP}' (the default) for no built-in map.",
                         f"'{NO_DEFAULT_MAP}' or one of: " + ', '.join(sorted(SCENARIOS)),
                         _scenario_or_none, read_only=True),
    'default_map_delay': _Spec(2.0, 'Seconds to wait for a map publisher before serving '
                               'default_map.', 'finite, >= 0', _finite_at_least_zero,
                               read_only=True),
}


@dataclass(frozen=True)
class _Focus:
    """Where the focus of a solve is: in the map's frame and in the grid's own axes."""

    x: float
    y: float
    u: float
    v: float
    resolution: float


@dataclass(frozen=True)
class _Settings:
    """The parameters a solve depends on, as one snapshot, and the focus it uses."""

    D: float
    budget_mode: str
    D_hat: float
    unknown_policy: str
    unknown_probability: float
    time_limit: float
    mip_rel_gap: float
    max_cells: int
    publish_borders: bool
    budgets: tuple[float, ...] = ()
    budget_names: tuple[str, ...] = ()
    prior: str = 'uniform'
    focus_sigma: float = 5.0
    focus_floor: float = 0.01
    method: str = 'milp'
    focus: _Focus | None = None
    max_leaves: int = 1000


# The parameters in the settings; the focus comes from focus_pose.
_SETTINGS = frozenset(field.name for field in fields(_Settings) if field.name in _PARAMETERS)


def _budget_settings(settings: _Settings) -> list[_Settings]:
    """Return the settings of each budget: D, D_hat or max_leaves, by the mode, set to it."""
    if not settings.budgets:
        return [settings]
    key = _BUDGET_KEYS[settings.budget_mode]
    # A whole leaf count is an int; solve names any other value as a bad max_leaves.
    return [dataclasses.replace(settings, **{key: int(budget) if key == 'max_leaves'
                                             and float(budget).is_integer() else budget})
            for budget in settings.budgets]


def _budget_names(settings: _Settings) -> list[str]:
    """Return the name of each budget: budget_names, b0, b1, ..., or '' for the single one."""
    if not settings.budgets:
        return ['']
    return list(settings.budget_names) or [f'b{index}' for index in range(len(settings.budgets))]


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
    budget: int = 0
    plane: np.ndarray | None = None
    gains_updated: bool = False
    started_from_last: bool = False
    method: str = 'greedy'


def _gap(bound: float | None, objective: float) -> float | None:
    """Return the relative gap of an objective to a bound, None without a bound."""
    if bound is None:
        return None
    if objective:
        return abs(bound - objective) / abs(objective)
    return math.inf if bound else 0.0


def _fallback_tree(tree: QuadTree, settings: _Settings) -> _Outcome:
    """
    Return the greedy ratio tree, for a solve that overruns its time limit.

    It is :func:`~ib_abstraction_ros.solvers.greedy_tree`, with its fractional knapsack
    bound, a relaxation; every ``milp`` solve starts from it too.
    """
    key = _BUDGET_KEYS[settings.budget_mode]
    greedy = greedy_tree(tree, **{key: getattr(settings, key)})
    objective = greedy.I_X if settings.budget_mode == 'relevance' else greedy.I_Y
    return _Outcome(leaves=greedy.leaves, I_X=greedy.I_X, I_Y=greedy.I_Y, I_XY=tree.I_XY,
                    H_X=tree.H_X, status='time_limit', bound=greedy.dual_bound,
                    gap=_gap(greedy.dual_bound, objective), fallback=True)


def _painted(outcome: _Outcome, occupancy: np.ndarray) -> _Outcome:
    """Return an outcome with its leaves painted, ready for the node's messages."""
    if outcome.leaves is None:
        return outcome
    values, painted = conversions.paint_leaves(outcome.leaves, occupancy)
    return dataclasses.replace(outcome, values=values, painted=painted)


def _solved_tree(tree: QuadTree, settings: _Settings, time_limit: float,
                 start: np.ndarray | None = None) -> tuple[_Outcome, np.ndarray | None]:
    """Return the tree of the settings' method and its expanded nodes, or why there is none."""
    key = _BUDGET_KEYS[settings.budget_mode]
    budget = {key: getattr(settings, key)}
    try:
        abstraction = solve(tree, **budget, method=settings.method, time_limit=time_limit,
                            mip_rel_gap=settings.mip_rel_gap, start=start)
    except AbstractionError as error:
        return _Outcome(error=str(error)), None
    except Exception as error:  # a solver bug is reported like any failed solve
        return _Outcome(error=f'unexpected {type(error).__name__}: {error}'), None
    return _Outcome(leaves=abstraction.leaves, I_X=abstraction.I_X, I_Y=abstraction.I_Y,
                    I_XY=tree.I_XY, H_X=tree.H_X, status=abstraction.status,
                    bound=abstraction.dual_bound, gap=abstraction.gap,
                    milp_seconds=abstraction.seconds, method=abstraction.method), \
        abstraction.expanded


def _preferred(milp: _Outcome, fallback: _Outcome | None, settings: _Settings) -> _Outcome:
    """
    Return the better tree of a MILP stopped short of optimality and the fallback.

    Its gap is against the tighter of the two bounds. An optimal MILP or a failed solve is
    returned as it is.
    """
    if fallback is None or milp.error or milp.status == 'optimal':
        return milp
    rate = settings.budget_mode != 'relevance'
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


def _exit_with_node(life: Connection) -> None:
    """Exit this solver process as soon as the node's end of the life pipe closes."""
    try:
        life.poll(None)  # the node never sends: this returns when its end closes
    except OSError:
        pass
    os._exit(0)


@dataclasses.dataclass
class _Memory:
    """What a solver process keeps of its last map: its tree and each budget's tree."""

    tree: QuadTree | None = None
    expanded: dict = dataclasses.field(default_factory=dict)


def _serve(connection: Connection, life: Connection, occupancy: np.ndarray,
           settings: _Settings, started: float) -> None:
    """
    Solve maps in a solver process, one after another, sending the outcomes to the node.

    The first map comes with the process; the next come on the connection, each once the
    node has taken the outcomes of the one before. The last map's tree is kept, so that a
    map that changes only locally has its gains recomputed only above the changed cells, and
    each budget's last tree is the next solve's start.
    """
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    # However the node ends, even killed, its solves end with it.
    threading.Thread(target=_exit_with_node, args=(life,), daemon=True).start()
    memory = _Memory()
    while True:
        _solve_outcomes(occupancy, settings, started,
                        lambda final, outcome: _send(connection, final, outcome), memory)
        try:
            occupancy, settings, started = connection.recv()
        except (EOFError, OSError):
            os._exit(0)


def _map_tree(occupancy: np.ndarray, settings: _Settings,
              memory: _Memory | None = None) -> tuple[QuadTree, bool]:
    """
    Return the full tree of a map under the settings' unknown policy and prior.

    With a memory of a map of the same shape and prior (uniform, not the focus), only the
    nodes above the changed cells are recomputed (:meth:`QuadTree.updated`); the second
    value says so. The memory keeps the tree of a uniform prior.
    """
    p_occupied, prior = occupancy_to_probability(occupancy, settings.unknown_policy,
                                                 settings.unknown_probability)
    focus = settings.focus
    if settings.prior != 'focus' or focus is None:
        if memory is None:
            return QuadTree.from_grid(p_occupied, prior), False
        before = memory.tree
        if before is None:
            memory.tree = QuadTree.from_grid(p_occupied, prior)
            return memory.tree, False
        memory.tree = before.updated(p_occupied, prior)
        # An update keeps dIx (the prior is the same); a tree built anew has its own.
        return memory.tree, memory.tree.dIx is before.dIx
    weights = focus_weights(occupancy.shape, focus.resolution, (focus.u, focus.v),
                            settings.focus_sigma, settings.focus_floor)
    return focus_tree(p_occupied, prior, weights), False


def _plane(tree: QuadTree, deadline: float) -> np.ndarray | None:
    """Return the tree's tradeoff curve, or None if it cannot be had."""
    try:
        return tradeoff_curve(tree, PLANE_POINTS, deadline)
    except Exception:  # the curve is a bonus: the abstractions must not depend on it
        return None


def _solve_outcomes(occupancy: np.ndarray, settings: _Settings, started: float,
                    send: Callable[[bool, _Outcome], None],
                    memory: _Memory | None = None) -> None:
    """
    Abstract one map: send a fallback tree (``final`` False), then the MILP's outcome.

    With ``settings.budgets`` every budget is solved on the one tree of the map: first a
    fallback tree for each, then the MILPs in turn, each with an equal share of what is left
    of the time limit; each outcome's ``budget`` is its index. The map's tradeoff curve,
    computed once after the fallbacks in at most a tenth of the time limit, rides on every
    MILP outcome as ``plane``.
    The MILPs get what is left of ``settings.time_limit``, counted from ``started``
    (``time.monotonic()`` in the node when the solve was started), less a reserve. With a
    memory, the tree is updated from the last map's where it can be, and each budget's MILP
    starts from that budget's last tree, if the trees have the same shape.
    """
    budgets = _budget_settings(settings)
    finished = 0
    try:
        before = None if memory is None else memory.tree
        tree, updated = _map_tree(occupancy, settings, memory)
        if memory is not None and (before is None or before.shape != tree.shape):
            memory.expanded.clear()
        for index, budget in enumerate(budgets if settings.method != 'greedy' else ()):
            try:
                fallback = _painted(_fallback_tree(tree, budget), occupancy)
            except Exception:  # no tree meets the budget: the MILP's outcome says why
                continue
            send(False, dataclasses.replace(fallback, budget=index))
        # The curve comes after the fallbacks, so that they are out as early as they can be.
        plane = _plane(tree, started + _PLANE_SHARE * settings.time_limit)
        for index, budget in enumerate(budgets):
            time_limit = settings.time_limit - (time.monotonic() - started) - _MILP_RESERVE
            start = None if memory is None else memory.expanded.get(index)
            outcome, expanded = _solved_tree(
                tree, budget, max(time_limit / (len(budgets) - index), _MIN_TIME_LIMIT), start)
            if memory is not None and expanded is not None:
                memory.expanded[index] = expanded
            send(True, dataclasses.replace(_painted(outcome, occupancy), budget=index,
                                           plane=plane, gains_updated=updated,
                                           started_from_last=start is not None))
            finished += 1
        return
    except AbstractionError as error:
        failure = _Outcome(error=str(error))
    except Exception as error:  # e.g. MemoryError: reported like any failed solve
        failure = _Outcome(error=f'unexpected {type(error).__name__}: {error}')
    for index in range(finished, len(budgets)):
        send(True, dataclasses.replace(failure, budget=index))


def _start_fork_server() -> None:
    """Start the solver processes' fork server, with this module loaded and SIGINT blocked."""
    _PROCESSES.set_forkserver_preload([__name__])
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


class _Worker:
    """A solver process, which solves the maps it is sent one after another."""

    def __init__(self, occupancy: np.ndarray, settings: _Settings, started: float) -> None:
        """Start the process on its first map."""
        # The node sends maps and receives outcomes on the connection; it never writes to
        # the life pipe, whose end closing (the node ending, even killed) ends the process.
        self.connection, child = _PROCESSES.Pipe(duplex=True)
        life, self._life = _PROCESSES.Pipe(duplex=False)
        self.process = _PROCESSES.Process(
            target=_serve, args=(child, life, occupancy, settings, started),
            name='ib_abstraction_solve', daemon=True)
        try:
            self.process.start()
        except BaseException:
            self.connection.close()
            self._life.close()
            raise
        finally:
            child.close()
            life.close()

    def send(self, occupancy: np.ndarray, settings: _Settings, started: float) -> None:
        """Give the idle process its next map."""
        self.connection.send((occupancy, settings, started))

    def stop(self) -> None:
        """Kill the process, if it still runs, and release its resources."""
        if self.connection.closed:
            return
        self.connection.close()
        self._life.close()
        if self.process.exitcode is None:
            self.process.kill()
            self.process.join(_REAP_TIMEOUT)
        if self.process.exitcode is not None:
            self.process.close()


class _Solve:
    """One map's solve, of one budget or several, in a solver process (a :class:`_Worker`)."""

    def __init__(self, msg: OccupancyGrid, occupancy: np.ndarray, settings: _Settings,
                 worker: _Worker | None = None) -> None:
        """Solve the map in the idle worker given, or in a new one."""
        self.msg, self.settings = msg, settings
        self.budgets = _budget_settings(settings)
        self.started = time.monotonic()
        self.seconds = math.nan
        self.outcomes: list[_Outcome | None] = [None] * len(self.budgets)
        self.plane: np.ndarray | None = None
        self._fallbacks: list[_Outcome | None] = [None] * len(self.budgets)
        self._idle = False
        if worker is not None:
            try:
                worker.send(occupancy, settings, self.started)
            except (OSError, ValueError):    # the idle process has gone: start another
                worker.stop()
                worker = None
        self._worker = worker or _Worker(occupancy, settings, self.started)

    @property
    def done(self) -> bool:
        """Whether every budget has its outcome."""
        return all(outcome is not None for outcome in self.outcomes)

    def poll(self, now: float) -> None:
        """Take the outcomes that have come; past the deadline, settle for the fallbacks."""
        while not self.done and self._worker.connection.poll():
            try:
                final, outcome = self._worker.connection.recv()
            except (EOFError, OSError):
                self._worker.process.join(_REAP_TIMEOUT)
                self._settle(now, lambda index: _Outcome(
                    error='the solver process ended without a result (exit code '
                          f'{self._worker.process.exitcode})'))
                return
            if self.plane is None:
                self.plane = outcome.plane
            index = outcome.budget
            if final:
                self.outcomes[index] = _preferred(outcome, self._fallbacks[index],
                                                  self.budgets[index])
            else:
                self._fallbacks[index] = outcome
        if self.done:
            # Every outcome came from the process: it waits for its next map.
            self._idle = True
            self.seconds = now - self.started
            return
        overrun = now - self.started - self.settings.time_limit
        if overrun > _DEADLINE_SLACK:
            for index, fallback in enumerate(self._fallbacks):
                if self.outcomes[index] is None and fallback is not None:
                    self.outcomes[index] = fallback
            if self.done:
                self._settle(now, None)
            elif overrun > _OVERRUN_GRACE:
                self._settle(now, lambda index: _Outcome(
                    error=f'the solve found no tree within time_limit = '
                          f'{self.settings.time_limit} s and was stopped'))

    def _settle(self, now: float, missing: Callable[[int], _Outcome] | None) -> None:
        """Give the budgets without an outcome ``missing(index)`` and stop the process."""
        for index, outcome in enumerate(self.outcomes):
            if outcome is None:
                self.outcomes[index] = missing(index)
        self.seconds = now - self.started
        self.stop()

    def stop(self) -> None:
        """Kill the solver process, if it still runs, and release its resources."""
        self._worker.stop()

    def release(self) -> _Worker | None:
        """Return the solver process if it finished the map and waits for another, else stop it."""
        if self._idle and self._worker.process.exitcode is None:
            return self._worker
        self.stop()
        return None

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


def _frame_text(frame: str) -> str:
    """Return a frame id for a message, cut at 64 characters."""
    if len(frame) > _MAX_FRAME_TEXT:
        return f'{frame[:_MAX_FRAME_TEXT]}... ({len(frame)} characters)'
    return frame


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
    if settings.budget_mode == 'leaves':
        if not len(outcome.leaves) <= settings.max_leaves:
            return (f'the solver returned a tree of {len(outcome.leaves)} leaves, over the '
                    f'budget max_leaves = {settings.max_leaves!r}')
    elif settings.budget_mode == 'rate':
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
        # The solver process of the last finished solve, waiting for the next map; only the
        # worker thread touches it.
        self._idle_worker: _Worker | None = None
        self._worker: threading.Thread | None = None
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
        for name, spec in _PARAMETERS.items():
            if self.has_parameter(name):
                continue
            descriptor = ParameterDescriptor(description=spec.description,
                                             additional_constraints=spec.constraints,
                                             read_only=spec.read_only)
            if spec.unit_range:
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)]
            if spec.array is None:
                self.declare_parameter(name, spec.default, descriptor)
            elif self.declare_parameter(name, spec.array, descriptor).type_ == \
                    Parameter.Type.NOT_SET:
                # An empty list has no type of its own: declare the type, then set the list.
                self.set_parameters([Parameter(name, spec.array, list(spec.default))])
        self._settings = self._read_settings()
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
            f'({self._budget_text(self._settings)}{focus}, time limit '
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
        self._worker = threading.Thread(target=self._work, name='ib_abstraction_solver',
                                        daemon=True)
        self._worker.start()

    def _stop_worker(self) -> None:
        """Stop the running solves, the solver processes and the worker thread."""
        with self._condition:
            self._stopping = True
            self._condition.notify_all()
        if self._worker is not None:
            self._worker.join(_JOIN_TIMEOUT)
            self._worker = None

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
                break
        else:
            # budgets and budget_names must fit together, with the values they will have.
            values = {parameter.name: parameter.value for parameter in parameters}
            budgets, names = (values[name] if name in values else self._value_of(name)
                              for name in ('budgets', 'budget_names'))
            reason = _budget_lists(budgets, names)
        if reason:
            self.get_logger().warning(f'Rejected a parameter: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _value_of(self, name: str) -> object:
        """Return a parameter's value, None while it is not declared."""
        return self.get_parameter(name).value if self.has_parameter(name) else None

    def _read_settings(self) -> _Settings:
        """Return the current values of the solve parameters."""
        values = {}
        for name in _SETTINGS:
            value = self.get_parameter(name).value
            values[name] = tuple(value or ()) if _PARAMETERS[name].array else value
        return _Settings(**values)

    def _parameters_set(self, parameters: list[Parameter]) -> None:
        """Take the new values and have the current map solved again, if they differ."""
        settings = self._read_settings()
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

    def _update_outputs(self, settings: _Settings) -> None:
        """Have one grid and one marker publisher per budget, and no others."""
        names = _budget_names(settings) if settings.budgets else []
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
            self._report_focus(f"focus pose dropped: it is in frame '{_frame_text(dropped[0])}', "
                               f"the new map in '{_frame_text(frame)}'; the map is solved with "
                               'the uniform prior until a focus_pose comes in its frame',
                               dropped[0])

    def _on_pose(self, msg: PoseStamped) -> None:
        """Take a focus pose; a move beyond focus_resolve_distance has the map solved again."""
        try:
            self._take_pose(msg)
        except Exception as error:  # a subscription callback must not end the node
            self._report_error(f'unexpected {type(error).__name__} on a focus pose: {error}',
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
            self._report_focus(f"focus pose rejected: its frame '{_frame_text(frame)}' is not "
                               f"the map's frame '{_frame_text(map_frame)}', and the node "
                               'transforms no poses (no TF): publish focus_pose in '
                               f"'{_frame_text(map_frame)}'", frame, msg)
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
                    self._report_error(f'unexpected {type(error).__name__}: {error}',
                                       current[0] if current else None, settings)
        finally:
            running = [solve_.describe() for solve_ in solves if not solve_.done]
            self._stop_all(solves)
            if self._idle_worker is not None:
                self._idle_worker.stop()
                self._idle_worker = None
            # The last map waits for the next start of the worker (a lifecycle activation).
            with self._condition:
                self._pending = self._pending or current
            if running:
                # After Ctrl-C the context is shut down: log without /rosout.
                logger = (self.get_logger() if self.context.ok()
                          else get_logger(f'{self.get_name()}.shutdown'))
                logger.info(f'Stopping: abandoned the solve of {", ".join(running)}')

    def _start(self, solves: list[_Solve], msg: OccupancyGrid, occupancy: np.ndarray,
               settings: _Settings, focus: tuple[str, float, float] | None) -> None:
        """Start solving a map, in place of the newer running solve if two run."""
        height, width = occupancy.shape
        side = 1 << padded_depth((height, width))
        if side * side > settings.max_cells:
            self._report_error(f'map not abstracted: the {width} x {height} map pads to a '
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
                settings = dataclasses.replace(settings, focus=_Focus(
                    x=focus[1], y=focus[2], u=u, v=v, resolution=float(msg.info.resolution)))
        if len(solves) >= _MAX_SOLVES:
            solves.pop().stop()
        worker, self._idle_worker = self._idle_worker, None
        try:
            solves.append(_Solve(msg, occupancy, settings, worker))
        except OSError as error:
            self._report_error(f'map not abstracted: could not start a solver process: '
                               f'{error}', msg, settings)

    def _collect(self, solves: list[_Solve]) -> None:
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
                    if self._idle_worker is not None:
                        self._idle_worker.stop()
                    self._idle_worker = worker

    @staticmethod
    def _stop_all(solves: list[_Solve]) -> None:
        """Stop every solve."""
        while solves:
            solves.pop().stop()

    def _publish(self, solve_: _Solve) -> None:
        """Publish a finished solve's abstractions and curve, or report why there are none."""
        msg = solve_.msg
        published = []
        for index, (name, settings, outcome) in enumerate(
                zip(_budget_names(solve_.settings), solve_.budgets, solve_.outcomes)):
            reason = outcome.error or _infeasibility(outcome, settings)
            if reason:
                self._report_error(f'map not abstracted: {reason}', msg, settings, name)
                continue
            grid = conversions.array_to_occupancy_grid(outcome.painted, msg.header, msg.info)
            share = outcome.I_Y / outcome.I_XY if outcome.I_XY > 0 else 1.0
            leaves = len(outcome.leaves)
            values = self._map_values(msg, settings, name)
            values.update({
                'I_X': outcome.I_X, 'I_Y': outcome.I_Y, 'I_XY': outcome.I_XY,
                'H_X': outcome.H_X, 'I_Y_share': share, 'leaves': leaves,
                'status': outcome.status, 'gap': outcome.gap, 'solve_seconds': solve_.seconds,
                'milp_seconds': outcome.milp_seconds, 'fallback': outcome.fallback,
                'method': outcome.method,
                'gains_updated': outcome.gains_updated,
                'started_from_last': outcome.started_from_last,
            })
            summary = (f'{msg.info.width} x {msg.info.height} map: {leaves} leaves, I_X '
                       f'{outcome.I_X:.4g} nats, I_Y {outcome.I_Y:.4g} nats = '
                       f'{100 * share:.1f} % of I(X;Y) {outcome.I_XY:.4g}, {outcome.status} '
                       f'in {solve_.seconds:.2f} s')
            if name:
                summary = f'{summary} (budget {name})'
            if outcome.fallback:
                summary += ' (the greedy fallback tree: the MILP stopped at its time limit)'
            if settings.prior == 'focus':
                summary += (f' (focus at ({settings.focus.x:.6g}, {settings.focus.y:.6g}))'
                            if settings.focus else ' (no focus_pose yet: the uniform prior)')
            optimal = outcome.status == 'optimal'
            level = DiagnosticStatus.OK if optimal else DiagnosticStatus.WARN
            # The grids first: markers of many leaves take a while to build and to publish.
            targets = [('grid', name)] + ([('grid', '')] if name and index == 0 else [])
            # get_plan plans on an abstraction from the moment its grid is out.
            for _, budget in targets:
                self._plans.offer(budget, msg, outcome.leaves)
            if not self._emit([(target, grid) for target in targets] + [
                    (self._diagnostic_publisher,
                     self._diagnostics(level, summary, values, name))]):
                return
            if index == 0:
                self._served = grid
            # rclpy's logger wants one severity per call site.
            if optimal:
                self.get_logger().info(f'Abstracted the {summary}')
            else:
                self.get_logger().warning(f'Abstracted the {summary}')
            published.append((index, name, settings, outcome))
        for index, name, settings, outcome in published:
            markers = conversions.leaves_to_markers(outcome.leaves, msg,
                                                    settings.publish_borders, outcome.values)
            targets = [('markers', name)] + ([('markers', '')] if name and index == 0 else [])
            if not self._emit([(target, markers) for target in targets]):
                return
        if solve_.plane is not None:
            self._emit([(self._plane_publisher,
                         conversions.tradeoff_to_multiarray(solve_.plane))])

    def _report_error(self, reason: str, msg: OccupancyGrid | None,
                      settings: _Settings | None = None, budget: str = '') -> None:
        """Log an error and publish it as an ERROR status."""
        with self._condition:
            settings = settings or self._settings
        values = self._map_values(msg, settings, budget) if msg is not None else {}
        if self._emit([(self._diagnostic_publisher,
                        self._diagnostics(DiagnosticStatus.ERROR, reason, values, budget))]):
            self.get_logger().error(f'{reason} (budget {budget})' if budget else reason)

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
        values = {'pose_frame': _frame_text(frame), 'map_frame':
                  _frame_text(self._map_frame or '')}
        if msg is not None:
            values['pose_stamp'] = _stamp(msg.header)
        array_msg = conversions.diagnostics(f'{self.get_name()}: focus pose',
                                            DiagnosticStatus.ERROR, reason, values,
                                            stamp=self.get_clock().now().to_msg())
        if self._emit([(self._diagnostic_publisher, array_msg)]):
            self.get_logger().warning(reason)

    def _emit(self, messages: list[tuple[Publisher | tuple[str, str], object]]) -> bool:
        """
        Publish messages unless the node is stopping or shut down; return whether it did.

        A target is a publisher, or ``(kind, budget)`` for the grid or markers publisher of
        a budget (``''`` for abstract_map and abstract_map_markers); a budget whose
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

    def _publisher_of(self, target: Publisher | tuple[str, str]) -> Publisher | None:
        """Return the publisher of a target of :meth:`_emit`, None if it is gone."""
        if not isinstance(target, tuple):
            return target
        kind, budget = target
        if not budget:
            return self._grid_publisher if kind == 'grid' else self._marker_publisher
        publishers = self._outputs.get(budget)
        if publishers is None:
            return None
        return publishers[0] if kind == 'grid' else publishers[1]

    # Reporting helpers.

    def _map_values(self, msg: OccupancyGrid, settings: _Settings,
                    budget: str = '') -> dict[str, object]:
        """Return the diagnostic values that describe a map, the budget and the prior."""
        values = {
            'map_stamp': _stamp(msg.header), 'map_frame': _frame_text(msg.header.frame_id),
            'map_width': msg.info.width, 'map_height': msg.info.height,
            'budget_mode': settings.budget_mode, 'D': settings.D, 'D_hat': settings.D_hat,
            'max_leaves': settings.max_leaves,
            'unknown_policy': settings.unknown_policy, 'time_limit': settings.time_limit,
            'prior': settings.prior,
        }
        if budget:
            values['budget'] = budget
        if settings.prior == 'focus':
            focus = settings.focus
            values.update({'focus_x': focus.x if focus else None,
                           'focus_y': focus.y if focus else None,
                           'focus_sigma': settings.focus_sigma,
                           'focus_floor': settings.focus_floor})
        return values

    def _diagnostics(self, level: bytes, message: str, values: dict[str, object],
                     budget: str = '') -> DiagnosticArray:
        """Return a diagnostic array with the node's one status (of a budget, if named)."""
        name = f'{self.get_name()}: map abstraction' + (f' {budget}' if budget else '')
        return conversions.diagnostics(name, level, message, values,
                                       stamp=self.get_clock().now().to_msg())

    @staticmethod
    def _budget_text(settings: _Settings) -> str:
        """Describe the budget, e.g. 'rate budget D = 3 nats'."""
        rate = settings.budget_mode == 'rate'
        if settings.budget_mode == 'leaves':
            counts = ', '.join(f'{name} {budget:g}' for name, budget in
                               zip(_budget_names(settings), settings.budgets))
            return (f'leaf budgets max_leaves {counts}' if settings.budgets else
                    f'leaf budget max_leaves = {settings.max_leaves}')
        if settings.budgets:
            key = 'D' if rate else 'D_hat'
            each = ', '.join(f'{name} {key} = {budget:g}' for name, budget in
                             zip(_budget_names(settings), settings.budgets))
            return f'{"rate budgets" if rate else "relevance floors"} {each} nats'
        if rate:
            return f'rate budget D = {settings.D:g} nats'
        return f'relevance floor D_hat = {settings.D_hat:g} nats'


def _spin(node: AbstractionNode) -> None:
    """Run the node's callbacks until a stop signal or shutdown; a callback's error is logged."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok() and not stop_requested():
            try:
                executor.spin_once(timeout_sec=_SPIN_PERIOD)
            except ExternalShutdownException:
                raise
            except Exception as error:  # e.g. a malformed service request inside rclpy
                node.get_logger().error(f'A callback failed: {type(error).__name__}: {error}',
                                        throttle_duration_sec=1.0)
    finally:
        executor.shutdown(timeout_sec=0.0)


def run(node_class: type[AbstractionNode], program: str, args: list[str] | None = None) -> int:
    """
    Run a node of ``node_class`` until a stop signal (SIGINT, SIGTERM) or an external shutdown.

    A stop signal, whenever it comes, only notes a stop request
    (:func:`~ib_abstraction_ros.startup.defer_stop_signals`): what is being built is
    finished, then destroyed, and the exit status is 0.

    Parameters
    ----------
    node_class : type
        :class:`AbstractionNode` or a subclass.
    program : str
        The executable's name, which starts error messages.
    args : list of str, optional
        Command line arguments, ``sys.argv`` by default.

    Returns
    -------
    int
        0, or 1 when a parameter given at startup is invalid.

    """
    defer_stop_signals()
    _start_fork_server()
    # rclpy's own handlers would shut the context down under a node being built.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        if not stop_requested():
            node = node_class()
            _spin(node)
    except ExternalShutdownException:
        pass
    except InvalidParameterTypeException as error:
        print(f'{program}: {error} (write a double with a point, e.g. 3.0)', file=sys.stderr)
        return 1
    except InvalidParameterValueException as error:
        print(f'{program}: {error}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        ignore_stop_signals()
    return 0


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


if __name__ == '__main__':
    # Run the importable module, whose functions solver processes find by name, and keep
    # multiprocessing from running this file again as the solver processes' main module.
    sys.modules[__name__].__spec__ = None
    del sys.modules[__name__].__file__
    from ib_abstraction_ros.node import main as _main
    sys.exit(_main())
