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

"""Pytest options of the suite: tests marked ``soak`` run only with ``--soak`` or ``-m soak``."""

import pytest


def pytest_addoption(parser):
    parser.addoption('--soak', action='store_true', default=False,
                     help='also run the soak tests, which take minutes')


def pytest_collection_modifyitems(config, items):
    if config.getoption('--soak') or 'soak' in (config.getoption('markexpr') or ''):
        return
    skip = pytest.mark.skip(reason='a soak test, minutes long: run with --soak or -m soak')
    for item in items:
        if 'soak' in item.keywords:
            item.add_marker(skip)
