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
Figures: a map beside its abstractions, and the normalised information plane.

matplotlib is the optional ``plot`` extra. It is imported only when a figure is drawn, and
only its Agg canvas is used, so no display is needed and pyplot's global state is untouched.
Without it every function raises :class:`MissingExtraError`, which says how to install it.
"""

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import AbstractionError, InputError
from .plane import dominance_pairs, kept_share
from .quadtree import QuadTree
from .solvers import Abstraction

__all__ = ['check_figure_path', 'MissingExtraError', 'PLOT_EXTRA', 'plane_figure',
           'render_abstractions', 'require_matplotlib']

PLOT_EXTRA = 'install the plot extra: pip install ib_abstraction_ros[plot]'

# Free cells white, occupied black, as map_server draws them; unknown cells tinted blue.
_UNKNOWN = (0.2, 0.45, 0.85)
_UNKNOWN_ALPHA = 0.35
_OUTLINE = '#e8590c'
_PANEL_INCHES = 3.2
_COLORS = {'milp': '#1f5fa8', 'qtree': '#e8590c', 'relaxation': '#2b9348', 'uniform': '#7b2cbf'}


class MissingExtraError(AbstractionError, ImportError):
    """An optional extra that the call needs is not installed."""


def require_matplotlib() -> tuple:
    """
    Import matplotlib's Figure and Agg canvas.

    Returns
    -------
    tuple
        The ``Figure`` class and the ``FigureCanvasAgg`` class.

    Raises
    ------
    MissingExtraError
        If matplotlib is not installed.

    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingExtraError(f'matplotlib is not installed; {PLOT_EXTRA}') from None
    return Figure, FigureCanvasAgg


def check_figure_path(path) -> None:
    """
    Check, before any work, that a figure can be written to a path.

    Parameters
    ----------
    path : str or Path
        The file to write; its suffix picks the format.

    Raises
    ------
    MissingExtraError
        If matplotlib is not installed.
    InputError
        If the suffix names no format that matplotlib writes.

    """
    _, canvas_class = require_matplotlib()
    suffix = Path(path).suffix.lstrip('.').lower()
    formats = canvas_class.get_supported_filetypes()
    if suffix not in formats:
        raise InputError(f'cannot write {path}: the file name must end in one of '
                         f'{", ".join("." + name for name in sorted(formats))}')


def _new_figure(path, figsize: tuple[float, float], dpi: float):
    """Return a figure on an Agg canvas, after checking the path and the dpi."""
    check_figure_path(path)
    if not dpi > 0:
        raise InputError(f'dpi must be > 0, got {dpi!r}')
    figure_class, canvas_class = require_matplotlib()
    figure = figure_class(figsize=figsize, dpi=dpi, layout='constrained')
    canvas_class(figure)
    return figure


def _draw_grid(axes, values: np.ndarray, unknown: np.ndarray | None):
    """Shade a grid of p(y=1) on 0..1 with unknown cells tinted; return the image."""
    from matplotlib.colors import ListedColormap

    height, width = values.shape
    extent = (0, width, 0, height)
    gray = np.linspace(1.0, 0.0, 256)
    colormap = ListedColormap(np.stack([gray, gray, gray], axis=1)).with_extremes(bad=_UNKNOWN)
    image = axes.imshow(np.ma.masked_invalid(values), cmap=colormap, vmin=0.0, vmax=1.0,
                        origin='lower', interpolation='nearest', extent=extent)
    if unknown is not None and unknown.any():
        tint = np.zeros((height, width, 4))
        tint[unknown] = (*_UNKNOWN, _UNKNOWN_ALPHA)
        axes.imshow(tint, origin='lower', interpolation='nearest', extent=extent)
    axes.set_xticks([])
    axes.set_yticks([])
    axes.set_xlim(0, width)
    axes.set_ylim(0, height)
    return image


def _draw_outlines(axes, result: Abstraction, linewidth: float) -> None:
    """Outline every leaf, clipped to the map."""
    from matplotlib.collections import PolyCollection

    leaves = result.leaves
    height, width = leaves.shape
    x0, y0 = leaves.col, leaves.row
    x1, y1 = np.minimum(x0 + leaves.size, width), np.minimum(y0 + leaves.size, height)
    corners = np.stack([np.stack([x0, y0], 1), np.stack([x1, y0], 1),
                        np.stack([x1, y1], 1), np.stack([x0, y1], 1)], axis=1)
    axes.add_collection(PolyCollection(corners, facecolors='none', edgecolors=_OUTLINE,
                                       linewidths=linewidth))


def render_abstractions(tree: QuadTree, p_occupied: np.ndarray,
                        panels: Sequence[tuple[str, Abstraction]], path, *,
                        unknown: np.ndarray | None = None, title: str | None = None,
                        dpi: float = 110.0) -> Path:
    """
    Draw a map beside its abstractions and write the figure.

    The map panel shades every cell by p(y=1|x); each abstraction panel shades every leaf by
    p(y=1|t) and outlines it. Cells that are unknown in the map are tinted blue in every
    panel, and a leaf without mass (all unknown under the ``ignore`` policy) is solid blue.

    Parameters
    ----------
    tree : QuadTree
        The full tree of the map.
    p_occupied : ndarray
        p(y=1|x) of the map, shape (H, W), row index y.
    panels : sequence of (str, Abstraction)
        A label, such as the budget, and the abstraction, one panel each.
    path : str or Path
        The file to write; its suffix picks the format (``.png``, ``.pdf``, ``.svg``...).
    unknown : ndarray of bool, optional
        (H, W) mask of the unknown cells.
    title : str, optional
        The figure's title, such as the map's name.
    dpi : float
        Resolution of raster formats.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    MissingExtraError
        If matplotlib is not installed.
    InputError
        If the format or dpi is not supported, or an array has the wrong shape.

    """
    p_occupied = np.asarray(p_occupied, dtype=np.float64)
    if p_occupied.shape != tree.shape or (unknown is not None
                                          and np.shape(unknown) != tree.shape):
        raise InputError(f'the map and the unknown mask must have the shape of the tree, '
                         f'{tree.shape}')
    height, width = tree.shape
    count = 1 + len(panels)
    panel_height = _PANEL_INCHES * min(max(height / width, 0.4), 2.5)
    figure = _new_figure(path, (count * _PANEL_INCHES + 0.9, panel_height + 1.0), dpi)
    axes = figure.subplots(1, count, squeeze=False)[0]
    image = _draw_grid(axes[0], p_occupied, unknown)
    axes[0].set_title(f'map, {width} x {height} cells\nH(X) = {tree.H_X:.3f} nats\n'
                      f'I(X;Y) = {tree.I_XY:.4f} nats', fontsize=9)
    cell_points = 72.0 * _PANEL_INCHES / max(height, width)
    linewidth = min(0.5, max(0.1, 0.15 * cell_points))
    for panel_axes, (label, result) in zip(axes[1:], panels):
        leaves = result.leaves
        noun = 'leaf' if len(leaves) == 1 else 'leaves'
        _draw_grid(panel_axes, leaves.paint(leaves.p_occupied), unknown)
        _draw_outlines(panel_axes, result, linewidth)
        panel_axes.set_title(f'{label}\nI_X = {result.I_X:.3f}, I_Y = {result.I_Y:.4f} nats\n'
                             f'{kept_share(result.I_Y, tree.I_XY):.1%} of I(X;Y), '
                             f'{len(leaves)} {noun}', fontsize=9)
    figure.colorbar(image, ax=list(axes), shrink=0.8, label='p(y=1|t)')
    if unknown is not None and unknown.any():
        from matplotlib.patches import Patch
        figure.legend(handles=[Patch(facecolor=(*_UNKNOWN, _UNKNOWN_ALPHA),
                                     edgecolor='none', label='unknown cells')],
                      loc='outside lower center', fontsize=8, frameon=False)
    if title:
        figure.suptitle(title, fontsize=10)
    figure.savefig(path)
    return Path(path)


def _normalised(points: list[dict], h_x: float, i_xy: float) -> tuple[np.ndarray, np.ndarray]:
    """Return I_X / H(X) and I_Y / I(X;Y) of points."""
    x = np.array([point['I_X'] / h_x if h_x > 0 else 0.0 for point in points])
    y = np.array([kept_share(point['I_Y'], i_xy) for point in points])
    return x, y


# The limits of the plane, and its zoom on the top of the curve in axes fractions: (left,
# bottom, width, height).
_XLIM = (-0.02, 1.04)
_YLIM = (-0.02, 1.06)
_INSET = (0.45, 0.33, 0.52, 0.4)


def _staircase(x: np.ndarray, y: np.ndarray, at: float) -> float:
    """Return the MILP staircase's height at a normalised rate, 0 left of its first step."""
    below = np.flatnonzero(x <= at)
    return float(y[below[-1]]) if below.size else 0.0


def _zoom(points: list[dict], h_x: float, i_xy: float, milp_x: np.ndarray,
          milp_y: np.ndarray) -> tuple | None:
    """
    Return the ((x0, x1), (y0, y1)) limits of a zoom on the top of the curve, or None.

    The zoom starts where the MILP keeps 90% of I(X;Y) and spans the points to its right; it
    is drawn only when the staircase passes above the inset, so that it hides no point.
    """
    reached = np.flatnonzero(milp_y >= 0.9)
    if not reached.size:
        return None
    start = float(milp_x[reached[0]])
    x, y = _normalised(points, h_x, i_xy)
    low = float(y[x >= start].min())
    inset_left = _XLIM[0] + _INSET[0] * (_XLIM[1] - _XLIM[0])
    inset_top = _YLIM[0] + (_INSET[1] + _INSET[3]) * (_YLIM[1] - _YLIM[0])
    if low > 0.999 or _staircase(milp_x, milp_y, inset_left) < inset_top + 0.05:
        return None
    margin = 0.1 * (1.0 - low)
    return (start - 0.02, 1.02), (low - margin, 1.0 + margin)


def _draw_plane(axes, points: list[dict], h_x: float, i_xy: float,
                labels: bool) -> tuple[np.ndarray, np.ndarray]:
    """Draw the points on axes; return the MILP's normalised points by increasing rate."""
    milp = sorted((point for point in points if point['method'] == 'milp'),
                  key=lambda point: (point['I_X'], point['I_Y']))
    pairs = dominance_pairs(points)
    if pairs:
        from matplotlib.collections import LineCollection
        low_x, low_y = _normalised([other for other, _ in pairs], h_x, i_xy)
        _, high_y = _normalised([best for _, best in pairs], h_x, i_xy)
        segments = np.stack([np.stack([low_x, low_y], 1), np.stack([low_x, high_y], 1)], 1)
        axes.add_collection(LineCollection(segments, colors='0.35', linewidths=0.8,
                                           linestyles=':', label='MILP at the same I_X'))
    x, y = _normalised(milp, h_x, i_xy)
    if milp:
        end = max(1.0, float(x.max()))
        axes.step(np.append(x, end), np.append(y, y[-1]), where='post',
                  color=_COLORS['milp'], linewidth=1.3, label='MILP, swept over D')
        axes.plot(x, y, '.', color=_COLORS['milp'], markersize=3)
        jump = np.flatnonzero(y > 0)
        if labels and jump.size:
            axes.annotate('root expansion', xy=(x[jump[0]], 0.5 * y[jump[0]]),
                          xytext=(x[jump[0]] + 0.04, 0.5 * y[jump[0]]), fontsize=8,
                          va='center', color=_COLORS['milp'])
    styles = (('qtree', 's', 'Q-tree search, swept over beta'),
              ('relaxation', '^', 'convex relaxation, z >= 0.5'),
              ('uniform', 'D', 'uniform 2^k x 2^k blocks'))
    for method, marker, label in styles:
        chosen = [point for point in points if point['method'] == method]
        if not chosen:
            continue
        other_x, other_y = _normalised(chosen, h_x, i_xy)
        axes.plot(other_x, other_y, marker=marker, linestyle='none', markersize=5,
                  markerfacecolor='none', color=_COLORS[method], label=label)
        if method == 'uniform' and labels:
            for point, x_k, y_k in zip(chosen, other_x, other_y):
                right = x_k > 0.9
                axes.annotate(f'k={point["k"]}', xy=(x_k, y_k), xytext=(-4 if right else 4, -9),
                              textcoords='offset points', fontsize=7,
                              ha='right' if right else 'left', color=_COLORS[method])
    return x, y


def plane_figure(points: list[dict], path, *, h_x: float, i_xy: float,
                 title: str | None = None, dpi: float = 110.0) -> Path:
    """
    Draw the normalised information plane of plane points and write the figure.

    The MILP is a staircase through its points: the best I_Y at each rate is a step
    function, flat at 0 until the rate of expanding the root. Dotted segments join every
    comparison point to the MILP point solved at its I_X. An inset zooms on the top of the
    curve, where the methods differ by a few percent of I(X;Y), when it hides no point.

    Parameters
    ----------
    points : list of dict
        Points as from :func:`ib_abstraction_ros.plane.information_plane`.
    path : str or Path
        The file to write; its suffix picks the format.
    h_x, i_xy : float
        H(X) and I(X;Y) of the map, in nats, that normalise the axes.
    title : str, optional
        The first line of the figure's title, such as the map's name.
    dpi : float
        Resolution of raster formats.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    MissingExtraError
        If matplotlib is not installed.
    InputError
        If the format or dpi is not supported.

    """
    figure = _new_figure(path, (6.4, 4.8), dpi)
    axes = figure.subplots()
    milp_x, milp_y = _draw_plane(axes, points, h_x, i_xy, labels=True)
    axes.set_xlim(*_XLIM)
    axes.set_ylim(*_YLIM)
    axes.set_xlabel('I(T;X) / H(X)')
    axes.set_ylabel('I(T;Y) / I(X;Y)')
    axes.grid(alpha=0.3)
    zoom = _zoom(points, h_x, i_xy, milp_x, milp_y)
    if zoom is not None:
        inset = axes.inset_axes(_INSET)
        _draw_plane(inset, points, h_x, i_xy, labels=False)
        inset.set_xlim(*zoom[0])
        inset.set_ylim(*zoom[1])
        inset.tick_params(labelsize=7)
        inset.grid(alpha=0.3)
        axes.indicate_inset_zoom(inset, edgecolor='0.5')
    if axes.get_legend_handles_labels()[0]:
        axes.legend(loc='lower right', fontsize=7)
    heading = f'H(X) = {h_x:.3f} nats, I(X;Y) = {i_xy:.4f} nats'
    axes.set_title(f'{title}\n{heading}' if title else heading, fontsize=10)
    figure.savefig(path)
    return Path(path)
