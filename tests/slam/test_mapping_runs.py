"""Mapping end to end: a seeded run on the small room, the map and the smoothed trajectory."""

from __future__ import annotations

import numpy as np

from slam import pipeline
from slam.config import RunConfig


def test_small_room_map_and_pose_graph():
    graph_ate, f1, chamfer, truth_chamfer, line_factors = [], [], [], [], 0
    for seed in range(3):
        # Without the EKF's single-echo updates, which the graph does not take: the smoothing
        # is compared with a filter that had the same measurements (with them the EKF's own
        # ATE is 1.2-1.8 cm here and the graph's 0.7-1.1 of it).
        loc_cfg = {"pose_source": "ekf", "echo_updates": False}
        cfg = RunConfig(scene="small_room", seed=seed, localisation=loc_cfg)
        result = pipeline.run(cfg)
        m = result.metrics()["mapping"]
        loc = result.metrics()["localisation"]
        q = m["map_quality"]
        assert m["map_from"] == "graph"
        assert m["graph"]["keyframes"] > 20
        line_factors += m["graph"]["line_factors"]  # the EKF's fused lines
        assert m["graph_ate_rmse_m"] < 0.05
        graph_ate.append(m["graph_ate_rmse_m"] / loc["ekf_ate_rmse_m"])
        # The map from the smoothed poses is close to the one from the true poses.
        assert q["graph"]["f1"] > 0.75 and q["graph"]["chamfer_m"] < 0.062
        chamfer.append(q["graph"]["chamfer_m"])
        truth_chamfer.append(q["truth"]["chamfer_m"])
        assert q["truth"]["f1"] > 0.8
        assert q["graph"]["f1"] > q["odometry"]["f1"] - 0.02
        f1.append(q["graph"]["f1"])
        # Keyframe poses: the interpolated trajectory passes through them.
        K = result.graph.key_steps
        np.testing.assert_allclose(result.graph_f0[K], result.graph.optimised, atol=1e-9)
    # 3, 0 and 2 line factors since the echo memory's arc trimming (the routes changed; 4, 4
    # and 7 before it, 12-13 before walls out of reach were left out).
    assert line_factors >= 3
    assert np.median(graph_ate) < 0.8  # smoothing beats filtering (measured 0.34-0.64)
    # Measured 0.85, 0.89, 0.89 and 5.8, 4.7, 4.6 cm with the calibrated odometry (the runs
    # took other paths); before it 0.90, 0.90, 0.88 and 5.1, 4.0, 4.1 cm with the attributing
    # rebuild, 0.88, 0.87, 0.88 and 5.1, 4.0, 4.1 cm in one pass, 0.86, 0.83, 0.83 and 4.8,
    # 4.3, 4.5 cm with the grid's earlier p_hit 0.58, p_hit_edge 0.5, p_free 0.4. In this
    # small room the second pass raises F1 but not the chamfer (docs/mapping.md). With the
    # walls' drift refit over the 1.5 m buffer (twenty-seventh session) 0.87, 0.88, 0.86 and
    # 5.4, 4.3, 5.2 cm, while the maps from the true poses have 5.2, 5.3, 5.5 cm (before: 5.3,
    # 5.3, 5.3): here the chamfer is the sonar's and the grid's, and the poses' part is noise.
    assert np.mean(f1) > 0.85
    assert np.median(chamfer) < np.median(truth_chamfer) + 0.005
