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
The ROS 2 side of the package: the nodes, their parameters, QoS and solver processes.

The modules import rclpy and ROS messages; the numerical core (:mod:`ib_abstraction_ros`'s
``quadtree``, ``solvers``, ``maps``, ``pipeline``, ...) does not. Import the submodule you
need:

``node``
    :class:`~ib_abstraction_ros.ros.node.AbstractionNode`, the ``abstraction_node``.
``lifecycle_node``
    The managed ``abstraction_lifecycle_node``.
``parameters``
    The declarative parameter table, :data:`~ib_abstraction_ros.ros.parameters.PARAMETERS`.
``qos``
    Every QoS profile.
``solver_process``
    The solver processes and the jobs that run in them.
``diagnostics``, ``reporter``
    The texts and values of the ``/diagnostics`` statuses, and the node's reports of problems.
``outputs``
    The node's publishers.
``conversions``
    The one adapter between messages and arrays.
``plan_service``
    ``get_plan`` on the abstraction.
``player``, ``sequences``
    ``publish_test_grids`` and the map sequences it plays.
``runner``, ``startup``, ``stop_signals``
    The executables' main loop, their entry points and their stop-signal handling.
"""
