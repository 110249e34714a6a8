"""Odometry calibration: the batch dead reckoning, recovering a drive's systematic errors, CLI."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from sim.simulator import DriveConfig, SimConfig
from slam import calibrate as cal
from slam.config import RunConfig, load_config
from slam.odometry import Odometry, OdometryConfig


def test_batch_dead_reckoning_is_the_odometry_step_by_step(robot):
    rng = np.random.default_rng(1)
    angles = np.cumsum(rng.uniform(-0.3, 0.6, (400, 2)), axis=0)
    cfg = OdometryConfig(radius_scale_left=1.004, radius_scale_right=0.997, track_scale=1.01)
    start = np.array([0.3, -1.2, 2.5])
    odo = Odometry(robot, cfg, start)
    for a in angles:
        odo.update(a)
    end = cal.dead_reckon(angles, start, robot, cfg)
    np.testing.assert_allclose(end[:2], odo.pose[:2], atol=1e-9)
    assert abs(np.remainder(end[2] - odo.pose[2] + np.pi, 2 * np.pi) - np.pi) < 1e-9


def _run_config(slip: float, left: float, right: float, track: float) -> RunConfig:
    drive = DriveConfig(
        latency_steps=1,
        slip_sigma_m_per_sqrt_m=slip,
        wheel_radius_error_left=left,
        wheel_radius_error_right=right,
        track_error=track,
    )
    return RunConfig(sim=SimConfig(dt_s=0.05, drive=drive))


def test_without_slip_the_drive_errors_come_back_exactly():
    fitted, before, after = cal.calibrate(_run_config(0.0, 0.003, -0.002, 0.008), 2, 2.0, 0)
    assert fitted.radius_scale_left == pytest.approx(1.003, abs=1e-7)
    assert fitted.radius_scale_right == pytest.approx(0.998, abs=1e-7)
    assert fitted.track_scale == pytest.approx(1.008, abs=1e-7)
    assert before > 0.05 and after < 1e-5
    fitted, _, _ = cal.calibrate(_run_config(0.0, 0.0, 0.0, 0.0), 2, 2.0, 0)
    for s in (fitted.radius_scale_left, fitted.radius_scale_right, fitted.track_scale):
        assert s == pytest.approx(1.0, abs=1e-7)


def test_with_slip_the_calibration_is_close_and_closes_the_squares():
    # Measured over seeds 0-9 with 30 runs of each kind on the default drive: errors -0.02 to
    # -0.04 % (the slip's heading noise shortens every run a little), spread 0.03 %.
    fitted, before, after = cal.calibrate(_run_config(0.005, 0.003, -0.002, 0.008), 30, 3.0, 4)
    assert fitted.radius_scale_left == pytest.approx(1.003, abs=1.5e-3)
    assert fitted.radius_scale_right == pytest.approx(0.998, abs=1.5e-3)
    assert fitted.track_scale == pytest.approx(1.008, abs=1.5e-3)
    assert after < 0.5 * before


def test_the_cli_writes_a_config_a_run_accepts(tmp_path, capsys):
    out = tmp_path / "calibration.yaml"
    assert cal.main(["--runs", "2", "--side", "1.0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "E_max,syst" in printed and yaml.safe_load(printed) == yaml.safe_load(out.read_text())
    odo = load_config(out).localisation.odometry
    assert odo.track_scale != 1.0 and odo.k_r_m == RunConfig().localisation.odometry.k_r_m


@pytest.mark.parametrize(
    "args", [["--runs", "1"], ["--side", "0.1"], ["--side", "nan"], ["--seed", "-1"]]
)
def test_bad_arguments_get_one_line(args, capsys):
    with pytest.raises(SystemExit) as e:
        cal.main(args)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "python -m slam.calibrate" in err[0]


def test_a_bad_config_or_output_gets_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("sim: {drive: {slip_sigma_m_per_sqrt_m: -1}}\n")
    cases = [
        ["--config", str(bad)],
        ["--config", str(tmp_path / "missing.yaml")],
        ["--runs", "2", "--side", "1.0", "--out", str(tmp_path / "no" / "dir.yaml")],
    ]
    for args in cases:
        assert cal.main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ")
