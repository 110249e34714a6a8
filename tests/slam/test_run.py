"""``python -m slam.run`` end to end on the small scene, its outputs, and its bad-input paths."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from slam.config import load_config
from slam.mapio import load_map
from slam.rrd import summarize_rrd
from slam.trajectory import read_tum


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "slam.run", *map(str, args)], capture_output=True, text=True, cwd=cwd
    )


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "small"
    proc = _run("--scene", "small_room", "--seed", "3", "--out", out, "-q")
    assert proc.returncode == 0, proc.stderr
    return out


def test_run_folder_contents(small_run):
    assert sorted(p.name for p in small_run.iterdir()) == [
        "config.yaml",
        "ekf.tum",
        "ekf_cov.npy",
        "graph.tum",
        "logodds.npy",
        "map.pgm",
        "map.yaml",
        "map_scale.png",
        "map_scale.yaml",
        "metrics.json",
        "odometry.tum",
        "run.rrd",
        "truth.tum",
    ]
    metrics = json.loads((small_run / "metrics.json").read_text())
    assert metrics["complete"] and metrics["collisions"] == 0
    assert metrics["goals_reached"] == metrics["goals_total"] == 2
    assert metrics["goals_reached_true"] == 2  # the true pose too ended within 0.2 m
    t, poses = read_tum(small_run / "truth.tum")
    assert len(t) == metrics["steps"] + 1
    assert np.allclose(np.diff(t), 0.05)
    # Starts at the scene's start, in F0: world (1, 2, 0 deg) -> F0 (2, 5, -90 deg).
    assert np.allclose(poses[0], [2.0, 5.0, -np.pi / 2], atol=1e-6)
    # The EKF drives (the default): its estimate ends at the last goal of the mission
    # (east_up, F0 (3.0, 1.0, 0 deg)) within tolerance, the true pose as far from it as the
    # estimate's final error says.
    assert metrics["localisation"]["pose_source"] == "ekf"
    _, est = read_tum(small_run / "ekf.tum")
    assert np.hypot(*(est[-1, :2] - [3.0, 1.0])) < 0.02
    err = metrics["localisation"]["ekf_final_position_error_m"]
    assert np.hypot(*(est[-1, :2] - poses[-1, :2])) == pytest.approx(err, abs=1e-4)
    assert err < 0.15


def test_rrd_has_the_expected_entities_and_steps(small_run):
    metrics = json.loads((small_run / "metrics.json").read_text())
    n = metrics["steps"] + 1
    s = summarize_rrd(small_run / "run.rrd")
    for static in [
        "/world",
        "/world/F0",
        "/world/scene/solid",
        "/world/F0/axes",
        "/world/F0/truth/robot/footprint",
    ]:
        assert s[static].static_rows >= 1, static
    for per_step in [
        "/world/F0/truth/robot",
        "/world/F0/truth/robot/sonar/hits",
        "/world/F0/truth/robot/sonar/cones",
        "/metrics/wheel_cmd",
    ]:
        assert s[per_step].steps == set(range(n)), per_step
    assert any(p.startswith("/world/F0/truth/path/c") for p in s)
    # The localiser's views: estimate with its ellipse, paths, scan, walls, map, NIS/NEES.
    for entity in [
        "/world/F0/ekf/pose",
        "/world/F0/ekf/ellipse",
        "/world/F0/scan",
        "/world/F0/lines",
        "/world/F0/line_map",
        "/metrics/nees",
        "/metrics/nis",
        "/metrics/position_error",
    ]:
        assert s[entity].temporal_rows >= 1, entity
    # The echoes' NIS, one row per reading that fused any (each a mean over its echoes).
    assert 1 <= s["/metrics/echo_nis"].temporal_rows < n
    assert s["/metrics/echo_nis"].temporal_rows <= metrics["localisation"]["echo_updates"]
    assert any(p.startswith("/world/F0/ekf/path/c") for p in s)
    assert any(p.startswith("/world/F0/odometry/path/c") for p in s)
    # The grid as it grows (and once at the end), the pose graph, the optimised trajectory.
    assert s["/world/F0/grid"].static_rows == 1
    assert s["/world/F0/grid/image"].temporal_rows >= 2
    for entity in ["/world/F0/graph/nodes", "/world/F0/graph/edges", "/world/F0/graph/path"]:
        assert s[entity].temporal_rows >= 1, entity
    assert s["/log"].temporal_rows >= 3  # two goals reached + mission complete
    assert 0 in s["/world/F0/goal"].steps


def test_the_map_files_load_back_as_the_grid(small_run):
    lo = np.load(small_run / "logodds.npy")
    m = load_map(small_run / "map.yaml")
    assert m.data.shape == lo.shape and m.resolution == 0.05
    occupied, free = lo > np.log(0.65 / 0.35), lo < np.log(0.196 / 0.804)
    assert np.array_equal(m.data == 100, occupied) and np.array_equal(m.data == 0, free)
    assert np.array_equal(m.data == -1, ~occupied & ~free)
    assert occupied.sum() > 100 and free.sum() > 1000
    meta = yaml.safe_load((small_run / "map.yaml").read_text())
    assert meta["free_thresh"] == 0.196 and meta["negate"] == 0


def test_config_reproduces_the_run(small_run, tmp_path):
    out = tmp_path / "again"
    proc = _run("--config", small_run / "config.yaml", "--out", out, "--no-rrd", "-q")
    assert proc.returncode == 0, proc.stderr
    assert (out / "truth.tum").read_text() == (small_run / "truth.tum").read_text()
    assert not (out / "run.rrd").exists()


def test_the_true_pose_drives_when_asked(small_run, tmp_path):
    # --pose-source truth over the run's own config: the oracle drives, the config says so
    # (and alone reproduces it), and the true pose ends at the last goal.
    out = tmp_path / "truth"
    args = ("--config", small_run / "config.yaml", "--pose-source", "truth", "--no-rrd", "-q")
    proc = _run(*args, "--out", out)
    assert proc.returncode == 0, proc.stderr
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["localisation"]["pose_source"] == "truth"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["localisation"]["pose_source"] == "truth"
    assert metrics["goals_reached"] == metrics["goals_total"] == 2
    _, poses = read_tum(out / "truth.tum")
    assert np.hypot(*(poses[-1, :2] - [3.0, 1.0])) < 0.02
    again = tmp_path / "again"
    assert _run("--config", out / "config.yaml", "--no-rrd", "-q", "--out", again).returncode == 0
    assert (again / "truth.tum").read_text() == (out / "truth.tum").read_text()


def test_existing_out_is_kept_without_force(small_run):
    before = {p.name: p.read_bytes() for p in small_run.iterdir()}
    proc = _run("--scene", "small_room", "--out", small_run)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--force" in proc.stderr
    assert {p.name: p.read_bytes() for p in small_run.iterdir()} == before


@pytest.mark.parametrize(
    "args, message",
    [
        (["--seed", "abc"], "argument --seed: invalid int value"),
        (["--seed", "-1"], "seed: Input should be greater than or equal to 0"),
        (["--duration", "nan"], "duration_s: must be a finite number"),
        (["--duration", "0"], "duration_s: Input should be greater than 0"),
        (["--scene", "nowhere"], "no such scene file or built-in scene"),
        (["--mission", "nope"], "mission: scene 'advrob' has no mission 'nope'"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["--pose-source", "gps"], "argument --pose-source: invalid choice: 'gps'"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(args, message, tmp_path):
    proc = _run(*args, "--out", tmp_path / "x", "--no-rrd")
    assert proc.returncode == 2
    assert message in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "content, message",
    [
        ({"sim": {"sonar": {"sigma_rang_m": 0.01}}}, "sim.sonar.sigma_rang_m: unknown key"),
        ({"controller": {"gains": {"k_beta": 1.0}}}, "controller.gains: Value error, gains"),
        ({"seed": 1.5}, "seed: Input should be a valid integer"),
        ("[1, 2", "invalid YAML"),
    ],
)
def test_bad_config_file(content, message, tmp_path):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    proc = _run("--config", cfg, "--out", tmp_path / "x")
    assert proc.returncode == 2
    line = proc.stderr.strip()
    assert "\n" not in line and str(cfg) in line and message.replace("Value error, ", "") in line


def test_unstable_gains_run_when_allowed(tmp_path):
    gains = {"controller": {"gains": {"k_beta": 0.5, "allow_unstable": True}}}
    cfg_file = tmp_path / "unstable.yaml"
    cfg_file.write_text(yaml.safe_dump(gains))
    assert not load_config(cfg_file).controller.gains.stability().locally_stable
    out = tmp_path / "run"
    proc = _run(
        "--config",
        cfg_file,
        "--scene",
        "small_room",
        "--duration",
        "5",
        "--no-rrd",
        "--out",
        out,
        "-q",
    )
    assert proc.returncode == 0, proc.stderr
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["controller"]["gains"]["k_beta"] == 0.5  # the run used the unstable gains
    assert json.loads((out / "metrics.json").read_text())["sim_time_s"] <= 5.0


def test_help_explains_every_option():
    proc = _run("--help")
    assert proc.returncode == 0
    for opt in ["--scene", "--config", "--seed", "--duration", "--out", "--no-rrd", "--force",
                "--pose-source"]:  # fmt: skip
        assert opt in proc.stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_run_and_keeps_what_was_done(tmp_path, sig):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "slam.run", "--out", str(out), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not (out / "run.rrd").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(2.0)  # well into the mission (the tour takes 15-25 s)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig, err
    assert "interrupted" in err and "Traceback" not in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["complete"] is False and m["interrupted"] is True
    assert 0 < m["sim_time_s"] < 200
    t, poses = read_tum(out / "truth.tum")
    assert len(t) == m["steps"] + 1 and np.all(np.isfinite(poses))
    for line in (out / "truth.tum").read_text().splitlines()[1:]:
        assert len(line.split()) == 8  # whole lines only
    verify = subprocess.run(
        [str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(out / "run.rrd")],
        capture_output=True,
        text=True,
    )
    assert verify.returncode == 0, verify.stderr
