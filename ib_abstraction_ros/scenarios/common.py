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
What the scenarios share: the occupancy values, the cell side and the checks of arguments.

Every check raises :class:`~ib_abstraction_ros.errors.InputError` naming the bad value.
"""

import math
from numbers import Integral
from numbers import Real

from ..errors import InputError

__all__ = [
    'FREE',
    'OCCUPIED',
    'SCENARIO_RESOLUTION',
    'UNKNOWN',
    'checked_count',
    'checked_resolution',
    'checked_seed',
    'grid_shape',
]

UNKNOWN = -1
FREE = 0
OCCUPIED = 100

# Side of a cell of a scenario frame, in metres.
SCENARIO_RESOLUTION = 0.05


def grid_shape(size: int | tuple[int, int]) -> tuple[int, int]:
    """
    Check a scenario size and return it as (height, width).

    Parameters
    ----------
    size : int or tuple of int
        Side length of a square map, or (height, width).

    Returns
    -------
    tuple of int
        (height, width).

    Raises
    ------
    InputError
        If a side is not an integer of at least 1.

    """
    sides = size if isinstance(size, tuple) and len(size) == 2 else (size, size)
    if not all(isinstance(side, Integral) and not isinstance(side, bool) and side >= 1
               for side in sides):
        raise InputError(f'size must be an integer of at least 1 or a (height, width) pair '
                         f'of them, not {size!r}.')
    return int(sides[0]), int(sides[1])


def checked_seed(seed: int) -> int:
    """Check a scenario seed: an integer of at least 0."""
    return _checked_integer('seed', seed, 0)


def checked_count(count: int) -> int:
    """Check a frame count: an integer of at least 1."""
    return _checked_integer('count', count, 1)


def _checked_integer(name: str, value: int, minimum: int) -> int:
    """
    Check an integer argument that has a lower bound.

    Parameters
    ----------
    name : str
        The argument's name, for the error message.
    value : int
        Its value.
    minimum : int
        The least value it may take.

    Returns
    -------
    int
        The value, as an int.

    Raises
    ------
    InputError
        If it is not an integer (a bool is not) of at least ``minimum``.

    """
    if not isinstance(value, Integral) or isinstance(value, bool) or value < minimum:
        raise InputError(f'{name} must be an integer of at least {minimum}, not {value!r}.')
    return int(value)


def checked_resolution(resolution: float) -> float:
    """
    Check a cell side.

    Parameters
    ----------
    resolution : float
        The side in metres.

    Returns
    -------
    float
        The side, as a float.

    Raises
    ------
    InputError
        If it is not a positive finite number.

    """
    if isinstance(resolution, bool) or not isinstance(resolution, Real) \
            or not math.isfinite(resolution) or resolution <= 0.0:
        raise InputError(f'resolution must be a positive finite number, not {resolution!r}.')
    return float(resolution)
