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


"""Tests of ib_abstraction_ros.maps: map_server loading, saving and probabilities."""

from pathlib import Path

from ib_abstraction_ros.errors import InputError
from ib_abstraction_ros.errors import MapFileError
from ib_abstraction_ros.maps import load_map
from ib_abstraction_ros.maps import MAP_MODES
from ib_abstraction_ros.maps import MapData
from ib_abstraction_ros.maps import occupancy_to_probability
from ib_abstraction_ros.maps import save_map
from ib_abstraction_ros.maps import UNKNOWN_POLICIES
import numpy as np
from PIL import Image
import pytest
import yaml

SHARED_MAPS = Path(__file__).resolve().parents[3] / 'shared' / 'maps'

# Image rows as written, top row first: the map's highest y.
PIXELS = np.array([[0, 255, 205],
                   [254, 100, 50]], dtype=np.uint8)


def write_pgm(path, pixels):
    """Write a binary 8-bit PGM by hand."""
    pixels = np.asarray(pixels, dtype=np.uint8)
    height, width = pixels.shape
    path.write_bytes(b'P5\n%d %d\n255\n' % (width, height) + pixels.tobytes())


def write_yaml(path, image='map.pgm', **overrides):
    """Write a map YAML file; a key given as None is left out."""
    keys = {
        'image': image,
        'resolution': 0.05,
        'origin': '[-1.5, 2.25, 0.5]',
        'negate': 0,
        'occupied_thresh': 0.65,
        'free_thresh': 0.196,
    }
    keys.update(overrides)
    lines = [f'{key}: {value}' for key, value in keys.items() if value is not None]
    path.write_text('\n'.join(lines) + '\n')
    return path


def load_pixels(tmp_path, pixels, **overrides):
    """Write pixels as a PGM with a YAML beside it and load them."""
    write_pgm(tmp_path / 'map.pgm', pixels)
    return load_map(write_yaml(tmp_path / 'map.yaml', **overrides))


def test_trinary_values_and_row_flip(tmp_path):
    # p = 1 - v / 255: 0 -> 1.0, 255 -> 0.0, 205 -> 0.196078, 254 -> 0.0039, 100 -> 0.608,
    # 50 -> 0.804; occupied above 0.65, free below 0.196, otherwise unknown.
    result = load_pixels(tmp_path, PIXELS)
    assert result.occupancy.dtype == np.int8
    np.testing.assert_array_equal(result.occupancy, [[0, -1, 100],
                                                     [100, 0, -1]])


def test_metadata(tmp_path):
    result = load_pixels(tmp_path, PIXELS)
    assert result.resolution == 0.05
    assert result.origin == (-1.5, 2.25, 0.5)
    assert all(isinstance(value, float) for value in result.origin)
    assert result.source == str(tmp_path / 'map.yaml')


def test_negate(tmp_path):
    # p = v / 255: 0 -> 0.0, 255 -> 1.0, 205 -> 0.804, 254 -> 0.996, 100 -> 0.392,
    # 50 -> 0.196078 (just above free_thresh 0.196, so unknown).
    expected = [[100, -1, -1],
                [0, 100, 100]]
    np.testing.assert_array_equal(load_pixels(tmp_path, PIXELS, negate=1).occupancy, expected)
    np.testing.assert_array_equal(
        load_pixels(tmp_path, PIXELS, negate='true').occupancy, expected)
    np.testing.assert_array_equal(
        load_pixels(tmp_path, PIXELS, negate='false').occupancy,
        load_pixels(tmp_path, PIXELS).occupancy)


def test_trinary_thresholds_are_inclusive(tmp_path):
    # nav2 compares in float32: p >= occupied_thresh is occupied, p <= free_thresh free.
    # The thresholds are the float32 p of pixels 51 (0.8) and 204 (0.2), so those tie.
    occupied_thresh = float(np.float32(1.0) - np.float32(51) / np.float32(255))
    free_thresh = float(np.float32(1.0) - np.float32(204) / np.float32(255))
    result = load_pixels(tmp_path, [[50, 51, 52, 203, 204, 205]],
                         occupied_thresh=repr(occupied_thresh), free_thresh=repr(free_thresh))
    np.testing.assert_array_equal(result.occupancy, [[100, 100, -1, -1, 0, 0]])


def test_trinary_thresholds_compare_in_float32(tmp_path):
    # float32(1 - 51 / 255) is float32(0.8), so occupied_thresh 0.8 ties with pixel 51 although
    # the double 1 - 51 / 255 = 0.79999999999999993 lies below 0.8.
    result = load_pixels(tmp_path, [[51, 52]], occupied_thresh=0.8, free_thresh=0.2)
    np.testing.assert_array_equal(result.occupancy, [[100, -1]])


def test_scale_mode(tmp_path):
    # free 0.2, occupied 0.8: in between, rint(100 (p - 0.2) / 0.6) with p = 1 - v / 255.
    # 0 -> p 1.0 -> 100; 255 -> p 0.0 -> 0; 127 -> p 0.50196 -> 50.33 -> 50;
    # 102 -> p 0.6 -> 66.67 -> 67; 191 -> p 0.25098 -> 8.50 (8.4967) -> 8;
    # 64 -> p 0.74902 -> 91.50 (91.503) -> 92; 40 -> p 0.84314 -> 100; 220 -> p 0.13725 -> 0.
    pixels = [[0, 255, 127, 102],
              [191, 64, 40, 220]]
    result = load_pixels(tmp_path, pixels, mode='scale', occupied_thresh=0.8, free_thresh=0.2)
    np.testing.assert_array_equal(result.occupancy, [[8, 92, 100, 0],
                                                     [100, 0, 50, 67]])


def test_scale_mode_negate(tmp_path):
    # p = v / 255: 0 -> 0, 255 -> 100, 127 -> p 0.49804 -> 49.67 -> 50, 153 -> p 0.6 -> 67.
    result = load_pixels(tmp_path, [[0, 255, 127, 153]], mode='scale', negate=1,
                         occupied_thresh=0.8, free_thresh=0.2)
    np.testing.assert_array_equal(result.occupancy, [[0, 100, 50, 67]])


def test_scale_mode_rounds_in_float32(tmp_path):
    # free 0.1, occupied 0.9: pixel 102 scales to 62.5 exactly in float32 and rounds half away
    # from zero to 63 (rint of the double gave 62); pixel 153 scales to 37.499996 in float32
    # and rounds to 37 (the double 37.50000000000001 gave 38).
    result = load_pixels(tmp_path, [[102, 153]], mode='scale', occupied_thresh=0.9,
                         free_thresh=0.1)
    np.testing.assert_array_equal(result.occupancy, [[63, 37]])


def test_raw_mode_ignores_negate(tmp_path):
    pixels = [[0, 7, 50, 100, 101, 255]]
    expected = [[0, 7, 50, 100, -1, -1]]
    for negate in (0, 1):
        result = load_pixels(tmp_path, pixels, mode='raw', negate=negate)
        np.testing.assert_array_equal(result.occupancy, expected)


def test_mode_is_case_insensitive(tmp_path):
    np.testing.assert_array_equal(load_pixels(tmp_path, PIXELS, mode='Trinary').occupancy,
                                  load_pixels(tmp_path, PIXELS).occupancy)
    np.testing.assert_array_equal(load_pixels(tmp_path, [[0, 50]], mode='RAW').occupancy,
                                  [[0, 50]])
    assert MAP_MODES == ('trinary', 'scale', 'raw')


def test_rgb_png_gray_is_luma_rounded_down(tmp_path):
    # floor(0.299 R + 0.587 G + 0.114 B): (255, 0, 0) -> 76, p 0.702 -> 100;
    # (0, 255, 0) -> 149, p 0.416 -> -1; (0, 255, 255) -> 178, p 0.302 -> -1;
    # (255, 255, 252) -> 254 -> 0; (0, 0, 3) -> 0 -> 100; (100, 100, 100) -> 100 -> -1.
    rgb = np.array([[[255, 0, 0], [0, 255, 0], [0, 255, 255]],
                    [[255, 255, 252], [0, 0, 3], [100, 100, 100]]], dtype=np.uint8)
    Image.fromarray(rgb, mode='RGB').save(tmp_path / 'map.png')
    result = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png'))
    np.testing.assert_array_equal(result.occupancy, [[0, 100, -1],
                                                     [100, -1, -1]])


def test_rgb_png_raw_mode_is_luma(tmp_path):
    # Raw gray levels: red 76, green 149 (over 100: -1), blue 29, (0, 100, 0) 58.7 -> 58,
    # gray 100 -> 100, (1, 1, 1) -> 1.
    rgb = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255],
                     [0, 100, 0], [100, 100, 100], [1, 1, 1]]], dtype=np.uint8)
    Image.fromarray(rgb, mode='RGB').save(tmp_path / 'map.png')
    result = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png', mode='raw'))
    np.testing.assert_array_equal(result.occupancy, [[76, -1, 29, 58, 100, 1]])


def test_rgba_png_trinary_transparent_is_unknown(tmp_path):
    # Any alpha below 255 is unknown: white and black with alpha 0, black with alpha 128
    # (half transparent) and black with alpha 254; opaque pixels keep their shade.
    rgba = np.array([[[255, 255, 255, 0], [255, 255, 255, 255], [0, 0, 0, 255],
                      [0, 0, 0, 0], [0, 0, 0, 128], [0, 0, 0, 254]]], dtype=np.uint8)
    Image.fromarray(rgba, mode='RGBA').save(tmp_path / 'map.png')
    result = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png'))
    np.testing.assert_array_equal(result.occupancy, [[-1, 0, 100, -1, -1, -1]])


def test_rgba_png_scale_mode_transparent_is_unknown(tmp_path):
    # Scale mode: any pixel not fully opaque is unknown; gray 127 -> p 0.502 -> 50.
    rgba = np.array([[[255, 255, 255, 254], [255, 255, 255, 255],
                      [127, 127, 127, 255], [0, 0, 0, 0]]], dtype=np.uint8)
    Image.fromarray(rgba, mode='RGBA').save(tmp_path / 'map.png')
    result = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png', mode='scale',
                                 occupied_thresh=0.8, free_thresh=0.2))
    np.testing.assert_array_equal(result.occupancy, [[-1, 0, 50, -1]])


def test_rgba_png_raw_mode_ignores_alpha(tmp_path):
    rgba = np.array([[[7, 7, 7, 0], [50, 50, 50, 128], [255, 255, 255, 0]]], dtype=np.uint8)
    Image.fromarray(rgba, mode='RGBA').save(tmp_path / 'map.png')
    result = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png', mode='raw'))
    np.testing.assert_array_equal(result.occupancy, [[7, 50, -1]])


def test_gray_alpha_png(tmp_path):
    # LA: gray 255 with alpha 0 and gray 0 with alpha 100 are unknown.
    la = np.array([[[255, 0], [255, 255], [0, 255], [0, 100]]], dtype=np.uint8)
    Image.fromarray(la, mode='LA').save(tmp_path / 'map.png')
    result = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png'))
    np.testing.assert_array_equal(result.occupancy, [[-1, 0, 100, -1]])


def test_palette_png(tmp_path):
    image = Image.fromarray(np.array([[0, 1]], dtype=np.uint8), mode='P')
    image.putpalette([255, 255, 252, 255, 0, 0] + [0] * 762)
    image.save(tmp_path / 'map.png')
    result = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png'))
    np.testing.assert_array_equal(result.occupancy, [[0, 100]])


def test_sixteen_bit_png(tmp_path):
    pixels = np.array([[0, 65535, 50 * 257, 101 * 257]], dtype=np.uint16)
    Image.fromarray(pixels).save(tmp_path / 'map.png')
    trinary = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png'))
    np.testing.assert_array_equal(trinary.occupancy, [[100, 0, 100, -1]])
    raw = load_map(write_yaml(tmp_path / 'map.yaml', image='map.png', mode='raw'))
    np.testing.assert_array_equal(raw.occupancy, [[0, -1, 50, -1]])


def test_quoted_numbers_load_as_in_nav2(tmp_path):
    # yaml-cpp converts a quoted scalar as it would the bare one.
    result = load_pixels(tmp_path, PIXELS, resolution='"0.05"', negate='"0"',
                         occupied_thresh="'0.65'", free_thresh='"1.96e-1"',
                         origin='["-1.5", "2.25", 0.5]')
    np.testing.assert_array_equal(result.occupancy, load_pixels(tmp_path, PIXELS).occupancy)
    assert result.resolution == 0.05 and result.origin == (-1.5, 2.25, 0.5)
    negated = load_pixels(tmp_path, PIXELS, negate=1).occupancy
    for negate in ('"1"', '"true"', 'yes', 'On', 'Y', '"TRUE"'):
        np.testing.assert_array_equal(load_pixels(tmp_path, PIXELS, negate=negate).occupancy,
                                      negated)


def test_image_path_relative_to_yaml_folder(tmp_path, monkeypatch):
    (tmp_path / 'maps' / 'images').mkdir(parents=True)
    write_pgm(tmp_path / 'maps' / 'images' / 'map.pgm', PIXELS)
    yaml_path = write_yaml(tmp_path / 'maps' / 'map.yaml', image='images/map.pgm')
    monkeypatch.chdir(tmp_path)
    relative = load_map(Path('maps') / 'map.yaml')
    np.testing.assert_array_equal(relative.occupancy, load_pixels(tmp_path, PIXELS).occupancy)
    absolute_yaml = write_yaml(tmp_path / 'other.yaml',
                               image=str(tmp_path / 'maps' / 'images' / 'map.pgm'))
    np.testing.assert_array_equal(load_map(absolute_yaml).occupancy, relative.occupancy)
    assert load_map(str(yaml_path)).source == str(yaml_path)


def test_save_load_round_trip_trinary(tmp_path):
    rng = np.random.default_rng(3)
    occupancy = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(7, 12))
    original = MapData(occupancy, 0.1, (1.25, -3.5, 0.75), 'test')
    image_path = save_map(tmp_path / 'saved.yaml', original)
    assert image_path == tmp_path / 'saved.pgm'
    with Image.open(image_path) as image:
        assert image.format == 'PPM' and image.mode == 'L' and image.size == (12, 7)
        pixels = np.asarray(image)
    assert set(np.unique(pixels)) <= {0, 205, 254}
    assert pixels[0, 0] == {-1: 205, 0: 254, 100: 0}[int(occupancy[-1, 0])]
    loaded = load_map(tmp_path / 'saved.yaml')
    np.testing.assert_array_equal(loaded.occupancy, occupancy)
    assert loaded.resolution == 0.1
    assert loaded.origin == (1.25, -3.5, 0.75)
    document = yaml.safe_load((tmp_path / 'saved.yaml').read_text())
    assert document == {'image': 'saved.pgm', 'mode': 'trinary', 'resolution': 0.1,
                        'origin': [1.25, -3.5, 0.75], 'negate': 0, 'occupied_thresh': 0.65,
                        'free_thresh': 0.196}


def test_save_trinary_quantises_like_map_saver(tmp_path):
    occupancy = np.array([[-1, 0, 1, 20, 21, 64, 65, 99, 100]], dtype=np.int8)
    save_map(tmp_path / 'saved.yaml', MapData(occupancy, 0.05, (0.0, 0.0, 0.0)))
    np.testing.assert_array_equal(load_map(tmp_path / 'saved.yaml').occupancy,
                                  [[-1, 0, 0, 0, -1, -1, 100, 100, 100]])


def test_save_load_round_trip_raw(tmp_path):
    occupancy = np.arange(-1, 101, dtype=np.int8).reshape(6, 17)
    original = MapData(occupancy, 0.025, (0.0, 0.0, -1.0))
    save_map(tmp_path / 'raw.yaml', original, mode='raw')
    loaded = load_map(tmp_path / 'raw.yaml')
    np.testing.assert_array_equal(loaded.occupancy, occupancy)
    assert loaded.origin == (0.0, 0.0, -1.0)


def test_save_map_errors(tmp_path):
    data = MapData(np.zeros((2, 2), dtype=np.int8), 1.0, (0.0, 0.0, 0.0))
    with pytest.raises(InputError, match='MapData'):
        save_map(tmp_path / 'x.yaml', np.zeros((2, 2), dtype=np.int8))
    with pytest.raises(InputError, match='scale'):
        save_map(tmp_path / 'x.yaml', data, mode='scale')
    missing = tmp_path / 'no_such_folder' / 'x.yaml'
    with pytest.raises(MapFileError, match='no_such_folder'):
        save_map(missing, data)


def test_map_data_checks_and_converts():
    data = MapData([[0, 100], [-1, 50]], 1, [1, 2, 3], 'list')
    assert data.occupancy.dtype == np.int8
    assert data.resolution == 1.0 and isinstance(data.resolution, float)
    assert data.origin == (1.0, 2.0, 3.0)
    assert MapData(np.zeros((1, 1), np.int8), 0.5, np.array([0.0, 1.0, 2.0])).origin == \
        (0.0, 1.0, 2.0)
    good = np.zeros((2, 2), dtype=np.int8)
    bad_fields = [
        ((np.zeros((2, 2)), 1.0, (0, 0, 0)), 'integers'),
        ((np.zeros(4, dtype=np.int8), 1.0, (0, 0, 0)), '2-D'),
        ((np.full((2, 2), 101), 1.0, (0, 0, 0)), '-1..100'),
        ((good, 0.0, (0, 0, 0)), 'resolution'),
        ((good, float('inf'), (0, 0, 0)), 'resolution'),
        ((good, True, (0, 0, 0)), 'resolution'),
        ((good, 1.0, (0, 0)), 'origin'),
        ((good, 1.0, (0, 0, float('nan'))), 'origin'),
        ((good, 1.0, ('a', 0, 0)), 'origin'),
    ]
    for fields, word in bad_fields:
        with pytest.raises(InputError, match=word):
            MapData(*fields)


def test_load_map_missing_file(tmp_path):
    with pytest.raises(MapFileError, match='nowhere.yaml') as error:
        load_map(tmp_path / 'nowhere.yaml')
    assert 'cannot be read' in str(error.value)


@pytest.mark.parametrize('text, words', [
    ('image: [unclosed\n', 'not valid YAML'),
    ('- just\n- a list\n', 'YAML mapping'),
    ('', 'YAML mapping'),
])
def test_load_map_malformed_yaml(tmp_path, text, words):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(MapFileError, match=words) as error:
        load_map(path)
    assert str(path) in str(error.value)


@pytest.mark.parametrize('key', ['image', 'resolution', 'origin', 'negate',
                                 'occupied_thresh', 'free_thresh'])
def test_load_map_missing_key(tmp_path, key):
    write_pgm(tmp_path / 'map.pgm', PIXELS)
    path = write_yaml(tmp_path / 'map.yaml', **{key: None})
    with pytest.raises(MapFileError, match=f"lacks the required key '{key}'") as error:
        load_map(path)
    assert str(path) in str(error.value)


@pytest.mark.parametrize('overrides, words', [
    ({'image': "''"}, 'image must be a non-empty'),
    ({'image': '[a, b]'}, 'image must be a non-empty'),
    ({'resolution': 0}, 'resolution must be positive'),
    ({'resolution': -0.05}, 'resolution must be positive'),
    ({'resolution': 'fine'}, 'resolution must be a finite number'),
    ({'resolution': '.nan'}, 'resolution must be a finite number'),
    ({'resolution': 'true'}, 'resolution must be a finite number'),
    ({'resolution': '"0.1 m"'}, 'resolution must be a finite number'),
    ({'resolution': '"nan"'}, 'resolution must be a finite number'),
    ({'resolution': '"-0.1"'}, 'resolution must be positive'),
    ({'resolution': '"0"'}, 'resolution must be positive'),
    ({'origin': '[0.0, 0.0]'}, 'origin must be a list of three numbers'),
    ({'origin': '[0.0, x, 0.0]'}, 'origin must be a list of three numbers'),
    ({'origin': '0.0'}, 'origin must be a list of three numbers'),
    ({'origin': '["0.0", "x", 0.0]'}, 'origin must be a list of three numbers'),
    ({'negate': 0.5}, 'negate must be 0, 1, true or false'),
    ({'negate': 'maybe'}, 'negate must be 0, 1, true or false'),
    ({'negate': '"0.5"'}, 'negate must be 0, 1, true or false'),
    ({'occupied_thresh': 1.5}, 'thresholds must satisfy'),
    ({'free_thresh': -0.1}, 'thresholds must satisfy'),
    ({'free_thresh': 0.7}, 'thresholds must satisfy'),
    ({'free_thresh': 0.65}, 'thresholds must satisfy'),
    ({'free_thresh': '"0.65"'}, 'thresholds must satisfy'),
    ({'occupied_thresh': '.inf'}, 'occupied_thresh must be a finite number'),
    ({'mode': 'fancy'}, 'mode must be one of trinary, scale, raw'),
    ({'mode': 3}, 'mode must be one of trinary, scale, raw'),
])
def test_load_map_bad_values(tmp_path, overrides, words):
    write_pgm(tmp_path / 'map.pgm', PIXELS)
    path = write_yaml(tmp_path / 'map.yaml', **overrides)
    with pytest.raises(MapFileError, match=words) as error:
        load_map(path)
    assert str(path) in str(error.value)


@pytest.mark.parametrize('content', [
    None,
    b'this is not an image',
    b'P5\n3 2\n255\n\x00\x01',
])
def test_load_map_bad_image(tmp_path, content):
    if content is not None:
        (tmp_path / 'map.pgm').write_bytes(content)
    path = write_yaml(tmp_path / 'map.yaml')
    with pytest.raises(MapFileError, match='cannot be read') as error:
        load_map(path)
    message = str(error.value)
    assert str(tmp_path / 'map.pgm') in message and str(path) in message


def test_load_map_names_a_broken_pgm_header_as_such(tmp_path):
    (tmp_path / 'map.pgm').write_bytes(b'P5\nabc 4\n255\n' + bytes(12))
    with pytest.raises(MapFileError, match='its header or pixel data is malformed'):
        load_map(write_yaml(tmp_path / 'map.yaml'))


# nav2's test map: nav2_map_server/test/testmap.pgm, .png and .bmp of ros-navigation/
# navigation2 (Apache-2.0), 10 x 10 pixels, black occupied and white free. Its expected
# content, g_valid_image_content of test/test_constants.cpp, lower-left cell first.
NAV2_TESTMAP_CONTENT = np.array([
    [0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 100, 100, 100, 0, 0, 100, 100, 100, 0],
    [100, 100, 100, 100, 0, 0, 100, 100, 100, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
], dtype=np.int8)
# nav2's test/testmap.yaml, as written there.
NAV2_TESTMAP_YAML = """image: "testmap.png"
resolution: 0.1
origin: [2.0, 3.0, 1.0]
occupied_thresh: 0.65
free_thresh: 0.196
negate: 0
mode: "trinary"
"""


def write_nav2_testmap(folder, suffix):
    """Write nav2's test map as its files have it: PGM gray 0/254, PNG and BMP RGB 0/255."""
    image_rows = NAV2_TESTMAP_CONTENT[::-1] == 100
    if suffix == 'pgm':
        write_pgm(folder / 'testmap.pgm', np.where(image_rows, 0, 254))
    else:
        rgb = np.repeat(np.where(image_rows, 0, 255).astype(np.uint8)[:, :, np.newaxis], 3, 2)
        Image.fromarray(rgb, mode='RGB').save(folder / f'testmap.{suffix}')
    text = NAV2_TESTMAP_YAML.replace('testmap.png', f'testmap.{suffix}')
    (folder / 'testmap.yaml').write_text(text)
    return folder / 'testmap.yaml'


@pytest.mark.parametrize('suffix', ['pgm', 'png', 'bmp'])
def test_nav2_testmap(tmp_path, suffix):
    # nav2's loadSaveValidPGM, PNG and BMP, and loadValidYAML: content, size, resolution,
    # origin; then saved and loaded again, in trinary and raw mode (loadSaveMapModes).
    loaded = load_map(write_nav2_testmap(tmp_path, suffix))
    np.testing.assert_array_equal(loaded.occupancy, NAV2_TESTMAP_CONTENT)
    assert loaded.resolution == 0.1 and loaded.origin == (2.0, 3.0, 1.0)
    for mode in ('trinary', 'raw'):
        save_map(tmp_path / f'saved_{mode}.yaml', loaded, mode=mode)
        again = load_map(tmp_path / f'saved_{mode}.yaml')
        np.testing.assert_array_equal(again.occupancy, NAV2_TESTMAP_CONTENT)
        assert again.resolution == 0.1 and again.origin == (2.0, 3.0, 1.0)


def test_nav2_testmap_in_scale_mode_and_negated(tmp_path):
    # Black and white only: scale mode gives the same cells, negate swaps them.
    path = write_nav2_testmap(tmp_path, 'png')
    path.write_text(NAV2_TESTMAP_YAML.replace('"trinary"', '"scale"'))
    np.testing.assert_array_equal(load_map(path).occupancy, NAV2_TESTMAP_CONTENT)
    path.write_text(NAV2_TESTMAP_YAML.replace('negate: 0', 'negate: 1'))
    np.testing.assert_array_equal(load_map(path).occupancy, 100 - NAV2_TESTMAP_CONTENT)


def test_nav2_invalid_file(tmp_path):
    # loadInvalidFile: no image named foo, no YAML foo.yaml.
    with pytest.raises(MapFileError, match='cannot be read'):
        load_map(tmp_path / 'foo.yaml')
    (tmp_path / 'bad.yaml').write_text(NAV2_TESTMAP_YAML.replace('testmap.png', 'foo'))
    with pytest.raises(MapFileError, match='foo'):
        load_map(tmp_path / 'bad.yaml')


def test_probability_policy():
    occupancy = np.array([[0, 100, -1], [25, -1, 73]], dtype=np.int8)
    p_occupied, prior = occupancy_to_probability(occupancy)
    assert prior is None
    assert p_occupied.dtype == np.float64 and p_occupied.shape == (2, 3)
    np.testing.assert_allclose(p_occupied, [[0.0, 1.0, 0.5], [0.25, 0.5, 0.73]], rtol=0,
                               atol=1e-15)
    p_occupied, prior = occupancy_to_probability(occupancy, unknown_probability=0.2)
    np.testing.assert_allclose(p_occupied, [[0.0, 1.0, 0.2], [0.25, 0.2, 0.73]], rtol=0,
                               atol=1e-15)
    assert occupancy[0, 2] == -1


def test_ignore_policy():
    occupancy = np.array([[0, 100, -1], [25, -1, 73]])
    p_occupied, prior = occupancy_to_probability(occupancy, 'ignore', unknown_probability=0.9)
    np.testing.assert_allclose(p_occupied, [[0.0, 1.0, 0.5], [0.25, 0.5, 0.73]], rtol=0,
                               atol=1e-15)
    assert prior.dtype == np.float64
    np.testing.assert_allclose(prior, [[0.25, 0.25, 0.0], [0.25, 0.0, 0.25]], rtol=0,
                               atol=1e-15)
    assert prior.sum() == pytest.approx(1.0, abs=1e-12)


def test_all_unknown():
    occupancy = np.full((3, 4), -1, dtype=np.int8)
    p_occupied, prior = occupancy_to_probability(occupancy, unknown_probability=0.3)
    assert prior is None and np.all(p_occupied == 0.3)
    with pytest.raises(InputError, match='Every cell is unknown'):
        occupancy_to_probability(occupancy, 'ignore')


def test_probability_accepts_lists_and_all_integer_types():
    expected = np.array([[0.0, 0.5, 1.0]])
    for values in ([[0, -1, 100]], np.array([[0, -1, 100]], dtype=np.int16),
                   np.array([[0, -1, 100]], dtype=np.int64)):
        np.testing.assert_array_equal(occupancy_to_probability(values)[0], expected)


def test_probability_bad_values_counted():
    occupancy = np.array([[0, 101, -2], [127, 50, -1]], dtype=np.int8)
    with pytest.raises(InputError, match=r'3 cell\(s\)') as error:
        occupancy_to_probability(occupancy)
    assert 'the value 101' in str(error.value)


@pytest.mark.parametrize('kwargs, words', [
    ({'unknown_policy': 'drop'}, 'unknown_policy must be one of probability, ignore'),
    ({'unknown_policy': None}, 'unknown_policy'),
    ({'unknown_probability': float('nan')}, 'unknown_probability must be a number in'),
    ({'unknown_probability': -0.01}, 'unknown_probability'),
    ({'unknown_probability': 1.01}, 'unknown_probability'),
    ({'unknown_probability': '0.5'}, 'unknown_probability'),
    ({'unknown_probability': True}, 'unknown_probability'),
])
def test_probability_bad_options(kwargs, words):
    with pytest.raises(InputError, match=words):
        occupancy_to_probability(np.zeros((2, 2), dtype=np.int8), **kwargs)


@pytest.mark.parametrize('occupancy, words', [
    (np.zeros(4, dtype=np.int8), '2-D'),
    (np.zeros((2, 2, 2), dtype=np.int8), '2-D'),
    (np.zeros((0, 3), dtype=np.int8), 'at least one cell'),
    (np.zeros((2, 2)), 'integers'),
    (np.zeros((2, 2), dtype=bool), 'integers'),
])
def test_probability_bad_arrays(occupancy, words):
    with pytest.raises(InputError, match=words):
        occupancy_to_probability(occupancy)


def test_unknown_policies():
    assert UNKNOWN_POLICIES == ('probability', 'ignore')


@pytest.mark.parametrize('name, shape, fractions', [
    ('depot', (307, 604), (96.8, 3.2, 0.0)),
    ('tb3_sandbox', (384, 384), (5.4, 0.6, 94.1)),
    ('warehouse', (1674, 1006), (84.5, 1.8, 13.7)),
])
def test_shared_maps(name, shape, fractions):
    path = SHARED_MAPS / f'{name}.yaml'
    if not path.exists():
        pytest.skip(f'{path} is not present')
    occupancy = load_map(path).occupancy
    assert occupancy.shape == shape
    found = [100.0 * np.count_nonzero(occupancy == value) / occupancy.size
             for value in (0, 100, -1)]
    assert found == pytest.approx(fractions, abs=0.05)
    assert np.count_nonzero(occupancy == 0) + np.count_nonzero(occupancy == 100) \
        + np.count_nonzero(occupancy == -1) == occupancy.size
