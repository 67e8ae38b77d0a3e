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

"""Tests of the message conversions, cross-checked against the core."""

import array
import math
import time

from diagnostic_msgs.msg import DiagnosticStatus
from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.information import mutual_information
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.quadtree import leaf_occupancy
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.ros import conversions
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import qtree_search
from ib_abstraction_ros.solvers import solve
from nav_msgs.msg import MapMetaData
import numpy as np
import pytest
from reference import expected_values
from std_msgs.msg import Header
from visualization_msgs.msg import Marker


def grid_msg(occupancy, frame='map', resolution=0.25, origin=(1.5, -2.0), yaw=0.3, sec=7):
    """Return a map message holding ``occupancy``."""
    occupancy = np.asarray(occupancy, dtype=np.int8)
    info = MapMetaData(width=occupancy.shape[1], height=occupancy.shape[0],
                       resolution=resolution)
    info.origin.position.x, info.origin.position.y = origin
    info.origin.orientation.z, info.origin.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    header = Header(frame_id=frame)
    header.stamp.sec = sec
    return conversions.array_to_occupancy_grid(occupancy, header, info)


def half_unknown(height=24, width=40, seed=3):
    """Return a map whose columns from 16 on are unknown, random to their left."""
    rng = np.random.default_rng(seed)
    occupancy = np.where(rng.random((height, width)) < 0.3, 100, 0).astype(np.int8)
    occupancy[::5, ::7] = 40
    occupancy[:, 16:] = -1
    return occupancy


def abstraction_of(occupancy, policy='probability', D=3.0):
    """Solve the rate form for a map; return the tree's inputs and the abstraction."""
    p_occupied, prior = occupancy_to_probability(occupancy, policy)
    return p_occupied, prior, solve(QuadTree.from_grid(p_occupied, prior), D=D)


def leaves_from_markers(markers, resolution):
    """Return {(level, row, col, size): colour} from the leaf CUBE_LISTs."""
    leaves = {}
    for marker in markers.markers[1:]:
        if marker.ns != 'leaves':
            continue
        size = round(marker.scale.x / resolution)
        assert marker.type == Marker.CUBE_LIST
        assert marker.scale.y == marker.scale.x
        assert len(marker.points) == len(marker.colors)
        for point, colour in zip(marker.points, marker.colors):
            col = round(point.x / resolution - size / 2)
            row = round(point.y / resolution - size / 2)
            assert math.isclose(point.x, (col + size / 2) * resolution, abs_tol=1e-9)
            key = (marker.id, row, col, size)
            assert key not in leaves
            leaves[key] = (colour.r, colour.g, colour.b, colour.a)
    return leaves


def test_array_round_trip_and_row_convention():
    occupancy = half_unknown()
    msg = grid_msg(occupancy)
    assert isinstance(msg.data, array.array) and msg.data.typecode == 'b'
    assert list(msg.data[:occupancy.shape[1]]) == occupancy[0].tolist()
    back = conversions.occupancy_grid_to_array(msg)
    assert back.dtype == np.int8 and back.shape == occupancy.shape
    assert not back.flags.writeable
    np.testing.assert_array_equal(back, occupancy)


def test_array_to_occupancy_grid_copies_header_and_info():
    header = Header(frame_id='odom')
    info = MapMetaData(width=3, height=2, resolution=0.5)
    msg = conversions.array_to_occupancy_grid(np.array([[0, 1, 2], [-1, 99, 100]]), header,
                                              info)
    header.frame_id = 'changed'
    info.width = 99
    assert msg.header.frame_id == 'odom' and msg.info.width == 3
    assert list(msg.data) == [0, 1, 2, -1, 99, 100]


@pytest.mark.parametrize('occupancy, match', [
    (np.zeros((2, 4), np.int8), 'shape'),
    (np.zeros((2, 3), np.float64), 'integers'),
    (np.array([[0, 1, 101], [0, 0, 0]]), '-1..100'),
    (np.array([[0, 1, -2], [0, 0, 0]]), '-1..100'),
])
def test_array_to_occupancy_grid_rejects(occupancy, match):
    with pytest.raises(InputError, match=match):
        conversions.array_to_occupancy_grid(occupancy, Header(frame_id='map'),
                                            MapMetaData(width=3, height=2, resolution=1.0))


def _width_zero(msg):
    msg.info.width = 0


def _length_mismatch(msg):
    msg.data = array.array('b', bytes(len(msg.data) - 1))


def _set_value(value):
    def change(msg):
        msg.data[5] = value
    return change


def _resolution(value):
    def change(msg):
        msg.info.resolution = value
    return change


def _empty_frame(msg):
    msg.header.frame_id = ''


def _nan_origin(msg):
    msg.info.origin.position.y = math.nan


def _quaternion(w):
    def change(msg):
        msg.info.origin.orientation.z = 0.0
        msg.info.origin.orientation.w = w
    return change


@pytest.mark.parametrize('change, match', [
    (_width_zero, 'at least 1'),
    (_length_mismatch, 'data values'),
    (_set_value(101), '-1..100'),
    (_set_value(-2), '-1..100'),
    (_set_value(-128), '-1..100'),
    (_resolution(0.0), 'resolution'),
    (_resolution(-0.1), 'resolution'),
    (_resolution(math.nan), 'resolution'),
    (_resolution(math.inf), 'resolution'),
    (_empty_frame, 'frame_id'),
    (_nan_origin, 'finite'),
    (_quaternion(0.0), 'unit quaternion'),
    (_quaternion(2.0), 'unit quaternion'),
], ids=['width0', 'length', 'value101', 'value-2', 'value-128', 'resolution0',
        'resolution-', 'resolution-nan', 'resolution-inf', 'frame', 'origin-nan', 'quat0',
        'quat2'])
def test_occupancy_grid_to_array_rejects(change, match):
    msg = grid_msg(half_unknown())
    change(msg)
    with pytest.raises(InputError, match=match):
        conversions.occupancy_grid_to_array(msg)


@pytest.mark.parametrize('policy', ['probability', 'ignore'])
def test_painted_grid_matches_the_core(policy):
    occupancy = half_unknown()
    msg = grid_msg(occupancy)
    _, _, abstraction = abstraction_of(occupancy, policy)
    values = expected_values(abstraction, occupancy)
    assert (values == -1).any() and (values >= 0).any()
    if policy == 'ignore':
        np.testing.assert_array_equal(values == -1, abstraction.leaves.mass == 0)
    out = conversions.abstraction_to_occupancy_grid(abstraction, msg)
    assert out.header == msg.header and out.info == msg.info
    painted = conversions.occupancy_grid_to_array(out)
    np.testing.assert_array_equal(painted, abstraction.leaves.paint(values))
    np.testing.assert_array_equal(
        leaf_occupancy(abstraction.leaves, occupancy), values)


def test_painted_grid_rejects_another_map():
    _, _, abstraction = abstraction_of(half_unknown())
    with pytest.raises(InputError, match='shape'):
        conversions.abstraction_to_occupancy_grid(abstraction, grid_msg(np.zeros((8, 8))))


@pytest.mark.parametrize('policy', ['probability', 'ignore'])
def test_markers_reproduce_the_core(policy):
    occupancy = half_unknown()
    resolution = 0.25
    msg = grid_msg(occupancy, resolution=resolution)
    p_occupied, prior, abstraction = abstraction_of(occupancy, policy)
    markers = conversions.abstraction_to_markers(abstraction, msg)
    first = markers.markers[0]
    assert first.action == Marker.DELETEALL and first.header.frame_id == 'map'
    cubes = markers.markers[1:]
    assert [marker.id for marker in cubes] == sorted(set(abstraction.leaves.level.tolist()))
    for marker in cubes:
        assert marker.ns == 'leaves' and marker.action == Marker.ADD
        assert marker.header == msg.header and marker.pose == msg.info.origin
        assert 0 < marker.scale.z <= resolution
    leaves = abstraction.leaves
    drawn = leaves_from_markers(markers, resolution)
    expected = set(zip(leaves.level.tolist(), leaves.row.tolist(), leaves.col.tolist(),
                       leaves.size.tolist()))
    assert set(drawn) == expected

    # p(t) and p(t, y=1) of the drawn squares, clipped to the map, give the core's I_X, I_Y.
    prior = np.full(occupancy.shape, 1.0 / occupancy.size) if prior is None else prior
    cover = np.zeros(occupancy.shape, dtype=int)
    mass, occupied = [], []
    for _, row, col, size in drawn:
        cover[row:row + size, col:col + size] += 1
        block = prior[row:row + size, col:col + size]
        mass.append(block.sum())
        occupied.append((block * p_occupied[row:row + size, col:col + size]).sum())
    assert (cover == 1).all()
    mass, occupied = np.array(mass), np.array(occupied)
    kept = mass > 0
    i_x = -(mass[kept] * np.log(mass[kept])).sum()
    i_y = mutual_information(occupied[kept], mass[kept] - occupied[kept])
    assert math.isclose(i_x, abstraction.I_X, rel_tol=1e-9, abs_tol=1e-12)
    assert math.isclose(i_y, abstraction.I_Y, rel_tol=1e-9, abs_tol=1e-12)

    # Colours: grey 1 - v / 100, and UNKNOWN_COLOR for leaves of unknown cells only.
    values = dict(zip(zip(leaves.level.tolist(), leaves.row.tolist(), leaves.col.tolist(),
                          leaves.size.tolist()), expected_values(abstraction, occupancy)))
    for key, colour in drawn.items():
        grey = 1.0 - values[key] / 100.0
        wanted = conversions.UNKNOWN_COLOR if values[key] == -1 else (grey, grey, grey, 1.0)
        np.testing.assert_allclose(colour, wanted, atol=1e-6)


def unit_edges(segments):
    """Return the unit cell edges a list of axis-parallel segments covers, with repeats."""
    edges = []
    for (x0, y0), (x1, y1) in segments:
        if x0 == x1:
            edges += [('v', x0, y) for y in range(min(y0, y1), max(y0, y1))]
        else:
            edges += [('h', x, y0) for x in range(min(x0, x1), max(x0, x1))]
    return edges


@pytest.mark.parametrize('height, width, D', [
    (21, 37, 3.0), (24, 40, 2.0), (33, 17, 4.0), (1, 5, 3.0), (16, 16, 9.0)])
def test_borders_outline_every_leaf_once(height, width, D):
    occupancy = half_unknown(height=height, width=width, seed=height)
    resolution = 0.5
    msg = grid_msg(occupancy, resolution=resolution)
    _, _, abstraction = abstraction_of(occupancy, D=D)
    markers = conversions.abstraction_to_markers(abstraction, msg, borders=True)
    assert conversions.abstraction_to_markers(abstraction, msg).markers[-1].ns == 'leaves'
    border = markers.markers[-1]
    assert border.ns == 'borders' and border.type == Marker.LINE_LIST
    assert border.pose == msg.info.origin and len(border.points) % 2 == 0
    corners = [(round(p.x / resolution), round(p.y / resolution)) for p in border.points]
    drawn = unit_edges(zip(corners[::2], corners[1::2]))
    assert len(drawn) == len(set(drawn))
    leaves = abstraction.leaves
    wanted = set()
    for row, col, size in zip(leaves.row.tolist(), leaves.col.tolist(), leaves.size.tolist()):
        wanted.update(unit_edges([((col, row), (col, row + size)),
                                  ((col + size, row), (col + size, row + size)),
                                  ((col, row), (col + size, row)),
                                  ((col, row + size), (col + size, row + size))]))
    assert set(drawn) == wanted


def test_markers_of_sixteen_thousand_leaves_are_fast():
    occupancy = make_scenario('terrain', 128)
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    abstraction = qtree_search(tree, 1e9)
    assert len(abstraction.leaves) > 10_000
    msg = grid_msg(occupancy)
    start = time.perf_counter()
    markers = conversions.abstraction_to_markers(abstraction, msg)
    assert time.perf_counter() - start < 2.0
    assert sum(len(marker.points) for marker in markers.markers) == len(abstraction.leaves)


def test_diagnostics():
    stamp = grid_msg(np.zeros((2, 2))).header.stamp
    diagnostics = conversions.diagnostics(
        'node: task', DiagnosticStatus.WARN, 'slow', {'I_X': 1.0 / 3.0, 'gap': None,
                                                      'leaves': 5, 'status': 'time_limit'},
        stamp=stamp, hardware_id='grid')
    assert diagnostics.header.stamp == stamp
    (status,) = diagnostics.status
    assert (status.level, status.name, status.message, status.hardware_id) == (
        DiagnosticStatus.WARN, 'node: task', 'slow', 'grid')
    assert {kv.key: kv.value for kv in status.values} == {
        'I_X': '0.333333333', 'gap': '', 'leaves': '5', 'status': 'time_limit'}
