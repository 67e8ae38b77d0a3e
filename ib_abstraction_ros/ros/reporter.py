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
The node's reports of problems: each a status on ``/diagnostics``, then a line in the log.

A :class:`Reporter` names each status after the node and what it is about (``<node>: map
abstraction [budget]``, ``<node>: plan [budget]``, ``<node>: focus pose``), logs a report once
it is published, and lets the same focus pose problem through at most once a second.
"""

import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node

from . import conversions
from .diagnostics import map_values
from .diagnostics import stamp_text
from .outputs import Kind
from .outputs import Output
from ..focus_tracking import frame_text
from ..focus_tracking import ReportThrottle
from ..pipeline import Settings

__all__ = ['Reporter']

# Where the reports go.
_DIAGNOSTICS = Output(Kind.DIAGNOSTICS)


class Reporter:
    """
    The node's statuses: each problem published on ``/diagnostics``, then logged.

    Parameters
    ----------
    node : rclpy.node.Node
        The node, whose name starts the status names.
    emit : callable
        ``emit([(output, message), ...])`` publishes unless the node is stopping or shut
        down, and returns whether it did; a report not published is not logged either.
    settings : callable
        ``settings()`` returns the node's settings, for a report that names none.

    """

    def __init__(self, node: Node, emit: Callable[[list[tuple[Output, object]]], bool],
                 settings: Callable[[], Settings]) -> None:
        self._node, self._emit, self._settings = node, emit, settings
        self._focus_reports = ReportThrottle()

    def status(self, level: bytes, message: str, values: dict[str, object],
               budget: str = '') -> DiagnosticArray:
        """Return the node's status of a map (of a budget, if named) as a diagnostic array."""
        return self._array('map abstraction' + (f' {budget}' if budget else ''), level,
                           message, values)

    def report(self, reason: str, msg: OccupancyGrid | None, settings: Settings | None = None,
               budget: str = '', level: bytes = DiagnosticStatus.ERROR,
               **values: object) -> None:
        """Log an error (or a warning) of a map and publish it as an ERROR (WARN) status."""
        settings = settings or self._settings()
        values = dict(map_values(msg, settings, budget), **values) if msg is not None else {}
        if self._emit([(_DIAGNOSTICS, self.status(level, reason, values, budget))]):
            text = f'{reason} (budget {budget})' if budget else reason
            # rclpy's logger wants one severity per call site.
            if level == DiagnosticStatus.ERROR:
                self._node.get_logger().error(text)
            else:
                self._node.get_logger().warning(text)

    def report_plan(self, level: bytes, reason: str, values: dict[str, object],
                    budget: str) -> None:
        """Publish why a get_plan request has no path."""
        topic = 'plan' + (f' {budget}' if budget else '')
        self._emit([(_DIAGNOSTICS, self._array(topic, level, reason, values))])

    def report_focus(self, reason: str, frame: str, map_frame: str | None,
                     msg: PoseStamped | None = None) -> None:
        """Log and publish a focus pose problem as an ERROR status, at most once a second."""
        if not self._focus_reports.allow(reason, time.monotonic()):
            return
        values = {'pose_frame': frame_text(frame), 'map_frame': frame_text(map_frame or '')}
        if msg is not None:
            values['pose_stamp'] = stamp_text(msg.header)
        status = self._array('focus pose', DiagnosticStatus.ERROR, reason, values)
        if self._emit([(_DIAGNOSTICS, status)]):
            self._node.get_logger().warning(reason)

    def _array(self, topic: str, level: bytes, message: str,
               values: dict[str, object]) -> DiagnosticArray:
        """Return a diagnostic array with one status, named after the node and its topic."""
        return conversions.diagnostics(f'{self._node.get_name()}: {topic}', level, message,
                                       values, stamp=self._node.get_clock().now().to_msg())
