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
``publish_test_grids``: play a timed sequence of occupancy grid maps, like ``ros2 bag play``.

The maps come from :mod:`ib_abstraction_ros.ros.sequences`: a built-in scenario, map_server YAML
files or rosbag2 recordings. :class:`GridPlayer` publishes them on ``map`` with the map QoS
(reliable, transient local, depth 1), waits for the subscription to match before the first
one, keeps their timing (divided by a speed factor), logs one line per map and lets the
reliable messages drain before it returns. :func:`main` is the command line.
"""

import argparse
from collections.abc import Callable
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
import itertools
import math
import signal
import sys
import threading
import time

from builtin_interfaces.msg import Time
from nav_msgs.msg import OccupancyGrid
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from .qos import map_qos
from .sequences import DEFAULT_FRAME_ID
from .sequences import DEFAULT_PERIOD
from .sequences import Entry
from .sequences import MapSequence
from .sequences import path_sequence
from .sequences import scenario_sequence
from ..errors import AbstractionError
from ..scenarios import DEFAULT_FRAME_COUNTS
from ..scenarios import SCENARIOS

__all__ = [
    'DEFAULT_SCENARIO',
    'DRAIN_TIMEOUT',
    'GridPlayer',
    'MATCH_TIMEOUT',
    'PROGRAM',
    'Playback',
    'main',
]

PROGRAM = 'publish_test_grids'
DEFAULT_SCENARIO = 'slam'
# Seconds to wait for a subscriber before the first map (without --start-paused; discovery
# between processes can take a few seconds), and for the subscribers to acknowledge the last
# map before exiting.
MATCH_TIMEOUT = 5.0
DRAIN_TIMEOUT = 5.0

# Longest single wait of the executor, in seconds: how often a wait checks its condition.
_SPIN_STEP = 0.05
# Seconds between a subscription matching and the first map.
_MATCH_SETTLE = 0.25
_NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Playback:
    """
    How :meth:`GridPlayer.play` times a sequence.

    Attributes
    ----------
    rate : float
        Speed factor, positive: every delay of the sequence is divided by it.
    loop : bool
        Play the sequence again and again, until ``end_after``.
    end_after : float or None
        Publish nothing later than this many seconds after the first map; ``None`` for no
        limit.
    start_paused : bool
        Wait for a subscriber before the first map, however long it takes.
    match_timeout : float
        Otherwise, seconds to wait for a subscriber before publishing anyway.
    drain_timeout : float
        Seconds to wait, at the end, for the subscribers to acknowledge the last map.

    """

    rate: float = 1.0
    loop: bool = False
    end_after: float | None = None
    start_paused: bool = False
    match_timeout: float = MATCH_TIMEOUT
    drain_timeout: float = DRAIN_TIMEOUT


class GridPlayer(Node):
    """
    Publish sequences of occupancy grid maps on one topic.

    Parameters
    ----------
    topic : str
        The topic, ``map`` by default; remapping rules apply to it.
    volatile : bool
        Publish with volatile durability instead of transient local.
    node_name : str
        The node's name.
    **kwargs
        Passed to :class:`rclpy.node.Node`: ``context``, ``namespace``, ``cli_args`` and so
        on.

    """

    def __init__(self, topic: str = 'map', volatile: bool = False,
                 node_name: str = PROGRAM, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._volatile = volatile
        self._publisher = self.create_publisher(OccupancyGrid, topic, map_qos(volatile))
        self._last_stamp_ns = -1

    @property
    def topic_name(self) -> str:
        """Return the fully qualified topic the maps go to."""
        return self._publisher.topic_name

    def play(self, sequence: MapSequence, playback: Playback = Playback()) -> int:
        """
        Publish a sequence in time, then let the subscribers acknowledge the last map.

        The first map goes out once a subscriber has matched (or after
        ``playback.match_timeout``); each later one its gap, divided by ``playback.rate``,
        after the one before, on a schedule that does not drift. With ``playback.loop`` the
        sequence starts over, ``sequence.period_ns`` after its last map. The node is spun
        meanwhile, so it answers parameter and other service calls.

        Parameters
        ----------
        sequence : MapSequence
            The maps.
        playback : Playback
            The timing.

        Returns
        -------
        int
            How many maps were published.

        Raises
        ------
        AbstractionError
            If a recording turns out to be damaged while it is played.

        """
        executor = SingleThreadedExecutor(context=self.context)
        executor.add_node(self)
        try:
            self.get_logger().info(
                f'Playing {sequence.description} on {self.topic_name} (reliable, '
                f'{"volatile" if self._volatile else "transient local"}, depth 1)'
                + (f' at {playback.rate:g}x' if playback.rate != 1.0 else '')
                + (', looping' if playback.loop else ''))
            self._wait_for_subscriber(executor, playback)
            published, started = self._publish_all(executor, sequence, playback)
            elapsed = time.monotonic() - started if published else 0.0
            self.get_logger().info(f'Played {published} map(s) in {elapsed:.1f} s')
            self._drain(playback.drain_timeout)
        finally:
            executor.remove_node(self)
            executor.shutdown()
        return published

    def publish_entry(self, entry: Entry, index: int) -> OccupancyGrid:
        """
        Stamp an entry's map if it asks for it, publish it and log it.

        A restamped map gets the node clock's time in ``header.stamp`` and
        ``info.map_load_time``, made later than the previous stamp if the clock has not
        moved on. An entry with recorded bytes is published as those bytes.

        Parameters
        ----------
        entry : Entry
            The map.
        index : int
            Its number in the log line, from 1.

        Returns
        -------
        nav_msgs.msg.OccupancyGrid
            The message published (or whose recorded bytes were).

        """
        message = entry.message
        if entry.restamp:
            stamp_ns = max(self.get_clock().now().nanoseconds, self._last_stamp_ns + 1)
            self._last_stamp_ns = stamp_ns
            stamp = Time(sec=stamp_ns // _NS_PER_S, nanosec=stamp_ns % _NS_PER_S)
            message.header.stamp = stamp
            message.info.map_load_time = stamp
        self._publisher.publish(message if entry.data is None else entry.data)
        info = message.info
        origin = info.origin.position
        self.get_logger().info(
            f'[{index}] {entry.label}: {info.width} x {info.height} cells of '
            f'{info.resolution:g} m, origin ({origin.x:g}, {origin.y:g}), frame '
            f'{message.header.frame_id!r}, stamp {message.header.stamp.sec}.'
            f'{message.header.stamp.nanosec:09d}')
        return message

    def _publish_all(self, executor: SingleThreadedExecutor, sequence: MapSequence,
                     playback: Playback) -> tuple[int, float]:
        """Publish the passes of a sequence; return the count and when the first went out."""
        published = 0
        started = due = end = None
        passes = itertools.repeat(sequence) if playback.loop else (sequence,)
        for one_pass in passes:
            for position, entry in enumerate(one_pass):
                if due is None:
                    due = time.monotonic()
                    started = due
                    end = math.inf if playback.end_after is None else due + playback.end_after
                else:
                    gap_ns = sequence.period_ns if position == 0 else entry.gap_ns
                    due += gap_ns / _NS_PER_S / playback.rate
                if max(due, time.monotonic()) > end:
                    return published, started
                self._spin_until(executor, due)
                published += 1
                self.publish_entry(entry, published)
        return published, started

    def _wait_for_subscriber(self, executor: SingleThreadedExecutor,
                             playback: Playback) -> None:
        """Wait until a subscription matches, or for ``match_timeout`` unless paused."""
        def matched() -> bool:
            return self._publisher.get_subscription_count() > 0

        if not matched() and playback.start_paused:
            self.get_logger().info(f'Waiting for a subscriber on {self.topic_name} '
                                   '(--start-paused)')
            self._spin_until(executor, math.inf, matched)
        elif not self._spin_until(executor, time.monotonic() + playback.match_timeout, matched):
            latched = '' if self._volatile else ': the map is latched (transient local)'
            self.get_logger().info(f'No subscriber on {self.topic_name} after '
                                   f'{playback.match_timeout:g} s; publishing anyway{latched}')
            return
        # The publisher sees the subscription before the subscription sees the publisher,
        # and drops what comes before that: give discovery a moment to finish both ways.
        self._spin_until(executor, time.monotonic() + _MATCH_SETTLE)

    def _spin_until(self, executor: SingleThreadedExecutor, deadline: float,
                    condition: Callable[[], bool] | None = None) -> bool:
        """
        Spin the executor until a monotonic deadline passes or a condition holds.

        Parameters
        ----------
        executor : rclpy.executors.SingleThreadedExecutor
            The executor the node is in.
        deadline : float
            A :func:`time.monotonic` time, or ``math.inf``.
        condition : callable or None
            Checked before every spin; ``None`` waits for the deadline.

        Returns
        -------
        bool
            Whether the condition held (False at the deadline, and always without one).

        """
        while condition is None or not condition():
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return False
            executor.spin_once(timeout_sec=min(remaining, _SPIN_STEP))
        return True

    def _drain(self, timeout: float) -> None:
        """Wait for the subscribers to acknowledge the last map; warn if they do not."""
        if self._publisher.get_subscription_count() == 0:
            return
        if not self._publisher.wait_for_all_acked(Duration(seconds=timeout)):
            self.get_logger().warning(f'Not every subscriber acknowledged the last map '
                                      f'within {timeout:g} s')


def _number(kind: Callable[[str], float], minimum: float, strict: bool,
            what: str) -> Callable[[str], float]:
    """Return an argparse type: a finite number of ``kind`` above ``minimum``."""
    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            value = None
        if value is None or not math.isfinite(value) or value < minimum \
                or (strict and value == minimum):
            raise argparse.ArgumentTypeError(f'must be {what}, not {text!r}')
        return value
    return parse


def _frame_id(text: str) -> str:
    """Return a frame id; argparse type that refuses an empty one."""
    if not text:
        raise argparse.ArgumentTypeError('must not be empty')
    return text


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line."""

    def error(self, message: str) -> None:
        """Print ``PROG: error: MESSAGE`` and exit with status 2."""
        self.exit(2, f'{self.prog}: error: {message} (see --help)\n')


def _parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    counts = ', '.join(f'{name} {count}' for name, count in sorted(DEFAULT_FRAME_COUNTS.items()))
    parser = _Parser(
        prog=PROGRAM, formatter_class=argparse.RawDescriptionHelpFormatter,
        description='Play a timed, ordered, reproducible sequence of nav_msgs/OccupancyGrid\n'
                    'maps, like ros2 bag play for maps: a built-in scenario, map_server YAML\n'
                    'files or rosbag2 recordings.',
        epilog=f'With no PATH and no --scenario it plays --scenario {DEFAULT_SCENARIO}. '
               'Generated and file maps\nare stamped with the node clock when published; '
               'recorded maps are published\nexactly as recorded. ROS arguments go last, '
               'e.g. --ros-args -r map:=other_map.')
    parser.add_argument(
        'paths', nargs='*', metavar='PATH',
        help='map_server YAML files (one map each) and rosbag2 recordings (.mcap, .db3 or a '
             'bag folder; their OccupancyGrid topic, at its recorded timing), in order')
    parser.add_argument(
        '--scenario', choices=sorted(SCENARIOS),
        help='built-in scenario: terrain (a continuous field), floorplan (a building) or '
             'slam (the growing map of a robot exploring a building)')
    parser.add_argument('--topic', default='map', help='topic to publish on (default: map)')
    parser.add_argument(
        '--volatile', action='store_true',
        help='publish with volatile durability instead of transient local, to test a QoS '
             'mismatch')
    parser.add_argument(
        '--period', type=_number(float, 0.0, False, 'a number of seconds, at least 0'),
        metavar='SECONDS',
        help=f'seconds between maps (default {DEFAULT_PERIOD:g}; recordings keep their '
             'timing unless given)')
    parser.add_argument(
        '--rate', type=_number(float, 0.0, True, 'a positive number'), default=1.0,
        metavar='FACTOR', help='speed factor: every delay is divided by FACTOR (default 1)')
    parser.add_argument(
        '--count', type=_number(int, 1, False, 'an integer of at least 1'), metavar='N',
        help=f'maps per pass (scenario frames, default {counts}; files: all)')
    parser.add_argument(
        '--loop', action='store_true',
        help='play the sequence over and over until Ctrl-C or --end-after')
    parser.add_argument(
        '--seed', type=_number(int, 0, False, 'an integer of at least 0'),
        help='scenario seed (default 0); terrain and floorplan frames take SEED, SEED+1, ...')
    parser.add_argument(
        '--size', type=_number(int, 1, False, 'an integer of at least 1'), metavar='CELLS',
        help='side of the (final) scenario map in cells of 0.05 m (default: slam 128, '
             'terrain 128, floorplan 256)')
    parser.add_argument(
        '--frame-id', type=_frame_id, metavar='FRAME',
        help="frame of every map (default: 'map'; recordings keep theirs)")
    parser.add_argument(
        '--bag-topic', metavar='TOPIC',
        help='OccupancyGrid topic to play from recordings (default: their only one, or /map)')
    parser.add_argument(
        '--start-paused', action='store_true',
        help=f'wait for a subscriber before the first map, however long (by default it waits '
             f'{MATCH_TIMEOUT:g} s, then publishes anyway)')
    parser.add_argument(
        '--end-after', type=_number(float, 0.0, True, 'a positive number of seconds'),
        metavar='SECONDS', help='publish nothing later than SECONDS after the first map')
    return parser


def _sequence(parser: argparse.ArgumentParser, options: argparse.Namespace) -> MapSequence:
    """Check the options that go together and build the sequence they ask for."""
    if options.paths:
        if options.scenario is not None:
            parser.error('give either --scenario or map files and recordings, not both')
        for name in ('seed', 'size'):
            if getattr(options, name) is not None:
                parser.error(f'--{name} applies to --scenario only')
        return path_sequence(options.paths, options.count, options.period, options.frame_id,
                             options.bag_topic)
    if options.bag_topic is not None:
        parser.error('--bag-topic applies to recordings only')
    return scenario_sequence(
        options.scenario or DEFAULT_SCENARIO, options.count, options.size,
        0 if options.seed is None else options.seed,
        DEFAULT_PERIOD if options.period is None else options.period,
        options.frame_id or DEFAULT_FRAME_ID)


def main(args: list[str] | None = None) -> int:
    """
    Run ``publish_test_grids``.

    Parameters
    ----------
    args : list of str, optional
        The command line with the program name first, ``sys.argv`` by default; ROS
        arguments after ``--ros-args`` go to the node.

    Returns
    -------
    int
        0, or 1 when an input cannot be played. A bad option exits with status 2.

    """
    argv = list(sys.argv if args is None else args)
    parser = _parser()
    options = parser.parse_args(remove_ros_args(argv)[1:])
    node = None
    try:
        with _interruptible():
            sequence = _sequence(parser, options)
            # rclpy's own handler would shut the context down under a publish in progress,
            # which would then fail instead of stopping.
            rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
            try:
                node = GridPlayer(options.topic, options.volatile)
                node.play(sequence, Playback(rate=options.rate, loop=options.loop,
                                             end_after=options.end_after,
                                             start_paused=options.start_paused))
            finally:
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except (AbstractionError, InvalidTopicNameException) as error:
        print(f'{PROGRAM}: {" ".join(str(error).split())}', file=sys.stderr)
        return 1
    return 0


@contextmanager
def _interruptible() -> Iterator[None]:
    """
    Make SIGINT raise KeyboardInterrupt for a while, even where it was inherited ignored.

    A shell without job control starts background commands with SIGINT ignored; a ROS node
    still stops on it. Off the main thread, where handlers cannot be set, nothing changes.

    Yields
    ------
    None
        While SIGINT raises KeyboardInterrupt.

    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
