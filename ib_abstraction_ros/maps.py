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
Occupancy maps: map_server files and occupancy-to-probability conversion.

:func:`load_map` reads a map_server map (a YAML file naming a PGM or PNG image) the way
nav2's ``map_io`` does since navigation2 1.3.7 (Jazzy; the Eigen loader of #5071), and
:func:`save_map` writes one that :func:`load_map` reads back.
Arrays follow the ``nav_msgs/OccupancyGrid`` convention: ``int8`` values in -1..100
(-1 unknown, 0 free, 100 occupied), row index = y, so row 0 is the bottom of the map.
:func:`occupancy_to_probability` turns such an array into the occupancy probabilities and the
cell prior of the information-bottleneck problem.
"""

from dataclasses import dataclass
import math
from numbers import Integral
from numbers import Real
from pathlib import Path
import re

import numpy as np
from PIL import Image
import yaml

from .errors import InputError
from .errors import MapFileError

__all__ = [
    'MAP_MODES',
    'MapData',
    'UNKNOWN_POLICIES',
    'load_map',
    'occupancy_to_probability',
    'save_map',
]

UNKNOWN_POLICIES = ('probability', 'ignore')
MAP_MODES = ('trinary', 'scale', 'raw')

# nav2's map_io (navigation2 1.3.7 and later, #5071) reads a pixel as one 8-bit gray level:
# colour by the luma 0.299 R + 0.587 G + 0.114 B rounded down (weights in thousandths here, so
# the sum is exact), a 16-bit level by integer division by 257, as GraphicsMagick scales.
_LUMA_WEIGHTS = np.array([299, 587, 114], dtype=np.int64)
_LUMA_SCALE = 1000
_SIXTEEN_TO_EIGHT = 257
_OPAQUE = 255
_SIXTEEN_BIT_MODES = ('I;16', 'I;16L', 'I;16B', 'I;16N', 'I')
# A number as yaml-cpp reads a quoted scalar: decimal, with an optional exponent.
_NUMBER_TEXT = re.compile(r'[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?')
_INTEGER_TEXT = re.compile(r'[-+]?[0-9]+')
# The words yaml-cpp reads as a boolean.
_BOOLEAN_WORDS = {word: value for value, words in ((True, ('y', 'yes', 'true', 'on')),
                                                   (False, ('n', 'no', 'false', 'off')))
                  for base in words for word in (base, base.capitalize(), base.upper())}

# Trinary pixels written by map_saver, and the thresholds that read them back unchanged:
# 1 - 205 / 255 = 0.196078... lies between free_thresh and occupied_thresh, so 205 is unknown.
_FREE_PIXEL = 254
_OCCUPIED_PIXEL = 0
_UNKNOWN_PIXEL = 205
_SAVE_FREE_THRESH = 0.196
_SAVE_OCCUPIED_THRESH = 0.65
_SAVE_MODES = ('trinary', 'raw')


@dataclass(frozen=True, eq=False)
class MapData:
    """
    An occupancy grid with its placement in the world.

    Attributes
    ----------
    occupancy : numpy.ndarray
        ``int8`` array of shape (H, W) with values in -1..100 (-1 unknown); row index = y,
        row 0 at the map's lowest y, as in ``nav_msgs/OccupancyGrid``.
    resolution : float
        Side of a cell in metres, positive.
    origin : tuple of float
        (x, y, yaw) of the lower-left corner of cell (0, 0) in the map frame, metres and
        radians.
    source : str
        Where the map came from: a file path or a short description.

    Notes
    -----
    The constructor checks every field and converts ``occupancy`` to ``int8`` and ``origin``
    to a tuple of floats; it raises :class:`~ib_abstraction_ros.errors.InputError` on a bad
    field. Instances compare by identity.

    """

    occupancy: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    source: str = ''

    def __post_init__(self) -> None:
        """Check the fields and store them in their canonical types."""
        occupancy = _checked_occupancy(self.occupancy)
        if isinstance(self.resolution, bool) or not isinstance(self.resolution, Real):
            raise InputError(f'resolution must be a number, not {self.resolution!r}.')
        resolution = float(self.resolution)
        if not math.isfinite(resolution) or resolution <= 0.0:
            raise InputError(f'resolution must be a positive finite number, not {resolution}.')
        if not _is_number_sequence(self.origin) or len(self.origin) != 3 \
                or not all(math.isfinite(float(value)) for value in self.origin):
            raise InputError(f'origin must be three finite numbers (x, y, yaw), not '
                             f'{self.origin!r}.')
        object.__setattr__(self, 'occupancy', occupancy.astype(np.int8, copy=False))
        object.__setattr__(self, 'resolution', resolution)
        object.__setattr__(self, 'origin', tuple(float(value) for value in self.origin))
        object.__setattr__(self, 'source', str(self.source))


def load_map(yaml_path: str | Path) -> MapData:
    """
    Read a map_server map as nav2's ``map_io`` does (navigation2 1.3.7 and later).

    The YAML file gives ``image`` (a PGM or PNG path, relative to the YAML file's folder unless
    absolute), ``resolution``, ``origin`` [x, y, yaw], ``negate``, ``occupied_thresh``,
    ``free_thresh`` and optionally ``mode`` (``trinary``, the default, ``scale`` or ``raw``).
    As with nav2's yaml-cpp, a number may be quoted (``resolution: "0.1"``) and ``negate``
    is an integer or a boolean word (``true``, ``yes``, ``on`` and their negations).
    A pixel's gray level g is its luma ``floor(0.299 R + 0.587 G + 0.114 B)`` on 0..255
    (its value for a gray image; a 16-bit level is divided by 257, rounded down). Then, per
    mode, with the occupancy ``p = 1 - g / 255`` (``g / 255`` when ``negate`` is set) in
    float32, as nav2 computes it:

    - trinary: p >= occupied_thresh gives 100, p <= free_thresh gives 0, anything else -1;
    - scale: the same, and in between ``round(100 (p - free) / (occupied - free))``, half
      away from zero, in float32;
    - trinary and scale: a pixel whose alpha is below 255 gives -1;
    - raw: g if it lies in 0..100, else -1 (``negate`` and alpha are ignored).

    The image's top row is the map's highest y, so rows are flipped.

    Parameters
    ----------
    yaml_path : str or pathlib.Path
        The map's YAML file; a leading ``~/`` is expanded.

    Returns
    -------
    MapData
        The occupancy grid, resolution and origin; ``source`` is the YAML path.

    Raises
    ------
    MapFileError
        If a file is missing or unreadable, the YAML is malformed, a key is missing or has a
        bad value (resolution <= 0, or thresholds outside 0 <= free_thresh < occupied_thresh
        <= 1, among others), the mode is unknown or the image cannot be decoded.

    """
    path = Path(yaml_path).expanduser()
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as error:
        raise MapFileError(f'Map file {path} cannot be read: {_reason(error)}.') from error
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise MapFileError(f'Map file {path} is not valid YAML: '
                           f'{" ".join(str(error).split())}.') from error
    if not isinstance(document, dict):
        raise MapFileError(f'Map file {path} must hold a YAML mapping of map keys.')
    image_name = _yaml_value(document, 'image', path)
    if not isinstance(image_name, str) or not image_name:
        raise MapFileError(f'Map file {path}: image must be a non-empty file name.')
    resolution = _yaml_number(document, 'resolution', path)
    if resolution <= 0.0:
        raise MapFileError(f'Map file {path}: resolution must be positive, not {resolution}.')
    origin = _yaml_value(document, 'origin', path)
    origin_values = [_number(value) for value in origin] if isinstance(origin, list) else []
    if len(origin_values) != 3 or None in origin_values:
        raise MapFileError(f'Map file {path}: origin must be a list of three numbers '
                           f'[x, y, yaw], not {origin!r}.')
    negate = _flag(_yaml_value(document, 'negate', path))
    if negate is None:
        raise MapFileError(f'Map file {path}: negate must be 0, 1, true or false, '
                           f'not {document["negate"]!r}.')
    occupied_thresh = _yaml_number(document, 'occupied_thresh', path)
    free_thresh = _yaml_number(document, 'free_thresh', path)
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise MapFileError(f'Map file {path}: the thresholds must satisfy 0 <= free_thresh '
                           f'< occupied_thresh <= 1, not free_thresh {free_thresh} and '
                           f'occupied_thresh {occupied_thresh}.')
    mode = document.get('mode', 'trinary')
    if not isinstance(mode, str) or mode.lower() not in MAP_MODES:
        raise MapFileError(f'Map file {path}: mode must be one of {", ".join(MAP_MODES)}, '
                           f'not {mode!r}.')
    image_path = Path(image_name)
    if not image_path.is_absolute():
        image_path = path.parent / image_path
    gray, alpha = _read_image(image_path, path)
    occupancy = _occupancy_from_gray(
        gray, alpha, mode.lower(), negate, occupied_thresh, free_thresh)
    return MapData(
        occupancy=occupancy[::-1].copy(),
        resolution=resolution,
        origin=origin_values,
        source=str(path),
    )


def save_map(yaml_path: str | Path, map_data: MapData, mode: str = 'trinary') -> Path:
    """
    Write a map as a map_server YAML file and a PGM image beside it.

    The image is named after the YAML file with the suffix ``.pgm``. In ``trinary`` mode the
    pixels are map_saver's: 254 free, 0 occupied, 205 unknown; a value in 1..99 is free up to
    20, occupied from 65, unknown between (map_saver's rule for thresholds 0.196 and 0.65,
    which the YAML file records). A map whose values are only -1, 0 and 100 therefore reads
    back unchanged. In ``raw`` mode each value v in 0..100 is the gray level v and unknown
    is 255, so any map reads back unchanged.

    Parameters
    ----------
    yaml_path : str or pathlib.Path
        The YAML file to write; its folder must exist.
    map_data : MapData
        The map to save.
    mode : str
        ``'trinary'`` (default) or ``'raw'``.

    Returns
    -------
    pathlib.Path
        The path of the image written.

    Raises
    ------
    InputError
        If ``map_data`` is not a :class:`MapData` or ``mode`` is not supported.
    MapFileError
        If a file cannot be written.

    """
    if not isinstance(map_data, MapData):
        raise InputError(f'map_data must be a MapData, not {type(map_data).__name__}.')
    if mode not in _SAVE_MODES:
        raise InputError(f'mode must be one of {", ".join(_SAVE_MODES)}, not {mode!r}.')
    path = Path(yaml_path).expanduser()
    image_path = path.with_suffix('.pgm')
    occupancy = map_data.occupancy
    if mode == 'trinary':
        pixels = np.full(occupancy.shape, _UNKNOWN_PIXEL, dtype=np.uint8)
        free_limit = round(_SAVE_FREE_THRESH * 100.0)
        occupied_limit = round(_SAVE_OCCUPIED_THRESH * 100.0)
        pixels[(occupancy >= 0) & (occupancy <= free_limit)] = _FREE_PIXEL
        pixels[occupancy >= occupied_limit] = _OCCUPIED_PIXEL
    else:
        pixels = np.where(occupancy < 0, 255, occupancy).astype(np.uint8)
    document = {
        'image': image_path.name,
        'mode': mode,
        'resolution': map_data.resolution,
        'origin': list(map_data.origin),
        'negate': 0,
        'occupied_thresh': _SAVE_OCCUPIED_THRESH,
        'free_thresh': _SAVE_FREE_THRESH,
    }
    try:
        Image.fromarray(np.ascontiguousarray(pixels[::-1]), mode='L').save(
            image_path, format='PPM')
        path.write_text(
            yaml.safe_dump(document, sort_keys=False, default_flow_style=None),
            encoding='utf-8')
    except OSError as error:
        raise MapFileError(f'Map file {path} cannot be written: {_reason(error)}.') from error
    return image_path


def occupancy_to_probability(
    occupancy: np.ndarray,
    unknown_policy: str = 'probability',
    unknown_probability: float = 0.5,
) -> tuple[np.ndarray, np.ndarray | None]:
    """
    Turn occupancy values into occupancy probabilities and a cell prior.

    A known cell's probability of being occupied is its value / 100. Unknown cells (-1) are
    handled by ``unknown_policy``:

    - ``'probability'``: an unknown cell is occupied with ``unknown_probability``, and every
      cell is equally likely (the prior is uniform, returned as ``None``);
    - ``'ignore'``: unknown cells get prior 0 and known cells share a uniform prior; their
      probability is set to 0.5, which then carries no weight.

    Parameters
    ----------
    occupancy : numpy.ndarray
        Integer array of shape (H, W) with values in -1..100.
    unknown_policy : str
        ``'probability'`` (default) or ``'ignore'``.
    unknown_probability : float
        Occupancy probability of an unknown cell under the ``'probability'`` policy, in
        [0, 1].

    Returns
    -------
    p_occupied : numpy.ndarray
        ``float64`` array of shape (H, W): the probability that each cell is occupied.
    prior : numpy.ndarray or None
        ``None`` for a uniform prior, else a ``float64`` array of shape (H, W) summing to 1.

    Raises
    ------
    InputError
        If the array is not 2-D integer data in -1..100, the policy is unknown,
        ``unknown_probability`` is not in [0, 1], or every cell is unknown under
        ``'ignore'``.

    """
    if not isinstance(unknown_policy, str) or unknown_policy not in UNKNOWN_POLICIES:
        raise InputError(f'unknown_policy must be one of {", ".join(UNKNOWN_POLICIES)}, '
                         f'not {unknown_policy!r}.')
    if isinstance(unknown_probability, bool) or not isinstance(unknown_probability, Real) \
            or not 0.0 <= float(unknown_probability) <= 1.0:
        raise InputError(f'unknown_probability must be a number in [0, 1], '
                         f'not {unknown_probability!r}.')
    values = _checked_occupancy(occupancy)
    unknown = values == -1
    p_occupied = values.astype(np.float64) / 100.0
    if unknown_policy == 'probability':
        p_occupied[unknown] = float(unknown_probability)
        return p_occupied, None
    known_count = values.size - int(np.count_nonzero(unknown))
    if known_count == 0:
        raise InputError('Every cell is unknown, so the ignore policy leaves no cell with '
                         'prior weight.')
    p_occupied[unknown] = 0.5
    prior = np.where(unknown, 0.0, 1.0 / known_count)
    return p_occupied, prior


def _checked_occupancy(occupancy: np.ndarray) -> np.ndarray:
    """
    Check that an array is a non-empty 2-D integer occupancy grid in -1..100.

    Parameters
    ----------
    occupancy : numpy.ndarray
        The array to check (anything :func:`numpy.asarray` accepts).

    Returns
    -------
    numpy.ndarray
        The array, not copied when already an array.

    Raises
    ------
    InputError
        If it is not 2-D, is empty, is not of an integer type or has values outside -1..100.

    """
    values = np.asarray(occupancy)
    if values.ndim != 2:
        raise InputError(f'occupancy must be a 2-D array, not one of shape {values.shape}.')
    if values.size == 0:
        raise InputError(f'occupancy must have at least one cell, not shape {values.shape}.')
    if values.dtype == np.bool_ or not np.issubdtype(values.dtype, np.integer):
        raise InputError(f'occupancy must hold integers, not {values.dtype} values.')
    bad = (values < -1) | (values > 100)
    bad_count = int(np.count_nonzero(bad))
    if bad_count:
        first_bad = int(values[bad][0])
        raise InputError(f'occupancy values must lie in -1..100, but {bad_count} cell(s) do '
                         f'not, for example the value {first_bad}.')
    return values


def _read_image(image_path: Path, yaml_path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """
    Read an image's pixels as nav2's 8-bit gray levels and alpha.

    Parameters
    ----------
    image_path : pathlib.Path
        The image file.
    yaml_path : pathlib.Path
        The map's YAML file, named in error messages.

    Returns
    -------
    gray : numpy.ndarray
        ``int64`` array (H, W) of gray levels on 0..255: the luma of a colour pixel,
        rounded down.
    alpha : numpy.ndarray or None
        ``int64`` array (H, W) of opacity on 0..255 (255 opaque), or ``None`` when the image
        has no alpha channel.

    Raises
    ------
    MapFileError
        If the image is missing, unreadable or not a 2-D image with at least one pixel.

    """
    try:
        with Image.open(image_path) as image:
            image.load()
            if image.mode == 'L' and 'transparency' in image.info:
                image = image.convert('LA')
            elif image.mode in ('P', 'RGB') and 'transparency' in image.info:
                image = image.convert('RGBA')
            elif image.mode in ('PA', 'La', 'RGBa'):
                image = image.convert('RGBA')
            elif image.mode == '1':
                image = image.convert('L')
            elif image.mode not in ('L', 'LA', 'RGB', 'RGBA') + _SIXTEEN_BIT_MODES:
                image = image.convert('RGB')
            mode = image.mode
            pixels = np.asarray(image).astype(np.int64)
    except ValueError as error:
        # Pillow's parsers say what they choked on, not that the file is malformed.
        raise MapFileError(f'Map image {image_path} named by map file {yaml_path} cannot be '
                           f'read: its header or pixel data is malformed ({_reason(error)}).'
                           ) from error
    except (OSError, Image.DecompressionBombError) as error:
        raise MapFileError(f'Map image {image_path} named by map file {yaml_path} cannot be '
                           f'read: {_reason(error)}.') from error
    if pixels.size == 0:
        raise MapFileError(f'Map image {image_path} named by map file {yaml_path} has no '
                           f'pixels.')
    if mode in _SIXTEEN_BIT_MODES:
        return np.clip(pixels, 0, 65535) // _SIXTEEN_TO_EIGHT, None
    if pixels.ndim == 2:
        return pixels, None
    alpha = pixels[:, :, -1] if mode in ('LA', 'RGBA') else None
    if mode in ('L', 'LA'):
        return pixels[:, :, 0], alpha
    return (pixels[:, :, :3] @ _LUMA_WEIGHTS) // _LUMA_SCALE, alpha


def _occupancy_from_gray(
    gray: np.ndarray,
    alpha: np.ndarray | None,
    mode: str,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
) -> np.ndarray:
    """
    Apply map_io's per-pixel rule to an image, keeping the image's row order.

    Parameters
    ----------
    gray : numpy.ndarray
        Gray levels (H, W) on 0..255, as :func:`_read_image` returns them.
    alpha : numpy.ndarray or None
        Opacity (H, W) on 0..255, or ``None``.
    mode : str
        ``'trinary'``, ``'scale'`` or ``'raw'``.
    negate : bool
        Whether dark pixels are free.
    occupied_thresh : float
        Occupancy from which a cell is occupied.
    free_thresh : float
        Occupancy up to which a cell is free.

    Returns
    -------
    numpy.ndarray
        ``int8`` occupancy (H, W), image row order (row 0 is the top).

    """
    if mode == 'raw':
        return np.where(gray <= 100, gray, -1).astype(np.int8)
    # map_io works in float32, thresholds included, as Eigen casts them to the array's type.
    shade = gray.astype(np.float32) / np.float32(255.0)
    occ = shade if negate else np.float32(1.0) - shade
    occupied, free = np.float32(occupied_thresh), np.float32(free_thresh)
    cells = np.where(occ <= free, 0, np.where(occ >= occupied, 100, -1))
    if mode == 'scale':
        scaled = (occ - free) / np.float32(occupied_thresh - free_thresh) * np.float32(100.0)
        whole = np.floor(scaled)
        rounded = np.where(scaled - whole >= np.float32(0.5), whole + 1, whole)
        cells = np.where((occ > free) & (occ < occupied), rounded, cells)
    if alpha is not None:
        cells = np.where(alpha < _OPAQUE, -1, cells)
    return cells.astype(np.int8)


def _yaml_value(document: dict, key: str, path: Path) -> object:
    """
    Return a required key of a map YAML document.

    Parameters
    ----------
    document : dict
        The parsed YAML file.
    key : str
        The key.
    path : pathlib.Path
        The YAML file, named in the error message.

    Returns
    -------
    object
        The key's value.

    Raises
    ------
    MapFileError
        If the key is missing.

    """
    if key not in document:
        raise MapFileError(f'Map file {path} lacks the required key {key!r}.')
    return document[key]


def _yaml_number(document: dict, key: str, path: Path) -> float:
    """
    Return a required finite number of a map YAML document.

    Parameters
    ----------
    document : dict
        The parsed YAML file.
    key : str
        The key.
    path : pathlib.Path
        The YAML file, named in the error message.

    Returns
    -------
    float
        The key's value.

    Raises
    ------
    MapFileError
        If the key is missing or its value is not a finite number.

    """
    value = _number(_yaml_value(document, key, path))
    if value is None:
        raise MapFileError(f'Map file {path}: {key} must be a finite number, '
                           f'not {document[key]!r}.')
    return value


def _number(value: object) -> float | None:
    """
    Read a finite number as yaml-cpp does: a YAML number, or one in quotes.

    Parameters
    ----------
    value : object
        A parsed YAML value.

    Returns
    -------
    float or None
        The number, or None if the value is not a finite number (booleans are not).

    """
    if isinstance(value, str) and _NUMBER_TEXT.fullmatch(value.strip()):
        value = float(value)
    return float(value) if _is_finite_number(value) else None


def _flag(value: object) -> bool | None:
    """
    Read ``negate`` as nav2 does: an integer (nonzero is set), else a boolean word.

    Parameters
    ----------
    value : object
        A parsed YAML value.

    Returns
    -------
    bool or None
        Whether the flag is set, or None if the value is neither.

    """
    if isinstance(value, str):
        text = value.strip()
        if _INTEGER_TEXT.fullmatch(text):
            return int(text) != 0
        return _BOOLEAN_WORDS.get(text)
    return bool(value) if isinstance(value, Integral) else None


def _is_finite_number(value: object) -> bool:
    """
    Tell whether a value is a finite real number (booleans are not).

    Parameters
    ----------
    value : object
        The value.

    Returns
    -------
    bool
        Whether it is an int or float other than bool, and finite.

    """
    return isinstance(value, Real) and not isinstance(value, bool) \
        and math.isfinite(float(value))


def _is_number_sequence(value: object) -> bool:
    """
    Tell whether a value is a list, tuple or array of real numbers.

    Parameters
    ----------
    value : object
        The value.

    Returns
    -------
    bool
        Whether every element is a real number other than bool.

    """
    if isinstance(value, np.ndarray):
        return value.ndim == 1 and (np.issubdtype(value.dtype, np.integer)
                                    or np.issubdtype(value.dtype, np.floating))
    return isinstance(value, (list, tuple)) and all(
        isinstance(item, Real) and not isinstance(item, bool) for item in value)


def _reason(error: BaseException) -> str:
    """
    Describe an exception in a few words for an error message.

    Parameters
    ----------
    error : BaseException
        The exception.

    Returns
    -------
    str
        Its ``strerror`` for an OS error, else its message, without a trailing period.

    """
    text = getattr(error, 'strerror', None) or str(error) or type(error).__name__
    return ' '.join(text.split()).rstrip('.')
