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
The node executables' entry points, in a module that imports nothing heavy.

SIGINT and SIGTERM are first made to note a stop request
(:func:`~ib_abstraction_ros.ros.stop_signals.defer_stop_signals`), and only then are the
node's modules imported (numpy, rclpy and the rest take a second or more), rclpy initialised
and the node built. Nothing of that is interrupted half-way; the node's main loop looks at
:func:`~ib_abstraction_ros.ros.stop_signals.stop_requested` and ends, however early the
signal came.
"""

import importlib

from .stop_signals import defer_stop_signals

__all__ = ['abstraction_lifecycle_node', 'abstraction_node']


def abstraction_node() -> int:
    """Run ``abstraction_node``: :func:`ib_abstraction_ros.ros.node.main`."""
    defer_stop_signals()
    return importlib.import_module('ib_abstraction_ros.ros.node').main()


def abstraction_lifecycle_node() -> int:
    """Run ``abstraction_lifecycle_node``: :func:`ib_abstraction_ros.ros.lifecycle_node.main`."""
    defer_stop_signals()
    return importlib.import_module('ib_abstraction_ros.ros.lifecycle_node').main()
