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
Error classes of ib_abstraction_ros.

Every error the package raises on bad input or a failed solve derives from
:class:`AbstractionError`, so a caller can catch one class and report ``str(error)``.
"""

__all__ = ['AbstractionError', 'InputError', 'MapFileError', 'SolverError']


class AbstractionError(Exception):
    """Base class of the package's errors."""


class InputError(AbstractionError, ValueError):
    """An argument is out of its domain: a bad array, probability, budget or option."""


class MapFileError(AbstractionError):
    """A map file is missing, unreadable or malformed."""


class SolverError(AbstractionError):
    """A solve failed: the solver reported an error or the budget cannot be met."""
