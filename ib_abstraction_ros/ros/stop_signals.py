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
Stop signals: Ctrl-C (SIGINT) or SIGTERM, whenever it comes, ends a node cleanly with status 0.

SIGINT and SIGTERM are made to note a stop request (:func:`defer_stop_signals`) before the
node's modules are imported; the node's main loop looks at :func:`stop_requested` and ends,
however early the signal came. A leaf module: it imports nothing of the package.
"""

import signal
import threading

__all__ = ['STOP_SIGNALS', 'defer_stop_signals', 'ignore_stop_signals', 'stop_requested']

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

# The stop signals received, appended by the handler (an append is atomic).
_received: list[int] = []


def _note(number: int, frame: object) -> None:
    """Note a stop signal; the main loop ends at its next look."""
    _received.append(number)


def defer_stop_signals() -> None:
    """
    Make SIGINT and SIGTERM note a stop request instead of raising or killing.

    Only the main thread can set signal handlers; elsewhere this does nothing.
    """
    _handle_stop_signals(_note)


def ignore_stop_signals() -> None:
    """
    Ignore SIGINT and SIGTERM from now on, for a process that has stopped its node.

    Python puts the default handlers back as it exits, and a second Ctrl-C would then kill
    the process on its way out; ignored signals stay ignored.
    """
    _handle_stop_signals(signal.SIG_IGN)


def _handle_stop_signals(handler: object) -> None:
    """Set the handler of both stop signals, from the main thread."""
    if threading.current_thread() is threading.main_thread():
        for number in STOP_SIGNALS:
            signal.signal(number, handler)


def stop_requested() -> bool:
    """Tell whether a stop signal has come since :func:`defer_stop_signals`."""
    return bool(_received)
