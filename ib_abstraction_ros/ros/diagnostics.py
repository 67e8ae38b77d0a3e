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
What the node's ``/diagnostics`` statuses say: the values that describe a map and a solve.

The statuses themselves are built by :func:`ib_abstraction_ros.ros.conversions.diagnostics`;
this module writes their texts and key-value pairs, whose keys are a contract of the node.
"""

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Header

from ..focus_tracking import frame_text
from ..pipeline import budget_names
from ..pipeline import Outcome
from ..pipeline import Settings

__all__ = [
    'SolveReport',
    'budget_text',
    'frame_text',
    'map_values',
    'solve_report',
    'stamp_text',
]


def stamp_text(header: Header) -> str:
    """Return a header stamp as seconds, e.g. '12.500000000'."""
    return f'{header.stamp.sec}.{header.stamp.nanosec:09d}'


def map_values(msg: OccupancyGrid, settings: Settings, budget: str = '') -> dict[str, object]:
    """Return the diagnostic values that describe a map, the budget and the prior."""
    values = {
        'map_stamp': stamp_text(msg.header), 'map_frame': frame_text(msg.header.frame_id),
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


@dataclass(frozen=True)
class SolveReport:
    """The status of one published abstraction: level, summary and values."""

    level: bytes
    summary: str
    values: dict[str, object]

    @property
    def optimal(self) -> bool:
        """Whether the tree is proven optimal."""
        return self.level == DiagnosticStatus.OK


def solve_report(msg: OccupancyGrid, settings: Settings, name: str, outcome: Outcome,
                 seconds: float) -> SolveReport:
    """
    Return the status of an abstraction about to be published.

    Parameters
    ----------
    msg : nav_msgs.msg.OccupancyGrid
        The map solved.
    settings : Settings
        The settings of the budget.
    name : str
        The budget's name, '' for the single budget.
    outcome : Outcome
        The budget's tree.
    seconds : float
        How long the solve took, from its start to its last outcome.

    Returns
    -------
    SolveReport
        OK when the tree is optimal or the stability chose it, WARN otherwise.

    """
    share = outcome.I_Y / outcome.I_XY if outcome.I_XY > 0 else 1.0
    leaves = len(outcome.leaves)
    values = map_values(msg, settings, name)
    values.update({
        'I_X': outcome.I_X, 'I_Y': outcome.I_Y, 'I_XY': outcome.I_XY,
        'H_X': outcome.H_X, 'I_Y_share': share, 'leaves': leaves,
        'status': outcome.status, 'gap': outcome.gap, 'solve_seconds': seconds,
        'milp_seconds': outcome.milp_seconds, 'fallback': outcome.fallback,
        'method': outcome.method,
        'gains_updated': outcome.gains_updated,
        'started_from_last': outcome.started_from_last,
    })
    report = outcome.stability
    if report is not None:
        values.update({'stability_outcome': report.outcome, 'stability_loss': report.loss,
                       'leaves_changed': report.leaves_changed,
                       'last_tree_loss': report.last_loss})
    noun = 'leaf' if leaves == 1 else 'leaves'
    summary = (f'{msg.info.width} x {msg.info.height} map: {leaves} {noun}, I_X '
               f'{outcome.I_X:.4g} nats, I_Y {outcome.I_Y:.4g} nats = '
               f'{100 * share:.1f} % of I(X;Y) {outcome.I_XY:.4g}, {outcome.status} '
               f'in {seconds:.2f} s')
    if name:
        summary = f'{summary} (budget {name})'
    if outcome.fallback:
        summary += ' (the greedy fallback tree: the MILP stopped at its time limit)'
    if settings.prior == 'focus':
        summary += (f' (focus at ({settings.focus.x:.6g}, {settings.focus.y:.6g}))'
                    if settings.focus else ' (no focus_pose yet: the uniform prior)')
    if report is not None and report.outcome != 'optimum':
        how = 'the last tree kept' if report.outcome == 'kept' else 'a tree near the last one'
        summary += (f' (stability: {how}, {report.leaves_changed} '
                    f'{"leaf" if report.leaves_changed == 1 else "leaves"} changed, '
                    f'{report.loss:.1e} from the optimum)')
    # A tree the stability chose is within it of the optimum: as asked, not a warning.
    chosen = report is not None and report.outcome != 'optimum'
    level = (DiagnosticStatus.OK if outcome.status == 'optimal' or chosen
             else DiagnosticStatus.WARN)
    return SolveReport(level=level, summary=summary, values=values)


def budget_text(settings: Settings) -> str:
    """Describe the budget, e.g. 'rate budget D = 3 nats'."""
    rate = settings.budget_mode == 'rate'
    if settings.budget_mode == 'leaves':
        counts = ', '.join(f'{name} {budget:g}' for name, budget in
                           zip(budget_names(settings), settings.budgets))
        return (f'leaf budgets max_leaves {counts}' if settings.budgets else
                f'leaf budget max_leaves = {settings.max_leaves}')
    if settings.budgets:
        key = 'D' if rate else 'D_hat'
        each = ', '.join(f'{name} {key} = {budget:g}' for name, budget in
                         zip(budget_names(settings), settings.budgets))
        return f'{"rate budgets" if rate else "relevance floors"} {each} nats'
    if rate:
        return f'rate budget D = {settings.D:g} nats'
    return f'relevance floor D_hat = {settings.D_hat:g} nats'
