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
The node's focus bookkeeping without ROS: which pose is the focus, and when to solve again.

A :class:`FocusTracker` keeps the frame of the last map, the last focus pose taken and the
focus of the last solve asked for. A pose is taken only in the map's frame (the node
transforms no poses); with the ``focus`` prior, one that has moved more than
``focus_resolve_distance`` from the focus becomes the focus and has the map solved again.
A map in another frame drops the poses of the old one. :func:`focused_settings` puts the focus
into a solve's settings, in the map's grid axes, and a :class:`ReportThrottle` keeps a stream
of the same bad pose to one report a second. This module uses no ROS.
"""

import dataclasses
from dataclasses import dataclass
import math

from .errors import InputError
from .focus import grid_point
from .pipeline import Focus
from .pipeline import Settings

__all__ = [
    'FOCUS_REPORT_PERIOD',
    'FocusPose',
    'FocusTracker',
    'ReportThrottle',
    'drop_reason',
    'focused_settings',
    'frame_text',
]

# The same focus pose problem is reported at most this often, in seconds.
FOCUS_REPORT_PERIOD = 1.0
# Longest frame id quoted in a message, in characters.
_MAX_FRAME_TEXT = 64
# A throttle forgets every text once it holds more than this many.
_MAX_TEXTS = 100


def frame_text(frame: str) -> str:
    """Return a frame id for a message, cut at 64 characters."""
    if len(frame) > _MAX_FRAME_TEXT:
        return f'{frame[:_MAX_FRAME_TEXT]}... ({len(frame)} characters)'
    return frame


@dataclass(frozen=True)
class FocusPose:
    """A focus pose: its frame and its position in that frame, in metres."""

    frame: str
    x: float
    y: float


class FocusTracker:
    """The frame of the last map, the last focus pose taken and the focus of the last solve."""

    def __init__(self) -> None:
        self.map_frame: str | None = None
        self.latest: FocusPose | None = None
        self.focus: FocusPose | None = None

    def take_map(self, frame: str) -> FocusPose | None:
        """Note the frame of a new map; return the pose dropped for being in another, if any."""
        self.map_frame, dropped = frame, None
        if self.latest is not None and self.latest.frame != frame:
            dropped, self.latest = self.latest, None
        if self.focus is not None and self.focus.frame != frame:
            dropped, self.focus = dropped or self.focus, None
        return dropped

    def rejection(self, frame: str, position: tuple[float, float, float]) -> str | None:
        """Return why a focus pose cannot be taken, or None."""
        if not all(math.isfinite(value) for value in position):
            x, y, z = position
            return f'focus pose rejected: its position ({x}, {y}, {z}) is not finite'
        if not frame:
            return ("focus pose rejected: its header.frame_id is empty; give it in the map's "
                    'frame')
        if self.map_frame is not None and frame != self.map_frame:
            return (f"focus pose rejected: its frame '{frame_text(frame)}' is not the map's "
                    f"frame '{frame_text(self.map_frame)}', and the node transforms no poses "
                    f"(no TF): publish focus_pose in '{frame_text(self.map_frame)}'")
        return None

    def take_pose(self, pose: FocusPose, focused: bool, distance: float) -> bool:
        """
        Keep a pose that :meth:`rejection` accepts; return whether to solve the map again.

        Parameters
        ----------
        pose : FocusPose
            The pose.
        focused : bool
            Whether the ``focus`` prior is on; without it the pose is only kept.
        distance : float
            ``focus_resolve_distance``: how far, in metres, the pose must be from the focus
            to become the focus.

        Returns
        -------
        bool
            True when the pose has become the focus.

        """
        self.latest = pose
        if not focused:
            return False
        focus = self.focus
        if focus is not None and focus.frame == pose.frame and \
                math.hypot(pose.x - focus.x, pose.y - focus.y) <= distance:
            return False
        self.focus = pose
        return True

    def focus_latest(self) -> None:
        """Make the last pose taken the focus, as the ``focus`` prior is switched on."""
        self.focus = self.latest


def drop_reason(dropped: FocusPose, map_frame: str) -> str:
    """Return the report of a pose dropped by :meth:`FocusTracker.take_map`."""
    return (f"focus pose dropped: it is in frame '{frame_text(dropped.frame)}', the new map in "
            f"'{frame_text(map_frame)}'; the map is solved with the uniform prior until a "
            'focus_pose comes in its frame')


def focused_settings(settings: Settings, focus: FocusPose | None, frame: str, origin_position,
                     origin_orientation, resolution: float) -> tuple[Settings, str | None]:
    """
    Return the settings of a map's solve, with the focus where it applies, and why not.

    Parameters
    ----------
    settings : Settings
        The node's settings.
    focus : FocusPose or None
        The focus of the solve asked for.
    frame : str
        The map's frame; a focus in another frame is not used.
    origin_position, origin_orientation : sequence of float
        The map's origin, (x, y, z) and the quaternion (x, y, z, w), as
        :func:`~ib_abstraction_ros.focus.grid_point` takes them.
    resolution : float
        The map's metres per cell.

    Returns
    -------
    tuple
        The settings, with :class:`~ib_abstraction_ros.pipeline.Focus` under the ``focus``
        prior and a focus in the map's frame; and None, or the report of a focus that cannot
        be placed on the grid (the map is then solved with the uniform prior).

    """
    if settings.prior != 'focus' or focus is None or focus.frame != frame:
        return settings, None
    try:
        u, v = grid_point((focus.x, focus.y), origin_position, origin_orientation)
    except InputError as error:
        return settings, f'focus pose not used: {error}; the map is solved with the uniform prior'
    return dataclasses.replace(settings, focus=Focus(x=focus.x, y=focus.y, u=u, v=v,
                                                     resolution=float(resolution))), None


class ReportThrottle:
    """
    Let each report text through at most once a period.

    Parameters
    ----------
    period : float
        Seconds between two reports of the same text.

    """

    def __init__(self, period: float = FOCUS_REPORT_PERIOD) -> None:
        self.period = period
        self._last: dict[str, float] = {}

    def allow(self, text: str, now: float) -> bool:
        """Return whether to report ``text`` at ``now`` (seconds), noting it if so."""
        if now - self._last.get(text, -math.inf) < self.period:
            return False
        if len(self._last) > _MAX_TEXTS:
            self._last.clear()
        self._last[text] = now
        return True
