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
The node's solve pipeline without ROS: settings in, abstractions out.

:func:`solve_map` abstracts one map under a :class:`Settings` snapshot: it builds the map's
tree (with a :class:`Memory`, only above the cells that changed since the last map), sends a
greedy fallback tree of each budget, then each budget's tree of the settings' method, as
:class:`Outcome` records. :func:`preferred` picks the better of a tree stopped by its time
limit and the fallback, and :func:`infeasibility` says why a tree must not be published.
The ROS node runs it in solver processes (:mod:`ib_abstraction_ros.ros.solver_process`);
a program without ROS can call it directly.
"""

import dataclasses
from dataclasses import dataclass
import math
import time
from typing import Callable

import numpy as np

from .errors import AbstractionError
from .focus import focus_tree
from .focus import focus_weights
from .maps import occupancy_to_probability
from .plane import tradeoff_curve
from .quadtree import Leaves
from .quadtree import paint_leaves
from .quadtree import QuadTree
from .solvers import Abstraction
from .solvers import greedy_tree
from .solvers import solve
from .solvers import StabilityReport
from .solvers.stability import STABLE_METHODS
from .solvers.tree_knapsack.workers import left_out

__all__ = [
    'BUDGET_KEYS',
    'BUDGET_MODES',
    'Focus',
    'Memory',
    'Outcome',
    'PLANE_POINTS',
    'PLANE_SHARE',
    'PRIORS',
    'Settings',
    'budget_names',
    'budget_settings',
    'fallback_tree',
    'infeasibility',
    'map_tree',
    'preferred',
    'relative_gap',
    'solve_map',
]

BUDGET_MODES = ('rate', 'relevance', 'leaves')
# The parameter that holds each budget mode's budget.
BUDGET_KEYS = {'rate': 'D', 'relevance': 'D_hat', 'leaves': 'max_leaves'}
PRIORS = ('uniform', 'focus')

# The most points of a map's tradeoff curve on information_plane.
PLANE_POINTS = 128
# The share of time_limit the tradeoff curve may take, from the start of the solve.
PLANE_SHARE = 0.1

# The MILP gets what building the tree and the fallback leave of time_limit, less the time
# its tree will take to be made and painted and this reserve, in seconds.
_MILP_RESERVE = 0.1
# The smallest time limit handed to the MILP, in seconds.
_MIN_TIME_LIMIT = 1e-3
# Relative slack of the node's own check that a tree meets its budget.
_FEASIBILITY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Focus:
    """Where the focus of a solve is: in the map's frame and in the grid's own axes."""

    x: float
    y: float
    u: float
    v: float
    resolution: float


@dataclass(frozen=True)
class Settings:
    """
    The parameters a solve depends on, as one snapshot, and the focus it uses.

    The defaults are the node's parameter defaults.
    """

    D: float = 3.0
    budget_mode: str = 'rate'
    D_hat: float = 0.1
    unknown_policy: str = 'probability'
    unknown_probability: float = 0.5
    time_limit: float = 10.0
    mip_rel_gap: float = 1e-6
    stability: float = 0.0
    max_cells: int = 67_108_864
    publish_borders: bool = False
    markers_max_leaves: int = 200_000
    budgets: tuple[float, ...] = ()
    budget_names: tuple[str, ...] = ()
    prior: str = 'uniform'
    focus_sigma: float = 5.0
    focus_floor: float = 0.01
    method: str = 'milp'
    workers: int = 2
    focus: Focus | None = None
    max_leaves: int = 1000


def budget_settings(settings: Settings) -> list[Settings]:
    """Return the settings of each budget: D, D_hat or max_leaves, by the mode, set to it."""
    if not settings.budgets:
        return [settings]
    key = BUDGET_KEYS[settings.budget_mode]
    # A whole leaf count is an int; solve names any other value as a bad max_leaves.
    return [dataclasses.replace(settings, **{key: int(budget) if key == 'max_leaves'
                                             and float(budget).is_integer() else budget})
            for budget in settings.budgets]


def budget_names(settings: Settings) -> list[str]:
    """Return the name of each budget: budget_names, b0, b1, ..., or '' for the single one."""
    if not settings.budgets:
        return ['']
    return list(settings.budget_names) or [f'b{index}' for index in range(len(settings.budgets))]


@dataclass(frozen=True)
class Outcome:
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
    stability: StabilityReport | None = None


def relative_gap(bound: float | None, objective: float) -> float | None:
    """Return the relative gap of an objective to a bound, None without a bound."""
    if bound is None:
        return None
    if objective:
        return abs(bound - objective) / abs(objective)
    return math.inf if bound else 0.0


def fallback_tree(tree: QuadTree, settings: Settings) -> Outcome:
    """
    Return the greedy ratio tree, for a solve that overruns its time limit.

    It is :func:`~ib_abstraction_ros.solvers.greedy_tree`, with its fractional knapsack
    bound, a relaxation; every ``milp`` solve starts from it too.
    """
    key = BUDGET_KEYS[settings.budget_mode]
    greedy = greedy_tree(tree, **{key: getattr(settings, key)})
    objective = greedy.I_X if settings.budget_mode == 'relevance' else greedy.I_Y
    return Outcome(leaves=greedy.leaves, I_X=greedy.I_X, I_Y=greedy.I_Y, I_XY=tree.I_XY,
                   H_X=tree.H_X, status='time_limit', bound=greedy.dual_bound,
                   gap=relative_gap(greedy.dual_bound, objective), fallback=True)


def _painted(outcome: Outcome, occupancy: np.ndarray) -> Outcome:
    """Return an outcome with its leaves painted, ready for the node's messages."""
    if outcome.leaves is None:
        return outcome
    values, painted = paint_leaves(outcome.leaves, occupancy)
    return dataclasses.replace(outcome, values=values, painted=painted)


def _solved_tree(tree: QuadTree, settings: Settings, time_limit: float,
                 last: Abstraction | None = None) -> tuple[Outcome, Abstraction | None]:
    """
    Return the tree of the settings' method and its abstraction, or why there is none.

    It starts from the last tree of the budget, if there is one, and with a stability keeps
    it where it stays within it (``milp`` and ``milp-full``).
    """
    key = BUDGET_KEYS[settings.budget_mode]
    budget = {key: getattr(settings, key)}
    stable = settings.method in STABLE_METHODS and last is not None
    try:
        abstraction = solve(tree, **budget, method=settings.method, time_limit=time_limit,
                            mip_rel_gap=settings.mip_rel_gap,
                            start=None if last is None else last.expanded,
                            workers=settings.workers, previous=last if stable else None,
                            stability=settings.stability if stable else 0.0)
    except AbstractionError as error:
        return Outcome(error=str(error)), None
    except Exception as error:  # a solver bug is reported like any failed solve
        return Outcome(error=f'unexpected {type(error).__name__}: {error}'), None
    return Outcome(leaves=abstraction.leaves, I_X=abstraction.I_X, I_Y=abstraction.I_Y,
                   I_XY=tree.I_XY, H_X=tree.H_X, status=abstraction.status,
                   bound=abstraction.dual_bound, gap=abstraction.gap,
                   milp_seconds=abstraction.seconds, method=abstraction.method,
                   stability=abstraction.stability), abstraction


def preferred(milp: Outcome, fallback: Outcome | None, settings: Settings) -> Outcome:
    """
    Return the better tree of a MILP stopped short of optimality and the fallback.

    Its gap is against the tighter of the two bounds. An optimal MILP or a failed solve is
    returned as it is, and so is a tree the stability kept, or chose near the last one: it is
    within the stability of the MILP's bound, so of the fallback too, and it keeps the leaves.
    """
    stable = milp.stability is not None and milp.stability.outcome != 'optimum'
    if fallback is None or milp.error or milp.status == 'optimal' or stable:
        return milp
    rate = settings.budget_mode != 'relevance'
    better = fallback if (fallback.I_Y > milp.I_Y if rate else fallback.I_X < milp.I_X) else milp
    bounds = [outcome.bound for outcome in (milp, fallback) if outcome.bound is not None]
    bound = (min(bounds) if rate else max(bounds)) if bounds else None
    return dataclasses.replace(better, status=milp.status, bound=bound,
                               gap=relative_gap(bound, better.I_Y if rate else better.I_X))


@dataclasses.dataclass
class Memory:
    """What a solver process keeps of its last map: its tree and each budget's abstraction."""

    tree: QuadTree | None = None
    last: dict[int, Abstraction] = dataclasses.field(default_factory=dict)


def map_tree(occupancy: np.ndarray, settings: Settings,
             memory: Memory | None = None) -> tuple[QuadTree, bool]:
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
            return QuadTree.from_grid(p_occupied, prior, copy=False), False
        before = memory.tree
        if before is None or before.shape != p_occupied.shape:
            # The last map's tree is dropped before this one is built, not held beside it.
            memory.tree = before = None
            memory.tree = QuadTree.from_grid(p_occupied, prior, copy=False)
            return memory.tree, False
        memory.tree = before.updated(p_occupied, prior, copy=False)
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


def _fallbacks(tree: QuadTree, occupancy: np.ndarray, budgets: list[Settings],
               send: Callable[[bool, Outcome], None]) -> float:
    """Send each budget's fallback tree, painted; return the longest one took, in seconds."""
    longest = 0.0
    for index, budget in enumerate(budgets):
        begun = time.monotonic()
        try:
            fallback = _painted(fallback_tree(tree, budget), occupancy)
        except Exception:  # no tree meets the budget: the MILP's outcome says why
            continue
        send(False, dataclasses.replace(fallback, budget=index))
        longest = max(longest, time.monotonic() - begun)
    return longest


def solve_map(occupancy: np.ndarray, settings: Settings, started: float,
              send: Callable[[bool, Outcome], None],
              memory: Memory | None = None) -> None:
    """
    Abstract one map: send a fallback tree (``final`` False), then the MILP's outcome.

    With ``settings.budgets`` every budget is solved on the one tree of the map: first a
    fallback tree for each, then the MILPs in turn, each with an equal share of what is left
    of the time limit; each outcome's ``budget`` is its index. The map's tradeoff curve,
    computed once after the fallbacks in at most a tenth of the time limit, rides on every
    MILP outcome as ``plane``.
    The MILPs get what is left of ``settings.time_limit``, counted from ``started``
    (``time.monotonic()`` in the node when the solve was started), less a reserve and, per
    MILP, the time a fallback tree took to be made and painted, as its tree will. With a
    memory, the tree is updated from the last map's where it can be, and each budget's MILP
    starts from that budget's last tree, if the trees have the same shape.
    """
    budgets = budget_settings(settings)
    finished = 0
    try:
        if memory is not None and (memory.tree is None or memory.tree.shape != occupancy.shape):
            memory.last.clear()
        tree, updated = map_tree(occupancy, settings, memory)
        # The solver's workers work on the informative core alone.
        with left_out([occupancy, *tree.arrays()]):
            after = _fallbacks(tree, occupancy,
                               budgets if settings.method != 'greedy' else [], send)
            # The curve comes after the fallbacks, so that they are out as early as they can be.
            plane = _plane(tree, started + PLANE_SHARE * settings.time_limit)
            for index, budget in enumerate(budgets):
                left = len(budgets) - index
                # Each tree left is then made and painted, as long as a fallback tree took.
                time_limit = (settings.time_limit - (time.monotonic() - started)
                              - _MILP_RESERVE - left * after) / left
                last = None if memory is None else memory.last.get(index)
                outcome, abstraction = _solved_tree(
                    tree, budget, max(time_limit, _MIN_TIME_LIMIT), last)
                if memory is not None and abstraction is not None:
                    memory.last[index] = abstraction
                send(True, dataclasses.replace(_painted(outcome, occupancy), budget=index,
                                               plane=plane, gains_updated=updated,
                                               started_from_last=last is not None))
                finished += 1
        return
    except AbstractionError as error:
        failure = Outcome(error=str(error))
    except Exception as error:  # e.g. MemoryError: reported like any failed solve
        failure = Outcome(error=f'unexpected {type(error).__name__}: {error}')
    for index in range(finished, len(budgets)):
        send(True, dataclasses.replace(failure, budget=index))


def infeasibility(outcome: Outcome, settings: Settings) -> str | None:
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
