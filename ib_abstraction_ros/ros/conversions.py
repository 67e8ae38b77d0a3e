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
Conversions between ROS 2 messages and the package's arrays and abstractions.

This module is the one adapter between messages and numpy, in the manner of
``sensor_msgs_py.point_cloud2``: it builds and reads messages but creates no node. Grids
follow ``nav_msgs/OccupancyGrid``: row-major ``int8`` data in -1..100 (-1 unknown), row
index = y, cell (0, 0) at the map origin. A leaf of an abstraction paints
``round(100 p(y=1|t))``, or -1 when every map cell under it is unknown. A tradeoff curve
travels as a ``std_msgs/Float64MultiArray`` of :data:`TRADEOFF_LAYOUT`.
"""

import array
from collections.abc import Mapping
import copy
import hashlib
import math
import struct

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from diagnostic_msgs.msg import KeyValue
from geometry_msgs.msg import Point
from geometry_msgs.msg import PoseStamped
from geometry_msgs.msg import Quaternion
from geometry_msgs.msg import Vector3
from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from nav_msgs.msg import Path
import numpy as np
from std_msgs.msg import ColorRGBA
from std_msgs.msg import Float64MultiArray
from std_msgs.msg import Header
from std_msgs.msg import MultiArrayDimension
from std_msgs.msg import MultiArrayLayout
from visualization_msgs.msg import Marker
from visualization_msgs.msg import MarkerArray

from ..errors import InputError
from ..plane import TRADEOFF_COLUMNS
from ..quadtree import leaf_occupancy
from ..quadtree import Leaves
from ..quadtree import paint_leaves
from ..solvers import Abstraction

__all__ = [
    'BORDER_COLOR',
    'TRADEOFF_LAYOUT',
    'UNKNOWN_COLOR',
    'abstraction_to_markers',
    'abstraction_to_occupancy_grid',
    'array_to_occupancy_grid',
    'diagnostics',
    'plan_to_path',
    'leaves_to_markers',
    'leaves_to_occupancy_grid',
    'map_digest',
    'multiarray_to_tradeoff',
    'occupancy_grid_to_array',
    'tradeoff_to_multiarray',
]

# RGBA of leaves whose cells are all unknown, and of the leaf outlines.
UNKNOWN_COLOR = (0.25, 0.45, 0.85, 1.0)
BORDER_COLOR = (1.0, 0.55, 0.0, 1.0)

# Marker thickness and outline width, in cells.
_CUBE_HEIGHT = 0.01
_LINE_WIDTH = 0.25

# Tolerance on the norm of the map origin's orientation quaternion (RViz uses the same).
_QUATERNION_TOLERANCE = 1e-3

# The labels of the two dimensions of a tradeoff curve's Float64MultiArray: one row per
# point, one column per quantity (I_X and I_Y in nats, the number of leaves on the map).
TRADEOFF_LAYOUT = ('point', ','.join(TRADEOFF_COLUMNS))


def occupancy_grid_to_array(msg: OccupancyGrid) -> np.ndarray:
    """
    Check an occupancy grid message and return its data as an (H, W) array.

    Parameters
    ----------
    msg : nav_msgs.msg.OccupancyGrid
        The map.

    Returns
    -------
    numpy.ndarray
        ``int8`` array of shape (info.height, info.width), a read-only view of ``msg.data``
        (no copy); row index = y.

    Raises
    ------
    InputError
        If the width or height is 0, ``data`` does not hold width x height values, a value
        lies outside -1..100, the resolution is not a positive finite number, the frame id is
        empty, the origin is not finite or its orientation is not a unit quaternion.

    """
    info = msg.info
    width, height = int(info.width), int(info.height)
    if width == 0 or height == 0:
        raise InputError(f'the map is {width} x {height} cells (width x height); both must '
                         'be at least 1')
    if len(msg.data) != width * height:
        raise InputError(f'the map has {len(msg.data)} data values, but width x height is '
                         f'{width} x {height} = {width * height}')
    resolution = float(info.resolution)
    if not math.isfinite(resolution) or resolution <= 0.0:
        raise InputError(f'the map resolution must be a positive finite number of metres, '
                         f'got {resolution!r}')
    if not msg.header.frame_id:
        raise InputError('the map has an empty header.frame_id')
    position, orientation = info.origin.position, info.origin.orientation
    coordinates = (position.x, position.y, position.z)
    quaternion = (orientation.x, orientation.y, orientation.z, orientation.w)
    if not all(math.isfinite(value) for value in coordinates + quaternion):
        raise InputError(f'the map origin must be finite, got position {coordinates} and '
                         f'orientation {quaternion}')
    norm = math.sqrt(math.fsum(value * value for value in quaternion))
    if abs(norm - 1.0) > _QUATERNION_TOLERANCE:
        raise InputError(f'the map origin orientation must be a unit quaternion, got '
                         f'{quaternion} of norm {norm:.6g}')
    data = np.frombuffer(msg.data, dtype=np.int8)
    if data.min() < -1 or data.max() > 100:
        bad = (data < -1) | (data > 100)
        raise InputError(f'occupancy values must lie in -1..100, but {int(bad.sum())} cell(s) '
                         f'do not, e.g. {int(data[bad][0])}')
    data.flags.writeable = False
    return data.reshape(height, width)


def array_to_occupancy_grid(occupancy: np.ndarray, header: Header,
                            info: MapMetaData) -> OccupancyGrid:
    """
    Build an occupancy grid message from an (H, W) array.

    Parameters
    ----------
    occupancy : numpy.ndarray
        Integer array of shape (info.height, info.width) with values in -1..100.
    header : std_msgs.msg.Header
        Copied into the message.
    info : nav_msgs.msg.MapMetaData
        Copied into the message.

    Returns
    -------
    nav_msgs.msg.OccupancyGrid
        The map; ``data`` is filled from the array's bytes in one copy.

    Raises
    ------
    InputError
        If the array is not integer, has another shape or holds values outside -1..100.

    """
    values = np.asarray(occupancy)
    if values.dtype == np.bool_ or not np.issubdtype(values.dtype, np.integer):
        raise InputError(f'occupancy must hold integers, not {values.dtype} values')
    shape = (int(info.height), int(info.width))
    if values.shape != shape:
        raise InputError(f'occupancy has shape {values.shape}, but info gives '
                         f'(height, width) = {shape}')
    if values.size and (values.min() < -1 or values.max() > 100):
        raise InputError('occupancy values must lie in -1..100')
    data = array.array('b')
    data.frombytes(np.ascontiguousarray(values, dtype=np.int8).data)
    return OccupancyGrid(header=copy.deepcopy(header), info=copy.deepcopy(info), data=data)


def abstraction_to_occupancy_grid(abstraction: Abstraction,
                                  source_msg: OccupancyGrid) -> OccupancyGrid:
    """
    Paint an abstraction as an occupancy grid on the grid of its source map.

    Parameters
    ----------
    abstraction : Abstraction
        An abstraction of the map in ``source_msg``.
    source_msg : nav_msgs.msg.OccupancyGrid
        The map it abstracts.

    Returns
    -------
    nav_msgs.msg.OccupancyGrid
        Same header and info as ``source_msg``; each leaf's cells hold
        :func:`~ib_abstraction_ros.quadtree.leaf_occupancy`.

    Raises
    ------
    InputError
        If the source map is invalid or of another shape than the abstraction.

    """
    return leaves_to_occupancy_grid(abstraction.leaves, source_msg)


def leaves_to_occupancy_grid(leaves: Leaves, source_msg: OccupancyGrid) -> OccupancyGrid:
    """
    Paint the leaves of an abstraction as an occupancy grid on its source map's grid.

    Parameters
    ----------
    leaves : Leaves
        The leaves of an abstraction of the map in ``source_msg``.
    source_msg : nav_msgs.msg.OccupancyGrid
        The map they abstract.

    Returns
    -------
    nav_msgs.msg.OccupancyGrid
        As :func:`abstraction_to_occupancy_grid`.

    Raises
    ------
    InputError
        If the source map is invalid or of another shape than the leaves.

    """
    _, painted = paint_leaves(leaves, occupancy_grid_to_array(source_msg))
    return array_to_occupancy_grid(painted, source_msg.header, source_msg.info)


def _palette() -> list[ColorRGBA]:
    """Return the colour of each value -1..100 at index value + 1: grey from white (free)."""
    palette = [ColorRGBA(r=UNKNOWN_COLOR[0], g=UNKNOWN_COLOR[1], b=UNKNOWN_COLOR[2],
                         a=UNKNOWN_COLOR[3])]
    for value in range(101):
        grey = 1.0 - value / 100.0
        palette.append(ColorRGBA(r=grey, g=grey, b=grey, a=1.0))
    return palette


def _points(x: np.ndarray, y: np.ndarray, z: float = 0.0) -> list[Point]:
    """Return one Point per coordinate pair."""
    return [Point(x=u, y=v, z=z) for u, v in zip(x.tolist(), y.tolist())]


def _borders(leaves: Leaves, index: np.ndarray, header: Header, info: MapMetaData) -> Marker:
    """
    Return the leaf outlines as one LINE_LIST, each edge drawn once.

    Every leaf draws its left and bottom edges. Its right edge is drawn where no other drawn
    leaf lies beyond it: all of it on the map's right edge (x1 >= W), else the part above the
    leaf that holds map cell (H - 1, x1), where the drawn leaves beyond it end; the top edge
    likewise. Segments that meet at a corner share a Point.
    """
    resolution = float(info.resolution)
    height, width = leaves.shape
    x0, y0 = leaves.col, leaves.row
    x1, y1 = x0 + leaves.size, y0 + leaves.size
    beside = index[height - 1, np.minimum(x1, width - 1)]
    right_from = np.where(x1 >= width, y0, np.maximum(y0, leaves.row[beside] +
                                                      leaves.size[beside]))
    above = index[np.minimum(y1, height - 1), width - 1]
    top_from = np.where(y1 >= height, x0, np.maximum(x0, leaves.col[above] +
                                                     leaves.size[above]))
    right, top = right_from < y1, top_from < x1
    starts_x = np.concatenate([x0, x0, x1[right], top_from[top]])
    starts_y = np.concatenate([y0, y0, right_from[right], y1[top]])
    ends_x = np.concatenate([x0, x1, x1[right], x1[top]])
    ends_y = np.concatenate([y1, y0, y1[right], y1[top]])
    stride = int(x1.max()) + 1
    keys = np.stack([starts_y * stride + starts_x, ends_y * stride + ends_x], axis=1).ravel()
    corners, index = np.unique(keys, return_inverse=True)
    corner_points = _points((corners % stride) * resolution, (corners // stride) * resolution,
                            _CUBE_HEIGHT * resolution)
    return Marker(header=copy.deepcopy(header), ns='borders', id=0, type=Marker.LINE_LIST,
                  action=Marker.ADD, pose=copy.deepcopy(info.origin),
                  scale=Vector3(x=_LINE_WIDTH * resolution),
                  color=ColorRGBA(r=BORDER_COLOR[0], g=BORDER_COLOR[1], b=BORDER_COLOR[2],
                                  a=BORDER_COLOR[3]),
                  points=[corner_points[i] for i in index.tolist()])


def abstraction_to_markers(abstraction: Abstraction, source_msg: OccupancyGrid,
                           borders: bool = False) -> MarkerArray:
    """
    Draw an abstraction's leaves as RViz markers.

    The array starts with a DELETEALL marker, then holds one CUBE_LIST per tree level that
    has leaves: namespace ``leaves``, id = level, one cube per leaf of side
    ``size * resolution``, centred at ``((col + size / 2) res, (row + size / 2) res)`` in the
    map's own frame (the pose is the map origin), coloured grey by
    :func:`~ib_abstraction_ros.quadtree.leaf_occupancy` (white free, black occupied,
    :data:`UNKNOWN_COLOR` unknown). Only leaves that overlap the map are drawn, at their true
    size: a leaf on the map's high edge may reach beyond it, into the padding of the
    quadtree's square. With ``borders``, a LINE_LIST in namespace ``borders`` outlines the
    leaves, each edge once. To keep large arrays cheap, points and
    colours that are equal may be one shared object: copy one before changing it.

    Parameters
    ----------
    abstraction : Abstraction
        An abstraction of the map in ``source_msg``.
    source_msg : nav_msgs.msg.OccupancyGrid
        The map it abstracts; its header and origin place the markers.
    borders : bool
        Whether to add the leaf outlines.

    Returns
    -------
    visualization_msgs.msg.MarkerArray
        The markers.

    Raises
    ------
    InputError
        If the source map is invalid or of another shape than the abstraction.

    """
    return leaves_to_markers(abstraction.leaves, source_msg, borders)


def leaves_to_markers(leaves: Leaves, source_msg: OccupancyGrid, borders: bool = False,
                      values: np.ndarray | None = None) -> MarkerArray:
    """
    Draw the leaves of an abstraction as RViz markers.

    Parameters
    ----------
    leaves : Leaves
        The leaves of an abstraction of the map in ``source_msg``.
    source_msg : nav_msgs.msg.OccupancyGrid
        The map they abstract; its header and origin place the markers.
    borders : bool
        Whether to add the leaf outlines.
    values : numpy.ndarray, optional
        The leaves' :func:`~ib_abstraction_ros.quadtree.leaf_occupancy`, if already known.

    Returns
    -------
    visualization_msgs.msg.MarkerArray
        As :func:`abstraction_to_markers`.

    Raises
    ------
    InputError
        If the source map is invalid or of another shape than the leaves.

    """
    header, info = source_msg.header, source_msg.info
    if values is None:
        values = leaf_occupancy(leaves, occupancy_grid_to_array(source_msg))
    elif len(values) != len(leaves) or tuple(leaves.shape) != (info.height, info.width):
        raise InputError(f'{len(values)} leaf values for {len(leaves)} leaves of a map of '
                         f'shape {tuple(leaves.shape)}, the map has shape '
                         f'{(info.height, info.width)}')
    values = np.asarray(values)
    resolution = float(info.resolution)
    markers = [Marker(header=copy.deepcopy(header), action=Marker.DELETEALL)]
    palette = _palette()
    centre_x = (leaves.col + leaves.size / 2.0) * resolution
    centre_y = (leaves.row + leaves.size / 2.0) * resolution
    for level in np.unique(leaves.level).tolist():
        selected = leaves.level == level
        side = float(leaves.size[selected][0]) * resolution
        markers.append(Marker(
            header=copy.deepcopy(header), ns='leaves', id=level, type=Marker.CUBE_LIST,
            action=Marker.ADD, pose=copy.deepcopy(info.origin),
            scale=Vector3(x=side, y=side, z=_CUBE_HEIGHT * resolution),
            color=ColorRGBA(r=0.5, g=0.5, b=0.5, a=1.0),
            points=_points(centre_x[selected], centre_y[selected]),
            colors=[palette[value + 1] for value in values[selected].tolist()]))
    if borders:
        markers.append(_borders(leaves, leaves.index_grid(), header, info))
    return MarkerArray(markers=markers)


def _format(value: object) -> str:
    """Return a diagnostic value as text: floats to 9 significant digits, None as ''."""
    if value is None:
        return ''
    if isinstance(value, float):
        return f'{value:.9g}'
    return str(value)


def diagnostics(name: str, level: bytes, message: str, values: Mapping[str, object],
                stamp: Time | None = None, hardware_id: str = '') -> DiagnosticArray:
    """
    Build a diagnostic array with one status.

    Parameters
    ----------
    name : str
        The status name, e.g. ``'ib_abstraction: map abstraction'``.
    level : bytes
        ``DiagnosticStatus.OK``, ``WARN``, ``ERROR`` or ``STALE``.
    message : str
        A one-line summary: the reason on an error.
    values : Mapping
        Key-value pairs; floats are written to 9 significant digits, None as ''.
    stamp : builtin_interfaces.msg.Time, optional
        The array's header stamp; zero by default.
    hardware_id : str
        The status's hardware id.

    Returns
    -------
    diagnostic_msgs.msg.DiagnosticArray
        The array.

    """
    status = DiagnosticStatus(
        level=level, name=name, message=message, hardware_id=hardware_id,
        values=[KeyValue(key=str(key), value=_format(value)) for key, value in values.items()])
    array_msg = DiagnosticArray(status=[status])
    if stamp is not None:
        array_msg.header.stamp = stamp
    return array_msg


def plan_to_path(poses: np.ndarray, header: Header, start: Quaternion,
                 goal: Quaternion | None) -> Path:
    """
    Build the path of a plan.

    Parameters
    ----------
    poses : numpy.ndarray
        (n, 2) positions (x, y) in metres in the header's frame; may be empty.
    header : std_msgs.msg.Header
        The path's and every pose's header.
    start : geometry_msgs.msg.Quaternion
        The orientation of the first pose.
    goal : geometry_msgs.msg.Quaternion or None
        The orientation of the last pose; None to face along the last segment, as every pose
        between faces along the segment it starts.

    Returns
    -------
    nav_msgs.msg.Path
        The path, planar (z = 0).

    """
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 2)
    step = np.diff(poses, axis=0)
    yaw = np.arctan2(step[:, 1], step[:, 0])
    yaw = np.concatenate([yaw, yaw[-1:]]) if yaw.size else np.zeros(len(poses))
    path = Path(header=copy.deepcopy(header))
    for index, ((x, y), heading) in enumerate(zip(poses.tolist(), yaw.tolist())):
        pose = PoseStamped(header=copy.deepcopy(header))
        pose.pose.position.x, pose.pose.position.y = x, y
        if index == 0:
            pose.pose.orientation = copy.deepcopy(start)
        elif index == len(poses) - 1 and goal is not None:
            pose.pose.orientation = copy.deepcopy(goal)
        else:
            pose.pose.orientation.z = math.sin(heading / 2)
            pose.pose.orientation.w = math.cos(heading / 2)
        path.poses.append(pose)
    return path


def tradeoff_to_multiarray(points: np.ndarray) -> Float64MultiArray:
    """
    Build the message of a tradeoff curve.

    The layout is row-major with two dimensions: ``dim[0]`` is labelled ``point``, of size
    n and stride 3 n, ``dim[1]`` is labelled ``I_X,I_Y,leaves``, of size and stride 3, and
    ``data_offset`` is 0. Point i is ``data[3 i:3 i + 3]``: I(T;X) and I(T;Y) in nats and
    the number of leaves on the map, as from
    :func:`~ib_abstraction_ros.plane.tradeoff_curve`.

    Parameters
    ----------
    points : numpy.ndarray
        (n, 3) float array.

    Returns
    -------
    std_msgs.msg.Float64MultiArray
        The curve.

    Raises
    ------
    InputError
        If the array is not (n, 3) or holds a value that is not finite.

    """
    points = np.asarray(points, dtype=np.float64)
    columns = len(TRADEOFF_COLUMNS)
    if points.ndim != 2 or points.shape[1] != columns:
        raise InputError(f'a tradeoff curve is an (n, {columns}) array, got shape '
                         f'{points.shape}')
    if not np.isfinite(points).all():
        raise InputError('a tradeoff curve must hold finite values only')
    count = points.shape[0]
    layout = MultiArrayLayout(dim=[
        MultiArrayDimension(label=TRADEOFF_LAYOUT[0], size=count, stride=count * columns),
        MultiArrayDimension(label=TRADEOFF_LAYOUT[1], size=columns, stride=columns)],
        data_offset=0)
    data = array.array('d')
    data.frombytes(points.tobytes())
    return Float64MultiArray(layout=layout, data=data)


def multiarray_to_tradeoff(msg: Float64MultiArray) -> np.ndarray:
    """
    Read a tradeoff curve from its message.

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray
        A message of :func:`tradeoff_to_multiarray`'s layout.

    Returns
    -------
    numpy.ndarray
        (n, 3) ``float64``: I_X, I_Y and leaves per point.

    Raises
    ------
    InputError
        If the layout is not the curve's or the data does not fill it.

    """
    dims = msg.layout.dim
    labels = tuple(dim.label for dim in dims)
    if labels != TRADEOFF_LAYOUT:
        raise InputError(f'a tradeoff curve has dimensions {TRADEOFF_LAYOUT}, got {labels}')
    count, columns = int(dims[0].size), int(dims[1].size)
    if columns != len(TRADEOFF_COLUMNS) or len(msg.data) != msg.layout.data_offset + \
            count * columns:
        raise InputError(f'the tradeoff curve of {count} x {columns} values has '
                         f'{len(msg.data)} data values and offset {msg.layout.data_offset}')
    data = np.frombuffer(msg.data, dtype=np.float64) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.float64)
    return data[msg.layout.data_offset:].reshape(count, columns).copy()


def map_digest(msg: OccupancyGrid) -> bytes:
    """Return a digest of a map's frame, geometry and data; the stamps are left out."""
    info = msg.info
    position, orientation = info.origin.position, info.origin.orientation
    frame = msg.header.frame_id.encode(errors='surrogatepass')
    digest = hashlib.blake2b(digest_size=16)
    digest.update(struct.pack('<Q', len(frame)) + frame)
    digest.update(struct.pack('<2I8d', info.width, info.height, info.resolution, position.x,
                              position.y, position.z, orientation.x, orientation.y,
                              orientation.z, orientation.w))
    digest.update(memoryview(msg.data))
    return digest.digest()
