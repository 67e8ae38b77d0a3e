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

"""Tests of the information measures and the quadtree against the paper's identities."""

from fractions import Fraction
import itertools
import math

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.information import entropy, mutual_information
from ib_abstraction_ros.information import relevant_split_information
from ib_abstraction_ros.quadtree import level_offset, padded_depth, QuadTree
import numpy as np
import pytest


def random_tree(shape, seed, prior=False):
    rng = np.random.default_rng(seed)
    p = rng.random(shape)
    return QuadTree.from_grid(p, rng.random(shape) if prior else None), p


def random_rooted_subtree(tree, rng):
    """Grow a random tree by expanding random leaves of the full tree."""
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    if tree.num_nodes == 0:
        return expanded
    expanded[0] = rng.random() < 0.9
    for level in range(1, tree.depth):
        parent = tree.to_children(tree.level_of(expanded, level - 1), level - 1)
        tree.level_of(expanded, level)[...] = parent & (rng.random(parent.shape) < 0.6)
    return expanded


def test_padded_depth_and_offsets():
    assert [padded_depth((h, 1)) for h in (1, 2, 3, 4, 5, 8, 9)] == [0, 1, 2, 2, 3, 3, 4]
    assert padded_depth((604, 307)) == 10
    assert [level_offset(k) for k in range(4)] == [0, 1, 5, 21]


@pytest.mark.parametrize('shape,prior', [((8, 8), False), ((5, 7), False), ((3, 11), True),
                                         ((16, 1), True), ((2, 2), False)])
def test_gains_sum_to_entropy_and_information(shape, prior):
    tree, p = random_tree(shape, 3, prior)
    px = tree.mass[-1]
    assert math.isclose(px.sum(), 1.0, rel_tol=1e-12)
    assert math.isclose(tree.dIx.sum(), tree.H_X, rel_tol=1e-12)
    assert math.isclose(tree.dIy.sum(), tree.I_XY, rel_tol=1e-12)
    assert math.isclose(tree.H_X, entropy(px), rel_tol=1e-12)
    # I(X;Y) = H(Y) - H(Y|X), written out directly.
    py = (px * p).sum()
    h_y = -(py * math.log(py) + (1 - py) * math.log(1 - py))
    h_y_x = -(px * (p * np.log(p) + (1 - p) * np.log(1 - p))).sum()
    assert math.isclose(tree.I_XY, h_y - h_y_x, rel_tol=1e-10)
    occupied = tree.cell_occupied(*np.indices(shape))
    cells = occupied, tree.mass[-1] - occupied
    assert math.isclose(tree.I_XY, mutual_information(*cells), rel_tol=1e-12)
    assert (tree.dIx >= 0).all() and (tree.dIy >= 0).all()


def test_padding_has_no_mass_and_grid_sits_at_low_corner():
    p = np.arange(15, dtype=float).reshape(3, 5) / 14
    tree = QuadTree.from_grid(p)
    assert tree.depth == 3
    cells = tree.mass[-1]
    assert cells.shape == (3, 5) and (cells == 1 / 15).all()
    assert [m.shape for m in tree.mass] == [(1, 1), (1, 2), (2, 3), (3, 5)]
    # The upper quadrants are padding: the root splits 12 cells against 3.
    assert np.allclose(tree.mass[1], [[12 / 15, 3 / 15]])
    assert math.isclose(tree.dIx[0], -(0.8 * math.log(0.8) + 0.2 * math.log(0.2)))
    assert math.isclose(tree.cell_occupied(2, 4), 1 / 15)
    assert math.isclose(tree.occupied[0][0, 0], p.mean(), rel_tol=1e-12)
    # Only the nodes over the map are stored: 1 + 2 + 6 interior nodes, not 1 + 4 + 16.
    assert tree.offsets == (0, 1, 3, 9) and tree.num_nodes == 9


@pytest.mark.parametrize('shape', [(3, 5), (17, 6), (1, 9), (33, 33), (64, 40)])
def test_tree_over_the_map_is_the_padded_square_tree_on_its_nodes(shape):
    # The padded square's tree, built with p(x) = 0 on the padding, holds the same nodes
    # over the map, and nothing but empty nodes elsewhere.
    p = np.round(np.random.default_rng(6).random(shape), 1)
    tree = QuadTree.from_grid(p)
    side = 1 << tree.depth
    square_p, square_prior = np.zeros((side, side)), np.zeros((side, side))
    square_p[:shape[0], :shape[1]] = p
    square_prior[:shape[0], :shape[1]] = 1.0
    square = QuadTree.from_grid(square_p, square_prior)
    assert square.depth == tree.depth
    assert np.allclose((square.H_X, square.I_XY), (tree.H_X, tree.I_XY), rtol=1e-14, atol=0)
    for level in range(tree.depth):
        rows, cols = tree.level_shape(level)
        for name in ('dIx', 'dIy', 'informative'):
            full = square.level_of(getattr(square, name), level)
            assert np.array_equal(full[:rows, :cols], tree.level_of(getattr(tree, name), level))
            assert not full[rows:].any() and not full[:, cols:].any()


def test_split_information_of_a_single_node_by_hand():
    p = np.array([[0.1, 0.9], [0.5, 0.5]])
    prior = np.array([[1.0, 1.0], [1.0, 3.0]])
    tree = QuadTree.from_grid(p, prior)
    pi = prior.ravel() / 6
    q = p.ravel()
    q_t = (pi * q).sum()
    kl = q * np.log(q / q_t) + (1 - q) * np.log((1 - q) / (1 - q_t))
    assert math.isclose(tree.dIx[0], -(pi * np.log(pi)).sum(), rel_tol=1e-14)
    assert math.isclose(tree.dIy[0], (pi * kl).sum(), rel_tol=1e-13)


@pytest.mark.parametrize('seed', range(6))
def test_random_trees_information_from_leaves_equals_sums(seed):
    tree, _ = random_tree([(8, 8), (5, 7), (13, 6)][seed % 3], seed, prior=seed % 2 == 1)
    rng = np.random.default_rng(seed)
    for _ in range(10):
        expanded = random_rooted_subtree(tree, rng)
        assert tree.is_tree(expanded)
        leaves = tree.leaves(expanded)
        i_x, i_y = leaves.information()
        assert math.isclose(i_x, tree.dIx[expanded].sum(), rel_tol=1e-10, abs_tol=1e-14)
        assert math.isclose(i_y, tree.dIy[expanded].sum(), rel_tol=1e-9, abs_tol=1e-14)
        assert math.isclose(leaves.mass.sum(), 1.0, rel_tol=1e-12)


def test_leaves_partition_the_map_and_paint_back():
    tree, p = random_tree((5, 7), 1)
    rng = np.random.default_rng(5)
    expanded = random_rooted_subtree(tree, rng)
    leaves = tree.leaves(expanded)
    index = leaves.index_grid()
    assert index.shape == (5, 7) and (index >= 0).all()
    covered = np.zeros((5, 7), dtype=int)
    for r, c, s in zip(leaves.row, leaves.col, leaves.size):
        covered[r:r + s, c:c + s] += 1
    assert (covered == 1).all()
    painted = leaves.paint(leaves.p_occupied)
    for i in range(len(leaves)):
        r, c, s = leaves.row[i], leaves.col[i], leaves.size[i]
        block = p[r:r + s, c:c + s]
        assert np.allclose(painted[r:r + s, c:c + s], block.mean())
    assert (leaves.size == 1 << (tree.depth - leaves.level)).all()


def test_not_a_tree_is_detected():
    tree, _ = random_tree((4, 4), 0)
    expanded = np.zeros(tree.num_nodes, dtype=bool)
    expanded[2] = True
    assert not tree.is_tree(expanded)
    expanded[0] = True
    assert tree.is_tree(expanded)


def test_uniform_grid_has_no_information():
    tree = QuadTree.from_grid(np.full((6, 9), 0.37))
    assert tree.I_XY == 0 and not tree.dIy.any() and not tree.informative.any()
    assert math.isclose(tree.H_X, math.log(54), rel_tol=1e-12)


def test_probabilities_exactly_zero_and_one():
    p = np.zeros((4, 4))
    p[:2, :2] = 1.0
    tree = QuadTree.from_grid(p)
    assert math.isclose(tree.I_XY, -(0.25 * math.log(0.25) + 0.75 * math.log(0.75)))
    assert math.isclose(tree.dIy[0], tree.I_XY, rel_tol=1e-14)
    assert not tree.dIy[1:].any()
    assert tree.informative.tolist() == [True] + [False] * 4


def test_one_cell_map():
    tree = QuadTree.from_grid([[0.25]])
    assert tree.depth == 0 and tree.num_nodes == 0
    assert tree.H_X == 0 and tree.I_XY == 0
    leaves = tree.leaves(np.zeros(0, dtype=bool))
    assert len(leaves) == 1 and leaves.p_occupied.tolist() == [0.25]


def test_zero_prior_cells_are_ignored_for_uniformity():
    p = np.array([[0.2, 0.9], [0.2, 0.2]])
    prior = np.array([[1.0, 0.0], [1.0, 1.0]])
    tree = QuadTree.from_grid(p, prior)
    assert tree.I_XY == 0 and not tree.informative.any()
    assert math.isclose(tree.H_X, math.log(3))


def test_mutual_information_matches_definition():
    rng = np.random.default_rng(2)
    px = rng.random(50)
    px /= px.sum()
    q = rng.random(50)
    py = (px * q).sum()
    direct = sum(px[i] * (q[i] * math.log(q[i] / py)
                          + (1 - q[i]) * math.log((1 - q[i]) / (1 - py))) for i in range(50))
    assert math.isclose(mutual_information(px * q, px * (1 - q)), direct, rel_tol=1e-12)


@pytest.mark.parametrize('p,prior,match', [
    (np.zeros(3), None, 'shape'),
    (np.zeros((0, 3)), None, 'shape'),
    (np.array([[0.5, np.nan]]), None, 'NaN'),
    (np.array([[0.5, 1.5]]), None, r'\[0, 1\]'),
    (np.array([[0.5, -0.1]]), None, r'\[0, 1\]'),
    (np.zeros((2, 2)), np.zeros((2, 3)), 'shape'),
    (np.zeros((2, 2)), -np.ones((2, 2)), 'non-negative'),
    (np.zeros((2, 2)), np.zeros((2, 2)), 'zero everywhere'),
])
def test_bad_grids_are_rejected(p, prior, match):
    with pytest.raises(InputError, match=match):
        QuadTree.from_grid(p, prior)


@pytest.mark.parametrize('shape', [(8, 8), (5, 7), (12, 3)])
def test_coordinates_and_parents_round_trip(shape):
    tree, _ = random_tree(shape, 0)
    ids = np.arange(tree.num_nodes)
    level, row, col = tree.coordinates(ids)
    cols = [tree.level_shape(k)[1] for k in range(tree.depth)]
    assert ids.tolist() == [tree.offsets[k] + r * cols[k] + c
                            for k, r, c in zip(level, row, col)]
    assert all(r < tree.level_shape(k)[0] and c < cols[k] for k, r, c in zip(level, row, col))
    for node, parent in zip(ids, tree.parents(ids)):
        k, r, c = level[node], row[node], col[node]
        expected = -1 if k == 0 else tree.offsets[k - 1] + (r // 2) * cols[k - 1] + c // 2
        assert parent == expected
    if shape == (8, 8):
        assert list(itertools.islice(tree.parents(ids), 6)) == [-1, 0, 0, 0, 0, 1]


@pytest.mark.parametrize('shape,box', [((37, 53), (3, 9, 40, 52)), ((64, 64), (0, 1, 0, 1)),
                                       ((20, 9), (19, 20, 8, 9)), ((33, 17), (0, 33, 0, 17))])
def test_incremental_update_equals_a_fresh_build(shape, box):
    rng = np.random.default_rng(4)
    p = np.round(rng.random(shape), 1)
    tree = QuadTree.from_grid(p)
    changed = p.copy()
    top, bottom, left, right = box
    changed[top:bottom, left:right] = np.round(rng.random((bottom - top, right - left)), 1)
    updated, fresh = tree.updated(changed), QuadTree.from_grid(changed)
    assert np.array_equal(updated.dIx, fresh.dIx)
    assert np.allclose(updated.dIy, fresh.dIy, rtol=1e-13, atol=0)
    assert np.array_equal(updated.informative, fresh.informative)
    for ours, theirs in zip(updated.value, fresh.value):
        assert np.array_equal(ours, theirs, equal_nan=True)
    assert math.isclose(updated.I_XY, fresh.I_XY, rel_tol=1e-13)
    assert tree.updated(p) is tree
    assert not np.array_equal(tree.dIy, updated.dIy) or np.array_equal(p, changed)


def test_update_with_another_prior_or_shape_rebuilds():
    p = np.random.default_rng(0).random((6, 6))
    tree = QuadTree.from_grid(p)
    prior = np.ones((6, 6))
    prior[0, 0] = 0
    assert math.isclose(tree.updated(p, prior).H_X, math.log(35))
    assert tree.updated(p[:5]).shape == (5, 6)
    # Rebuilt exactly as a fresh build: the uniform prior is not normalised twice.
    rebuilt, fresh = tree.updated(p[:5, :5]), QuadTree.from_grid(p[:5, :5])
    assert np.array_equal(rebuilt.dIx, fresh.dIx) and np.array_equal(rebuilt.dIy, fresh.dIy)
    for ours, theirs in zip(rebuilt.mass + rebuilt.occupied, fresh.mass + fresh.occupied):
        assert np.array_equal(ours, theirs)


def test_split_gain_of_nearly_occupied_tiny_masses_is_finite_and_exact():
    # Found under a focus with floor 0: one child almost wholly occupied dominates the parent,
    # so 1 - p(y=1|t) cancels to 0 in floating point while another child has free mass.
    child_mass = np.array([[3.58955140e-75], [1.31742306e-66], [3.08763183e-95],
                           [8.22533871e-93]])
    child_occupied = np.array([[3.58955140e-75], [1.31742306e-66], [2.87800319e-95],
                               [8.22533856e-93]])
    gain = relevant_split_information(child_mass, child_occupied)
    # The reference: sum_i sum_y p(t'_i, y) log(p(y|t'_i) / p(y|t)), ratios in exact fractions.
    masses = [Fraction(float(value)) for value in child_mass[:, 0]]
    occupied = [Fraction(float(value)) for value in child_occupied[:, 0]]
    joints = [occupied, [mass - part for mass, part in zip(masses, occupied)]]
    total = sum(masses)
    reference = math.fsum(
        float(joint[i]) * math.log((joint[i] / masses[i]) / (sum(joint) / total))
        for joint in joints for i in range(4) if joint[i] > 0)
    assert np.isfinite(gain).all()
    assert math.isclose(gain[0], reference, rel_tol=1e-12)


def test_a_tree_that_may_keep_the_grid_holds_it_once_read_only():
    p = np.round(np.random.default_rng(8).random((9, 13)), 1)
    kept = QuadTree.from_grid(p, copy=False)
    assert kept.value[-1] is p and not p.flags.writeable
    with pytest.raises(ValueError, match='read-only'):
        p[0, 0] = 0.5
    copied = QuadTree.from_grid(np.round(np.random.default_rng(8).random((9, 13)), 1))
    assert copied.value[-1] is not p and copied.value[-1].flags.writeable
    for name in ('dIx', 'dIy', 'informative'):
        assert np.array_equal(getattr(kept, name), getattr(copied, name))
    # With cells of p(x) = 0 the tree holds its own values, NaN there.
    q, prior = p.copy(), np.ones(p.shape)
    prior[0, 0] = 0.0
    tree = QuadTree.from_grid(q, prior, copy=False)
    assert q.flags.writeable and np.isnan(tree.value[-1][0, 0])
