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

"""The scenarios by name: :data:`SCENARIOS` and :func:`make_scenario`."""

from collections.abc import Callable

import numpy as np

from .building import floorplan
from .elevation import terrain
from .exploration import slam
from ..errors import InputError

__all__ = ['SCENARIOS', 'checked_name', 'make_scenario']

SCENARIOS: dict[str, Callable[..., np.ndarray]] = {
    'terrain': terrain,
    'floorplan': floorplan,
    'slam': slam,
}


def make_scenario(
    name: str,
    size: int | tuple[int, int] | None = None,
    seed: int = 0,
) -> np.ndarray:
    """
    Make the synthetic map called ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`SCENARIOS`.
    size : int or tuple of int or None
        Side length of a square map, or (height, width); ``None`` takes the scenario's
        default size.
    seed : int
        Seed of the random layout, at least 0.

    Returns
    -------
    numpy.ndarray
        ``int8`` occupancy of the scenario, values in -1..100.

    Raises
    ------
    InputError
        If the name is not a scenario, or the size or seed is invalid.

    """
    checked_name(name)
    if size is None:
        return SCENARIOS[name](seed=seed)
    return SCENARIOS[name](size=size, seed=seed)


def checked_name(name: str) -> str:
    """
    Check a scenario name.

    Parameters
    ----------
    name : str
        The name.

    Returns
    -------
    str
        The name.

    Raises
    ------
    InputError
        If it is not a key of :data:`SCENARIOS`.

    """
    if not isinstance(name, str) or name not in SCENARIOS:
        raise InputError(f'Unknown scenario {name!r}; the scenarios are '
                         f'{", ".join(sorted(SCENARIOS))}.')
    return name
