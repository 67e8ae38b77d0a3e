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


"""The checks of a tree knapsack's input arrays, each naming what is wrong."""

import numpy as np

from .levels import Tree
from .tuning import Tuning
from ...errors import InputError

# Negative costs or gains of at most this relative size are rounding noise, read as 0.
_NOISE = 1e-9


def checked_workers(workers: int) -> int:
    """Return the number of worker processes asked for, an integer >= 1."""
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise InputError(f'workers must be an integer >= 1, not {workers!r}')
    return int(workers)


def as_mask(values: np.ndarray, n: int) -> np.ndarray:
    """Return values as a boolean vector of length n, or raise InputError."""
    mask = np.asarray(values)
    if mask.dtype != bool or mask.shape != (n,):
        raise InputError(f'start must be a boolean vector with one entry per node ({n})')
    return mask


def _as_vector(values: np.ndarray, name: str, n: int) -> np.ndarray:
    """Return values as a float64 vector of length n, or raise InputError."""
    try:
        vector = np.array(values, dtype=np.float64).reshape(-1) + 0.0
    except (TypeError, ValueError) as error:
        raise InputError(f'{name} must be an array of numbers: {error}') from None
    if np.ndim(values) != 1 or vector.size != n:
        raise InputError(f'{name} must be a vector with one entry per node ({n})')
    if not np.all(np.isfinite(vector)):
        raise InputError(f'{name} must be finite')
    if np.any(vector < -_NOISE * max(1.0, float(np.abs(vector).max()))):
        raise InputError(f'{name} must be non-negative')
    return np.maximum(vector, 0.0) + 0.0


def _as_parent(parent: np.ndarray) -> np.ndarray:
    """Return parent as an int64 preorder parent vector, or raise InputError."""
    try:
        raw = np.asarray(parent)
        checked = raw.astype(np.int64)
    except (TypeError, ValueError) as error:
        raise InputError(f'parent must be an array of integers: {error}') from None
    if raw.ndim != 1 or checked.size == 0:
        raise InputError('parent must be a non-empty vector')
    if not np.array_equal(checked, raw):
        raise InputError('parent must hold integers')
    if (checked[0] != -1 or np.any(checked[1:] < 0)
            or np.any(checked[1:] >= np.arange(1, checked.size))):
        raise InputError('parent must describe a preorder tree: parent[0] = -1 and '
                         '0 <= parent[i] < i')
    return checked


def checked_tree(cost: np.ndarray, gain: np.ndarray, parent: np.ndarray,
                 tuning: Tuning) -> Tree:
    """Return the level structure of checked arrays, or raise InputError naming the fault."""
    checked = _as_parent(parent)
    tree = Tree(_as_vector(cost, 'cost', checked.size), _as_vector(gain, 'gain', checked.size),
                checked, tuning)
    for nodes in tree.levels:
        # The level DP needs the children of a node contiguous in the next level.
        descent = np.flatnonzero(np.diff(checked[nodes]) < 0)
        if descent.size:
            node = int(nodes[descent[0] + 1])
            raise InputError(
                'parent must describe a preorder tree (depth or breadth first): node '
                f'{node} of parent {int(checked[node])} comes after node '
                f'{int(nodes[descent[0]])} of parent {int(checked[nodes[descent[0]]])} '
                'in its level')
    return tree
