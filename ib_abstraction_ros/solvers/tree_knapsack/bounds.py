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


"""The objective of a solve, its bound tests, the dual values and the multiplier grids."""

from dataclasses import dataclass, field
import math
import time

import numpy as np

from .levels import Tree
from .tuning import Tuning

# The slack of plainly summed points against the budget, and of a value against a bound,
# relative to the total cost or gain.
_SUM_SLACK = 1e-12
_VALUE_SLACK = 1e-11
# Relevance bounds divide by the multipliers: rounding of about this relative size in the
# Lagrangian values is magnified by 1 / lam.
_ROUNDING = 1e-14


def _screen(lams: np.ndarray, positive: np.ndarray, centre: float | None) -> int:
    """Return the multiplier that screens the merges: the positive one nearest centre."""
    if positive.size == 0:
        return 0
    if centre is None:
        return int(np.argmax(lams))
    return int(positive[np.argmin(np.abs(lams[positive] - centre))])


class Timeout(Exception):
    """The deadline of a solve has passed."""


def bound_gap(bound: float, value: float, rate: bool) -> float:
    """Return how far the bound lies beyond the value: above it (rate), below it (relevance)."""
    return bound - value if rate else value - bound


def settled(objective: 'Objective', bound: float, value: float, rel_gap: float) -> bool:
    """Whether the gap from a proven bound to the value is within rel_gap or rounding."""
    return (bound_gap(bound, value, objective.rate)
            <= max(rel_gap * abs(value), objective.value_tolerance))


def check_deadline(deadline: float | None) -> None:
    """Raise Timeout if the monotonic clock is past the deadline."""
    if deadline is not None and time.monotonic() > deadline:
        raise Timeout


@dataclass(frozen=True)
class Objective:
    """
    The objective of a solve, its Lagrangian tables and the bound tests.

    Frozen: a threshold run, a coarse run or a try with a time budget of its own is the
    objective made anew with :func:`dataclasses.replace`, and shares its tables.

    Attributes
    ----------
    tree : Tree
        The tree.
    rate : bool
        The form: True maximises the gain within a cost budget, False minimises the cost
        above a gain floor (the relevance form).
    budget : float
        D (rate) or D_hat (relevance).
    lams : numpy.ndarray
        The multipliers, increasing: the bounds' windows of multipliers rely on it.
    q_plus, outside : numpy.ndarray
        The tables Q+ and Out at lams, shape (n, K); outside may be None where no DP runs.
    deadline : float or None
        The ``time.monotonic()`` instant at which the work stops (:class:`Timeout`).
    threshold : float or None
        The incumbent the points must reach: a lower bound on the gain (rate) or an upper
        bound on the cost (relevance); None keeps every feasible point.
    cost_bin : float
        If > 0, heuristic mode: a merge keeps, per node, only the point of most gain in each
        cost bin ``[k cost_bin, (k + 1) cost_bin)`` (:func:`.pareto.best_per_bin`).
    lattice : bool
        Whether the DP merges the frontiers on the cost lattice by key, if the tree has one
        (:func:`.pareto.lattice_pairs`); False merges them block by block only.
    centre : float or None
        The multiplier nearest which the screen is chosen; None: the largest.
    cost_cap, gain_floor : float
        The budget with the rounding slack of plainly summed points.
    positive, inverse, zero : numpy.ndarray
        The multipliers with 1 / lam finite, those inverses, and the others.
    screen : int
        The multiplier whose linear bound screens the blocks of a merge.
    rounding : float
        The rounding a relevance bound may carry.
    value_tolerance : float
        The rounding of a value against a bound: 1e-11 of the total gain (rate) or cost
        (relevance).
    gain_tolerance : float
        The rounding of a gain against the floor: 1e-11 of the total gain.
    tolerance : float
        The slack of the pruning tests: ``value_tolerance`` plus the rounding.

    """

    tree: Tree
    rate: bool
    budget: float
    lams: np.ndarray
    q_plus: np.ndarray
    outside: np.ndarray | None
    deadline: float | None = None
    threshold: float | None = None
    cost_bin: float = 0.0
    lattice: bool = True
    centre: float | None = None
    gain_scale: float = field(init=False)
    cost_scale: float = field(init=False)
    cost_cap: float = field(init=False)
    gain_floor: float = field(init=False)
    positive: np.ndarray = field(init=False)
    inverse: np.ndarray = field(init=False)
    zero: np.ndarray = field(init=False)
    screen: int = field(init=False)
    rounding: float = field(init=False)
    value_tolerance: float = field(init=False)
    gain_tolerance: float = field(init=False)
    tolerance: float = field(init=False)

    def __post_init__(self) -> None:
        lams, tree = self.lams, self.tree
        if np.any(np.diff(lams) <= 0):
            raise ValueError('the multipliers must be increasing')
        derived = {'gain_scale': max(float(tree.gain.sum()), 1e-300),
                   'cost_scale': max(float(tree.cost.sum()), 1e-300)}
        # Screens on plainly summed points allow for rounding; the chosen set is then checked
        # with exactly rounded sums.
        derived['cost_cap'] = self.budget + _SUM_SLACK * derived['cost_scale']
        derived['gain_floor'] = self.budget - _SUM_SLACK * derived['gain_scale']
        positive = lams > 1.0 / np.finfo(np.float64).max     # 1 / lam is finite
        derived['positive'] = np.flatnonzero(positive)
        derived['inverse'] = 1.0 / lams[positive]
        derived['zero'] = np.flatnonzero(~positive)
        derived['screen'] = _screen(lams, derived['positive'], self.centre)
        derived['rounding'] = (0.0 if self.rate or not positive.any() else
                               _ROUNDING * derived['gain_scale'] * float(derived['inverse'].max()))
        derived['value_tolerance'] = _VALUE_SLACK * derived['gain_scale' if self.rate
                                                            else 'cost_scale']
        derived['gain_tolerance'] = _VALUE_SLACK * derived['gain_scale']
        derived['tolerance'] = derived['value_tolerance'] + derived['rounding']
        for name, value in derived.items():
            object.__setattr__(self, name, value)

    @property
    def tuning(self) -> Tuning:
        """Return the solver's tuning, the tree's."""
        return self.tree.tuning

    @property
    def merges_by_key(self) -> bool:
        """Whether the DP merges by key: ``lattice``, and the tree has a cost lattice."""
        return self.lattice and self.tree.cost_unit is not None

    def score(self, c: np.ndarray, g: np.ndarray, outside: np.ndarray, forced_cost: np.ndarray,
              rows: np.ndarray) -> np.ndarray:
        """
        Bound the objective of any completion of the points.

        Rate: an upper bound on the total gain, -inf if the cost is infeasible. Relevance: a
        lower bound on the total cost, inf if the gain is infeasible. outside and forced_cost
        are the per-node outside values and forced outside cost; rows is the node row of each
        point. The bound is the best over the multipliers of a line in x = D - c (rate) or
        D - g (relevance), and where a node has many points only the multipliers of its
        window (:meth:`_windows`) are evaluated.
        """
        check_deadline(self.deadline)
        rate, tuning = self.rate, self.tuning
        slopes = self.lams if rate else self.inverse
        x = self.budget - (c if rate else g)
        value = np.empty(c.size)
        first, width = self._windows(x, slopes, outside, rows)
        narrow = np.flatnonzero(width <= tuning.window_lines)
        value[narrow] = np.inf if rate else -np.inf
        for step in range(int(width[narrow].max(initial=0))):
            line = first[narrow] + np.minimum(step, width[narrow] - 1)
            column = line if rate else self.positive[line]
            value[narrow] = (np.minimum if rate else np.maximum)(
                value[narrow], self._line(slopes[line], x[narrow], outside[rows[narrow], column]))
        wide = np.flatnonzero(width > tuning.window_lines)
        for start in range(0, wide.size, tuning.bound_rows):
            check_deadline(self.deadline)
            part = wide[start:start + tuning.bound_rows]
            table = outside[rows[part]]
            lines = self._line(slopes[None, :], x[part, None],
                               table if rate else table[:, self.positive])
            value[part] = lines.min(1) if rate else lines.max(1)
        forced = forced_cost[rows]
        if rate:
            bound = g + value
            bound[c + forced > self.cost_cap] = -np.inf
            return bound
        bound = c + np.maximum(value, forced)
        if self.zero.size:
            unreachable = g + outside[rows, self.zero[0]] < self.budget - self.gain_tolerance
            bound[unreachable] = np.inf
        return bound

    def _line(self, slope: np.ndarray, x: np.ndarray, outside: np.ndarray) -> np.ndarray:
        """Return a multiplier's line at x: lam x + Out (rate), (x - Out) / lam (relevance)."""
        return slope * x + outside if self.rate else (x - outside) * slope

    def _windows(self, x: np.ndarray, slopes: np.ndarray, outside: np.ndarray,
                 rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Return per point the first multiplier of its window and the window's width.

        slopes are the lines' slopes: lam (rate) or 1 / lam of the positive ones (relevance).
        The lines' slopes are ordered with lam, so the best multiplier does not fall as x
        falls: for x between a node's least and most, some best one lies from the first best
        at its most x to the last best at its least. A node of at most ``tuning.window_points``
        points, or a call of fewer than ``tuning.window_call`` points, gets every multiplier (a
        width above K).
        """
        rate, tuning = self.rate, self.tuning
        count = outside.shape[0]
        lines = slopes.size
        first = np.zeros(count, np.int64)
        width = np.full(count, lines + 1, np.int64)
        many = (np.bincount(rows, minlength=count) > tuning.window_points
                if x.size >= tuning.window_call else np.zeros(count, bool))
        nodes = np.flatnonzero(many)
        if nodes.size:
            windowed = np.flatnonzero(many[rows])
            x_low = np.full(count, np.inf)
            x_high = np.full(count, -np.inf)
            np.minimum.at(x_low, rows[windowed], x[windowed])
            np.maximum.at(x_high, rows[windowed], x[windowed])
            table = outside[nodes] if rate else outside[nodes][:, self.positive]
            at_largest = self._line(slopes[None, :], x_high[nodes, None], table)
            at_smallest = self._line(slopes[None, :], x_low[nodes, None], table)[:, ::-1]
            best = np.argmin if rate else np.argmax
            first[nodes] = best(at_largest, 1)
            width[nodes] = lines - best(at_smallest, 1) - first[nodes]
        return first[rows], width[rows]

    def keep(self, c: np.ndarray, g: np.ndarray, outside: np.ndarray, forced_cost: np.ndarray,
             rows: np.ndarray) -> np.ndarray:
        """
        Return the mask of the candidate points to keep.

        c and g are the subtree-part totals of the points; outside is the (m, K) outside value
        per node, not-yet-merged children included; forced_cost is the forced outside cost per
        node; rows is the node row of each point.
        """
        if self.rate and self.threshold is None:
            return c + forced_cost[rows] <= self.cost_cap
        scores = self.score(c, g, outside, forced_cost, rows)
        if self.threshold is None:
            return scores < np.inf
        if self.rate:
            return scores >= self.threshold - self.tolerance
        return scores <= self.threshold + self.tolerance


def top_bound(objective: Objective, cost: float | np.ndarray, gain: float | np.ndarray,
              roots_value: np.ndarray) -> float | np.ndarray:
    """
    Bound partial top assignments: upper bound on gain (rate), lower bound on cost (relevance).

    cost and gain are the totals of their chosen top nodes, roots_value the sum of Q+ over the
    subtrees still open, per multiplier: scalars and a vector of K for one assignment (a float
    is returned), or vectors of S and an (S, K) array for S of them (S bounds are returned).
    """
    lams = objective.lams
    budget = objective.budget
    single = np.ndim(roots_value) == 1
    cost, gain = np.atleast_1d(cost), np.atleast_1d(gain)
    roots_value = np.atleast_2d(roots_value)
    if objective.rate:
        bounds = gain + (lams * (budget - cost[:, None]) + roots_value).min(1)
        bounds[cost > budget] = -math.inf
    else:
        need = ((budget - gain[:, None] - roots_value[:, objective.positive])
                * objective.inverse).max(1)
        bounds = cost + np.maximum(need, 0.0)
        if objective.zero.size:
            bounds[gain + roots_value[:, objective.zero[0]]
                   < budget - objective.gain_tolerance] = math.inf
    return float(bounds[0]) if single else bounds


def coarse_grid(tree: Tree) -> np.ndarray:
    """Return the coarse multiplier grid of a tree."""
    base = max(tree.gain.sum(), 1e-300) / max(tree.cost.sum(), 1e-300)
    return np.concatenate([[0.0], base * 2.0 ** np.linspace(-24, 12, 37)])


def top_value(tree: Tree, q_plus: np.ndarray, top_level: int,
              mask: np.ndarray) -> tuple[float, float, np.ndarray]:
    """
    Return the cost, gain and roots value of a top assignment.

    The roots value is the sum of q_plus over its forest roots, per multiplier.
    """
    top = np.flatnonzero(tree.level <= top_level)
    chosen = np.zeros(tree.n, bool)
    chosen[top[mask]] = True
    roots_value = np.zeros(q_plus.shape[1])
    if top_level + 1 < tree.level_count:
        roots = tree.levels[top_level + 1]
        forest_roots = roots[chosen[tree.parent[roots]]]
        roots_value = q_plus[forest_roots].sum(0)
    return float(tree.cost[chosen].sum()), float(tree.gain[chosen].sum()), roots_value


def dual_values(rate: bool, budget: float, lams: np.ndarray, cost: float, gain: float,
                roots_value: np.ndarray) -> np.ndarray:
    """Return the dual bound of a top assignment per multiplier, in the rate form or not."""
    if rate:
        return gain + lams * (budget - cost) + roots_value          # minimised over lambda
    with np.errstate(divide='ignore', invalid='ignore'):
        duals = cost + (budget - gain - roots_value) / lams        # maximised over lambda > 0
    duals[lams <= 0] = -np.inf
    return duals


def refine_multiplier(objective: Objective, top_level: int, mask: np.ndarray) -> float:
    """
    Zoom on the optimal multiplier of a top assignment's dual, convex in lambda.

    Each of ``tuning.refine_rounds`` zooms evaluates the dual at ``tuning.refine_points``
    multipliers between the neighbours of the best one, from the objective's multipliers and
    Q+ table on.
    """
    tree, rate, tuning = objective.tree, objective.rate, objective.tuning
    lams, q_plus = np.asarray(objective.lams), objective.q_plus
    for zoom in range(tuning.refine_rounds):
        if zoom:
            q_plus = tree.q_plus(lams)
        cost, gain, roots_value = top_value(tree, q_plus, top_level, mask)
        duals = dual_values(rate, objective.budget, lams, cost, gain, roots_value)
        best = int(np.argmin(duals) if rate else np.argmax(duals))
        low = lams[max(best - 1, 0)]
        high = lams[min(best + 1, lams.size - 1)]
        if low <= 0:
            low = high * 1e-3
        lams = np.geomspace(low, high, tuning.refine_points)
    return float(lams[tuning.refine_points // 2])


def fine_grid(tree: Tree, centre: float, span: float = 0.25, dense: int = 21) -> np.ndarray:
    """
    Return the multipliers: dense around centre, every half octave within 4, and every 2.

    On a tree of over ``tuning.wide_nodes`` nodes the far ones are every 4 octaves, to keep
    the tables' memory down.
    """
    stride = 2 if tree.n <= tree.tuning.wide_nodes else 4
    return np.unique(np.concatenate([coarse_grid(tree)[::stride],
                                     centre * 2.0 ** np.linspace(-4, 4, 17),
                                     centre * 2.0 ** np.linspace(-span, span, dense)]))
