"""Localisation end to end: the EKF on the small room, F0 found from the advRob start."""

from __future__ import annotations

import numpy as np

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
        assert loc["line_updates"] > 5
        assert loc["ekf_ate_rmse_m"] < 0.05
        ratios.append(loc["ekf_ate_rmse_m"] / loc["odometry_ate_rmse_m"])
        ok = np.all(np.isfinite(result.ekf_cov), axis=(1, 2))
        assert np.all(np.linalg.eigvalsh(result.ekf_cov[ok]) > 0)  # stays positive definite
    assert np.median(ratios) < 0.7  # the walls halve the dead-reckoning error


def test_f0_is_found_from_the_advrob_start():
    cfg = RunConfig(seed=0, duration_s=60.0)
    result = pipeline.run(cfg)
    loc = result.metrics()["localisation"]
    assert loc["f0_found_t_s"] is not None and loc["f0_found_t_s"] < 50
    assert loc["f0_origin_error_m"] < 0.03
    assert loc["f0_axis_error_deg"] < 1.0
    assert result.collisions == 0
