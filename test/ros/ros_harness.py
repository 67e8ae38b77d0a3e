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
What the node tests share: a domain id, a context per test, and a tester node.

Each test has its own context, executor and namespace, so tests cannot hear each other; the
node's ``/diagnostics`` is remapped into the namespace. Every test module runs on
:func:`domain_id`: ``ROS_DOMAIN_ID`` when it is set, else a domain that no other test process
on this host holds.
"""

from contextlib import contextmanager
import fcntl
import functools
import os
from pathlib import Path
import tempfile
import time
from typing import IO
import uuid

from ib_abstraction_ros.ros.node import AbstractionNode
from ib_abstraction_ros.ros.qos import result_qos
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

# What the tester subscribes with: it keeps the node's latched outputs and a backlog.
RESULT_QOS = result_qos(20)
TIMEOUT = 10.0
# The domain ids a test process may claim: 0 is every ROS user's default, and above 101 the
# ports of a domain reach Linux's ephemeral ports.
DOMAIN_IDS = range(1, 102)


def domain_id():
    """
    Return the ROS domain id of this test process.

    It is ``ROS_DOMAIN_ID`` when that is set. Otherwise the process claims one of
    :data:`DOMAIN_IDS`, from a start that depends on its pid, by a lock on a file of the
    temporary directory that it holds until it ends: test processes that run at the same time
    on this host get distinct ids, and every module of one process the same.
    """
    if os.environ.get('ROS_DOMAIN_ID'):
        return int(os.environ['ROS_DOMAIN_ID'])
    return _claimed_domain()[0]


@functools.cache
def _claimed_domain() -> tuple[int, IO]:
    """Claim the first domain id no other process holds; return it and its locked file."""
    start = os.getpid() % len(DOMAIN_IDS)
    for index in [*DOMAIN_IDS[start:], *DOMAIN_IDS[:start]]:
        lock = open(Path(tempfile.gettempdir()) / f'ib_abstraction_ros_domain_{index}.lock', 'a')
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        return index, lock
    raise RuntimeError(f'other test processes hold every domain id of {DOMAIN_IDS}: set '
                       'ROS_DOMAIN_ID')


@contextmanager
def ros_context(monkeypatch, domain_id):
    """Yield a fresh rclpy context on a domain of its own, discovery on this host only."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@contextmanager
def harnessed(monkeypatch, domain_id, harness_class):
    """Yield ``harness_class(context)`` on a fresh context, closed when the test ends."""
    with ros_context(monkeypatch, domain_id) as context:
        harness = harness_class(context)
        try:
            yield harness
        finally:
            harness.close()


def quiet(node):
    """
    Return the node, logging at WARN and above only.

    Its worker thread logs an INFO line per map, which can come between pytest's captures and
    land in its progress; the tests read /diagnostics, and WARN lines still reach capfd.
    """
    node.get_logger().set_level(LoggingSeverity.WARN)
    return node


class NodeHarness:
    """A tester node in the test's executor, and the node under test once started."""

    def __init__(self, context, prefix):
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.namespace = f'/{prefix}_' + uuid.uuid4().hex[:12]
        self.tester = Node('tester', context=context, namespace=self.namespace)
        self.executor.add_node(self.tester)
        self.node = None
        self.client = None

    def start(self, **parameters):
        """Create the node under test with parameter overrides (no built-in map: the default)."""
        self.node = quiet(AbstractionNode(
            context=self.context, namespace=self.namespace,
            parameter_overrides=[Parameter(name, value=value)
                                 for name, value in parameters.items()],
            cli_args=['--ros-args', '-r', f'/diagnostics:={self.namespace}/diagnostics']))
        self.executor.add_node(self.node)
        self.client = AsyncParameterClient(self.tester, self.node.get_fully_qualified_name())
        assert self.client.wait_for_services(timeout_sec=TIMEOUT)
        return self.node

    def spin_until(self, predicate, timeout=TIMEOUT):
        """Spin until ``predicate()`` holds; return whether it does."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def spin_for(self, seconds):
        """Spin for a while, collecting whatever arrives."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)

    def set_parameters(self, atomically=False, **values):
        """Set parameters through the node's service; return the results."""
        parameters = [value if isinstance(value, Parameter) else Parameter(name, value=value)
                      for name, value in values.items()]
        call = self.client.set_parameters_atomically if atomically else \
            self.client.set_parameters
        future = call(parameters)
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done()
        result = future.result()
        return [result.result] if atomically else result.results

    def get_parameters(self, *names):
        """Get parameter values through the node's service."""
        future = self.client.get_parameters(list(names))
        self.executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
        assert future.done()
        return [parameter_value_to_python(value) for value in future.result().values]

    def close(self):
        """Destroy the nodes and the executor."""
        if self.node is not None:
            self.node.destroy_node()
        self.tester.destroy_node()
        self.executor.shutdown()
