"""``python -m slam.evaluate``: a small sweep end to end, evaluating folders, bad input."""

from __future__ import annotations

import csv
import json
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from slam.sweep import sweep_seeds


def _evaluate(*args):
    return subprocess.run(
        [sys.executable, "-m", "slam.evaluate", *map(str, args)], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "sweep"
    proc = _evaluate("--seeds", 2, "--workers", 2, "--scene", "small_room", "--out", out, "-q")
    assert proc.returncode == 0, proc.stderr
    return out


def test_a_sweep_writes_runs_tables_report_and_figures(sweep):
    runs = sorted(p.name for p in (sweep / "runs").iterdir())
    assert runs == ["seed_000", "seed_001"]
    seeds = [yaml.safe_load((sweep / "runs" / r / "config.yaml").read_text())["seed"] for r in runs]
    assert seeds == sweep_seeds(2, 0)  # spawned from the root seed, recorded per run
    rows = list(csv.DictReader((sweep / "results.csv").open()))
    assert sorted((r["run"], r["estimate"]) for r in rows) == [
        (run, est) for run in runs for est in ("ekf", "graph", "odometry")
    ]
    for r in rows:  # the table agrees with each run's own metrics
        m = json.loads((sweep / "runs" / r["run"] / "metrics.json").read_text())
        key = {"ekf": "ekf_ate_rmse_m", "odometry": "odometry_ate_rmse_m"}.get(r["estimate"])
        own = m["mapping"]["graph_ate_rmse_m"] if key is None else m["localisation"][key]
        assert float(r["ate_rmse_m"]) == pytest.approx(own, abs=1e-4)
    report = (sweep / "report.md").read_text()
    assert "## Trajectory error" in report and "two-sided 95 % band" in report
    assert "## Error over time" in report
    # The small room's 4 goals, all truly reached within 0.2 m (the EKF within 5 cm there).
    assert "Reached goals by the true pose (4): within 0.2 m 4," in report
    assert "| truly within the arrival radius |" in report
    assert "| goal | reached | truly within 0.2 m | median [cm] | worst [cm] |" in report
    assert "| south_middle | 2 | 2 |" in report and "| east_up | 2 | 2 |" in report
    for png in ("trajectories.png", "errors.png", "ate.png"):
        assert (sweep / png).read_bytes().startswith(b"\x89PNG"), png
    assert json.loads((sweep / "results.json").read_text())[0]["alignment"] == "none"


def test_evaluating_the_folders_again_gives_the_same_table(sweep, tmp_path):
    runs = sorted((sweep / "runs").iterdir())
    proc = _evaluate(*runs, "--out", tmp_path / "again", "-q", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    a = (sweep / "results.csv").read_text()
    assert (tmp_path / "again" / "results.csv").read_text() == a
    # With SE(2) alignment the ATE can only go down.
    proc = _evaluate(*runs, "--out", tmp_path / "se2", "--align", "se2", "-q", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    none = {
        (r["run"], r["estimate"]): float(r["ate_rmse_m"]) for r in csv.DictReader(a.splitlines())
    }
    for r in csv.DictReader((tmp_path / "se2" / "results.csv").open()):
        assert float(r["ate_rmse_m"]) <= none[(r["run"], r["estimate"])] + 1e-9


@pytest.mark.parametrize(
    ("name", "text", "message"),
    [
        (None, None, "not a run folder"),
        ("metrics.json", '{"complete": tr', "metrics.json: not valid JSON"),
        ("truth.tum", "0.0 1 2 0 0 0 0\n", "truth.tum: line 1"),
        ("config.yaml", "seed: -1\n", "seed"),
    ],
)
def test_bad_run_folders_give_one_line_and_exit_2(sweep, tmp_path, name, text, message):
    folder = tmp_path / "run"
    if name is not None:
        shutil.copytree(sweep / "runs" / "seed_000", folder)
        (folder / name).write_text(text)
    out = tmp_path / "out"
    proc = _evaluate(folder, "--out", out)
    assert proc.returncode == 2
    assert message in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_an_existing_out_is_kept(sweep):
    before = (sweep / "report.md").read_bytes()
    proc = _evaluate(*sorted((sweep / "runs").iterdir()), "--out", sweep)
    assert proc.returncode == 2 and "--force" in proc.stderr
    assert (sweep / "report.md").read_bytes() == before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give run folders"),
        (["--seeds", "0"], "--seeds"),
        (["--seeds", "2", "--rpe-m", "nan"], "--rpe-m"),
        (["--seeds", "2", "--workers", "0"], "--workers"),
        (["--seeds", "2", "--scene", "nowhere"], "nowhere"),
        (["--align", "sim3", "x"], "--align"),
        (["--pose-source", "truth", "x"], "--pose-source: settings of a sweep"),
        (["--config", "c.yaml", "--rrd", "x"], "--config, --rrd: settings of a sweep"),
    ],
)
def test_bad_arguments(args, message, tmp_path):
    proc = _evaluate(*args, "--out", tmp_path / "o")
    assert proc.returncode == 2 and message in proc.stderr
    assert not (tmp_path / "o").exists()


def test_the_pose_source_applies_to_every_run_of_a_sweep(tmp_path):
    # --pose-source over --seeds and over a sweep file (whose set leaves it alone); without
    # it the runs drive with the EKF, the default.
    from slam.evaluate import build_parser, sweep_jobs

    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text("seeds: 2\ngrid:\n  navigation.avoider: [dwa, braitenberg]\n")
    for given in (["--seeds", "3"], ["--sweep", str(sweep_file)]):
        for source, want in ((None, "ekf"), ("truth", "truth"), ("odometry", "odometry")):
            extra = [] if source is None else ["--pose-source", source]
            jobs = sweep_jobs(build_parser().parse_args([*given, *extra]))
            assert len(jobs) in (3, 4)
            assert {j.cfg.localisation.pose_source for j in jobs} == {want}


def test_sweep_seeds_are_distinct_and_reproducible():
    a = sweep_seeds(50, 7)
    assert a == sweep_seeds(50, 7) and len(set(a)) == 50
    assert sweep_seeds(3, 8) != a[:3]
    assert all(isinstance(s, int) and 0 <= s < 2**32 for s in a)
    assert np.all(np.array(a) >= 0)


def test_the_dask_path_gives_the_same_table(sweep, tmp_path):
    out = tmp_path / "dask"
    proc = _evaluate("--seeds", 2, "--dask-local", 2, "--scene", "small_room", "--out", out, "-q")
    assert proc.returncode == 0, proc.stderr
    assert (out / "results.csv").read_text() == (sweep / "results.csv").read_text()


def test_the_local_cluster_listens_on_loopback_only():
    import psutil

    from slam.evaluate import make_local_cluster

    cluster = make_local_cluster(1)
    try:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        workers = cluster.scheduler_info["workers"]
        assert workers and all(w.startswith("tcp://127.0.0.1:") for w in workers)
        me = psutil.Process()
        listening = [
            c.laddr.ip
            for p in (me, *me.children(recursive=True))
            for c in p.net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert listening and set(listening) <= {"127.0.0.1", "::1"}
    finally:
        cluster.close()


def test_a_sweep_file_runs_every_combination(tmp_path):
    sweep_file = tmp_path / "sweep.yaml"
    sweep_file.write_text(
        "seeds: 1\nset: {scene: small_room}\ngrid:\n  navigation.avoider: [dwa, braitenberg]\n"
    )
    out = tmp_path / "out"
    proc = _evaluate("--sweep", sweep_file, "--out", out, "-q", "--no-figures")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads((out / "sweep.json").read_text())
    assert {k: v["navigation.avoider"] for k, v in plan.items()} == {
        "c00_seed_000": "dwa",
        "c01_seed_000": "braitenberg",
    }
    for name, entry in plan.items():
        cfg = yaml.safe_load((out / "runs" / name / "config.yaml").read_text())
        assert cfg["navigation"]["avoider"] == entry["navigation.avoider"]
        assert cfg["seed"] == entry["seed"]
    report = (out / "report.md").read_text()
    assert "| navigation.avoider=dwa | EKF | 1 |" in report
    assert "| navigation.avoider=braitenberg | EKF | 1 |" in report
    # A bad sweep file: one line, nothing written.
    sweep_file.write_text("grid:\n  navigation.avoider: [wings]\n")
    proc = _evaluate("--sweep", sweep_file, "--out", tmp_path / "bad")
    assert proc.returncode == 2 and "navigation.avoider=wings" in proc.stderr
    assert not (tmp_path / "bad").exists()


def test_an_interrupted_sweep_evaluates_the_runs_that_finished(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "slam.evaluate",
            "--seeds",
            "40",
            "--scene",
            "small_room",
            "--workers",
            "1",
            "--out",
            str(out),
            "-q",
            "--no-figures",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not any((out / "runs").glob("*/metrics.json")):
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    finished = sorted(p.parent.name for p in (out / "runs").glob("*/metrics.json"))
    assert 1 <= len(finished) < 40
    rows = list(csv.DictReader((out / "results.csv").open()))
    assert sorted({r["run"] for r in rows}) == finished
    assert f"{len(finished)} of 40 runs finished" in (out / "report.md").read_text()


def test_runs_that_never_found_f0_are_evaluated_without_a_traceback(tmp_path):
    # 20 s is too short for the F0 bootstrap: no estimate in F0, so no ATE to plot. The
    # sweep still ends normally with its tables, report and the figures that have data.
    out = tmp_path / "short"
    proc = _evaluate("--seeds", 2, "--duration", 20, "--out", out, "-q")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    assert (out / "report.md").exists() and (out / "results.json").exists()
    for png in ("trajectories.png", "errors.png"):
        assert (out / png).read_bytes().startswith(b"\x89PNG"), png
    assert not (out / "ate.png").exists()


def test_the_error_over_time_is_each_runs_rms_per_window_since_f0():
    from slam.report import error_over_time

    def run(n, ekf_err):
        t = 0.05 * np.arange(n)
        truth = np.zeros((n, 3))
        est = {name: np.full((n, 3), np.nan) for name in ("odometry", "ekf", "graph")}
        known = t >= 10.0  # F0 found at 10 s; no pose graph in this run
        est["ekf"][known] = 0.0
        est["ekf"][known, 0] = ekf_err(t[known])
        est["odometry"][known] = 0.0
        est["odometry"][known, 1] = 0.2
        return {"t": t, "truth": truth, **est}

    long = run(1200, lambda t: np.where(t < 30.0, 0.1, 0.3))  # 60 s: windows from 10 s
    short = run(500, lambda t: np.full_like(t, 0.5))  # 25 s
    p = error_over_time([long, short], 20.0)
    assert set(p) == {"start_s", "odometry", "ekf"}
    np.testing.assert_allclose(p["start_s"], [0.0, 20.0, 40.0])
    np.testing.assert_allclose(p["ekf"][0], [0.1, 0.3, 0.3])
    np.testing.assert_allclose(p["ekf"][1, 0], 0.5)
    assert np.isnan(p["ekf"][1, 1:]).all()
    np.testing.assert_allclose(p["odometry"][0], 0.2)
    with pytest.raises(ValueError):
        error_over_time([long], 0.0)
