"""The CoppeliaSim backend against a fake CoppeliaSim on loopback (sim/coppelia_fake.py),
through the real ``coppeliasim-zmqremoteapi-client``: protocol, object lookup, stepping, units,
the no-detection mapping, timeouts and the whole pipeline. Not tested against a live
CoppeliaSim."""

from __future__ import annotations

import contextlib
import json
import math
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("coppeliasim_zmqremoteapi_client")

from sim.coppelia import CoppeliaBackend, CoppeliaConfig, CoppeliaError
from sim.coppelia_fake import FakeCoppelia, legacy_paths, modern_paths
from sim.simulator import Simulator
from slam import pipeline
from slam.config import RunConfig
from slam.trajectory import read_tum


def _builtin(cfg: RunConfig) -> Simulator:
    return pipeline.make_backend(cfg, pipeline.prepare(cfg))


@contextlib.contextmanager
def _serving(cfg, **kw):
    server = FakeCoppelia(lambda: _builtin(cfg), **kw)
    try:
        yield server
    finally:
        server.close()


@pytest.fixture
def small():
    cfg = RunConfig(scene="small_room")
    return cfg, pipeline.prepare(cfg)


@pytest.fixture
def fake(small):
    with _serving(small[0]) as server:
        yield server


def _backend(cfg, prepared, port, **kw) -> CoppeliaBackend:
    cc = CoppeliaConfig(port=port, timeout_s=kw.pop("timeout_s", 5.0), **kw)
    return CoppeliaBackend(cc, cfg.robot, prepared.scene, cfg.sim.dt_s)


def test_frames_match_the_simulator_it_drives(small, fake):
    """Step for step, the backend reports what the simulator behind the fake computed: the
    same ranges (inf where nothing was detected), the wheel angles unwrapped from the
    wrapped joint positions, the pose and the clock."""
    cfg, prepared = small
    robot = _backend(cfg, prepared, fake.port)
    ref = _builtin(cfg)
    rng = np.random.default_rng(1)
    f, g = robot.reset(), ref.reset()
    g = ref.step(np.zeros(2))  # the backend's settling step
    n_inf = 0
    for k in range(400):
        np.testing.assert_array_equal(f.sonar_ranges, g.sonar_ranges)
        np.testing.assert_allclose(f.wheel_angles, g.wheel_angles, atol=1e-9)
        np.testing.assert_allclose(f.true_pose, g.true_pose, atol=1e-12)
        assert f.t == pytest.approx(k * cfg.sim.dt_s)
        n_inf += int(np.isinf(f.sonar_ranges).sum())
        cmd = rng.uniform(-4.0, 6.0, 2)
        f, g = robot.step(cmd), ref.step(cmd)
    robot.close()
    assert n_inf > 0 and abs(f.wheel_angles).max() > 2 * math.pi  # both paths were exercised


def test_requests_carry_plain_numbers_and_commands_are_clipped(small, fake):
    cfg, prepared = small
    robot = _backend(cfg, prepared, fake.port)
    robot.reset()
    robot.step(np.array([np.float32(20.0), -np.float64(30.0)]))
    assert fake.target == [12.0, -12.0]
    first = fake.requests[0]
    assert first["ver"] == 2 and first["lang"] == "python"
    assert all(
        r["func"] != "sim.getObject" or r["args"][1] == {"noError": True} for r in fake.requests
    )
    assert fake.stepping and fake.steps == 2
    robot.close()
    assert not fake.running  # stop_at_end


def test_modern_object_names_are_found_too(small):
    cfg, prepared = small
    with _serving(cfg, paths=modern_paths()) as server:
        robot = _backend(cfg, prepared, server.port)
        assert np.isfinite(robot.reset().true_pose).all()
        robot.close()


def test_a_missing_sensor_is_named(small):
    cfg, prepared = small
    paths = legacy_paths()
    del paths["/Pioneer_p3dx/Pioneer_p3dx_ultrasonicSensor16"]
    message = r"no ultrasonic sensor 16: tried /Pioneer_p3dx/"
    with _serving(cfg, paths=paths) as server, pytest.raises(CoppeliaError, match=message):
        _backend(cfg, prepared, server.port).connect()


def test_a_different_time_step_is_refused(small):
    cfg, prepared = small
    message = r"steps at 0.01 s .* set sim.dt_s"
    with _serving(cfg, dt=0.01) as server, pytest.raises(CoppeliaError, match=message):
        _backend(cfg, prepared, server.port).connect()


def test_no_coppeliasim_means_one_line_after_the_timeout(small):
    cfg, prepared = small
    t0 = time.perf_counter()
    with pytest.raises(CoppeliaError) as err:
        _backend(cfg, prepared, 1, timeout_s=0.3).connect()  # nothing listens on port 1
    assert time.perf_counter() - t0 < 3.0
    msg = str(err.value)
    assert "tcp://127.0.0.1:1" in msg and "ZeroMQ remote API" in msg and "\n" not in msg


@pytest.mark.parametrize("pose_source", ["truth", "ekf"])
def test_the_pipeline_runs_the_same_on_the_fake_as_on_the_builtin(small, fake, pose_source):
    """The whole mission through CoppeliaSim's protocol: same goals, same trajectory (the
    settling step shifts the clock by one period) and the run says which backend it used.
    Driven by the true pose the two runs stay within 5 cm all along (3.1 cm). Driven by the
    EKF, which fuses every echo, the shifted clock is enough for the two estimates to steer
    apart for a while: they part by up to 11 cm before the second goal and end 2 cm apart."""
    cfg, prepared = small
    cfg = cfg.model_copy(
        update={"localisation": cfg.localisation.model_copy(update={"pose_source": pose_source})}
    )
    ccfg = cfg.model_copy(
        update={"backend": "coppeliasim", "coppelia": CoppeliaConfig(port=fake.port)}
    )
    via = pipeline.run(ccfg, prepared=prepared)
    ref = pipeline.run(cfg, prepared=prepared)
    assert via.metrics()["backend"] == "coppeliasim" and via.backend_error is None
    assert [o.status for o in via.outcomes] == [o.status for o in ref.outcomes] == ["reached"] * 2
    assert via.collisions == ref.collisions == 0
    n = min(len(via.t), len(ref.t))
    err = np.hypot(*(via.truth_f0[:n, :2] - ref.truth_f0[:n, :2]).T)
    along = err if pose_source == "truth" else err[-1:]
    assert along.max() < 0.05, f"trajectories part by {along.max():.3f} m"


def _run_args(port, out, *extra) -> list[str]:
    """``python -m slam.run`` on the small room through the CoppeliaSim backend."""
    args = ["--scene", "small_room", "--backend", "coppeliasim", "--port", port, "--out", out]
    return [sys.executable, "-m", "slam.run", *map(str, [*args, *extra])]


def test_cli_runs_on_the_fake_and_writes_the_run_folder(fake, tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        _run_args(fake.port, out, "-q", "--no-rrd"), capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["backend"] == "coppeliasim" and metrics["goals_reached"] == 2
    assert len(read_tum(out / "truth.tum")[0]) > 100
    assert "backend: coppeliasim" in (out / "config.yaml").read_text()


def test_cli_without_coppeliasim_writes_nothing(tmp_path):
    out = tmp_path / "run"
    args = _run_args(1, out, "--config", _timeout_config(tmp_path))  # nothing on port 1
    proc = subprocess.run(args, capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "no answer from CoppeliaSim at tcp://127.0.0.1:1" in proc.stderr
    assert not out.exists()


def test_cli_keeps_what_was_done_when_coppeliasim_stops_answering(small, tmp_path):
    out = tmp_path / "run"
    with _serving(small[0]) as server:
        args = _run_args(server.port, out, "-q", "--no-rrd", "--config", _timeout_config(tmp_path))
        proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True)
        while server.steps < 200 and proc.poll() is None:
            time.sleep(0.01)
        server.mute = True
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 1, stderr
    assert "no answer from CoppeliaSim" in stderr and "what was done is written" in stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["complete"] is False and "no answer" in metrics["backend_error"]
    t, poses = read_tum(out / "truth.tum")
    assert len(t) >= 190 and np.isfinite(poses).all()


def _timeout_config(folder):
    path = folder / "coppelia.yaml"
    path.write_text("coppelia: {timeout_s: 0.5}\n")
    return path
