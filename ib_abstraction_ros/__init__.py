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
Information-bottleneck quadtree abstractions of occupancy grid maps.

Importing the package loads nothing heavy: import the module you need. The numerical core
uses no ROS:

``quadtree``
    :class:`~ib_abstraction_ros.quadtree.QuadTree`, the tree of a map and its gains, and the
    :class:`~ib_abstraction_ros.quadtree.Leaves` of an abstraction (defined in ``leaves``, with
    the painting of the grid).
``solvers``
    :func:`~ib_abstraction_ros.solvers.solve` and its methods: the exact tree knapsack, the
    paper's MILP in HiGHS, Q-tree search, the relaxation and the greedy tree.
``maps``, ``scenarios``
    map_server maps, and synthetic test maps.
``focus``, ``plane``
    A robot-centred focus, and the information plane with its tradeoff curve.
``pipeline``
    The node's solve pipeline without ROS: settings in, abstractions out.
``scheduling``, ``focus_tracking``
    The node's solve scheduling and its focus bookkeeping, without ROS.
``planning``
    Paths planned on the leaves of an abstraction.
``cli``, ``render``
    The ``ib-abstraction`` command and its figures.

:mod:`ib_abstraction_ros.ros` holds the nodes and everything that imports rclpy, and
:mod:`ib_abstraction_ros.testing` what the tests and tools share.
"""

__all__ = ['__version__']

__version__ = '0.1.0'
