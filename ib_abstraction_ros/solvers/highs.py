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

"""The tree problem as a HiGHS model, scaled, and its solve with tight tolerances."""

import math

import highspy
import numpy as np

from ..errors import SolverError

__all__ = ['precedence_model', 'run_highs']

_STATUS = {
    highspy.HighsModelStatus.kOptimal: 'optimal',
    highspy.HighsModelStatus.kTimeLimit: 'time_limit',
    highspy.HighsModelStatus.kInterrupt: 'interrupted',
    highspy.HighsModelStatus.kInfeasible: 'infeasible',
}


def precedence_model(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray, form: str,
                     bound: float, integral: bool) -> tuple[tuple, float]:
    """
    Return the arguments of ``Highs.passModel`` for the scaled tree model, and its scale.

    Row 0 is the budget row divided by its bound; rows 1.. are z_child - z_parent <= 0. The
    objective is divided by its total, the returned scale, which turns it back into nats.
    """
    if form == 'rate':
        scale = math.fsum(gain)
        budget, objective = cost / bound, gain / scale
    else:
        scale = math.fsum(cost)
        budget, objective = gain / bound, cost / scale
    n = parent.size
    children = np.flatnonzero(parent >= 0)
    num_rows = 1 + children.size
    starts = np.concatenate([[0, n], n + 2 * np.arange(1, children.size + 1)])
    index = np.empty(n + 2 * children.size, dtype=np.int32)
    value = np.empty(n + 2 * children.size)
    index[:n] = np.arange(n)
    value[:n] = budget
    index[n::2] = children
    index[n + 1::2] = parent[children]
    value[n::2] = 1.0
    value[n + 1::2] = -1.0
    inf = highspy.kHighsInf
    if form == 'rate':
        row_lower = np.concatenate([[-inf], np.full(children.size, -inf)])
        row_upper = np.concatenate([[1.0], np.zeros(children.size)])
        sense = highspy.ObjSense.kMaximize
    else:
        row_lower = np.concatenate([[1.0], np.full(children.size, -inf)])
        row_upper = np.concatenate([[inf], np.zeros(children.size)])
        sense = highspy.ObjSense.kMinimize
    integrality = np.full(n, 1 if integral else 0, dtype=np.int32)
    return (n, num_rows, index.size, highspy.MatrixFormat.kRowwise, sense, 0.0,
            objective, np.zeros(n), np.ones(n), row_lower, row_upper,
            starts.astype(np.int32), index, value, integrality), scale


def run_highs(model: tuple, *, time_limit: float, mip_rel_gap: float,
              warm_start: np.ndarray | None = None) -> tuple:
    """Solve a model with tight tolerances; return (status, x, objective, bound)."""
    # The bare binding: highspy.Highs() prints a banner to stdout when it is constructed.
    highs = highspy._core._Highs()
    highs.setOptionValue('output_flag', False)
    highs.setOptionValue('time_limit', float(time_limit))
    highs.setOptionValue('mip_rel_gap', float(mip_rel_gap))
    highs.setOptionValue('mip_abs_gap', 0.0)
    # HiGHS's smallest tolerances: deep nodes' scaled gains are far below the defaults.
    for tolerance in ('mip_feasibility_tolerance', 'primal_feasibility_tolerance',
                      'dual_feasibility_tolerance'):
        highs.setOptionValue(tolerance, 1e-10)
    highs.setOptionValue('small_matrix_value', 1e-12)
    status = highs.passModel(*model)
    if status == highspy.HighsStatus.kError:
        raise SolverError('HiGHS rejected the model')
    if warm_start is not None:
        solution = highspy.HighsSolution()
        solution.col_value = warm_start.astype(np.float64).tolist()
        highs.setSolution(solution)
    highs.run()
    model_status = highs.getModelStatus()
    info = highs.getInfo()
    has_solution = info.primal_solution_status == 2
    x = np.asarray(highs.getSolution().col_value) if has_solution else None
    integral = model[-1].any()
    bound = info.mip_dual_bound if integral else info.objective_function_value
    objective = info.objective_function_value if has_solution else None
    return _STATUS.get(model_status, model_status.name), x, objective, bound
