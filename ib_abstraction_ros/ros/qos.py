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
Every QoS profile of the package: the node's topics and services, the player's, a client's.

The map profile is nav2's map_server's, so that the node, the player and nav2 all match.
"""

from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy

__all__ = [
    'DIAGNOSTICS_QOS',
    'FOCUS_QOS',
    'MAP_QOS',
    'SERVICE_QOS',
    'map_qos',
    'result_qos',
]


def map_qos(volatile: bool = False) -> QoSProfile:
    """
    Return the QoS of a map topic: reliable, keep last 1, transient local.

    Parameters
    ----------
    volatile : bool
        Use volatile durability instead, which a transient local subscriber (such as
        ``abstraction_node`` or nav2) does not match.

    Returns
    -------
    rclpy.qos.QoSProfile
        The profile.

    """
    durability = DurabilityPolicy.VOLATILE if volatile else DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def result_qos(depth: int, volatile: bool = False) -> QoSProfile:
    """
    Return the QoS of a client of the node's outputs: reliable, transient local, a backlog.

    Parameters
    ----------
    depth : int
        How many messages of each topic the client keeps.
    volatile : bool
        Use volatile durability instead: the client gets only what is sent after it matched.

    Returns
    -------
    rclpy.qos.QoSProfile
        The profile; it matches the node's latched outputs and ``/diagnostics``.

    """
    durability = DurabilityPolicy.VOLATILE if volatile else DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


# The QoS of nav2's map_server: a late subscriber still gets the last map.
MAP_QOS = map_qos()
# /diagnostics keeps a backlog, so a burst of rejections reaches a slow subscriber whole.
DIAGNOSTICS_QOS = result_qos(100)
# The services keep every request and response: a fleet calling at once is served whole,
# where the default keep-last-10 drops all but ten callers of a burst.
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# Poses: only the latest matters; best effort and volatile match every publisher.
FOCUS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
