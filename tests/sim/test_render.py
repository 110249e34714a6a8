"""Rasterising a scene into a ground-truth occupancy image, and rendering it."""

from __future__ import annotations

import numpy as np
import pytest

from sim.render import rasterize, render_scene, save_png


def test_raster_of_the_small_room(small_room):
    grid = rasterize(small_room, 0.05)
    xs, ys = grid.cell_centers()
    assert xs[0] == pytest.approx(-0.975) and ys[0] == pytest.approx(-0.975)
    assert grid.shape == (150, 160)  # bounds 8 x 7.5 m at 5 cm
    occ = grid.data

    def cell(x, y):
        return occ[int((y - grid.origin[1]) / 0.05), int((x - grid.origin[0]) / 0.05)]

    assert cell(3.0, 2.0)  # inside the box
    assert not cell(1.0, 2.0)  # the start, free
    assert cell(0.5, -0.07) and cell(-0.07, 2.0)  # south and west walls
    assert not cell(4.385, 4.075)  # the middle of the open doorway
    # The 0.6 x 0.6 m box covers 12 x 12 cells, plus at most a ring of boundary cells.
    sub = occ[
        int((1.6 + 1) / 0.05) : int((2.4 + 1) / 0.05), int((2.6 + 1) / 0.05) : int((3.4 + 1) / 0.05)
    ]
    assert 144 <= sub.sum() <= 14 * 14


def test_thin_bodies_are_not_lost(advrob):
    # The 5 cm door leaves and 5.5 cm legs must survive even a 10 cm raster.
    grid = rasterize(advrob, 0.10)
    r = int((-0.2 - grid.origin[1]) / 0.10)
    c = int((-10.923 - grid.origin[0]) / 0.10)
    assert grid.data[r, c]
    leg_r = int((-5.9995 - grid.origin[1]) / 0.10)
    leg_c = int((-10.6275 - grid.origin[0]) / 0.10)
    assert grid.data[leg_r, leg_c]


def test_raster_kinds(advrob):
    sonar = rasterize(advrob, 0.05, "sonar")
    blocking = rasterize(advrob, 0.05, "blocking")
    # Foliage is seen but does not block; table tops are neither.
    foliage_only = sonar.data & ~blocking.data
    assert foliage_only.sum() > 100
    with pytest.raises(ValueError):
        rasterize(advrob, 0.0)


def test_render_png(advrob, robot, tmp_path):
    img = render_scene(advrob, 20.0, robot, advrob.start_pose)
    assert img.ndim == 3 and img.shape[2] == 3
    assert img.shape[0] == int(np.ceil(15 * 20)) + 40
    out = tmp_path / "scene.png"
    save_png(img, out)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
