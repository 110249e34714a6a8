"""Braitenberg avoidance: eq. 2.3 on hand-computed readings, presets, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from navigation.braitenberg import (
    STOCK_LEFT,
    STOCK_RIGHT,
    Braitenberg,
    BraitenbergConfig,
    activation,
)


def test_equation_2_3_by_hand():
    # W with one non-zero column each, s_max = 1 m, no saturation distance.
    left = [0.0] * 16
    right = [0.0] * 16
    left[3], right[3] = -2.0, -4.0  # US4
    left[7], right[7] = -1.0, 0.5  # US8
    cfg = BraitenbergConfig(left=left, right=right, s_max_m=1.0, s_sat_m=0.0)
    s = np.full(16, np.inf)
    s[3], s[7] = 0.25, 0.8
    # (1 - s/s_max) = 0.75 for US4 and 0.2 for US8.
    want = np.array([-2.0 * 0.75 - 1.0 * 0.2, -4.0 * 0.75 + 0.5 * 0.2])
    assert Braitenberg(cfg)(s) == pytest.approx(want)


def test_no_echo_counts_as_s_max_and_far_readings_do_nothing():
    a = activation(np.array([np.inf, 1.0, 2.0, 0.0, 0.5]), s_max=1.0)
    assert a == pytest.approx([0.0, 0.0, 0.0, 1.0, 0.5])


def test_stock_coppeliasim_preset():
    cfg = BraitenbergConfig(preset="coppeliasim")
    assert cfg.s_max_m == 0.5 and cfg.s_sat_m == 0.2
    assert cfg.left == STOCK_LEFT and cfg.right == STOCK_RIGHT
    assert all(w == 0 for w in cfg.left[8:] + cfg.right[8:])  # only the front eight act
    # The stock script: detect = 1 - (max(d, 0.2) - 0.2) / 0.3 below 0.5 m.
    s = np.full(16, np.inf)
    s[7] = 0.35  # US8, front right, obstacle on the right
    detect = 1 - (0.35 - 0.2) / 0.3
    out = Braitenberg(cfg)(s)
    assert out == pytest.approx([-1.6 * detect, -0.2 * detect])
    assert out[0] < out[1]  # the left wheel slows more: the robot turns left, away from it
    s[7] = 0.1  # closer than the saturation distance: full activation
    assert Braitenberg(cfg)(s) == pytest.approx([-1.6, -0.2])


def test_default_uses_all_sixteen_sonars_and_turns_away():
    cfg = BraitenbergConfig()
    assert cfg.preset == "all16" and math.isclose(cfg.s_max_m, 0.6)
    W = cfg.W
    assert W.shape == (2, 16) and np.all(np.abs(W).sum(axis=0) > 0)
    for i in range(8):  # front half: turn away from the echo
        s = np.full(16, np.inf)
        s[i] = 0.3
        wl, wr = Braitenberg(cfg)(s)
        assert (wr < wl) if i < 4 else (wl < wr), i  # US1-US4 are left of the axis
    for i in range(8, 16):  # rear half: push forwards
        s = np.full(16, np.inf)
        s[i] = 0.3
        wl, wr = Braitenberg(cfg)(s)
        assert wl > 0 and wr > 0, i


def test_bad_configs():
    with pytest.raises(ValidationError, match="unknown preset"):
        BraitenbergConfig(preset="nope")
    with pytest.raises(ValidationError, match="s_sat_m must be smaller"):
        BraitenbergConfig(s_sat_m=0.7)
    with pytest.raises(ValidationError):
        BraitenbergConfig(s_max_m=float("nan"))
    with pytest.raises(ValueError, match="columns"):
        Braitenberg(BraitenbergConfig(left=[0.0] * 8, right=[0.0] * 8, s_max_m=0.5))
