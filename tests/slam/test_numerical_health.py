"""Numerical health: the EKF covariance stays symmetric positive definite over a whole tour
(faults included), a gtsam failure falls back to the EKF with one clear event, and no NaN
reaches an output file."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from slam import pipeline
from slam.config import parse_config
from slam.posegraph import PoseGraph


def _spd_everywhere(cov: np.ndarray) -> None:
    known = np.isfinite(cov).all(axis=(1, 2))
    c = cov[known]
    assert len(c) > 1000
    np.testing.assert_allclose(c, c.transpose(0, 2, 1), rtol=0, atol=1e-12)
    assert np.linalg.eigvalsh(c).min() > 0.0


def test_ekf_covariance_stays_spd_over_a_tour_with_faults():
    """Seed 4's whole tour with spurious echoes, crosstalk, a slip burst, an encoder glitch
    and a kidnapping: every one of its ~4,700 covariances is symmetric and positive definite,
    and the glitch is refused by the odometry."""
    faults = {
        "spurious_prob": 0.05,
        "crosstalk_prob": 0.05,
        "slip_bursts": [{"t_s": 60.0}],
        "encoder_glitches": [{"t_s": 90.0, "jump_rad": 1.0}],
        "kidnaps": [{"t_s": 120.0}],
    }
    base = parse_config({}, "defaults").sim.model_dump()
    cfg = parse_config(
        {
            "seed": 4,
            "graph": {"enabled": False},
            "sonar_filter": "confirmed",
            "navigation": {"confirm_steps": 10},
            "sim": {**base, "faults": faults},
        },
        "test",
    )
    r = pipeline.run(cfg)
    _spd_everywhere(r.ekf_cov)
    known = np.isfinite(r.ekf_f0).any(axis=1)
    assert np.isfinite(r.ekf_f0[known]).all()
    assert [t for t, what in r.faults if "kidnapped" in what] == [pytest.approx(120.0)]
    assert r.encoder_glitches == 1  # the +1 rad jump, refused by the odometry
    assert r.localisation_metrics()["encoder_glitches"] == 1


def test_a_gtsam_failure_falls_back_to_the_ekf(monkeypatch, tmp_path):
    calls = {"n": 0}
    flush = PoseGraph._flush

    def failing_flush(self):
        calls["n"] += 1
        if calls["n"] == 5:
            raise RuntimeError(
                "\nIndeterminant linear system detected while working near variable 42.\n"
            )
        flush(self)

    monkeypatch.setattr(PoseGraph, "_flush", failing_flush)
    cfg = parse_config({"scene": "small_room", "log": {"rrd": False}}, "test")
    r = pipeline.run(cfg)
    assert r.complete and r.graph is None
    assert "Indeterminant linear system" in r.graph_error
    m = r.metrics()
    assert m["mapping"]["map_from"] == "ekf"
    pipeline.write_outputs(r, cfg, tmp_path)
    assert not (tmp_path / "graph.tum").exists() and (tmp_path / "map.yaml").exists()
    _no_nan_in(tmp_path)


def _no_nan_in(folder):
    for path in folder.iterdir():
        if path.suffix in (".tum", ".yaml"):
            assert "nan" not in path.read_text().lower(), path.name
        elif path.suffix == ".json":
            text = path.read_text()
            assert "NaN" not in text and "Infinity" not in text, path.name
            json.loads(text)
        elif path.suffix == ".npy":
            assert np.isfinite(np.load(path, allow_pickle=False)).all(), path.name


def test_a_run_folder_holds_no_nan(tmp_path):
    cfg = parse_config({"scene": "small_room", "seed": 1, "log": {"rrd": False}}, "test")
    r = pipeline.run(cfg)
    pipeline.write_outputs(r, cfg, tmp_path)
    assert math.isfinite(r.metrics()["localisation"]["ekf_ate_rmse_m"])
    _no_nan_in(tmp_path)
