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
A fault corpus of ``OccupancyGrid`` messages and the abstractions good maps must get.

:func:`malformed_corpus` is a seeded list of malformed maps (one to three faults of
:data:`FAULTS` each) interleaved with good ones; :func:`expected_grid` is the abstraction the
core library gives a good map, which :func:`same_grid` compares with the node's, cell by cell.
:data:`BAD_PARAMETERS` are values the node must refuse.
"""

import array
from collections.abc import Callable
from collections.abc import Iterator
import math

from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rclpy.serialization import deserialize_message
from rclpy.serialization import serialize_message
from std_msgs.msg import Header

from ..maps import occupancy_to_probability
from ..quadtree import QuadTree
from ..ros import conversions
from ..scenarios import make_scenario
from ..scenarios import SCENARIOS
from ..solvers import solve

# The node's budget during the soak, in nats.
SOAK_D = 3.0


def _set_width(value: int) -> Callable[[OccupancyGrid, np.random.Generator], None]:
    """Return a fault that sets info.width."""
    def change(msg, rng):
        msg.info.width = value
    return change


def _set_height(value: int) -> Callable[[OccupancyGrid, np.random.Generator], None]:
    """Return a fault that sets info.height."""
    def change(msg, rng):
        msg.info.height = value
    return change


def _huge_dimensions(msg: OccupancyGrid, rng: np.random.Generator) -> None:
    """Make the width or the height (or both) huge: 2^16 .. 2^32 - 1 cells."""
    choice = int(rng.integers(3))
    if choice != 1:
        msg.info.width = int(rng.choice([1 << 16, 1 << 24, (1 << 31) + 7, (1 << 32) - 1]))
    if choice != 0:
        msg.info.height = int(rng.choice([1 << 16, 1 << 20, (1 << 31) - 1, (1 << 32) - 1]))


def _length(msg: OccupancyGrid, rng: np.random.Generator) -> None:
    """Drop or add data values, from one to a few thousand."""
    data = np.frombuffer(msg.data, dtype=np.int8)
    change = int(rng.integers(1, 4000))
    if rng.random() < 0.5 and change < data.size:
        data = data[:-change]
    else:
        data = np.concatenate([data, np.zeros(change, dtype=np.int8)])
    msg.data = _int8(data)


def _out_of_range(msg: OccupancyGrid, rng: np.random.Generator) -> None:
    """Write values outside -1..100 (101..127 or -128..-2) into a few cells."""
    data = np.frombuffer(msg.data, dtype=np.int8).copy()
    if not data.size:
        return
    cells = rng.choice(data.size, size=min(data.size, int(rng.integers(1, 20))), replace=False)
    high = rng.random(cells.size) < 0.5
    data[cells] = np.where(high, rng.integers(101, 128, cells.size),
                           rng.integers(-128, -1, cells.size))
    msg.data = _int8(data)


def _int8(data: np.ndarray) -> array.array:
    """Return int8 values as the array an OccupancyGrid's data takes."""
    values = array.array('b')
    values.frombytes(np.ascontiguousarray(data, dtype=np.int8).tobytes())
    return values


def _resolution(msg: OccupancyGrid, rng: np.random.Generator) -> None:
    """Make the resolution NaN, +-inf, zero or negative."""
    msg.info.resolution = float(rng.choice([math.nan, math.inf, -math.inf, 0.0, -0.05, -1e30]))


def _quaternion(msg: OccupancyGrid, rng: np.random.Generator) -> None:
    """Make the origin orientation a non-unit (or non-finite) quaternion."""
    orientation = msg.info.origin.orientation
    choice = int(rng.integers(4))
    if choice == 0:
        orientation.x = orientation.y = orientation.z = orientation.w = 0.0
    elif choice == 1:
        scale = float(rng.choice([0.5, 0.9, 1.1, 2.0, 1e6]))
        orientation.z, orientation.w = orientation.z * scale, orientation.w * scale
    elif choice == 2:
        orientation.w = float(rng.choice([math.nan, math.inf]))
    else:
        orientation.x, orientation.y = float(rng.uniform(0.1, 5)), float(rng.uniform(0.1, 5))


def _empty_frame(msg: OccupancyGrid, rng: np.random.Generator) -> None:
    """Empty the frame id."""
    msg.header.frame_id = ''


def _origin(msg: OccupancyGrid, rng: np.random.Generator) -> None:
    """Make the origin position non-finite."""
    msg.info.origin.position.x = float(rng.choice([math.nan, math.inf, -math.inf]))


# Each fault and the words of the rejections it may cause.
FAULTS = {
    'zero width': (_set_width(0), ('cells (width x height)',)),
    'zero height': (_set_height(0), ('cells (width x height)',)),
    'huge dimensions': (_huge_dimensions, ('data values',)),
    'data length': (_length, ('data values',)),
    'out-of-range values': (_out_of_range, ('-1..100',)),
    'bad resolution': (_resolution, ('resolution',)),
    'non-unit quaternion': (_quaternion, ('unit quaternion', 'origin must be finite')),
    'empty frame_id': (_empty_frame, ('frame_id',)),
    'non-finite origin': (_origin, ('origin must be finite',)),
}

# Parameter values the node must refuse, leaving everything as it was.
BAD_PARAMETERS = [
    ('D', -1.0), ('D', -1e-300), ('D', math.nan), ('D', math.inf), ('D', -math.inf),
    ('D', 'three'), ('D', 3), ('D', True), ('D', [1.0, 2.0]),
    ('D_hat', -0.5), ('D_hat', math.nan), ('D_hat', math.inf),
    ('budget_mode', 'both'), ('budget_mode', ''), ('budget_mode', 'RATE'), ('budget_mode', 1.0),
    ('unknown_policy', 'zero'),
    ('unknown_probability', 1.5), ('unknown_probability', -0.1),
    ('unknown_probability', math.nan), ('unknown_probability', math.inf),
    ('time_limit', 0.0), ('time_limit', -0.0), ('time_limit', -1.0), ('time_limit', math.nan),
    ('time_limit', math.inf), ('time_limit', -math.inf),
    ('mip_rel_gap', -1e-3), ('mip_rel_gap', math.nan), ('mip_rel_gap', math.inf),
    ('mip_rel_gap', -math.inf),
    ('max_cells', 0), ('max_cells', -5), ('max_cells', 1.5),
    ('workers', 0), ('workers', -2), ('workers', 2.0),
    ('publish_borders', 'yes'),
    ('default_map', 'terrain'), ('default_map_delay', 1.0),
    ('no_such_parameter', 1.0),
]


def good_map(rng: np.random.Generator, sec: int, size: int | None = None) -> OccupancyGrid:
    """
    Return a valid random map: a scenario of random shape, frame, origin and resolution.

    Parameters
    ----------
    rng : numpy.random.Generator
        The randomness.
    sec : int
        The header stamp's seconds.
    size : int, optional
        A square side; random shapes of 4..48 cells by default.

    Returns
    -------
    nav_msgs.msg.OccupancyGrid
        The map.

    """
    shape = (size, size) if size else tuple(int(v) for v in rng.integers(4, 49, size=2))
    occupancy = make_scenario(str(rng.choice(sorted(SCENARIOS))), shape,
                              int(rng.integers(1000)))
    if rng.random() < 0.3:
        row, col = (int(rng.integers(s)) for s in shape)
        occupancy[row:row + 6, col:col + 6] = -1
    info = MapMetaData(width=shape[1], height=shape[0],
                       resolution=float(rng.choice([0.01, 0.05, 0.25, 1.0])))
    yaw = float(rng.uniform(-math.pi, math.pi))
    info.origin.position.x, info.origin.position.y = (float(v) for v in rng.normal(0, 10, 2))
    info.origin.orientation.z, info.origin.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    header = Header(frame_id=str(rng.choice(['map', 'odom', 'world'])))
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


def bad_map(rng: np.random.Generator, sec: int) -> tuple[OccupancyGrid, list[str]]:
    """
    Return a malformed map: a good one with one to three random faults of :data:`FAULTS`.

    Parameters
    ----------
    rng : numpy.random.Generator
        The randomness.
    sec : int
        The header stamp's seconds.

    Returns
    -------
    tuple
        The map and the names of its faults.

    """
    msg = good_map(rng, sec)
    names = [str(name) for name in rng.choice(sorted(FAULTS), size=int(rng.integers(1, 4)),
                                              replace=False)]
    for name in names:
        FAULTS[name][0](msg, rng)
    return msg, names


def malformed_corpus(count: int, seed: int = 0,
                     good_every: int = 10) -> Iterator[tuple[OccupancyGrid, list[str]]]:
    """
    Yield ``count`` malformed maps with a good map after every ``good_every`` of them.

    Parameters
    ----------
    count : int
        Malformed maps.
    seed : int
        Seed of the randomness: the same seed gives the same corpus.
    good_every : int
        Malformed maps between good ones.

    Yields
    ------
    tuple
        A map (stamp seconds 1, 2, ... in order) and its faults, empty for a good map.

    """
    rng = np.random.default_rng(seed)
    sec = 0
    for index in range(count):
        sec += 1
        yield bad_map(rng, sec)
        if (index + 1) % good_every == 0:
            sec += 1
            yield good_map(rng, sec), []


def expected_grid(msg: OccupancyGrid, D: float = SOAK_D, **options) -> OccupancyGrid:
    """
    Return the abstraction of a map as the core library computes it, painted as the node does.

    Parameters
    ----------
    msg : nav_msgs.msg.OccupancyGrid
        A valid map.
    D : float
        The rate budget, in nats.
    **options
        ``unknown_policy``, ``unknown_probability``, ``time_limit``, ``mip_rel_gap``.

    Returns
    -------
    nav_msgs.msg.OccupancyGrid
        What ``abstract_map`` must hold.

    """
    occupancy = conversions.occupancy_grid_to_array(msg)
    tree = QuadTree.from_grid(*occupancy_to_probability(
        occupancy, options.get('unknown_policy', 'probability'),
        options.get('unknown_probability', 0.5)))
    abstraction = solve(tree, D=D, method='milp', time_limit=options.get('time_limit', 60.0),
                        mip_rel_gap=options.get('mip_rel_gap', 1e-6))
    return conversions.abstraction_to_occupancy_grid(abstraction, msg)


def same_grid(grid: OccupancyGrid, expected: OccupancyGrid) -> bool:
    """
    Return whether a received abstraction is the expected one, as it is once sent.

    Parameters
    ----------
    grid : nav_msgs.msg.OccupancyGrid
        The abstraction received.
    expected : nav_msgs.msg.OccupancyGrid
        What it should be; it is serialised first, which rounds its float32 fields.

    Returns
    -------
    bool
        Whether every field is equal (serialised bytes are not comparable: CDR padding).

    """
    return grid == deserialize_message(serialize_message(expected), OccupancyGrid)
