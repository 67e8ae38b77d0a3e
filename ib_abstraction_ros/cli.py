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

``ib-abstraction solve MAP (--D NATS | --D-hat NATS) [--method ...] [--json]`` where MAP is a
map_server YAML, a ``.npy`` array of p(occupied) (rows = y) or ``scenario:NAME[:SIZE[:SEED]]``.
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
from .quadtree import QuadTree
from .scenarios import make_scenario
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
    if spec.startswith('scenario:'):
        occupancy = _scenario(spec)
    elif spec.endswith('.npy'):
        try:
            grid = np.load(spec, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise MapFileError(f'cannot read {spec}: {error}') from None
        if not np.issubdtype(grid.dtype, np.number) or grid.dtype == np.complex128:
            raise MapFileError(f'{spec} does not hold a real array')
        return np.asarray(grid, dtype=np.float64), None
    elif Path(spec).suffix in ('.yaml', '.yml'):
        occupancy = load_map(spec).occupancy
    else:
        raise InputError(f'MAP must be a .yaml, a .npy or scenario:NAME, got {spec!r}')
    return occupancy_to_probability(occupancy, unknown_policy, unknown_probability)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='ib-abstraction',
        description='Information-bottleneck quadtree abstractions of occupancy maps.')
    commands = parser.add_subparsers(dest='command', required=True)
    solve_command = commands.add_parser(
        'solve', help='solve one budget and print the abstraction',
        description='Solve the rate form (--D) or the relevance form (--D-hat).')
    solve_command.add_argument(
        'map', metavar='MAP',
        help='map_server YAML, .npy array of p(occupied) or scenario:NAME[:SIZE[:SEED]]')
    budget = solve_command.add_mutually_exclusive_group()
    budget.add_argument('--D', type=float, metavar='NATS', dest='D',
                        help='rate budget: maximise I_Y s.t. I_X <= D')
    budget.add_argument('--D-hat', type=float, metavar='NATS', dest='D_hat',
                        help='relevance floor: minimise I_X s.t. I_Y >= D_hat')
    solve_command.add_argument('--method', choices=METHODS, default='milp')
    solve_command.add_argument('--beta', type=float,
                               help='Q-tree search trade-off (required by --method qtree)')
    solve_command.add_argument('--unknown-policy', choices=UNKNOWN_POLICIES,
                               default='probability')
    solve_command.add_argument('--unknown-probability', type=float, default=0.5, metavar='P')
    solve_command.add_argument('--time-limit', type=float, default=60.0, metavar='S')
    solve_command.add_argument('--mip-rel-gap', type=float, default=1e-6)
    solve_command.add_argument('--json', action='store_true',
                               help='print one JSON object instead of a summary')
    return parser


def _report(result: Abstraction, seconds: float) -> dict:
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
    tree = result.tree
    share = result.I_Y / tree.I_XY if tree.I_XY > 0 else 1.0
    gap = 'n/a' if result.gap is None else f'{result.gap:.2e}'
    return '\n'.join([
        f'map      {spec}: {tree.shape[1]} x {tree.shape[0]} cells, tree depth {tree.depth}',
        f'method   {result.method}, status {result.status}, gap {gap}',
        f'I_X      {result.I_X:.6f} nats of H(X) = {tree.H_X:.6f}',
        f'I_Y      {result.I_Y:.6f} nats of I(X;Y) = {tree.I_XY:.6f} ({100 * share:.1f}%)',
        f'leaves   {len(result.leaves)}',
        f'seconds  {seconds:.3f}',
    ])


def _solve(args: argparse.Namespace) -> int:
    for name in ('D', 'D_hat', 'beta', 'unknown_probability', 'time_limit', 'mip_rel_gap'):
        value = getattr(args, name)
        if value is not None and math.isnan(value):
            raise InputError(f'--{name.replace("_", "-")} is NaN')
    if args.method != 'qtree' and args.D is None and args.D_hat is None:
        raise InputError('give --D NATS (rate form) or --D-hat NATS (relevance form)')
    start = time.perf_counter()
    p_occupied, prior = load_grid(args.map, args.unknown_policy, args.unknown_probability)
    tree = QuadTree.from_grid(p_occupied, prior)
    result = solve(tree, D=args.D, D_hat=args.D_hat, method=args.method, beta=args.beta,
                   time_limit=args.time_limit, mip_rel_gap=args.mip_rel_gap)
    seconds = time.perf_counter() - start
    if args.json:
        print(json.dumps(_report(result, seconds)))
    else:
        print(_summary(args.map, result, seconds))
    return 0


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
        return _solve(args)
    except (AbstractionError, OSError) as error:
        print(f'ib-abstraction: error: {error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
