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
``python -m ib_abstraction_ros.lifecycle_node``: run the ``abstraction_lifecycle_node``.

The node lives in :mod:`ib_abstraction_ros.ros.lifecycle_node`; this module keeps the command.
"""

import sys

if __name__ == '__main__':
    # Keep multiprocessing from running this file again as the solver processes' main module.
    sys.modules[__name__].__spec__ = None
    del sys.modules[__name__].__file__
    from ib_abstraction_ros.ros.startup import abstraction_lifecycle_node
    sys.exit(abstraction_lifecycle_node())
