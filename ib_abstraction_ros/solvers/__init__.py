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
Solvers of the information-bottleneck tree problem.

:func:`solve` runs any of :data:`METHODS` on a :class:`~ib_abstraction_ros.quadtree.QuadTree`
with a budget in one of the problem's three forms (rate D, relevance D_hat, or leaves
max_leaves) and returns an :class:`Abstraction`, checked exactly and made minimal. One module
per concern:

- ``problem``: the forms and their budgets, :func:`leaf_costs`, :func:`informative_core`;
- ``abstraction``: :class:`Abstraction`, and how a solver's tree becomes one;
- ``milp``: :func:`solve_milp`, the tree knapsack on the core with HiGHS where it runs out,
  and :func:`solve_core_highs`, HiGHS alone on the core;
- ``highs``: the scaled HiGHS model of the tree problem;
- ``baselines``: :func:`qtree_search` and :func:`convex_relaxation`;
- ``greedy``: :func:`greedy_tree`;
- ``methods``: :data:`METHODS` and :func:`solve`;
- ``stability``: stable leaves, the last tree kept while it stays within a loss of the optimum;
- ``tree_knapsack``: the exact combinatorial solver.
"""

from .abstraction import Abstraction, StabilityReport
from .baselines import convex_relaxation, qtree_search
from .greedy import greedy_tree
from .methods import METHODS, solve
from .milp import solve_core_highs, solve_milp
from .problem import Core, informative_core, leaf_costs
from .stability import leaves_changed

__all__ = [
    'Abstraction',
    'Core',
    'METHODS',
    'convex_relaxation',
    'greedy_tree',
    'informative_core',
    'leaf_costs',
    'leaves_changed',
    'qtree_search',
    'solve',
    'solve_core_highs',
    'solve_milp',
    'StabilityReport',
]
