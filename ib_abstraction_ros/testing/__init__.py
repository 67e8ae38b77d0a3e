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
What the tests and the tools share: faults, node processes, a client over DDS, reports.

``faults``
    Malformed and good ``OccupancyGrid`` messages, the parameter values a node must refuse,
    and the abstraction a good map must get.
``processes``
    A node in a process of its own, and its process tree, memory and solver processes.
``clients``
    A client node that publishes maps, sets parameters and keeps the node's outputs.
``report``
    The stamp (commit, date, CPU) and the Markdown page of every benchmark and soak tool.
"""
