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

"""Tests of the ib-abstraction command line."""

import json
import math
import subprocess
import sys

from ib_abstraction_ros import cli
from ib_abstraction_ros.maps import MapData, occupancy_to_probability, save_map
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
import numpy as np
import pytest
from reference import path_clear

KEYS = {'I_X', 'I_Y', 'I_XY', 'H_X', 'num_leaves', 'status', 'mip_gap', 'seconds', 'leaves'}


def run_json(capsys, *argv):
    assert cli.main(['solve', *argv, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def test_json_has_exactly_the_documented_keys(capsys):
    report = run_json(capsys, 'scenario:terrain:32:1', '--D', '2.0')
    assert set(report) == KEYS
    tree = QuadTree.from_grid(*occupancy_to_probability(make_scenario('terrain', 32, 1)))
    expected = solve(tree, D=2.0)
    assert math.isclose(report['I_Y'], expected.I_Y, rel_tol=1e-12)
    assert math.isclose(report['I_X'], expected.I_X, rel_tol=1e-12)
    assert math.isclose(report['I_XY'], tree.I_XY, rel_tol=1e-12)
    assert math.isclose(report['H_X'], tree.H_X, rel_tol=1e-12)
    assert report['num_leaves'] == len(report['leaves']) == len(expected.leaves)
    assert report['status'] == 'optimal'
    leaves = expected.leaves
    assert report['leaves'] == np.stack([leaves.row, leaves.col, leaves.size], 1).tolist()


def test_relevance_form_and_other_methods(capsys):
    report = run_json(capsys, 'scenario:floorplan:40:2', '--D-hat', '0.05')
    assert report['I_Y'] >= 0.05
    for method in ('relaxation', 'milp-full'):
        other = run_json(capsys, 'scenario:floorplan:40:2', '--D-hat', '0.05', '--method', method)
        assert other['I_Y'] >= 0.05 - 1e-9 or method == 'relaxation'
    qtree = run_json(capsys, 'scenario:floorplan:40:2', '--method', 'qtree', '--beta', '20')
    assert qtree['mip_gap'] is None
    alone = run_json(capsys, 'scenario:floorplan:40:2', '--D-hat', '0.05', '--workers', '1')
    assert alone['I_X'] == report['I_X'] and alone['I_Y'] == report['I_Y']


def test_leaf_form(capsys):
    report = run_json(capsys, 'scenario:floorplan:40:2', '--max-leaves', '30')
    tree = QuadTree.from_grid(*occupancy_to_probability(make_scenario('floorplan', 40, 2)))
    expected = solve(tree, max_leaves=30)
    assert report['num_leaves'] == len(expected.leaves) <= 30
    assert math.isclose(report['I_Y'], expected.I_Y, rel_tol=1e-12)


def test_yaml_and_npy_maps(tmp_path, capsys):
    occupancy = np.full((20, 30), 0, dtype=np.int8)
    occupancy[5:9, 3:25] = 100
    occupancy[15:, 20:] = -1
    yaml_path = tmp_path / 'room.yaml'
    save_map(yaml_path, MapData(occupancy, 0.05, (0.0, 0.0, 0.0)))
    report = run_json(capsys, str(yaml_path), '--D', '5')
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy))
    assert math.isclose(report['I_XY'], tree.I_XY, rel_tol=1e-12)
    ignored = run_json(capsys, str(yaml_path), '--D', '5', '--unknown-policy', 'ignore')
    tree = QuadTree.from_grid(*occupancy_to_probability(occupancy, 'ignore'))
    assert math.isclose(ignored['H_X'], tree.H_X, rel_tol=1e-12)
    p = np.random.default_rng(0).random((9, 5))
    np.save(tmp_path / 'p.npy', p)
    report = run_json(capsys, str(tmp_path / 'p.npy'), '--D', '1.5')
    assert math.isclose(report['I_XY'], QuadTree.from_grid(p).I_XY, rel_tol=1e-12)


def test_human_summary(capsys):
    assert cli.main(['solve', 'scenario:terrain:16', '--D', '1']) == 0
    out = capsys.readouterr().out
    assert 'I(X;Y)' in out and 'leaves' in out and 'optimal' in out


@pytest.mark.parametrize('argv,message', [
    (['missing.yaml', '--D', '1'], 'missing.yaml'),
    (['scenario:terrain:16', '--D', '-1'], '>= 0'),
    (['scenario:terrain:16', '--D', 'nan'], 'NaN'),
    (['scenario:terrain:16'], '--D'),
    (['scenario:nowhere', '--D', '1'], 'scenario'),
    (['scenario:terrain:x', '--D', '1'], 'integers'),
    (['map.txt', '--D', '1'], 'MAP must be'),
    (['scenario:terrain:16', '--D-hat', '50'], 'exceeds'),
    (['scenario:terrain:16', '--D', '1', '--unknown-probability', '1.5'], 'unknown'),
    (['scenario:terrain:16', '--max-leaves', '0'], 'max_leaves'),
    (['scenario:terrain:16', '--D', '1', '--workers', '0'], 'workers must be an integer >= 1'),
])
def test_bad_input_is_one_line_and_exit_1(argv, message, capsys):
    assert cli.main(['solve', *argv]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith('ib-abstraction: error:') and message in err
    assert len(err.splitlines()) == 1


def test_bad_files(tmp_path, capsys):
    (tmp_path / 'bad.yaml').write_text('image: [unclosed\n')
    (tmp_path / 'nope.npy').write_bytes(b'not numpy')
    np.save(tmp_path / 'range.npy', np.full((3, 3), 2.0))
    np.save(tmp_path / 'nan.npy', np.full((3, 3), np.nan))
    for name in ('bad.yaml', 'nope.npy', 'range.npy', 'nan.npy'):
        assert cli.main(['solve', str(tmp_path / name), '--D', '1']) == 1
        err = capsys.readouterr().err.strip()
        assert err.startswith('ib-abstraction: error:') and len(err.splitlines()) == 1


def test_console_script_has_no_traceback_and_clean_stdout():
    done = subprocess.run([sys.executable, '-m', 'ib_abstraction_ros.cli', 'solve',
                           'scenario:terrain:16', '--D', '1', '--json'],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0
    assert set(json.loads(done.stdout)) == KEYS
    done = subprocess.run([sys.executable, '-m', 'ib_abstraction_ros.cli', 'solve',
                           'nowhere.yaml', '--D', '1'], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 1 and 'Traceback' not in done.stderr


PLAN_KEYS = {'found', 'path', 'length', 'leaves', 'solve_seconds', 'graph_seconds',
             'query_seconds'}


def run_plan(capsys, *argv):
    assert cli.main(['plan', *argv, '--json']) == 0
    return json.loads(capsys.readouterr().out)


def test_plan_on_npy_and_yaml_maps(tmp_path, capsys):
    p = np.zeros((20, 30))
    p[:15, 12] = 1.0
    p[5, 3] = 0.06
    np.save(tmp_path / 'wall.npy', p)
    report = run_plan(capsys, str(tmp_path / 'wall.npy'), '--max-leaves', '12',
                      '--start', '2.5', '3.5', '--goal', '25.5', '3.5')
    assert set(report) == PLAN_KEYS and report['found']
    path = np.array(report['path'])
    assert path[0].tolist() == [2.5, 3.5] and path[-1].tolist() == [25.5, 3.5]
    assert path_clear(p >= 0.65, path) and any(y > 15 for _, y in path)
    assert math.isclose(report['length'], np.hypot(*np.diff(path, axis=0).T).sum())
    assert report['length'] < 2 * math.hypot(10, 12) + 4
    occupancy = np.rint(100 * p).astype(np.int8)
    occupancy[15:, 12] = -1
    yaml_path = tmp_path / 'wall.yaml'
    save_map(yaml_path, MapData(occupancy, 0.5, (-2.0, 1.0, 0.0)), mode='raw')
    assert cli.main(['plan', str(yaml_path), '--D', '3', '--start', '-0.5', '2.5', '--goal',
                     '11', '2.5', '--json']) == 0
    out, err = capsys.readouterr()
    closed = json.loads(out)
    assert not closed['found'] and closed['path'] == [] and closed['length'] == 0
    assert 'not reachable' in err
    opened = run_plan(capsys, str(yaml_path), '--D', '3', '--start', '-0.5', '2.5',
                      '--goal', '11', '2.5', '--allow-unknown')
    assert opened['found'] and opened['leaves'] > 0
    cells = (np.array(opened['path']) - (-2.0, 1.0)) / 0.5
    assert path_clear(occupancy >= 65, cells)
    assert cli.main(['plan', str(yaml_path), '--D', '3', '--start', '0', '0',
                     '--goal', '1', '1']) == 0
    assert 'none: ' in capsys.readouterr().out


def test_plan_on_npy_blocks_exactly_where_100_p_reaches_lethal(tmp_path, capsys):
    p = np.zeros((6, 9))
    p[:, 4] = 0.57
    np.save(tmp_path / 'line.npy', p)
    argv = [str(tmp_path / 'line.npy'), '--D', '1', '--start', '1.5', '2.5', '--goal', '7.5',
            '2.5']
    assert not run_plan(capsys, *argv, '--lethal', '57')['found']
    assert run_plan(capsys, *argv, '--lethal', '58')['length'] == pytest.approx(6.0)


def test_plan_needs_a_budget_and_points(capsys):
    with pytest.raises(SystemExit):
        cli.main(['plan', 'scenario:terrain:16', '--start', '1', '1', '--goal', '2', '2'])
    assert cli.main(['plan', 'scenario:terrain:16', '--D', '1', '--start', '1', 'nan',
                     '--goal', '2', '2']) == 1
    assert 'NaN' in capsys.readouterr().err
