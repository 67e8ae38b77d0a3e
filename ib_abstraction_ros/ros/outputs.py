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
The node's publishers, its own four and a grid and a marker publisher per budget of a fleet.

The node's own are ``abstract_map``, ``abstract_map_markers``, ``information_plane`` and
``/diagnostics``; a budget's, ``abstract_map/<name>`` and ``abstract_map_markers/<name>``.

:class:`Outputs` creates and destroys them through the node's own functions (the lifecycle
node's publishers are lifecycle publishers), and publishes to an :class:`Output` by name, so
that a budget whose publishers the parameters have removed meanwhile is skipped.
"""

from dataclasses import dataclass
import enum
import threading
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from .qos import DIAGNOSTICS_QOS
from .qos import MAP_QOS

__all__ = ['Kind', 'Output', 'Outputs']


class Kind(enum.Enum):
    """Which of the node's publishers."""

    GRID = enum.auto()
    MARKERS = enum.auto()
    PLANE = enum.auto()
    DIAGNOSTICS = enum.auto()


@dataclass(frozen=True)
class Output:
    """A publisher of the node; of a budget by name ('' for abstract_map and the rest)."""

    kind: Kind
    budget: str = ''


# The node's own publishers: message type, topic and QoS.
_TOPICS = {
    Kind.GRID: (OccupancyGrid, 'abstract_map', MAP_QOS),
    Kind.MARKERS: (MarkerArray, 'abstract_map_markers', MAP_QOS),
    Kind.PLANE: (Float64MultiArray, 'information_plane', MAP_QOS),
    Kind.DIAGNOSTICS: (DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS),
}
# A budget's publishers: message type and topic prefix.
_BUDGET_TOPICS = {
    Kind.GRID: (OccupancyGrid, 'abstract_map/'),
    Kind.MARKERS: (MarkerArray, 'abstract_map_markers/'),
}


class Outputs:
    """
    The publishers of a node, created by :meth:`create` and destroyed by :meth:`close`.

    Parameters
    ----------
    create : callable
        ``create(msg_type, topic, qos)`` returns a new publisher of the node.
    destroy : callable
        ``destroy(publisher)`` destroys one.

    """

    def __init__(self, create: Callable[[type, str, QoSProfile], Publisher],
                 destroy: Callable[[Publisher], None]) -> None:
        self._create, self._destroy = create, destroy
        self._lock = threading.Lock()
        self._publishers: dict[Output, Publisher] = {}
        self._budgets: list[str] = []

    def create(self) -> None:
        """Create the node's own publishers."""
        publishers = {Output(kind): self._create(*topic) for kind, topic in _TOPICS.items()}
        with self._lock:
            self._publishers.update(publishers)

    def update(self, names: list[str]) -> None:
        """Have one grid and one marker publisher per budget named, and no others."""
        with self._lock:
            if self._budgets == names:
                return
            old = self._publishers
            publishers = {target: publisher for target, publisher in old.items()
                          if not target.budget}
            for name in names:
                for kind, (msg_type, prefix) in _BUDGET_TOPICS.items():
                    target = Output(kind, name)
                    publishers[target] = (old[target] if target in old else
                                          self._create(msg_type, prefix + name, MAP_QOS))
            self._publishers, self._budgets = publishers, list(names)
            for target, publisher in old.items():
                if target not in publishers:
                    self._destroy(publisher)

    def topic(self, kind: Kind) -> str:
        """Return the topic of one of the node's own publishers."""
        return self._publishers[Output(kind)].topic_name

    def map_topics(self) -> list[str]:
        """Return the topics of the grids and markers: the node's own, then each budget's."""
        with self._lock:
            return [publisher.topic_name for target, publisher in self._publishers.items()
                    if target.kind in (Kind.GRID, Kind.MARKERS)]

    def publish(self, messages: list[tuple[Output, object]]) -> None:
        """Publish messages; a target without a publisher (a budget removed) is skipped."""
        with self._lock:
            for target, message in messages:
                publisher = self._publishers.get(target)
                if publisher is not None:
                    publisher.publish(message)

    def close(self) -> None:
        """Destroy every publisher."""
        with self._lock:
            publishers, self._publishers, self._budgets = self._publishers, {}, []
        for publisher in publishers.values():
            self._destroy(publisher)
