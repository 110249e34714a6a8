"""Map files: map_server pair written and read back by nav2's rules; the unknown-cell gotcha."""

from __future__ import annotations

import numpy as np
import pytest

from slam.grid import logit
from slam.mapio import MapFileError, load_map, save_map


def _logodds(rng) -> np.ndarray:
    lo = np.zeros((40, 60), dtype=np.float32)  # unknown
    u = rng.random(lo.shape)
    lo[u < 0.3] = -1.5  # free
    lo[u > 0.8] = 2.0  # occupied
    lo[(u > 0.3) & (u < 0.35)] = 0.2  # observed, but neither free nor occupied
    lo[0, :] = 3.5  # a wall along the bottom row (row 0 = smallest y)
    return lo


def _expected(lo: np.ndarray) -> np.ndarray:
    return np.where(lo > logit(0.65), 100, np.where(lo < logit(0.196), 0, -1)).astype(np.int8)


def test_trinary_round_trip_is_exact_for_free_occupied_and_unknown(tmp_path):
    lo = _logodds(np.random.default_rng(0))
    save_map(tmp_path, lo, 0.05, np.array([-1.25, 2.5]))
    m = load_map(tmp_path / "map.yaml")
    assert m.mode == "trinary"
    assert m.resolution == 0.05 and m.origin == (-1.25, 2.5, 0.0)
    np.testing.assert_array_equal(m.data, _expected(lo))
    assert (m.data == -1).sum() > 500  # plenty of unknown cells, and they stayed unknown
    # The image is the other way up: its top row is the map's last row.
    raw = (tmp_path / "map.pgm").read_bytes()
    assert raw.startswith(b"P5\n60 40\n255\n")
    pixels = np.frombuffer(raw[len(b"P5\n60 40\n255\n") :], np.uint8).reshape(40, 60)
    assert np.all(pixels[-1] == 0)  # the bottom image row is row 0 of the map: the wall
    assert set(np.unique(pixels)) <= {0, 205, 254}
    np.testing.assert_array_equal(np.load(tmp_path / "logodds.npy"), lo)  # lossless


def test_the_yaml_has_nav2s_keys_and_the_safe_free_threshold(tmp_path):
    save_map(tmp_path, np.zeros((2, 3), np.float32), 0.05, np.array([0.0, 0.0]))
    text = (tmp_path / "map.yaml").read_text().splitlines()
    keys = [line.split(":")[0] for line in text]
    assert keys == [
        "image",
        "mode",
        "resolution",
        "origin",
        "negate",
        "occupied_thresh",
        "free_thresh",
    ]
    assert "free_thresh: 0.196" in text and "occupied_thresh: 0.650" in text


def test_with_free_thresh_025_every_unknown_cell_would_come_back_free(tmp_path):
    """The gotcha the 0.196 threshold avoids: grey 205 is occupancy 50/255 = 0.196."""
    lo = _logodds(np.random.default_rng(1))
    save_map(tmp_path, lo, 0.05, np.array([0.0, 0.0]))
    y = tmp_path / "map.yaml"
    y.write_text(y.read_text().replace("free_thresh: 0.196", "free_thresh: 0.25"))
    m = load_map(y)
    unknown = _expected(lo) == -1
    assert np.all(m.data[unknown] == 0)


def test_scale_png_keeps_unknown_cells_unknown(tmp_path):
    lo = _logodds(np.random.default_rng(2))
    save_map(tmp_path, lo, 0.05, np.array([0.0, 0.0]))
    m = load_map(tmp_path / "map_scale.yaml")
    assert m.mode == "scale"
    exp = _expected(lo)
    np.testing.assert_array_equal(m.data[lo == 0], -1)  # transparent = unknown
    np.testing.assert_array_equal(m.data[exp == 100], 100)
    np.testing.assert_array_equal(m.data[exp == 0], 0)
    between = (lo != 0) & (exp == -1)
    assert np.all((m.data[between] >= 0) & (m.data[between] <= 100))


def test_negate_swaps_free_and_occupied(tmp_path):
    lo = _logodds(np.random.default_rng(3))
    save_map(tmp_path, lo, 0.05, np.array([0.0, 0.0]))
    y = tmp_path / "map.yaml"
    y.write_text(y.read_text().replace("negate: 0", "negate: 1"))
    m = load_map(y)
    exp = _expected(lo)
    assert np.all(m.data[exp == 0] == 100) and np.all(m.data[exp == 100] == 0)


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (
            "image: map.pgm\nresolution: 0.05\norigin: [0, 0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
            "origin",
        ),
        (
            "image: map.pgm\nresolution: .nan\norigin: [0, 0, 0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
            "resolution",
        ),
        (
            "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
            "occupied_thresh: 0.65\n",
            "free_thresh",
        ),
        (
            "image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
            "image",
        ),
        (
            "image: map.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\ncolour: red\n",
            "colour",
        ),
        ("image: [unclosed\n", "YAML"),
    ],
)
def test_bad_map_files_name_the_field(tmp_path, text, field):
    save_map(tmp_path, np.zeros((2, 3), np.float32), 0.05, np.array([0.0, 0.0]))
    y = tmp_path / "bad.yaml"
    y.write_text(text)
    with pytest.raises(MapFileError) as e:
        load_map(y)
    msg = str(e.value)
    assert str(y) in msg and field in msg and "\n" not in msg
