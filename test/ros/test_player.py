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
Tests of publish_test_grids: its map sequences, its player node and its command line.

The ROS tests use real rclpy without launch or mocks: each has its own context on the
module's domain id, its own topic names, and executors spun in the test. Recordings are
written with rosbags' own writer and serializer, so that the round trip through the player
checks one implementation against another.
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
import uuid

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.errors import MapFileError
from ib_abstraction_ros.maps import MapData
from ib_abstraction_ros.maps import save_map
from ib_abstraction_ros.ros import player
from ib_abstraction_ros.ros.conversions import occupancy_grid_to_array
from ib_abstraction_ros.ros.node import AbstractionNode
from ib_abstraction_ros.ros.player import GridPlayer
from ib_abstraction_ros.ros.player import Playback
from ib_abstraction_ros.ros.qos import map_qos
from ib_abstraction_ros.ros.qos import result_qos
from ib_abstraction_ros.ros.sequences import map_to_occupancy_grid
from ib_abstraction_ros.ros.sequences import path_sequence
from ib_abstraction_ros.ros.sequences import scenario_sequence
from ib_abstraction_ros.scenarios import make_scenario
from ib_abstraction_ros.scenarios import SCENARIOS
from ib_abstraction_ros.scenarios import slam_frames
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy
from rclpy.serialization import deserialize_message
from ros_harness import domain_id
from ros_harness import quiet
from ros_harness import ros_context

DOMAIN_ID = domain_id()
TIMEOUT = 20.0
GRID_TYPE = 'nav_msgs/msg/OccupancyGrid'
# Keeps every message the player sends, for counting.
COLLECT_QOS = result_qos(100)


def grid_array(message):
    """Return a message's data as an (H, W) array."""
    return occupancy_grid_to_array(message).copy()


def stamp_ns(stamp):
    """Return a builtin_interfaces Time in nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# Sequences.

@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_scenario_sequence_is_deterministic_by_seed(name):
    def arrays(seed):
        return [(grid_array(entry.message), entry.message.info.origin.position.x)
                for entry in scenario_sequence(name, count=3, size=40, seed=seed)]

    first, again, other = arrays(6), arrays(6), arrays(7)
    assert len(first) == 3
    for (data, x), (same, same_x) in zip(first, again):
        np.testing.assert_array_equal(data, same)
        assert x == same_x
    assert any(data.shape != different.shape or not np.array_equal(data, different)
               for (data, _), (different, _) in zip(first, other))


def test_scenario_sequence_timing_labels_and_frames():
    sequence = scenario_sequence('slam', size=32, seed=1, period=0.25, frame_id='world')
    entries = list(sequence)
    assert len(entries) == 10 and sequence.period_ns == 250_000_000
    assert [entry.gap_ns for entry in entries] == [0] + [250_000_000] * 9
    assert [entry.label for entry in entries] == [f'slam frame {i}/10' for i in range(1, 11)]
    assert all(entry.restamp for entry in entries)
    for entry, frame in zip(entries, slam_frames(10, 32, 1)):
        message = entry.message
        assert message.header.frame_id == 'world'
        assert stamp_ns(message.header.stamp) == 0
        assert message.info.resolution == pytest.approx(0.05)
        assert (message.info.origin.position.x, message.info.origin.position.y) == \
            pytest.approx(frame.origin[:2])
        np.testing.assert_array_equal(grid_array(message), frame.occupancy)
    assert 'slam' in sequence.description


def test_slam_sequence_changes_size_origin_and_content():
    entries = list(scenario_sequence('slam', size=64, seed=2))
    infos = [entry.message.info for entry in entries]
    assert len({(info.width, info.height) for info in infos}) >= 5
    assert len({(info.origin.position.x, info.origin.position.y) for info in infos}) >= 3
    assert infos[-1].width > infos[0].width and infos[-1].height > infos[0].height
    for entry, following in zip(entries, entries[1:]):
        assert bytes(entry.message.data) != bytes(following.message.data) \
            or entry.message.info != following.message.info


@pytest.mark.parametrize('name', ['terrain', 'floorplan'])
def test_still_scenarios_step_the_seed(name):
    entries = list(scenario_sequence(name, count=3, size=24, seed=4))
    assert [entry.label for entry in entries] == [f'{name} seed {seed}' for seed in (4, 5, 6)]
    for entry, seed in zip(entries, (4, 5, 6)):
        np.testing.assert_array_equal(grid_array(entry.message), make_scenario(name, 24, seed))
        assert entry.message.info.origin.position.x == 0.0
    assert len(list(scenario_sequence(name, size=24))) == 1


def test_every_pass_is_made_afresh():
    sequence = scenario_sequence('terrain', size=16)
    (first,), (second,) = list(sequence), list(sequence)
    assert first.message is not second.message
    assert first.message == second.message


@pytest.mark.parametrize('arguments, error, message', [
    (('slam_loop',), InputError, 'Unknown scenario'),
    (('slam', 0), InputError, 'count must be'),
    (('slam', 2, 0), InputError, 'size must be'),
    (('terrain', 1, 8, -2), InputError, 'seed must be'),
    (('terrain', 1, 8, 0, -0.5), InputError, 'period must be'),
    (('terrain', 1, 8, 0, math.nan), InputError, 'period must be'),
    (('terrain', 1, 8, 0, 1.0, ''), InputError, 'frame_id must be'),
])
def test_scenario_sequence_errors(arguments, error, message):
    with pytest.raises(error, match=message):
        scenario_sequence(*arguments)


def test_map_to_occupancy_grid_places_and_rotates():
    occupancy = np.array([[0, 100, -1], [5, 0, 0]], dtype=np.int8)
    message = map_to_occupancy_grid(MapData(occupancy, 0.2, (1.0, -2.0, math.pi / 2)), 'odom')
    assert message.header.frame_id == 'odom'
    assert (message.info.width, message.info.height) == (3, 2)
    assert message.info.resolution == pytest.approx(0.2)
    orientation = message.info.origin.orientation
    assert (orientation.z, orientation.w) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    assert (message.info.origin.position.x, message.info.origin.position.y) == (1.0, -2.0)
    np.testing.assert_array_equal(grid_array(message), occupancy)


def test_sequences_do_not_import_rclpy():
    code = 'import sys; import ib_abstraction_ros.ros.sequences; print("rclpy" in sys.modules)'
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.strip() == 'False', done.stderr


def write_maps(folder, count):
    """Save ``count`` small map files; return their paths and maps."""
    paths, maps = [], []
    for index in range(count):
        occupancy = make_scenario('floorplan', 16 + 4 * index, seed=index)
        map_data = MapData(occupancy, 0.1, (index, -index, 0.0))
        path = folder / f'map{index}.yaml'
        save_map(path, map_data)
        paths.append(path)
        maps.append(map_data)
    return paths, maps


def test_path_sequence_plays_map_files_in_order(tmp_path):
    paths, maps = write_maps(tmp_path, 3)
    entries = list(path_sequence([str(path) for path in paths], period=0.5))
    assert [entry.label for entry in entries] == [str(path) for path in paths]
    assert [entry.gap_ns for entry in entries] == [0, 500_000_000, 500_000_000]
    for entry, map_data in zip(entries, maps):
        assert entry.restamp and entry.message.header.frame_id == 'map'
        np.testing.assert_array_equal(grid_array(entry.message), map_data.occupancy)
        assert entry.message.info.origin.position.x == map_data.origin[0]
    limited = list(path_sequence(paths[::-1], count=2, frame_id='odom'))
    assert [entry.label for entry in limited] == [str(paths[2]), str(paths[1])]
    assert [entry.gap_ns for entry in limited] == [0, 1_000_000_000]
    assert all(entry.message.header.frame_id == 'odom' for entry in limited)


def test_path_sequence_errors(tmp_path):
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(MapFileError, match='missing.yaml cannot be read') as error:
        path_sequence([missing])
    assert '\n' not in str(error.value)
    with pytest.raises(InputError, match='neither a map_server YAML file'):
        path_sequence([tmp_path / 'map.png'])
    with pytest.raises(InputError, match='nothing to play'):
        path_sequence([])
    paths, _ = write_maps(tmp_path, 1)
    for kwargs, message in [({'count': 0}, 'count must be'), ({'period': -1.0}, 'period must'),
                            ({'frame_id': ''}, 'frame_id must be')]:
        with pytest.raises(InputError, match=message):
            path_sequence(paths, **kwargs)


# Recordings.

@pytest.fixture
def typestore():
    """Return rosbags' Jazzy type store, skipping without rosbags (the 'bag' extra)."""
    pytest.importorskip('rosbags')
    from rosbags.typesys import get_typestore
    from rosbags.typesys import Stores
    return get_typestore(Stores.ROS2_JAZZY)


def recorded_grid(typestore, index, frame='map'):
    """Serialize a small map with rosbags; every index gives another size and content."""
    types = typestore.types
    time_type = types['builtin_interfaces/msg/Time']
    stamp = time_type(sec=100 + index, nanosec=250 * index)
    rng = np.random.default_rng(index)
    width, height = 3 + index, 2 + 2 * index
    origin = types['geometry_msgs/msg/Pose'](
        position=types['geometry_msgs/msg/Point'](x=-1.5 * index, y=0.25, z=0.0),
        orientation=types['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    message = types[GRID_TYPE](
        header=types['std_msgs/msg/Header'](stamp=stamp, frame_id=frame),
        info=types['nav_msgs/msg/MapMetaData'](map_load_time=stamp, resolution=0.05,
                                               width=width, height=height, origin=origin),
        data=rng.integers(-1, 101, size=width * height).astype(np.int8))
    return bytes(typestore.serialize_cdr(message, GRID_TYPE))


def recorded_string(typestore, text):
    """Serialize a std_msgs/String with rosbags."""
    message = typestore.types['std_msgs/msg/String'](data=text)
    return bytes(typestore.serialize_cdr(message, 'std_msgs/msg/String'))


def write_bag(folder, storage, typestore, records):
    """Write (topic, type, nanoseconds, data) records with rosbags; return the storage file."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer
    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
    connections = {}
    with Writer(folder, version=9, storage_plugin=plugin) as writer:
        for topic, msgtype, timestamp, data in records:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
            writer.write(connections[topic], timestamp, data)
    return folder / f'{folder.name}{".mcap" if storage == "mcap" else ".db3"}'


RECORDED_TIMES = [1_000_000_000, 1_150_000_000, 1_400_000_000, 1_450_000_000]


def grid_records(typestore, topic='/map'):
    """Return four map records on ``topic`` at RECORDED_TIMES, with chatter in between."""
    records = []
    for index, timestamp in enumerate(RECORDED_TIMES):
        records.append((topic, GRID_TYPE, timestamp, recorded_grid(typestore, index)))
        records.append(('/chatter', 'std_msgs/msg/String', timestamp + 10,
                        recorded_string(typestore, f'hello {index}')))
    return records


@pytest.mark.parametrize('storage, as_folder', [
    ('mcap', False), ('mcap', True), ('sqlite3', False), ('sqlite3', True)])
def test_bag_sequence_keeps_messages_and_timing(tmp_path, typestore, storage, as_folder):
    records = grid_records(typestore)
    storage_file = write_bag(tmp_path / 'bag', storage, typestore, records)
    path = storage_file.parent if as_folder else storage_file
    entries = list(path_sequence([path]))
    recorded = [data for topic, _, _, data in records if topic == '/map']
    assert [entry.data for entry in entries] == recorded
    for entry, data in zip(entries, recorded):
        assert entry.message == deserialize_message(data, OccupancyGrid)
    assert [entry.gap_ns for entry in entries] == [0, 150_000_000, 250_000_000, 50_000_000]
    assert not any(entry.restamp for entry in entries)
    assert [entry.label for entry in entries] == [f'{path.name} /map {i}/4' for i in range(1, 5)]
    assert entries[2].message.info.width == 5 and entries[2].message.header.stamp.sec == 102


def test_bag_sequence_period_count_and_frame(tmp_path, typestore):
    path = write_bag(tmp_path / 'bag', 'mcap', typestore, grid_records(typestore))
    entries = list(path_sequence([path], count=3, period=0.2, frame_id='odom'))
    assert [entry.gap_ns for entry in entries] == [0, 200_000_000, 200_000_000]
    assert all(entry.message.header.frame_id == 'odom' for entry in entries)
    assert all(entry.data is None for entry in entries)


def test_files_and_bags_play_in_order(tmp_path, typestore):
    (map_path,), _ = write_maps(tmp_path, 1)
    bag = write_bag(tmp_path / 'bag', 'mcap', typestore, grid_records(typestore))
    entries = list(path_sequence([bag, map_path, bag]))
    assert [entry.gap_ns for entry in entries] == [
        0, 150_000_000, 250_000_000, 50_000_000, 1_000_000_000,
        1_000_000_000, 150_000_000, 250_000_000, 50_000_000]
    assert [entry.restamp for entry in entries] == [False] * 4 + [True] + [False] * 4


def test_bag_topic_choice(tmp_path, typestore):
    records = grid_records(typestore, '/other') + grid_records(typestore, '/map')[:2]
    bag = write_bag(tmp_path / 'two', 'mcap', typestore, sorted(records, key=lambda r: r[2]))
    assert len(list(path_sequence([bag]))) == 1
    assert len(list(path_sequence([bag], bag_topic='/other'))) == 4
    with pytest.raises(MapFileError, match='no nav_msgs/msg/OccupancyGrid topic /nope'):
        path_sequence([bag], bag_topic='/nope')
    no_map = write_bag(tmp_path / 'no_map', 'mcap', typestore,
                       grid_records(typestore, '/a') + grid_records(typestore, '/b'))
    with pytest.raises(MapFileError, match=r'several .* topics \(/a, /b\); choose one'):
        path_sequence([no_map])


def test_bag_without_a_map_topic(tmp_path, typestore):
    bag = write_bag(tmp_path / 'chatter', 'sqlite3', typestore,
                    [('/chatter', 'std_msgs/msg/String', 5, recorded_string(typestore, 'hi'))])
    with pytest.raises(MapFileError) as error:
        path_sequence([bag])
    assert str(error.value) == (f'Recording {bag} has no nav_msgs/msg/OccupancyGrid topic; '
                                'its topics are: /chatter (std_msgs/msg/String).')


@pytest.mark.parametrize('name', ['damaged.mcap', 'damaged.db3'])
def test_damaged_or_missing_bag(tmp_path, typestore, name):
    path = tmp_path / name
    path.write_bytes(b'\x89not a bag at all' * 64)
    with pytest.raises(MapFileError, match=f'Recording {path} cannot be read: ') as error:
        path_sequence([path])
    assert '\n' not in str(error.value)
    with pytest.raises(MapFileError, match='cannot be read'):
        path_sequence([tmp_path / 'absent.mcap'])
    with pytest.raises(MapFileError, match='is a folder without metadata.yaml'):
        path_sequence([tmp_path])


def test_bags_need_rosbags(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, 'rosbags', None)
    monkeypatch.setitem(sys.modules, 'rosbags.rosbag2', None)
    with pytest.raises(MapFileError, match='cannot be read without the rosbags package; '
                                           'install it with pip install rosbags'):
        path_sequence([tmp_path / 'maps.mcap'])


# The player node.

class Collector:
    """A node that records every map it hears, spun on its own executor in a thread."""

    def __init__(self, topic, qos=COLLECT_QOS, raw=False, *, context):
        self.node = Node('collector_' + uuid.uuid4().hex[:8], context=context)
        self.messages = []
        self.arrivals = []
        self._condition = threading.Condition()
        self.node.create_subscription(OccupancyGrid, topic, self._receive, qos, raw=raw)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _receive(self, message):
        with self._condition:
            self.messages.append(message)
            self.arrivals.append(time.monotonic())
            self._condition.notify_all()

    def wait_for(self, count, timeout=TIMEOUT):
        """Wait until ``count`` messages have arrived; return whether they have."""
        with self._condition:
            return self._condition.wait_for(lambda: len(self.messages) >= count, timeout)

    def close(self):
        """Stop spinning and destroy the node."""
        self.executor.shutdown()
        self._thread.join(TIMEOUT)
        self.node.destroy_node()


@pytest.fixture
def context(monkeypatch):
    """Give a fresh rclpy context on the module's domain."""
    with ros_context(monkeypatch, DOMAIN_ID) as context:
        yield context


@pytest.fixture
def topic():
    """Give a topic name no other test uses."""
    return f'/test_player_{uuid.uuid4().hex[:12]}/map'


@pytest.fixture
def make(context):
    """Make players and collectors in the test's context, and clean them up."""
    made = []

    def make_one(kind, *args, **kwargs):
        thing = kind(*args, context=context, **kwargs)
        made.append(thing)
        return thing

    yield make_one
    for thing in reversed(made):
        if isinstance(thing, Collector):
            thing.close()
        else:
            thing.destroy_node()


def test_player_publishes_the_sequence_in_order(make, topic):
    collector = make(Collector, topic)
    grid_player = make(GridPlayer, topic)
    sequence = scenario_sequence('slam', count=4, size=24, seed=3, period=0.05)
    assert grid_player.play(sequence) == 4
    assert collector.wait_for(4)
    received = collector.messages
    assert len(received) == 4
    for message, entry in zip(received, sequence):
        np.testing.assert_array_equal(grid_array(message), grid_array(entry.message))
        assert message.info.width == entry.message.info.width
        assert message.info.origin == entry.message.info.origin
        assert message.header.frame_id == 'map'
        assert message.info.map_load_time == message.header.stamp
    stamps = [stamp_ns(message.header.stamp) for message in received]
    assert stamps == sorted(set(stamps)) and stamps[0] > 0
    assert grid_player.topic_name == topic


def test_player_keeps_the_schedule_and_the_rate(make, topic):
    collector = make(Collector, topic)
    grid_player = make(GridPlayer, topic)
    sequence = scenario_sequence('terrain', count=5, size=16, period=0.2)
    assert grid_player.play(sequence, Playback(rate=2.0)) == 5
    assert collector.wait_for(5)
    stamps = np.array([stamp_ns(message.header.stamp) / 1e9 for message in collector.messages])
    # On a schedule that does not drift: the i-th map i / 10 s after the first, or a bit late.
    late = (stamps - stamps[0]) - 0.1 * np.arange(5)
    assert np.all(late >= -0.02) and np.all(late <= 0.2), late


def test_loop_restamps_and_end_after_stops(make, topic):
    collector = make(Collector, topic)
    grid_player = make(GridPlayer, topic)
    sequence = scenario_sequence('floorplan', size=16, period=0.2)
    # A loop without end: play returns, after the maps of 0, 0.2 and 0.4 s, by end_after.
    published = grid_player.play(sequence, Playback(loop=True, end_after=0.5))
    assert published == 3
    assert collector.wait_for(3)
    first = grid_array(collector.messages[0])
    assert all(np.array_equal(grid_array(message), first) for message in collector.messages)
    stamps = [stamp_ns(message.header.stamp) for message in collector.messages]
    assert stamps == sorted(set(stamps))


def test_transient_local_keeps_the_last_map_for_a_late_subscriber(make, topic):
    grid_player = make(GridPlayer, topic)
    sequence = scenario_sequence('terrain', count=2, size=16, period=0.0)
    assert grid_player.play(sequence, Playback(match_timeout=0.1)) == 2
    late = make(Collector, topic)
    assert late.wait_for(1)
    time.sleep(0.3)
    assert len(late.messages) == 1
    np.testing.assert_array_equal(grid_array(late.messages[0]), make_scenario('terrain', 16, 1))


def test_start_paused_waits_for_a_subscriber(make, topic):
    grid_player = make(GridPlayer, topic)
    collectors = []

    def subscribe_later():
        time.sleep(0.5)
        collectors.append(make(Collector, topic, qos=result_qos(10, volatile=True)))

    thread = threading.Thread(target=subscribe_later)
    thread.start()
    sequence = scenario_sequence('terrain', count=3, size=16, period=0.05)
    assert grid_player.play(sequence, Playback(start_paused=True, match_timeout=0.0)) == 3
    thread.join()
    # A volatile subscriber gets only what is sent after it matched: all of it, so the player
    # waited for it.
    assert collectors[0].wait_for(3)
    assert len(collectors[0].messages) == 3


def test_volatile_player_does_not_match_the_map_qos(make, topic):
    transient = make(Collector, topic)
    volatile = make(Collector, topic, qos=result_qos(10, volatile=True))
    grid_player = make(GridPlayer, topic, volatile=True)
    assert map_qos(volatile=True).durability == DurabilityPolicy.VOLATILE
    assert map_qos().durability == DurabilityPolicy.TRANSIENT_LOCAL
    sequence = scenario_sequence('terrain', count=2, size=16, period=0.05)
    assert grid_player.play(sequence, Playback(match_timeout=1.0)) == 2
    assert volatile.wait_for(2)
    time.sleep(0.3)
    assert transient.messages == []
    assert grid_player.count_subscribers(topic) == 2


def test_bag_playback_is_byte_for_byte(make, topic, tmp_path, typestore):
    records = grid_records(typestore)
    bag = write_bag(tmp_path / 'bag', 'mcap', typestore, records)
    collector = make(Collector, topic, raw=True)
    grid_player = make(GridPlayer, topic)
    sequence = path_sequence([bag])
    assert grid_player.play(sequence, Playback(rate=2.0)) == 4
    assert collector.wait_for(4)
    recorded = [data for record_topic, _, _, data in records if record_topic == '/map']
    assert [bytes(message) for message in collector.messages] == recorded
    # Recorded 0.45 s from the first map to the last, played at twice the speed.
    spread = collector.arrivals[-1] - collector.arrivals[0]
    assert 0.15 <= spread <= 0.225 + 1.0


# The player and the abstraction node.

class AbstractionHarness:
    """The abstraction node and a recorder of its abstractions, in one context."""

    def __init__(self, context):
        self.namespace = '/ib_player_' + uuid.uuid4().hex[:12]
        self.node = quiet(AbstractionNode(
            context=context, namespace=self.namespace,
            parameter_overrides=[Parameter('D', value=2.0)],
            cli_args=['--ros-args', '-r', f'/diagnostics:={self.namespace}/diagnostics']))
        self.abstractions = Collector(f'{self.namespace}/abstract_map', context=context)
        self.abstractions.executor.add_node(self.node)

    def close(self):
        """Destroy the nodes."""
        self.abstractions.close()
        self.node.destroy_node()


@pytest.fixture
def abstraction(context):
    """Give an abstraction node under a namespace of its own, spun in a thread."""
    harness = AbstractionHarness(context)
    try:
        yield harness
    finally:
        harness.close()


def test_the_node_abstracts_each_map_of_a_played_sequence_once(make, abstraction):
    grid_player = make(GridPlayer, f'{abstraction.namespace}/map')
    # The node's first solve loads the solver, which takes longer than the period.
    assert grid_player.play(scenario_sequence('terrain', size=8)) == 1
    assert abstraction.abstractions.wait_for(1)
    # The maps solve in about 0.1 s: each is solved before the next arrives.
    sequence = scenario_sequence('slam', count=5, size=16, seed=1, period=0.75)
    assert grid_player.play(sequence) == 5
    assert abstraction.abstractions.wait_for(6)
    time.sleep(1.0)
    results = abstraction.abstractions.messages[1:]
    assert len(results) == 5
    for result, entry in zip(results, sequence):
        assert (result.info.width, result.info.height) == \
            (entry.message.info.width, entry.message.info.height)
        assert result.info.origin == entry.message.info.origin
    stamps = [stamp_ns(result.header.stamp) for result in results]
    assert stamps == sorted(set(stamps))


def test_the_node_does_not_solve_a_looped_map_again(make, abstraction):
    grid_player = make(GridPlayer, f'{abstraction.namespace}/map')
    sequence = scenario_sequence('terrain', size=24, seed=2, period=0.2)
    published = grid_player.play(sequence, Playback(loop=True, end_after=0.9))
    assert published == 5
    assert abstraction.abstractions.wait_for(1)
    time.sleep(1.0)
    assert len(abstraction.abstractions.messages) == 1


# The command line.

def run_main(*arguments):
    """Run the command line in this process; return its exit status."""
    return player.main([player.PROGRAM, *arguments])


@pytest.mark.parametrize('arguments, message', [
    (['--rate', '0'], 'argument --rate: must be a positive number'),
    (['--period', '-1'], 'argument --period: must be a number of seconds, at least 0'),
    (['--period', 'nan'], 'argument --period: must be a number of seconds, at least 0'),
    (['--count', '0'], 'argument --count: must be an integer of at least 1'),
    (['--size', '2.5'], 'argument --size: must be an integer of at least 1'),
    (['--seed', '-1'], 'argument --seed: must be an integer of at least 0'),
    (['--end-after', '0'], 'argument --end-after: must be a positive number of seconds'),
    (['--scenario', 'maze'], "argument --scenario: invalid choice: 'maze'"),
    (['--frame-id', ''], 'argument --frame-id: must not be empty'),
    (['--volume'], 'unrecognized arguments: --volume'),
    (['m.yaml', '--scenario', 'slam'], 'give either --scenario or map files'),
    (['m.yaml', '--size', '8'], '--size applies to --scenario only'),
    (['m.yaml', '--seed', '1'], '--seed applies to --scenario only'),
    (['--bag-topic', '/map'], '--bag-topic applies to recordings only'),
])
def test_bad_options_exit_with_a_one_line_error(capsys, arguments, message):
    with pytest.raises(SystemExit) as exit_info:
        run_main(*arguments)
    assert exit_info.value.code == 2
    error = capsys.readouterr().err
    assert error.startswith(f'{player.PROGRAM}: error: {message}')
    assert error.endswith(' (see --help)\n') and error.count('\n') == 1


def test_unreadable_inputs_exit_with_a_one_line_error(capsys, tmp_path):
    missing = tmp_path / 'missing.yaml'
    assert run_main(str(missing)) == 1
    error = capsys.readouterr().err
    assert error.startswith(f'{player.PROGRAM}: Map file {missing} cannot be read: ')
    assert error.count('\n') == 1
    assert run_main(str(tmp_path / 'map.pgm')) == 1
    assert 'is neither a map_server YAML file' in capsys.readouterr().err


def test_bag_without_a_map_topic_exits_with_a_one_line_error(capsys, tmp_path, typestore):
    bag = write_bag(tmp_path / 'chatter', 'mcap', typestore,
                    [('/chatter', 'std_msgs/msg/String', 5, recorded_string(typestore, 'hi'))])
    assert run_main(str(bag)) == 1
    error = capsys.readouterr().err
    assert error == (f'{player.PROGRAM}: Recording {bag} has no nav_msgs/msg/OccupancyGrid '
                     'topic; its topics are: /chatter (std_msgs/msg/String).\n')


@pytest.mark.parametrize('how', ['remap', 'option'])
def test_main_plays_with_ros_arguments_and_logs_each_map(capfd, monkeypatch, make, topic, how):
    collector = make(Collector, topic)
    route = ['--ros-args', '-r', f'map:={topic}'] if how == 'remap' else ['--topic', topic]
    # Paused until the collector, a participant of its own, has been discovered.
    arguments = ['--scenario', 'floorplan', '--size', '16', '--count', '2', '--period', '0.1',
                 '--seed', '3', '--frame-id', 'world', '--start-paused', *route]
    monkeypatch.setenv('ROS_DOMAIN_ID', str(DOMAIN_ID))
    assert run_main(*arguments) == 0
    assert collector.wait_for(2), capfd.readouterr().err
    assert [message.header.frame_id for message in collector.messages] == ['world', 'world']
    np.testing.assert_array_equal(grid_array(collector.messages[1]),
                                  make_scenario('floorplan', 16, 4))
    logged = [line for line in capfd.readouterr().err.splitlines() if '] floorplan seed' in line]
    assert len(logged) == 2
    for index, (line, message) in enumerate(zip(logged, collector.messages), 1):
        stamp = message.header.stamp
        assert f'[{index}] floorplan seed {2 + index}: 16 x 16 cells of 0.05 m' in line
        assert line.endswith(f'stamp {stamp.sec}.{stamp.nanosec:09d}')


@pytest.mark.parametrize('arguments, waits_for', [
    (['--start-paused'], 'Waiting for a subscriber'),
    (['--loop', '--period', '0.1'], '] terrain seed 0: '),
])
def test_ctrl_c_exits_cleanly(tmp_path, arguments, waits_for):
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    err = tmp_path / 'stderr.txt'
    code = f'import sys; sys.argv[0] = {player.PROGRAM!r}; from ib_abstraction_ros.ros.player ' \
           'import main; sys.exit(main())'
    with open(err, 'w') as stderr:
        process = subprocess.Popen(
            [sys.executable, '-c', code, '--scenario', 'terrain', '--size', '16', *arguments],
            env=env, stdout=subprocess.DEVNULL, stderr=stderr)
    try:
        deadline = time.monotonic() + TIMEOUT
        while waits_for not in Path(err).read_text() and time.monotonic() < deadline:
            assert process.poll() is None, Path(err).read_text()
            time.sleep(0.05)
        assert waits_for in Path(err).read_text()
        process.send_signal(signal.SIGINT)
        assert process.wait(TIMEOUT) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert 'Traceback' not in Path(err).read_text()
