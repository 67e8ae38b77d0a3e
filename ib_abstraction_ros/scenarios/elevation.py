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
The ``terrain`` scenario: a smooth elevation-like field, every cell known.

The field is drawn in map-relative units, so a seed gives the same landscape at every size.
"""

import numpy as np

from .common import checked_seed, grid_shape, OCCUPIED

__all__ = ['terrain']

# Terrain: Gaussian bumps of random sign, centre and width, in map-relative units.
_TERRAIN_BUMPS = 96
_TERRAIN_WIDTHS = (0.02, 0.25)
_SEA_FRACTION = 0.25
_PLATEAU_FRACTION = 0.12
_QUANTILE_SAMPLES = 512


def terrain(size: int | tuple[int, int] = 128, seed: int = 0) -> np.ndarray:
    """
    Make a smooth elevation-like occupancy field, every cell known.

    The field is a sum of Gaussian bumps of random sign, centre and width. Its lowest quarter
    is flattened to 0 (sea level) and its highest eighth to 100 (plateaus), so it has large
    uniform regions next to smooth slopes, like the paper's 128 x 128 elevation example.

    Parameters
    ----------
    size : int or tuple of int
        Side length of a square map, or (height, width); each at least 1.
    seed : int
        Seed of the random layout, at least 0.

    Returns
    -------
    numpy.ndarray
        ``int8`` array of shape (height, width) with values in 0..100.

    Raises
    ------
    InputError
        If the size or seed is invalid.

    """
    height, width = grid_shape(size)
    rng = np.random.default_rng(checked_seed(seed))
    centres = rng.uniform(-0.1, 1.1, size=(_TERRAIN_BUMPS, 2))
    widths = np.exp(rng.uniform(*np.log(_TERRAIN_WIDTHS), size=_TERRAIN_BUMPS))
    amplitudes = rng.normal(0.0, 1.0, size=_TERRAIN_BUMPS) * widths
    rows = (np.arange(height) + 0.5) / height
    cols = (np.arange(width) + 0.5) / width
    row_factors = np.exp(-0.5 * ((rows[:, np.newaxis] - centres[:, 1]) / widths) ** 2)
    col_factors = np.exp(-0.5 * ((cols[:, np.newaxis] - centres[:, 0]) / widths) ** 2)
    # A sum of separable bumps is one matrix product: (H, K) @ (K, W).
    field = (row_factors * amplitudes) @ col_factors.T
    row_step = -(-height // _QUANTILE_SAMPLES)
    col_step = -(-width // _QUANTILE_SAMPLES)
    sea, summit = np.quantile(
        field[::row_step, ::col_step], [_SEA_FRACTION, 1.0 - _PLATEAU_FRACTION])
    span = max(summit - sea, np.finfo(float).tiny)
    scaled = np.clip((field - sea) / span, 0.0, 1.0)
    return np.rint(scaled * OCCUPIED).astype(np.int8)
