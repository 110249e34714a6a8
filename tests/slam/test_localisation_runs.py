"""Localisation end to end: the EKF on the small room, F0 found from the advRob start."""

from __future__ import annotations

import numpy as np
import pytest

from navigation.navigator import Navigator
from slam import pipeline
from slam.config import RunConfig


def test_ekf_drives_the_small_room_mission():
    ratios = []
    for seed in range(4):
        cfg = RunConfig(scene="small_room", seed=seed, localisation={"pose_source": "ekf"})
        result = pipeline.run(cfg)
        m = result.metrics()
        loc = m["localisation"]
        assert m["goals_reached"] == m["goals_total"] and m["collisions"] == 0
        # 5-6 lines fused on this short mission (12-13 before walls out of reach were left
        # out, with the same ATE).
        assert loc["line_updates"] >= 4
        assert loc["ekf_ate_rmse_m"] < 0.05
        ratios.append(loc["ekf_ate_rmse_m"] / loc["odometry_ate_rmse_m"])
        ok = np.all(np.isfinite(result.ekf_cov), axis=(1, 2))
        assert np.all(np.linalg.eigvalsh(result.ekf_cov[ok]) > 0)  # stays positive definite
    assert np.median(ratios) < 0.7  # the walls halve the dead-reckoning error


@pytest.mark.parametrize("seed", [0, 18])
def test_f0_is_found_from_the_advrob_start(seed, monkeypatch):
    """Seed 18's buffer put the east wall 1.8 deg off; the side sonars, standing still,
    measure it. The navigator knows the F0 walls from its first step (a plan made without
    them led the robot into the open room: stuck, on 40 of 40 seeds)."""
    calls = []
    set_walls, update = Navigator.set_known_walls, Navigator.update

    def record_walls(nav, walls):
        calls.append(("walls", nav))
        return set_walls(nav, walls)

    def record_update(nav, *args, **kwargs):
        calls.append(("update", nav))
        return update(nav, *args, **kwargs)

    monkeypatch.setattr(Navigator, "set_known_walls", record_walls)
    monkeypatch.setattr(Navigator, "update", record_update)
    cfg = RunConfig(seed=seed, duration_s=45.0)
    result = pipeline.run(cfg)
    loc = result.metrics()["localisation"]
    assert loc["f0_found_t_s"] is not None and loc["f0_found_t_s"] < 45
    assert loc["f0_origin_error_m"] < 0.03
    assert loc["f0_axis_error_deg"] < 0.6
    assert result.collisions == 0
    main = next(nav for kind, nav in calls if kind == "walls")  # not the bootstrap's
    assert next(kind for kind, nav in calls if nav is main) == "walls"
