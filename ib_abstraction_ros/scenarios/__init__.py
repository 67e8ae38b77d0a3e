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
Synthetic occupancy maps for tests, examples and benchmarks.

Every scenario is deterministic: the same seed and size give the same array, built from
:func:`numpy.random.default_rng`. A scenario returns ``int8`` occupancy in -1..100 in the
``nav_msgs/OccupancyGrid`` convention (row index = y, row 0 at the bottom). Its layout is
drawn in coordinates relative to the map's sides, so one seed gives the same world at every
size, sampled more finely on a larger grid. :func:`slam_frames` plays a floor plan as the
growing map of a robot that explores it, one :class:`~ib_abstraction_ros.maps.MapData` per
step.

One module per kind of map, and two that list and sequence them:

- ``elevation``: :func:`terrain`, a smooth elevation-like field;
- ``building``: :func:`floorplan`, rooms off two crossing corridors;
- ``exploration``: :func:`slam` and :func:`slam_frames`, a floor plan as a robot maps it;
- ``registry``: :data:`SCENARIOS` by name and :func:`make_scenario`;
- ``frames``: :func:`scenario_frames` and :data:`DEFAULT_FRAME_COUNTS`;
- ``common``: the occupancy values, :data:`SCENARIO_RESOLUTION` and the argument checks.
"""

from .building import floorplan
from .common import SCENARIO_RESOLUTION
from .elevation import terrain
from .exploration import slam, slam_frames
from .frames import DEFAULT_FRAME_COUNTS, scenario_frames
from .registry import make_scenario, SCENARIOS

__all__ = [
    'DEFAULT_FRAME_COUNTS',
    'SCENARIOS',
    'SCENARIO_RESOLUTION',
    'floorplan',
    'make_scenario',
    'scenario_frames',
    'slam',
    'slam_frames',
    'terrain',
]
