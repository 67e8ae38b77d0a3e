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
The ``ib-abstraction`` command: run the core on map files.

MAP is a map_server YAML, a ``.npy`` array of p(occupied) (rows = y) or
``scenario:NAME[:SIZE[:SEED]]``.

- ``ib-abstraction solve MAP (--D NATS | --D-hat NATS | --max-leaves K) [--method ...]
  [--json]`` solves one budget.
- ``ib-abstraction render MAP (--D NATS... | --D-hat NATS...) -o FIGURE`` draws the map beside
  its abstractions.
- ``ib-abstraction plane MAP [-o FIGURE] [--json POINTS]`` computes the information plane of
  the MILP, Q-tree search, the convex relaxation and uniform coarsening.
- ``ib-abstraction plan MAP (--D X | --D-hat X | --max-leaves K) --start X Y --goal X Y
  [--json]`` plans on the abstraction's leaves (:mod:`ib_abstraction_ros.planning`), in metres
  in the map frame: a YAML map has its own placement, a ``.npy`` map 1 m cells with the origin
  at (0, 0) (a cell is blocked where 100 p(occupied) >= ``--lethal``), a scenario cells of
  ``SCENARIO_RESOLUTION`` m with the origin at (0, 0).

``render`` and ``plane -o`` need the ``plot`` extra (matplotlib), imported only by them.
"""

import argparse
import json
import math
from pathlib import Path
import sys
import time

import numpy as np

from .errors import AbstractionError, InputError, MapFileError
from .maps import load_map, occupancy_to_probability, UNKNOWN_POLICIES
from .plane import COMPARISONS, dominance_pairs, information_plane, kept_share
from .planning import LeafGraph, warm_up
from .quadtree import QuadTree
from .render import check_figure_path, plane_figure, render_abstractions
from .scenarios import make_scenario, SCENARIO_RESOLUTION
from .solvers import Abstraction, METHODS, solve

__all__ = ['load_grid', 'main']


def _scenario(spec: str) -> np.ndarray:
    """Return the occupancy of ``scenario:NAME[:SIZE[:SEED]]``."""
    parts = spec.split(':')[1:]
    if not 1 <= len(parts) <= 3 or not parts[0]:
        raise InputError(f'a scenario is scenario:NAME[:SIZE[:SEED]], got {spec!r}')
    try:
        numbers = [int(part) for part in parts[1:]]
    except ValueError:
        raise InputError(f'SIZE and SEED of {spec!r} must be integers') from None
    size = numbers[0] if numbers else None
    seed = numbers[1] if len(numbers) > 1 else 0
    return make_scenario(parts[0], size=size, seed=seed)


def _read_map(spec: str, unknown_policy: str, unknown_probability: float) -> tuple:
    """Return p(y=1|x), the prior and the mask of unknown cells, None for a .npy array."""
    if spec.startswith('scenario:'):
        occupancy = _scenario(spec)
    elif spec.endswith('.npy'):
        try:
            grid = np.load(spec, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise MapFileError(f'cannot read {spec}: {error}') from None
        if not np.issubdtype(grid.dtype, np.number) or grid.dtype == np.complex128:
            raise MapFileError(f'{spec} does not hold a real array')
        return np.asarray(grid, dtype=np.float64), None, None
    elif Path(spec).suffix in ('.yaml', '.yml'):
        occupancy = load_map(spec).occupancy
    else:
        raise InputError(f'MAP must be a .yaml, a .npy or scenario:NAME, got {spec!r}')
    p_occupied, prior = occupancy_to_probability(occupancy, unknown_policy,
                                                 unknown_probability)
    return p_occupied, prior, np.asarray(occupancy) == -1


def load_grid(spec: str, unknown_policy: str = 'probability',
              unknown_probability: float = 0.5) -> tuple[np.ndarray, np.ndarray | None]:
    """
    Read a MAP argument as p(y=1|x) and a prior.

    Parameters
    ----------
    spec : str
        A map_server YAML path, a ``.npy`` path or ``scenario:NAME[:SIZE[:SEED]]``.
    unknown_policy : str
        How unknown cells of an occupancy map count, see :mod:`ib_abstraction_ros.maps`.
    unknown_probability : float
        p(occupied) of unknown cells under the ``probability`` policy.

    Returns
    -------
    tuple of ndarray
        p(y=1|x) of shape (H, W), and the prior or None for uniform.

    Raises
    ------
    InputError, MapFileError
        On a bad specification or file.

    """
    p_occupied, prior, _ = _read_map(spec, unknown_policy, unknown_probability)
    return p_occupied, prior


def _map_arguments(command: argparse.ArgumentParser) -> None:
    """Add MAP, the unknown-cell options and the time limit to a subcommand."""
    command.add_argument(
        'map', metavar='MAP',
        help='map_server YAML, .npy array of p(occupied) or scenario:NAME[:SIZE[:SEED]]')
    command.add_argument('--unknown-policy', choices=UNKNOWN_POLICIES, default='probability')
    command.add_argument('--unknown-probability', type=float, default=0.5, metavar='P')
    command.add_argument('--time-limit', type=float, default=60.0, metavar='S',
                         help='seconds each solve may take')
    command.add_argument('--workers', type=int, default=2, metavar='N',
                         help="processes each 'milp' solve may use at once (1: one core)")


def _parser() -> argparse.ArgumentParser:
    """Return the parser of the solve, render, plane and plan subcommands."""
    parser = argparse.ArgumentParser(
        prog='ib-abstraction',
        description='Information-bottleneck quadtree abstractions of occupancy maps.')
    commands = parser.add_subparsers(dest='command', required=True)
    _solve_arguments(commands.add_parser(
        'solve', help='solve one budget and print the abstraction',
        description='Solve the rate form (--D), the relevance form (--D-hat) or the leaf form '
                    '(--max-leaves).'))
    _render_arguments(commands.add_parser(
        'render', help='draw the map beside its abstractions',
        description='Draw the map beside its abstractions at one or more budgets: leaves '
                    'outlined and shaded by p(y=1|t), unknown cells tinted. Needs the plot '
                    'extra (matplotlib).'))
    _plane_arguments(commands.add_parser(
        'plane', help='compare the methods in the information plane',
        description='Sweep the MILP densely over D and solve it at the rate of every point '
                    'of Q-tree search (swept over beta), the convex relaxation (truncated at '
                    '0.5) and uniform coarsening to 2^k x 2^k blocks; plot the normalised '
                    'information plane (-o, needs the plot extra) and write the points '
                    '(--json).'))
    _plan_arguments(commands.add_parser(
        'plan', help='plan a path on the abstraction',
        description='Solve one budget, build the leaf graph and plan from --start to --goal '
                    '(metres in the map frame); the path touches no cell of occupancy >= '
                    '--lethal, nor an unknown cell unless --allow-unknown.'))
    return parser


def _solve_arguments(command: argparse.ArgumentParser) -> None:
    """Add the arguments of ``solve``: the map, one budget, the method and the output."""
    _map_arguments(command)
    budget = command.add_mutually_exclusive_group()
    budget.add_argument('--D', type=float, metavar='NATS', dest='D',
                        help='rate budget: maximise I_Y s.t. I_X <= D')
    budget.add_argument('--D-hat', type=float, metavar='NATS', dest='D_hat',
                        help='relevance floor: minimise I_X s.t. I_Y >= D_hat')
    budget.add_argument('--max-leaves', type=int, metavar='K', dest='max_leaves',
                        help='leaf budget: maximise I_Y with at most K leaves over the map')
    command.add_argument('--method', choices=METHODS, default='milp')
    command.add_argument('--beta', type=float,
                         help='Q-tree search trade-off I_Y - I_X / beta (--method qtree; '
                              'without it, qtree takes the budget instead)')
    command.add_argument('--mip-rel-gap', type=float, default=1e-6)
    command.add_argument('--json', action='store_true',
                         help='print one JSON object instead of a summary')


def _render_arguments(command: argparse.ArgumentParser) -> None:
    """Add the arguments of ``render``: the map, the budgets and the figure."""
    _map_arguments(command)
    budgets = command.add_mutually_exclusive_group(required=True)
    budgets.add_argument('--D', type=float, nargs='+', metavar='NATS', dest='D',
                         help='rate budgets: maximise I_Y s.t. I_X <= D, one panel each')
    budgets.add_argument('--D-hat', type=float, nargs='+', metavar='NATS', dest='D_hat',
                         help='relevance floors: minimise I_X s.t. I_Y >= D_hat')
    command.add_argument('-o', '--output', required=True, metavar='FIGURE',
                         help='image to write; .png, .pdf, .svg, ...')
    command.add_argument('--method', choices=METHODS, default='milp')
    command.add_argument('--mip-rel-gap', type=float, default=1e-6, metavar='G')
    command.add_argument('--dpi', type=float, default=110.0, metavar='DPI',
                         help='resolution of raster images')


def _plane_arguments(command: argparse.ArgumentParser) -> None:
    """Add the arguments of ``plane``: the map, the outputs and the sweeps."""
    _map_arguments(command)
    command.add_argument('-o', '--output', metavar='FIGURE',
                         help='image to write; .png, .pdf, .svg, ...')
    command.add_argument('--json', metavar='POINTS', dest='json_path',
                         help='write the points as a JSON list')
    command.add_argument('--points', type=int, default=41, metavar='N',
                         help='evenly spaced budgets of the dense MILP sweep')
    command.add_argument('--betas', type=int, default=40, metavar='N',
                         help='beta values of the Q-tree search sweep')
    command.add_argument('--relaxations', type=int, default=12, metavar='N',
                         help='budgets of the convex relaxation sweep')
    command.add_argument('--methods', nargs='+', choices=COMPARISONS, default=list(COMPARISONS),
                         help='the methods to compare with the MILP')
    command.add_argument('--mip-rel-gap', type=float, default=0.0, metavar='G',
                         help='relative gap of the MILP solves; 0 asks for proven optima')
    command.add_argument('--dpi', type=float, default=110.0, metavar='DPI',
                         help='resolution of raster images')


def _plan_arguments(command: argparse.ArgumentParser) -> None:
    """Add the arguments of ``plan``: the map, one budget, the ends and the planner's options."""
    _map_arguments(command)
    budget = command.add_mutually_exclusive_group(required=True)
    budget.add_argument('--D', type=float, metavar='NATS', dest='D')
    budget.add_argument('--D-hat', type=float, metavar='NATS', dest='D_hat')
    budget.add_argument('--max-leaves', type=int, metavar='K', dest='max_leaves')
    command.add_argument('--start', type=float, nargs=2, required=True, metavar=('X', 'Y'))
    command.add_argument('--goal', type=float, nargs=2, required=True, metavar=('X', 'Y'))
    command.add_argument('--tolerance', type=float, default=0.0, metavar='M',
                         help='goal tolerance in metres')
    command.add_argument('--lethal', type=int, default=65, metavar='OCC',
                         help='occupancy from which a cell is blocked')
    command.add_argument('--allow-unknown', action='store_true')
    command.add_argument('--occupancy-weight', type=float, default=1.0, metavar='W')
    command.add_argument('--mip-rel-gap', type=float, default=1e-6, metavar='G')
    command.add_argument('--json', action='store_true',
                         help='print one JSON object instead of a summary')


def _report(result: Abstraction, seconds: float) -> dict:
    """Return the object that ``solve --json`` prints."""
    leaves = result.leaves
    return {
        'I_X': result.I_X,
        'I_Y': result.I_Y,
        'I_XY': result.tree.I_XY,
        'H_X': result.tree.H_X,
        'num_leaves': len(leaves),
        'status': result.status,
        'mip_gap': result.gap,
        'seconds': seconds,
        'leaves': np.stack([leaves.row, leaves.col, leaves.size], axis=1).tolist(),
    }


def _summary(spec: str, result: Abstraction, seconds: float) -> str:
    """Return the summary that ``solve`` prints without ``--json``."""
    tree = result.tree
    share = kept_share(result.I_Y, tree.I_XY)
    gap = 'n/a' if result.gap is None else f'{result.gap:.2e}'
    return '\n'.join([
        f'map      {spec}: {tree.shape[1]} x {tree.shape[0]} cells, tree depth {tree.depth}',
        f'method   {result.method}, status {result.status}, gap {gap}',
        f'I_X      {result.I_X:.6f} nats of H(X) = {tree.H_X:.6f}',
        f'I_Y      {result.I_Y:.6f} nats of I(X;Y) = {tree.I_XY:.6f} ({100 * share:.1f}%)',
        f'leaves   {len(result.leaves)}',
        f'seconds  {seconds:.3f}',
    ])


def _check_numbers(args: argparse.Namespace, names: tuple[str, ...]) -> None:
    """Raise InputError if an option, or a value of a list option, is NaN."""
    for name in names:
        value = getattr(args, name, None)
        values = value if isinstance(value, list) else [value]
        if any(item is not None and math.isnan(item) for item in values):
            raise InputError(f'--{name.replace("_", "-")} is NaN')


_NUMBERS = ('D', 'D_hat', 'beta', 'unknown_probability', 'time_limit', 'mip_rel_gap', 'dpi',
            'start', 'goal', 'tolerance', 'occupancy_weight')


def _solve(args: argparse.Namespace) -> int:
    """Run ``solve``: one budget, printed as JSON or as a summary."""
    _check_numbers(args, _NUMBERS)
    if args.method != 'qtree' and args.D is None and args.D_hat is None \
            and args.max_leaves is None:
        raise InputError('give --D NATS (rate form), --D-hat NATS (relevance form) or '
                         '--max-leaves K (leaf form)')
    start = time.perf_counter()
    p_occupied, prior = load_grid(args.map, args.unknown_policy, args.unknown_probability)
    tree = QuadTree.from_grid(p_occupied, prior, copy=False)
    result = solve(tree, D=args.D, D_hat=args.D_hat, max_leaves=args.max_leaves,
                   method=args.method, beta=args.beta, time_limit=args.time_limit,
                   mip_rel_gap=args.mip_rel_gap, workers=args.workers)
    seconds = time.perf_counter() - start
    if args.json:
        print(json.dumps(_report(result, seconds)))
    else:
        print(_summary(args.map, result, seconds))
    return 0


def _render(args: argparse.Namespace) -> int:
    """Run ``render``: the map beside its abstractions, one panel per budget."""
    _check_numbers(args, _NUMBERS)
    check_figure_path(args.output)
    p_occupied, prior, unknown = _read_map(args.map, args.unknown_policy,
                                           args.unknown_probability)
    tree = QuadTree.from_grid(p_occupied, prior, copy=False)
    form, bounds = ('D', args.D) if args.D is not None else ('D_hat', args.D_hat)
    suffix = '' if args.method == 'milp' else f' ({args.method})'
    panels = []
    for bound in bounds:
        result = solve(tree, method=args.method, time_limit=args.time_limit,
                       mip_rel_gap=args.mip_rel_gap, workers=args.workers, **{form: bound})
        panels.append((f'{form} = {bound:g} nats{suffix}', result))
    render_abstractions(tree, p_occupied, panels, args.output, unknown=unknown, title=args.map,
                        dpi=args.dpi)
    for label, result in panels:
        share = kept_share(result.I_Y, tree.I_XY)
        print(f'{label:<24} I_X {result.I_X:9.6f}  I_Y {result.I_Y:9.6f} '
              f'({100 * share:5.1f}% of I(X;Y))  leaves {len(result.leaves)}  {result.status}')
    print(f'wrote {args.output}')
    return 0


def _plane_summary(spec: str, tree: QuadTree, points: list[dict], seconds: float) -> str:
    """Describe the plane: point counts, dominance and the uniform baseline at equal rate."""
    def share(value: float) -> str:
        return f'{100 * kept_share(value, tree.I_XY):6.2f}%'

    counts = ', '.join(f'{method} {sum(point["method"] == method for point in points)}'
                       for method in ('milp', *COMPARISONS))
    pairs = dominance_pairs(points)
    below = [best['I_Y'] - other['I_Y'] for other, best in pairs
             if best['I_Y'] < other['I_Y']]
    dominance = (f'the MILP is at or above all {len(pairs)} comparison points at their I_X'
                 if not below else
                 f'the MILP is below {len(below)} of {len(pairs)} comparison points at their '
                 f'I_X, by up to {-min(below):.3g} nats')
    lines = [
        f'map        {spec}: {tree.shape[1]} x {tree.shape[0]} cells, tree depth {tree.depth}',
        f'H(X)       {tree.H_X:.6f} nats, I(X;Y) {tree.I_XY:.6f} nats',
        f'points     {counts}',
        f'dominance  {dominance}',
    ]
    uniform = [(other, best) for other, best in pairs if other['method'] == 'uniform']
    if uniform:
        lines.append('equal rate  share of I(X;Y) kept by uniform 2^k x 2^k blocks and by the '
                     'MILP at the same I_X')
        lines.append('    k  block side  I_X nats   uniform     milp  milp status')
        for other, best in uniform:
            lines.append(f'   {other["k"]:2d}  {1 << other["k"]:10d}  {other["I_X"]:8.4f}  '
                         f'{share(other["I_Y"])}  {share(best["I_Y"])}  {best["status"]}')
    lines.append(f'seconds    {seconds:.1f}')
    return '\n'.join(lines)


def _plane(args: argparse.Namespace) -> int:
    """Run ``plane``: the information plane, as a figure, a JSON list or both."""
    _check_numbers(args, _NUMBERS)
    if args.output is None and args.json_path is None:
        raise InputError('give -o FIGURE, --json POINTS or both')
    if args.output is not None:
        check_figure_path(args.output)
    start = time.perf_counter()
    p_occupied, prior = load_grid(args.map, args.unknown_policy, args.unknown_probability)
    tree = QuadTree.from_grid(p_occupied, prior, copy=False)
    points = information_plane(tree, methods=args.methods, points=args.points,
                               betas=args.betas, relaxations=args.relaxations,
                               time_limit=args.time_limit, mip_rel_gap=args.mip_rel_gap,
                               workers=args.workers)
    seconds = time.perf_counter() - start
    written = []
    if args.json_path is not None:
        with open(args.json_path, 'w', encoding='utf-8') as stream:
            json.dump(points, stream, indent=1)
        written.append(args.json_path)
    if args.output is not None:
        plane_figure(points, args.output, h_x=tree.H_X, i_xy=tree.I_XY, title=args.map,
                     dpi=args.dpi)
        written.append(args.output)
    print(_plane_summary(args.map, tree, points, seconds))
    print(f'wrote      {", ".join(written)}')
    return 0


def _placed_occupancy(spec: str, p_occupied: np.ndarray) -> tuple[np.ndarray, float, tuple]:
    """Return a MAP's occupancy values, resolution and origin (x, y, yaw)."""
    if Path(spec).suffix in ('.yaml', '.yml'):
        map_data = load_map(spec)
        return map_data.occupancy, map_data.resolution, map_data.origin
    if spec.startswith('scenario:'):
        return _scenario(spec), SCENARIO_RESOLUTION, (0.0, 0.0, 0.0)
    # floor, so that 100 p >= lethal exactly where the value is >= lethal (p = 0.57 gives
    # 56.99999999999999, hence the nudge).
    return np.floor(100.0 * p_occupied + 1e-9).astype(np.int16), 1.0, (0.0, 0.0, 0.0)


def _plan(args: argparse.Namespace) -> int:
    """Run ``plan``: one budget's leaf graph and one path on it."""
    _check_numbers(args, _NUMBERS)
    p_occupied, prior = load_grid(args.map, args.unknown_policy, args.unknown_probability)
    started = time.perf_counter()
    tree = QuadTree.from_grid(p_occupied, prior, copy=False)
    result = solve(tree, D=args.D, D_hat=args.D_hat, max_leaves=args.max_leaves,
                   time_limit=args.time_limit, mip_rel_gap=args.mip_rel_gap,
                   workers=args.workers)
    solve_seconds = time.perf_counter() - started
    occupancy, resolution, origin = _placed_occupancy(args.map, p_occupied)
    graph = LeafGraph.build(result.leaves, occupancy, resolution=resolution, origin=origin,
                            lethal=args.lethal, allow_unknown=args.allow_unknown,
                            occupancy_weight=args.occupancy_weight)
    # Load the compiled query kernels first, so that query_seconds is the query's own time.
    warm_up()
    plan = graph.plan(args.start, args.goal, args.tolerance)
    if args.json:
        print(json.dumps({
            'found': plan.found, 'path': plan.poses.tolist(), 'length': plan.length,
            'leaves': graph.num_vertices, 'solve_seconds': solve_seconds,
            'graph_seconds': graph.seconds, 'query_seconds': plan.seconds,
        }))
    else:
        print('\n'.join([
            f'map      {args.map}: {tree.shape[1]} x {tree.shape[0]} cells of {resolution:g} m',
            f'leaves   {len(result.leaves)} ({result.status}), graph {graph.num_vertices} '
            f'vertices, {graph.num_edges} edges',
            f'path     {len(plan.poses)} poses, {plan.length:.3f} m' if plan.found else
            f'path     none: {plan.reason}',
            f'seconds  solve {solve_seconds:.3f}, graph {graph.seconds:.3f}, query '
            f'{plan.seconds:.4f}',
        ]))
    if not plan.found:
        print(f'ib-abstraction: no path: {plan.reason}', file=sys.stderr)
    return 0


_COMMANDS = {'solve': _solve, 'render': _render, 'plane': _plane, 'plan': _plan}


def main(argv=None) -> int:
    """
    Run ``ib-abstraction``.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        The exit status: 0 on success, 1 on bad input or a failed solve, 2 on bad usage.

    """
    args = _parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except (AbstractionError, OSError) as error:
        print(f'ib-abstraction: error: {error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
