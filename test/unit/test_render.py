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

"""Tests of the figures and of the render and plane subcommands."""

import json
import subprocess
import sys

from ib_abstraction_ros import cli
from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.maps import MapData, occupancy_to_probability, save_map
from ib_abstraction_ros.plane import information_plane
from ib_abstraction_ros.quadtree import QuadTree
from ib_abstraction_ros.render import plane_figure, PLOT_EXTRA, render_abstractions
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.solvers import solve
import numpy as np
from PIL import Image
import pytest

pytest.importorskip('matplotlib')


def assert_png(path, min_width=200):
    with Image.open(path) as image:
        image.verify()
    with Image.open(path) as image:
        assert image.format == 'PNG'
        assert image.width >= min_width and image.height >= 100


def floorplan(size=16, seed=1):
    occupancy = make_scenario('floorplan', size, seed)
    p_occupied, prior = occupancy_to_probability(occupancy)
    return QuadTree.from_grid(p_occupied, prior), p_occupied, occupancy == -1


def test_render_writes_a_valid_png(tmp_path):
    tree, p_occupied, unknown = floorplan()
    assert unknown.any()
    panels = [(f'D = {bound}', solve(tree, D=bound)) for bound in (1.0, 3.0)]
    path = render_abstractions(tree, p_occupied, panels, tmp_path / 'map.png',
                               unknown=unknown, title='floor plan')
    assert path == tmp_path / 'map.png'
    assert_png(path, min_width=600)


def test_render_other_formats_and_shapes(tmp_path):
    p_occupied = np.random.default_rng(0).random((9, 21))
    tree = QuadTree.from_grid(p_occupied)
    panels = [('D = 2', solve(tree, D=2.0))]
    render_abstractions(tree, p_occupied, panels, tmp_path / 'wide.svg')
    assert '<svg' in (tmp_path / 'wide.svg').read_text()
    render_abstractions(tree, p_occupied, [], tmp_path / 'alone.png')
    assert_png(tmp_path / 'alone.png')


def test_render_ignore_policy_paints_massless_leaves(tmp_path):
    occupancy = np.zeros((16, 16), dtype=np.int8)
    occupancy[:8, :8] = -1
    occupancy[10, 3:14] = 100
    p_occupied, prior = occupancy_to_probability(occupancy, 'ignore')
    tree = QuadTree.from_grid(p_occupied, prior)
    result = solve(tree, D=1.5)
    assert np.isnan(result.leaves.p_occupied).any()
    render_abstractions(tree, p_occupied, [('D = 1.5', result)], tmp_path / 'ignore.png',
                        unknown=occupancy == -1)
    assert_png(tmp_path / 'ignore.png')


def test_render_rejects_bad_arguments(tmp_path):
    tree, p_occupied, unknown = floorplan()
    with pytest.raises(InputError, match='.png'):
        render_abstractions(tree, p_occupied, [], tmp_path / 'map.nope')
    with pytest.raises(InputError, match='shape'):
        render_abstractions(tree, p_occupied[:-1], [], tmp_path / 'map.png')
    with pytest.raises(InputError, match='dpi'):
        render_abstractions(tree, p_occupied, [], tmp_path / 'map.png', dpi=0)


def test_plane_figure_writes_a_valid_png(tmp_path):
    for grid in (make_scenario('terrain', 8, 3) / 100.0, np.full((4, 4), 0.5)):
        tree = QuadTree.from_grid(grid)
        points = information_plane(tree, points=5, betas=5, relaxations=3)
        path = plane_figure(points, tmp_path / 'plane.png', h_x=tree.H_X, i_xy=tree.I_XY,
                            title='terrain')
        assert_png(path, min_width=500)
    plane_figure([], tmp_path / 'empty.png', h_x=0.0, i_xy=0.0)
    assert_png(tmp_path / 'empty.png')


def test_cli_render(tmp_path, capsys):
    out = tmp_path / 'render.png'
    assert cli.main(['render', 'scenario:floorplan:16:1', '--D', '1', '3', '-o', str(out)]) == 0
    assert_png(out, min_width=600)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith('D = 1 nats') and lines[1].startswith('D = 3 nats')
    assert 'of I(X;Y)' in lines[0] and lines[-1] == f'wrote {out}'
    assert cli.main(['render', 'scenario:terrain:16', '--D-hat', '0.1', '--method', 'qtree',
                     '-o', str(out)]) == 0
    assert 'D_hat = 0.1 nats (qtree)' in capsys.readouterr().out


def test_cli_render_map_file_and_npy(tmp_path, capsys):
    occupancy = np.zeros((12, 20), dtype=np.int8)
    occupancy[4, 2:18] = 100
    occupancy[9:, 12:] = -1
    save_map(tmp_path / 'room.yaml', MapData(occupancy, 0.05, (0.0, 0.0, 0.0)))
    for spec in (tmp_path / 'room.yaml', tmp_path / 'p.npy'):
        np.save(tmp_path / 'p.npy', np.random.default_rng(1).random((7, 7)))
        out = tmp_path / f'{spec.stem}.png'
        assert cli.main(['render', str(spec), '--D', '1.5', '-o', str(out),
                         '--unknown-policy', 'ignore']) == 0
        assert_png(out)
    capsys.readouterr()


def test_cli_plane_writes_the_figure_and_the_points(tmp_path, capsys):
    figure, points = tmp_path / 'plane.png', tmp_path / 'points.json'
    assert cli.main(['plane', 'scenario:terrain:16:1', '-o', str(figure), '--json', str(points),
                     '--points', '9', '--betas', '10', '--relaxations', '4']) == 0
    assert_png(figure, min_width=500)
    report = json.loads(points.read_text())
    assert {point['method'] for point in report} == {'milp', 'qtree', 'relaxation', 'uniform'}
    for point in report:
        key = {'milp': 'D', 'qtree': 'beta', 'relaxation': 'D', 'uniform': 'k'}[point['method']]
        assert {'method', key, 'I_X', 'I_Y'} <= set(point)
    out = capsys.readouterr().out
    assert 'the MILP is at or above all' in out and 'equal rate' in out
    assert out.splitlines()[-1] == f'wrote      {points}, {figure}'


def test_cli_plane_json_only_and_some_methods(tmp_path, capsys):
    points = tmp_path / 'points.json'
    assert cli.main(['plane', 'scenario:terrain:16', '--json', str(points), '--methods',
                     'uniform', '--points', '0']) == 0
    report = json.loads(points.read_text())
    assert {point['method'] for point in report} == {'milp', 'uniform'}
    capsys.readouterr()


@pytest.mark.parametrize('argv,message', [
    (['plane', 'scenario:terrain:8'], '-o FIGURE'),
    (['plane', 'scenario:terrain:8', '-o', 'plane.txt'], '.png'),
    (['plane', 'scenario:terrain:8', '--json', 'p.json', '--points', '-2'], '>= 0'),
    (['render', 'scenario:terrain:8', '--D', '1', 'nan', '-o', 'x.png'], 'NaN'),
    (['render', 'scenario:terrain:8', '--D', '-1', '-o', 'x.png'], '>= 0'),
    (['render', 'missing.yaml', '--D', '1', '-o', 'x.png'], 'missing.yaml'),
])
def test_cli_bad_input_is_one_line_and_exit_1(argv, message, capsys, tmp_path,
                                              monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith('ib-abstraction: error:') and message in err
    assert len(err.splitlines()) == 1


def test_cli_render_needs_a_budget_and_an_output(capsys):
    for argv in (['render', 'scenario:terrain:8', '-o', 'x.png'],
                 ['render', 'scenario:terrain:8', '--D', '1']):
        with pytest.raises(SystemExit) as exit_info:
            cli.main(argv)
        assert exit_info.value.code == 2
    capsys.readouterr()


BLOCKED = ('import sys; sys.modules["matplotlib"] = None; '
           'from ib_abstraction_ros import cli; sys.exit(cli.main(sys.argv[1:]))')


def test_without_matplotlib_the_commands_say_how_to_install_it(tmp_path):
    for argv in (['render', 'scenario:terrain:8', '--D', '1', '-o', str(tmp_path / 'r.png')],
                 ['plane', 'scenario:terrain:8', '-o', str(tmp_path / 'p.png')]):
        done = subprocess.run([sys.executable, '-c', BLOCKED, *argv], capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 1 and 'Traceback' not in done.stderr
        assert done.stderr.strip() == f'ib-abstraction: error: matplotlib is not installed; ' \
                                      f'{PLOT_EXTRA}'
    points = tmp_path / 'points.json'
    done = subprocess.run([sys.executable, '-c', BLOCKED, 'plane', 'scenario:terrain:8',
                           '--json', str(points)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and json.loads(points.read_text())


def test_importing_render_does_not_import_matplotlib():
    code = ('import sys; import ib_abstraction_ros.render, ib_abstraction_ros.cli; '
            'print("matplotlib" in sys.modules)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.strip() == 'False'
