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

"""The node's focus bookkeeping without ROS: poses, frames, the focus of a solve, reports."""

import math

from ib_abstraction_ros.focus_tracking import drop_reason
from ib_abstraction_ros.focus_tracking import focused_settings
from ib_abstraction_ros.focus_tracking import FocusPose
from ib_abstraction_ros.focus_tracking import FocusTracker
from ib_abstraction_ros.focus_tracking import frame_text
from ib_abstraction_ros.focus_tracking import ReportThrottle
from ib_abstraction_ros.pipeline import Focus
from ib_abstraction_ros.pipeline import Settings

IDENTITY = (0.0, 0.0, 0.0, 1.0)
FOCUSED = Settings(prior='focus')


def test_poses_are_taken_only_in_the_maps_frame():
    tracker = FocusTracker()
    # Before any map, a pose in any named frame is taken.
    assert tracker.rejection('odom', (1.0, 2.0, 0.0)) is None
    tracker.take_map('map')
    assert tracker.rejection('map', (1.0, 2.0, 0.5)) is None
    assert tracker.rejection('map', (math.nan, 2.0, 0.0)) == \
        'focus pose rejected: its position (nan, 2.0, 0.0) is not finite'
    assert tracker.rejection('', (1.0, 2.0, 0.0)) == \
        "focus pose rejected: its header.frame_id is empty; give it in the map's frame"
    assert tracker.rejection('odom', (1.0, 2.0, 0.0)) == (
        "focus pose rejected: its frame 'odom' is not the map's frame 'map', and the node "
        "transforms no poses (no TF): publish focus_pose in 'map'")


def test_a_pose_becomes_the_focus_when_it_moves_beyond_the_distance():
    tracker = FocusTracker()
    tracker.take_map('map')
    assert tracker.take_pose(FocusPose('map', 0.0, 0.0), True, 1.0)
    assert tracker.focus == FocusPose('map', 0.0, 0.0)
    # 0.6 m, then 1.0 m from the focus: kept as the latest pose, the focus stays.
    assert not tracker.take_pose(FocusPose('map', 0.6, 0.0), True, 1.0)
    assert not tracker.take_pose(FocusPose('map', 0.6, 0.8), True, 1.0)
    assert tracker.latest == FocusPose('map', 0.6, 0.8)
    assert tracker.focus == FocusPose('map', 0.0, 0.0)
    assert tracker.take_pose(FocusPose('map', 0.8, 0.8), True, 1.0)
    assert tracker.focus == FocusPose('map', 0.8, 0.8)
    # Distance 0: every pose that moves at all is a new focus, the same one is not.
    assert not tracker.take_pose(FocusPose('map', 0.8, 0.8), True, 0.0)
    assert tracker.take_pose(FocusPose('map', 0.8, 0.81), True, 0.0)


def test_without_the_focus_prior_poses_are_only_kept_until_it_is_on():
    tracker = FocusTracker()
    assert not tracker.take_pose(FocusPose('map', 3.0, 4.0), False, 1.0)
    assert tracker.latest == FocusPose('map', 3.0, 4.0) and tracker.focus is None
    tracker.focus_latest()
    assert tracker.focus == FocusPose('map', 3.0, 4.0)


def test_a_map_in_another_frame_drops_the_poses_of_the_old_one():
    tracker = FocusTracker()
    tracker.take_map('map')
    tracker.take_pose(FocusPose('map', 1.0, 1.0), True, 1.0)
    tracker.take_pose(FocusPose('map', 1.5, 1.0), True, 1.0)
    assert tracker.take_map('map') is None and tracker.focus is not None
    assert tracker.take_map('odom') == FocusPose('map', 1.5, 1.0)
    assert tracker.map_frame == 'odom' and tracker.latest is None and tracker.focus is None
    assert drop_reason(FocusPose('map', 1.5, 1.0), 'odom') == (
        "focus pose dropped: it is in frame 'map', the new map in 'odom'; the map is solved "
        'with the uniform prior until a focus_pose comes in its frame')


def test_focused_settings_place_the_focus_on_the_grid():
    focus = FocusPose('map', 3.0, 4.0)
    settings, reason = focused_settings(FOCUSED, focus, 'map', (1.0, 1.0, 0.0), IDENTITY, 0.25)
    assert reason is None
    assert settings.focus == Focus(x=3.0, y=4.0, u=2.0, v=3.0, resolution=0.25)
    # A quarter turn of the grid: its u axis is the frame's y.
    quarter = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    settings, _ = focused_settings(FOCUSED, focus, 'map', (0.0, 0.0, 0.0), quarter, 0.5)
    assert math.isclose(settings.focus.u, 4.0) and math.isclose(settings.focus.v, -3.0)


def test_focused_settings_leave_the_settings_without_a_focus_that_applies():
    focus = FocusPose('map', 3.0, 4.0)
    origin = (0.0, 0.0, 0.0)
    assert focused_settings(Settings(), focus, 'map', origin, IDENTITY, 0.25) == \
        (Settings(), None)
    assert focused_settings(FOCUSED, None, 'map', origin, IDENTITY, 0.25) == (FOCUSED, None)
    assert focused_settings(FOCUSED, focus, 'odom', origin, IDENTITY, 0.25) == (FOCUSED, None)
    settings, reason = focused_settings(FOCUSED, focus, 'map', origin, (0.0, 0.0, 0.0, 0.0),
                                        0.25)
    assert settings == FOCUSED
    assert reason == ('focus pose not used: the grid origin orientation is a zero quaternion; '
                      'the map is solved with the uniform prior')


def test_the_throttle_lets_each_text_through_once_a_period():
    throttle = ReportThrottle(1.0)
    assert throttle.allow('a', 10.0)
    assert not throttle.allow('a', 10.5)
    assert throttle.allow('b', 10.5)
    assert throttle.allow('a', 11.0)
    assert not throttle.allow('a', 11.9)
    # Past a hundred texts it forgets them all, so a stream of changing texts stays bounded.
    for index in range(101):
        assert throttle.allow(f'text {index}', 12.0)
    assert throttle.allow('text 0', 12.0)


def test_frame_text_cuts_long_frames():
    assert frame_text('map') == 'map'
    assert frame_text('f' * 64) == 'f' * 64
    assert frame_text('f' * 70) == 'f' * 64 + '... (70 characters)'
