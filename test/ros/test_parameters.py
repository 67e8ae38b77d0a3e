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

"""The parameter table, the installed parameters file and the README's table agree."""

import dataclasses
from pathlib import Path
import subprocess
import sys

from ib_abstraction_ros.pipeline import Settings
from ib_abstraction_ros.ros.node import AbstractionNode
from ib_abstraction_ros.ros.parameters import markdown_table
from ib_abstraction_ros.ros.parameters import PARAMETERS
from ib_abstraction_ros.ros.parameters import SETTING_NAMES
from ros_harness import domain_id
from ros_harness import ros_context
import yaml

ROOT = Path(__file__).resolve().parents[2]
PARAMETERS_FILE = ROOT / 'config' / 'abstraction_node.yaml'
DOMAIN_ID = domain_id()


def ros_value(value):
    """Return a default as rclpy reports it: tuples as lists."""
    return list(value) if isinstance(value, tuple) else value


def test_parameters_file_holds_every_parameter_at_its_default():
    document = yaml.safe_load(PARAMETERS_FILE.read_text())
    assert list(document) == ['ib_abstraction']
    values = document['ib_abstraction']['ros__parameters']
    assert list(values) == list(PARAMETERS)
    for name, spec in PARAMETERS.items():
        assert values[name] == ros_value(spec.default), name
        assert type(values[name]) is type(ros_value(spec.default)), name


def test_node_started_with_the_parameters_file_has_every_default(monkeypatch):
    with ros_context(monkeypatch, DOMAIN_ID) as context:
        node = AbstractionNode(context=context, cli_args=[
            '--ros-args', '--params-file', str(PARAMETERS_FILE), '-p', 'D:=2.5'])
        try:
            for name, spec in PARAMETERS.items():
                expected = 2.5 if name == 'D' else ros_value(spec.default)
                assert node.get_parameter(name).value == expected, name
        finally:
            node.destroy_node()


def test_settings_default_to_the_parameter_defaults():
    defaults = Settings()
    assert SETTING_NAMES == {field.name for field in dataclasses.fields(Settings)} & set(
        PARAMETERS)
    for name in SETTING_NAMES:
        assert getattr(defaults, name) == PARAMETERS[name].default, name


def test_markdown_table_has_a_row_per_parameter():
    rows = markdown_table().splitlines()[2:]
    assert [row.split(' | ')[0].strip('| `') for row in rows] == list(PARAMETERS)
    assert all(row.count(' | ') == 4 for row in rows)


def test_readme_and_parameters_file_are_current():
    done = subprocess.run([sys.executable, str(ROOT / 'tools' / 'write_parameters.py'),
                           '--check'], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
