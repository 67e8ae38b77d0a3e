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
Timed sequences of occupancy grid messages: what ``publish_test_grids`` plays.

A :class:`MapSequence` is a re-iterable series of :class:`Entry` items, each an
``nav_msgs/OccupancyGrid`` message with the delay since the entry before it. It comes from
a built-in scenario (:func:`scenario_sequence`) or from map_server YAML files and rosbag2
recordings (:func:`path_sequence`). Recordings are read with the pure-Python ``rosbags``
package (the ``bag`` extra) and deserialized with :mod:`rclpy.serialization`, which is
imported only then; a recorded message keeps its serialized bytes too, so that it is played
exactly as it was recorded, as ``ros2 bag play`` does. This module makes messages but creates
no node; every problem with an input is raised as a one-sentence
:class:`~ib_abstraction_ros.errors.AbstractionError` before anything is played.
"""

from collections.abc import Callable
from collections.abc import Iterator
from collections.abc import Sequence
from contextlib import contextmanager
import dataclasses
from dataclasses import dataclass
from dataclasses import field
import itertools
import math
from numbers import Real
from pathlib import Path
import struct

from nav_msgs.msg import MapMetaData
from nav_msgs.msg import OccupancyGrid
from std_msgs.msg import Header

from .conversions import array_to_occupancy_grid
from ..errors import InputError
from ..errors import MapFileError
from ..maps import load_map
from ..maps import MapData
from ..scenarios import DEFAULT_FRAME_COUNTS
from ..scenarios import scenario_frames

__all__ = [
    'BAG_SUFFIXES',
    'DEFAULT_FRAME_ID',
    'DEFAULT_PERIOD',
    'Entry',
    'MAP_SUFFIXES',
    'MapSequence',
    'OCCUPANCY_GRID_TYPE',
    'map_to_occupancy_grid',
    'path_sequence',
    'scenario_sequence',
]

DEFAULT_PERIOD = 1.0
DEFAULT_FRAME_ID = 'map'
MAP_SUFFIXES = ('.yaml', '.yml')
BAG_SUFFIXES = ('.mcap', '.db3')
OCCUPANCY_GRID_TYPE = 'nav_msgs/msg/OccupancyGrid'

_NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Entry:
    """
    One message of a sequence.

    Attributes
    ----------
    gap_ns : int
        Nanoseconds from the entry before it on the sequence's own timeline (before any
        speed factor); 0 for the first entry.
    message : nav_msgs.msg.OccupancyGrid
        The map. A fresh object on every pass, so a player may set its stamp in place.
    label : str
        Where it comes from, for the log: e.g. ``'slam frame 3/10'``.
    restamp : bool
        Whether a player stamps it with its clock (generated and file maps) or plays it as
        it is (recorded maps).
    data : bytes or None
        The recorded serialization of ``message``, which a player publishes as it is, to the
        byte (padding included); ``None`` for a map to serialize from ``message``.

    """

    gap_ns: int
    message: OccupancyGrid
    label: str
    restamp: bool
    data: bytes | None = None


@dataclass(frozen=True)
class MapSequence:
    """
    A re-iterable, timed sequence of maps; every iteration is one pass, made afresh.

    Attributes
    ----------
    description : str
        What it plays, e.g. ``'scenario slam (10 frames of 128 x 128, seed 0)'``.
    period_ns : int
        Nanoseconds between the last entry of a pass and the first of the next, when looping.

    """

    description: str
    period_ns: int
    _passes: Callable[[], Iterator[Entry]] = field(repr=False)

    def __iter__(self) -> Iterator[Entry]:
        """Return the entries of one pass."""
        return self._passes()


def map_to_occupancy_grid(map_data: MapData, frame_id: str = DEFAULT_FRAME_ID) -> OccupancyGrid:
    """
    Build an occupancy grid message from a map, with a zero stamp.

    Parameters
    ----------
    map_data : MapData
        The map; its origin's yaw becomes a rotation about z.
    frame_id : str
        The header's frame.

    Returns
    -------
    nav_msgs.msg.OccupancyGrid
        The message; ``header.stamp`` and ``info.map_load_time`` are zero.

    """
    height, width = map_data.occupancy.shape
    x, y, yaw = map_data.origin
    info = MapMetaData(resolution=map_data.resolution, width=width, height=height)
    info.origin.position.x = x
    info.origin.position.y = y
    info.origin.orientation.z = math.sin(0.5 * yaw)
    info.origin.orientation.w = math.cos(0.5 * yaw)
    return array_to_occupancy_grid(map_data.occupancy, Header(frame_id=frame_id), info)


def scenario_sequence(
    name: str,
    count: int | None = None,
    size: int | None = None,
    seed: int = 0,
    period: float = DEFAULT_PERIOD,
    frame_id: str = DEFAULT_FRAME_ID,
) -> MapSequence:
    """
    Play the frames of a built-in scenario, ``period`` seconds apart.

    Parameters
    ----------
    name : str
        A scenario of :data:`~ib_abstraction_ros.scenarios.SCENARIOS`.
    count : int or None
        Number of frames; ``None`` takes the scenario's default (10 for ``slam``, else 1).
    size : int or None
        Side of the (final) map; ``None`` takes the scenario's default.
    seed : int
        Seed of the first frame.
    period : float
        Seconds between frames, at least 0.
    frame_id : str
        The maps' frame.

    Returns
    -------
    MapSequence
        The frames as :func:`~ib_abstraction_ros.scenarios.scenario_frames` makes them, at
        0.05 m a cell.

    Raises
    ------
    InputError
        If the name, count, size, seed, period or frame is invalid.

    """
    period_ns = _period_ns(period)
    frame_id = _checked_frame_id(frame_id)
    scenario_frames(name, count, size, seed)  # checks the arguments before anything plays
    frames = DEFAULT_FRAME_COUNTS[name] if count is None else count
    sides = '' if size is None else f' of {size} x {size} cells'
    description = f'scenario {name}: {frames} frame(s){sides}, seed {seed}'

    def passes() -> Iterator[Entry]:
        for index, map_data in enumerate(scenario_frames(name, count, size, seed)):
            yield Entry(0 if index == 0 else period_ns,
                        map_to_occupancy_grid(map_data, frame_id), map_data.source, True)

    return MapSequence(description, period_ns, passes)


def path_sequence(
    paths: Sequence[str | Path],
    count: int | None = None,
    period: float | None = None,
    frame_id: str | None = None,
    bag_topic: str | None = None,
) -> MapSequence:
    """
    Play map_server YAML files and rosbag2 recordings, in the order given.

    A YAML file (``.yaml`` or ``.yml``) is one message. A recording (``.mcap``, ``.db3`` or
    a bag folder with ``metadata.yaml``) is every message of its OccupancyGrid topic, in
    recorded order, each as it was recorded, and spaced as recorded unless ``period`` is
    given. Consecutive paths are ``period`` apart (1 s by default).

    Parameters
    ----------
    paths : sequence of str or pathlib.Path
        The files, at least one.
    count : int or None
        Play only the first ``count`` messages of a pass; ``None`` plays all.
    period : float or None
        Seconds between messages, at least 0; ``None`` keeps the recorded timing of bags
        and puts 1 s between files.
    frame_id : str or None
        The frame of every message; ``None`` gives map files ``'map'`` and leaves recorded
        messages as they are.
    bag_topic : str or None
        The topic to play from recordings; ``None`` takes their one OccupancyGrid topic, or
        ``/map`` when they have several.

    Returns
    -------
    MapSequence
        The messages.

    Raises
    ------
    InputError
        If there is no path, a path is neither a map file nor a recording, or the count,
        period or frame is invalid.
    MapFileError
        If a map file cannot be read, or a recording cannot be read, has no OccupancyGrid
        topic (or not ``bag_topic``) or no message on it; and if ``rosbags`` is missing.

    """
    if not paths:
        raise InputError('There is nothing to play: give map files or recordings.')
    if count is not None and (isinstance(count, bool) or not isinstance(count, int)
                              or count < 1):
        raise InputError(f'count must be an integer of at least 1, not {count!r}.')
    between_ns = _period_ns(DEFAULT_PERIOD if period is None else period)
    recorded_ns = None if period is None else between_ns
    if frame_id is not None:
        frame_id = _checked_frame_id(frame_id)
    segments = []
    for path in (Path(path).expanduser() for path in paths):
        if path.suffix.lower() in MAP_SUFFIXES:
            segments.append(_map_file_segment(path, frame_id or DEFAULT_FRAME_ID))
        elif path.suffix.lower() in BAG_SUFFIXES or path.is_dir():
            segments.append(_bag_segment(path, bag_topic, recorded_ns, frame_id))
        else:
            raise InputError(f'{path} is neither a map_server YAML file '
                             f'({", ".join(MAP_SUFFIXES)}) nor a rosbag2 recording '
                             f'({", ".join(BAG_SUFFIXES)} or a bag folder).')

    def passes() -> Iterator[Entry]:
        entries = itertools.chain.from_iterable(
            _after(segment(), 0 if index == 0 else between_ns)
            for index, segment in enumerate(segments))
        return itertools.islice(entries, count)

    names = ', '.join(str(path) for path in paths)
    return MapSequence(f'{len(paths)} file(s): {names}', between_ns, passes)


def _period_ns(period: float) -> int:
    """Check a period in seconds and return it in nanoseconds."""
    if isinstance(period, bool) or not isinstance(period, Real) \
            or not math.isfinite(period) or period < 0.0:
        raise InputError(f'period must be a finite number of seconds, at least 0, '
                         f'not {period!r}.')
    return round(float(period) * _NS_PER_S)


def _checked_frame_id(frame_id: str) -> str:
    """Check that a frame id is a non-empty string and return it."""
    if not isinstance(frame_id, str) or not frame_id:
        raise InputError(f'frame_id must be a non-empty string, not {frame_id!r}.')
    return frame_id


def _after(entries: Iterator[Entry], gap_ns: int) -> Iterator[Entry]:
    """Yield entries with the first one's gap replaced by ``gap_ns``."""
    for index, entry in enumerate(entries):
        yield dataclasses.replace(entry, gap_ns=gap_ns) if index == 0 else entry


def _map_file_segment(path: Path, frame_id: str) -> Callable[[], Iterator[Entry]]:
    """
    Read a map file now and return a pass over its one message.

    Parameters
    ----------
    path : pathlib.Path
        The map_server YAML file.
    frame_id : str
        The message's frame.

    Returns
    -------
    callable
        Makes an iterator of one :class:`Entry`.

    Raises
    ------
    MapFileError
        If the map cannot be read.

    """
    map_data = load_map(path)

    def segment() -> Iterator[Entry]:
        yield Entry(0, map_to_occupancy_grid(map_data, frame_id), str(path), True)

    return segment


def _bag_segment(path: Path, topic: str | None, period_ns: int | None,
                 frame_id: str | None) -> Callable[[], Iterator[Entry]]:
    """
    Check a recording now and return a pass over the maps on its OccupancyGrid topic.

    Parameters
    ----------
    path : pathlib.Path
        An ``.mcap`` or ``.db3`` file or a bag folder.
    topic : str or None
        The topic to play; ``None`` picks it as :func:`path_sequence` says.
    period_ns : int or None
        Fixed nanoseconds between messages; ``None`` keeps the recorded timing.
    frame_id : str or None
        A frame to put in every message; ``None`` leaves the recorded one (and the entries
        keep the recorded bytes).

    Returns
    -------
    callable
        Makes an iterator of the topic's entries; each call reads the recording again.

    Raises
    ------
    MapFileError
        If ``rosbags`` is missing, the recording cannot be read, or it has no such topic or
        no message on it.

    """
    with _opened_bag(path) as reader:
        connections = reader.connections
        grids = sorted({connection.topic for connection in connections
                        if connection.msgtype == OCCUPANCY_GRID_TYPE})
        if topic is None and len(grids) > 1:
            if '/map' not in grids:
                raise MapFileError(f'Recording {path} has several {OCCUPANCY_GRID_TYPE} topics '
                                   f'({", ".join(grids)}); choose one with --bag-topic.')
            topic = '/map'
        if not grids or (topic is not None and topic not in grids):
            found = ', '.join(sorted(f'{connection.topic} ({connection.msgtype})'
                                     for connection in connections)) or 'none'
            wanted = f'topic {topic}' if topic is not None else 'topic'
            raise MapFileError(f'Recording {path} has no {OCCUPANCY_GRID_TYPE} {wanted}; its '
                               f'topics are: {found}.')
        topic = topic or grids[0]
        total = sum(connection.msgcount for connection in connections
                    if connection.topic == topic)
        if next(_bag_messages(path, reader, topic), None) is None:
            raise MapFileError(f'Recording {path} has no message on {topic}.')

    def segment() -> Iterator[Entry]:
        # Imported here so that making scenario and file sequences does not load rclpy.
        from rclpy.serialization import deserialize_message

        with _opened_bag(path) as reader:
            previous = None
            for index, (timestamp, data) in enumerate(_bag_messages(path, reader, topic), 1):
                try:
                    message = deserialize_message(data, OccupancyGrid)
                except RuntimeError as error:
                    raise MapFileError(f'Recording {path}: message {index} on {topic} is not a '
                                       f'valid {OCCUPANCY_GRID_TYPE}: '
                                       f'{_reason(error)}.') from error
                if frame_id is not None:
                    message.header.frame_id = frame_id
                    data = None
                if previous is None:
                    gap = 0
                elif period_ns is not None:
                    gap = period_ns
                else:
                    gap = max(0, timestamp - previous)
                previous = timestamp
                number = f'{index}/{total}' if total else str(index)
                yield Entry(gap, message, f'{path.name} {topic} {number}', False, data)

    return segment


def _reader_errors() -> tuple[type[BaseException], ...]:
    """Return the exceptions that reading a damaged recording with rosbags raises."""
    from rosbags.rosbag2 import ReaderError
    return (ReaderError, OSError, EOFError, ValueError, KeyError, IndexError, TypeError,
            struct.error)


@contextmanager
def _opened_bag(path: Path) -> Iterator[object]:
    """
    Open a recording with rosbags for the time of a ``with`` block.

    Parameters
    ----------
    path : pathlib.Path
        The recording.

    Yields
    ------
    rosbags.rosbag2.Reader
        The open reader.

    Raises
    ------
    MapFileError
        If ``rosbags`` is missing or the recording cannot be opened.

    """
    try:
        from rosbags.rosbag2 import Reader
    except ImportError as error:
        raise MapFileError(f'Recording {path} cannot be read without the rosbags package; '
                           "install it with pip install rosbags (the package's bag "
                           'extra).') from error
    if path.is_dir() and not (path / 'metadata.yaml').is_file():
        raise MapFileError(f'Recording {path} is a folder without metadata.yaml, so not a '
                           'rosbag2 bag.')
    try:
        reader = Reader(path)
        reader.open()
    except _reader_errors() as error:
        raise MapFileError(f'Recording {path} cannot be read: {_reason(error)}.') from error
    try:
        yield reader
    finally:
        reader.close()


def _bag_messages(path: Path, reader: object, topic: str) -> Iterator[tuple[int, bytes]]:
    """
    Yield the recorded time and serialized data of every message on a topic, in order.

    Parameters
    ----------
    path : pathlib.Path
        The recording, for error messages.
    reader : rosbags.rosbag2.Reader
        Its open reader.
    topic : str
        The topic.

    Yields
    ------
    tuple of int and bytes
        Nanoseconds of the recording clock, and the CDR data.

    Raises
    ------
    MapFileError
        If the recording cannot be read.

    """
    connections = [connection for connection in reader.connections
                   if connection.topic == topic]
    messages = reader.messages(connections=connections)
    while True:
        try:
            _, timestamp, data = next(messages)
        except StopIteration:
            return
        except _reader_errors() as error:
            raise MapFileError(f'Recording {path} cannot be read: {_reason(error)}.') from error
        yield timestamp, data


def _reason(error: BaseException) -> str:
    """Return an exception's message as one sentence without the final full stop."""
    text = ' '.join(str(error).split()) or type(error).__name__
    return text.rstrip('.')
