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
The node's parameters: one declarative table, :data:`PARAMETERS`, of :class:`Spec` records.

The table drives the ParameterDescriptors the node declares, the checks of every value set,
the defaults of :class:`~ib_abstraction_ros.pipeline.Settings`, the installed
``config/abstraction_node.yaml`` and the README's parameters table
(:func:`markdown_table`).
"""

from dataclasses import dataclass
from dataclasses import fields
import math
import re
from typing import Callable

from rcl_interfaces.msg import FloatingPointRange
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..maps import UNKNOWN_POLICIES
from ..pipeline import BUDGET_MODES
from ..pipeline import PRIORS
from ..pipeline import Settings
from ..scenarios import SCENARIO_RESOLUTION
from ..scenarios import SCENARIOS
from ..solvers import METHODS

__all__ = [
    'DEFAULT_MAP_FRAME',
    'DEFAULT_MAP_RESOLUTION',
    'DEFAULT_MAP_SIZE',
    'NO_DEFAULT_MAP',
    'PARAMETERS',
    'SETTING_NAMES',
    'Spec',
    'budget_lists',
    'declare_parameters',
    'markdown_table',
    'parameter_text',
    'parameter_problem',
    'read_settings',
]

# The built-in map served when no map publisher appears, if default_map names one.
NO_DEFAULT_MAP = 'none'
DEFAULT_MAP_SIZE = 128
DEFAULT_MAP_RESOLUTION = SCENARIO_RESOLUTION
DEFAULT_MAP_FRAME = 'map'

# The settings of a solve at their defaults, which are the parameters' defaults.
_SOLVE = Settings()
# A budget name: one ROS name token, without the double underscore ROS reserves.
_BUDGET_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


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


def _share_below_one(name: str, value: float) -> str | None:
    """Return why a value is not a number in [0, 1), or None."""
    if not 0.0 <= value < 1.0:
        return f'{name} must lie in [0, 1), got {value!r}'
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


def budget_lists(budgets, names) -> str | None:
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
class Spec:
    """One parameter: default, description, constraints and check."""

    default: object
    description: str
    constraints: str
    check: Callable[[str, object], str | None] | None = None
    unit_range: bool = False
    read_only: bool = False
    array: Parameter.Type | None = None


PARAMETERS = {
    'D': Spec(_SOLVE.D, 'Rate budget in nats (budget_mode rate): maximise I(T;Y) subject to '
              'I(T;X) <= D.', 'finite, >= 0', _finite_at_least_zero),
    'budget_mode': Spec(_SOLVE.budget_mode, "'rate' maximises I(T;Y) subject to I(T;X) <= D; "
                        "'relevance' minimises I(T;X) subject to I(T;Y) >= D_hat; 'leaves' "
                        'maximises I(T;Y) with at most max_leaves leaves over the map.',
                        'one of: ' + ', '.join(BUDGET_MODES), _one_of(*BUDGET_MODES)),
    'max_leaves': Spec(_SOLVE.max_leaves,
                       'Leaf budget (budget_mode leaves): the most leaves over the '
                       'map, the vertices a planner on the abstraction has.', '>= 1',
                       _at_least_one),
    'D_hat': Spec(_SOLVE.D_hat, 'Relevance floor in nats (budget_mode relevance); at most the '
                  "map's I(X;Y).", 'finite, >= 0', _finite_at_least_zero),
    'unknown_policy': Spec(_SOLVE.unknown_policy, "How unknown cells (-1) count: 'probability' "
                           'makes each occupied with unknown_probability, '
                           "'ignore' gives them no weight.",
                           'one of: ' + ', '.join(UNKNOWN_POLICIES),
                           _one_of(*UNKNOWN_POLICIES)),
    'unknown_probability': Spec(_SOLVE.unknown_probability,
                                'Occupancy probability of an unknown cell under '
                                'unknown_policy probability.', 'in [0, 1]', _probability,
                                unit_range=True),
    'time_limit': Spec(_SOLVE.time_limit,
                       'Seconds a solve may take, from the start of the solve to '
                       'its result; the MILP gets what building the tree leaves. On expiry '
                       'the best tree found is published with status time_limit '
                       '(diagnostics WARN).', 'finite, > 0', _finite_positive),
    'mip_rel_gap': Spec(_SOLVE.mip_rel_gap, 'Relative optimality gap at which the MILP stops.',
                        'finite, >= 0', _finite_at_least_zero),
    'method': Spec(_SOLVE.method, "The solver: 'milp' the exact tree knapsack of the informative "
                   "core (HiGHS on small cores when it runs out of time), 'milp-full' the "
                   "paper's whole-tree MILP in HiGHS, 'qtree' the best Q-tree search tree "
                   "within the budget, 'relaxation' the paper's LP relaxation rounded at 0.5 "
                   "(a tree over the budget is reported, not published), 'greedy' the greedy "
                   'ratio tree.', 'one of: ' + ', '.join(METHODS), _one_of(*METHODS)),
    'workers': Spec(_SOLVE.workers, "Processes the 'milp' solver may use at once, at most the "
                    'cores available: with 2 or more, a slow proof runs that many of its '
                    'threshold runs at a time (forked, on Linux). 1 keeps each solve on one '
                    'core. The optimum is the same.', '>= 1', _at_least_one),
    'stability': Spec(_SOLVE.stability, 'Relative loss of the objective that buys stable '
                      "leaves ('milp', 'milp-full'): the last tree is kept while it meets the "
                      'budget within stability of the new optimum, else a tree within it that '
                      'keeps most of its nodes; 0 publishes the optimum. /diagnostics says '
                      'which (stability_outcome) and what it lost.', 'in [0, 1)',
                      _share_below_one),
    'max_cells': Spec(_SOLVE.max_cells, 'Largest map accepted, in map cells (width x height); '
                      'larger maps are rejected. The default takes 8192 x 8192.', '>= 1',
                      _at_least_one),
    'publish_borders': Spec(_SOLVE.publish_borders, 'Add the leaf outlines (namespace borders) to '
                            'abstract_map_markers.', ''),
    'markers_max_leaves': Spec(_SOLVE.markers_max_leaves,
                               'Most leaves of an abstraction that abstract_map_markers are built '
                               'for: above it no markers are published (a WARN diagnostic says so '
                               'for each such abstraction) and the grid still is. Markers take '
                               'about 40 B a leaf, the grid 1 B a map cell.', '>= 1',
                               _at_least_one),
    'budgets': Spec(_SOLVE.budgets,
                    'Budgets in nats, one abstraction each on abstract_map/<name> and '
                    'abstract_map_markers/<name>, all solved on the one tree of the map: rate '
                    'budgets D (budget_mode rate), relevance floors D_hat (relevance) or '
                    'leaf counts max_leaves (leaves, whole numbers). '
                    'abstract_map carries the first. Empty: the single budget D, D_hat or '
                    'max_leaves.',
                    'each finite, >= 0', _budget_values, array=Parameter.Type.DOUBLE_ARRAY),
    'budget_names': Spec(_SOLVE.budget_names,
                         'The names of the budgets in the topics abstract_map/<name>; '
                         'empty for b0, b1, ...', 'empty, or one distinct ROS name token per '
                         'budget', _budget_tokens, array=Parameter.Type.STRING_ARRAY),
    'prior': Spec(_SOLVE.prior, "'uniform' weighs the occupancy of every cell alike; 'focus' "
                  'weighs it by exp(-d^2 / (2 focus_sigma^2)) + focus_floor, d the distance '
                  'in metres to the last focus_pose, while the rate stays that of the map.',
                  'one of: ' + ', '.join(PRIORS), _one_of(*PRIORS)),
    'focus_sigma': Spec(_SOLVE.focus_sigma,
                        'Radius of the focus in metres (prior focus).', 'finite, > 0',
                        _finite_positive),
    'focus_floor': Spec(_SOLVE.focus_floor,
                        'Weight of a cell far from the focus, relative to the peak of '
                        '1 (prior focus).', 'finite, >= 0', _finite_at_least_zero),
    'focus_resolve_distance': Spec(1.0, 'Metres the focus_pose must move from the focus of '
                                   'the last solve to have the map solved again (prior '
                                   'focus).', 'finite, >= 0', _finite_at_least_zero),
    'plan_lethal': Spec(65, 'get_plan: occupancy from which a cell of the map is blocked; '
                        'no path touches a blocked cell.', 'in 1..100', _percent),
    'plan_allow_unknown': Spec(False, 'get_plan: whether paths may cross unknown cells.', ''),
    'plan_occupancy_weight': Spec(1.0, 'get_plan: lambda of the edge cost, metres times '
                                  '(1 + lambda mean occupancy / 100) of the leaves crossed.',
                                  'finite, >= 0', _finite_at_least_zero),
    'default_map': Spec(NO_DEFAULT_MAP, f'Built-in map ({", ".join(sorted(SCENARIOS))}; '
                        f'{DEFAULT_MAP_SIZE} x {DEFAULT_MAP_SIZE} cells of '
                        f'{DEFAULT_MAP_RESOLUTION} m in frame {DEFAULT_MAP_FRAME}) abstracted '
                        'when no map publisher appears within default_map_delay; '
                        f"'{NO_DEFAULT_MAP}' (the default) for no built-in map.",
                        f"'{NO_DEFAULT_MAP}' or one of: " + ', '.join(sorted(SCENARIOS)),
                        _scenario_or_none, read_only=True),
    'default_map_delay': Spec(2.0, 'Seconds to wait for a map publisher before serving '
                              'default_map.', 'finite, >= 0', _finite_at_least_zero,
                              read_only=True),
}


# The parameters in the settings; the focus comes from focus_pose.
SETTING_NAMES = frozenset(field.name for field in fields(Settings) if field.name in PARAMETERS)


def declare_parameters(node: Node) -> None:
    """
    Declare the parameters of :data:`PARAMETERS` that a node has not declared yet.

    Each gets its description, constraints and read-only flag; the overrides given at startup
    are checked by the node's set-parameters callbacks, as any later value is.

    Parameters
    ----------
    node : rclpy.node.Node
        The node.

    """
    for name, spec in PARAMETERS.items():
        if node.has_parameter(name):
            continue
        descriptor = ParameterDescriptor(description=spec.description,
                                         additional_constraints=spec.constraints,
                                         read_only=spec.read_only)
        if spec.unit_range:
            descriptor.floating_point_range = [
                FloatingPointRange(from_value=0.0, to_value=1.0, step=0.0)]
        if spec.array is None:
            node.declare_parameter(name, spec.default, descriptor)
        elif node.declare_parameter(name, spec.array, descriptor).type_ == \
                Parameter.Type.NOT_SET:
            # An empty list has no type of its own: declare the type, then set the list.
            node.set_parameters([Parameter(name, spec.array, list(spec.default))])


def parameter_problem(parameters: list[Parameter], node: Node) -> str | None:
    """
    Return why values about to be set on a node are out of their domain, or None.

    Parameters
    ----------
    parameters : list of rclpy.parameter.Parameter
        The values being set, at once.
    node : rclpy.node.Node
        The node, whose current values of ``budgets`` and ``budget_names`` the new ones must
        fit when only one of them is set.

    Returns
    -------
    str or None
        The first problem, naming the parameter and its value.

    """
    for parameter in parameters:
        spec = PARAMETERS.get(parameter.name)
        try:
            reason = (spec.check(parameter.name, parameter.value)
                      if spec and spec.check else None)
        except (TypeError, ValueError) as error:
            reason = f'{parameter.name} has an unusable value {parameter.value!r}: {error}'
        if reason:
            return reason
    # budgets and budget_names must fit together, with the values they will have.
    values = {parameter.name: parameter.value for parameter in parameters}
    budgets, names = (values[name] if name in values else
                      node.get_parameter(name).value if node.has_parameter(name) else None
                      for name in ('budgets', 'budget_names'))
    return budget_lists(budgets, names)


def read_settings(node: Node) -> Settings:
    """Return the settings of a node's current parameter values."""
    values = {}
    for name in SETTING_NAMES:
        value = node.get_parameter(name).value
        values[name] = tuple(value or ()) if PARAMETERS[name].array else value
    return Settings(**values)


def markdown_table() -> str:
    """
    Return the parameters as a Markdown table: name, type, default, constraints, meaning.

    Returns
    -------
    str
        The table, one row per parameter in the order of :data:`PARAMETERS`, ending with a
        newline; the README holds it between its ``parameters`` markers.

    """
    rows = ['| parameter | type | default | constraints | description |',
            '|---|---|---|---|---|']
    for name, spec in PARAMETERS.items():
        constraints = spec.constraints + ('; read only' if spec.read_only else '')
        cells = [f'`{name}`', _type_name(spec), f'`{parameter_text(spec.default)}`', constraints,
                 spec.description]
        rows.append('| ' + ' | '.join(cell.replace('|', '\\|') for cell in cells) + ' |')
    return '\n'.join(rows) + '\n'


def _type_name(spec: Spec) -> str:
    """Return the ROS parameter type of a spec, e.g. 'double' or 'string[]'."""
    if spec.array is not None:
        return {Parameter.Type.DOUBLE_ARRAY: 'double[]',
                Parameter.Type.STRING_ARRAY: 'string[]'}[spec.array]
    return {bool: 'bool', int: 'integer', float: 'double', str: 'string'}[type(spec.default)]


def parameter_text(value: object) -> str:
    """
    Return a parameter value as YAML that every reader takes back with its type.

    Parameters
    ----------
    value : bool, int, float, str or tuple
        A default of :data:`PARAMETERS`.

    Returns
    -------
    str
        ``true``/``false``, an integer, a float with a point (YAML 1.1 reads ``1e-06`` as a
        string, ``1.0e-06`` as a float), a string, or a ``[...]`` list of these.

    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, tuple):
        return '[' + ', '.join(map(parameter_text, value)) + ']'
    if isinstance(value, float):
        mantissa, _, exponent = repr(value).partition('e')
        if '.' not in mantissa:
            mantissa += '.0'
        return mantissa + ('e' + exponent if exponent else '')
    return str(value)
