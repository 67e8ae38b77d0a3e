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
The ``abstraction_lifecycle_node``: the abstraction node as a managed (lifecycle) node.

It is :class:`~ib_abstraction_ros.node.AbstractionNode` (node name ``ib_abstraction``, the
same parameters, topics and service) brought up by the standard ``lifecycle_msgs``
transitions, as nav2's ``nav2_lifecycle_manager`` does with its servers:

- configure declares and checks the parameters and creates the publishers (lifecycle
  publishers), the subscriptions, the ``get_abstract_map`` service and the default map
  timer; a bad parameter fails the transition;
- activate starts abstracting: the map waiting, if any, is solved and published;
- deactivate stops the solves and publishing, keeping the last map, which is solved again
  on the next activate;
- cleanup and shutdown release the solver processes and destroy what configure created.

Nothing is published while the node is unconfigured or inactive.
"""


from rclpy.exceptions import InvalidParameterTypeException
from rclpy.exceptions import InvalidParameterValueException
from rclpy.lifecycle import LifecycleNode
from rclpy.lifecycle import LifecycleState
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile

from .node import AbstractionNode
from .runner import run

__all__ = ['AbstractionLifecycleNode', 'main']


class AbstractionLifecycleNode(AbstractionNode, LifecycleNode):
    """
    The abstraction node as a managed node: it abstracts maps only while active.

    Parameters
    ----------
    node_name : str
        The node's name.
    **kwargs
        Passed to :class:`rclpy.lifecycle.LifecycleNode`: ``context``, ``namespace``,
        ``cli_args``, ``parameter_overrides`` and so on.

    """

    def _bring_up(self) -> None:
        """Wait unconfigured: the transitions bring the node up."""
        self.get_logger().info(
            f'Unconfigured: waiting for configure and activate on '
            f'{self._service_change_state.srv_name}')

    def _create_output(self, msg_type: type, topic: str, qos: QoSProfile) -> Publisher:
        """Create a lifecycle publisher, which publishes only while the node is active."""
        return self.create_lifecycle_publisher(msg_type, topic, qos)

    def _destroy_output(self, publisher: Publisher) -> None:
        """Destroy a lifecycle publisher."""
        self.destroy_lifecycle_publisher(publisher)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Declare and check the parameters, and create the publishers and subscriptions."""
        try:
            self._declare_parameters()
        except (InvalidParameterTypeException, InvalidParameterValueException) as error:
            self.get_logger().error(f'Not configured: {error}')
            return TransitionCallbackReturn.FAILURE
        self._open()
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the publishers and start abstracting."""
        result = super().on_activate(state)
        if result == TransitionCallbackReturn.SUCCESS:
            self._start_worker()
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop the solves and publishing; the last map waits for the next activate."""
        self._stop_worker()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the solver processes and destroy what configure created."""
        self._release()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the solver processes and destroy what configure created, in any state."""
        self._release()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release everything, so that the node can be configured again."""
        self._release()
        return super().on_error(state)

    def _release(self) -> None:
        """Stop the worker and its solver processes, and close the topics."""
        self._stop_worker()
        self._close()


def main(args: list[str] | None = None) -> int:
    """
    Run the lifecycle node until Ctrl-C or an external shutdown.

    Parameters
    ----------
    args : list of str, optional
        Command line arguments, ``sys.argv`` by default.

    Returns
    -------
    int
        0.

    """
    return run(AbstractionLifecycleNode, 'abstraction_lifecycle_node', args)
