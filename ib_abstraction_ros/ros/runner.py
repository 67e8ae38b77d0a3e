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

"""The executables' main loop: build a node, spin it until a stop signal, end it cleanly."""

import sys

import rclpy
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .solver_process import start_fork_server
from .stop_signals import defer_stop_signals
from .stop_signals import ignore_stop_signals
from .stop_signals import stop_requested

__all__ = ['run']

# The main loop looks at the context at least this often, so that no shutdown is missed.
_SPIN_PERIOD = 0.1


def _spin(node: Node) -> None:
    """Run the node's callbacks until a stop signal or shutdown; a callback's error is logged."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok() and not stop_requested():
            try:
                executor.spin_once(timeout_sec=_SPIN_PERIOD)
            except ExternalShutdownException:
                raise
            except Exception as error:  # e.g. a malformed service request inside rclpy
                node.get_logger().error(f'A callback failed: {type(error).__name__}: {error}',
                                        throttle_duration_sec=1.0)
    finally:
        executor.shutdown(timeout_sec=0.0)


def run(node_class: type[Node], program: str, args: list[str] | None = None) -> int:
    """
    Run a node of ``node_class`` until a stop signal (SIGINT, SIGTERM) or an external shutdown.

    A stop signal, whenever it comes, only notes a stop request
    (:func:`~ib_abstraction_ros.ros.stop_signals.defer_stop_signals`): what is being built is
    finished, then destroyed, and the exit status is 0.

    Parameters
    ----------
    node_class : type
        :class:`~ib_abstraction_ros.ros.node.AbstractionNode` or a subclass.
    program : str
        The executable's name, which starts error messages.
    args : list of str, optional
        Command line arguments, ``sys.argv`` by default.

    Returns
    -------
    int
        0, or 1 when a parameter given at startup is invalid.

    """
    defer_stop_signals()
    start_fork_server()
    # rclpy's own handlers would shut the context down under a node being built.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        if not stop_requested():
            node = node_class()
            _spin(node)
    except ExternalShutdownException:
        pass
    except InvalidParameterTypeException as error:
        print(f'{program}: {error} (write a double with a point, e.g. 3.0)', file=sys.stderr)
        return 1
    except InvalidParameterValueException as error:
        print(f'{program}: {error}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        ignore_stop_signals()
    return 0
