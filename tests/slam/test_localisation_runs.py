"""Localisation end to end: the EKF on the small room, F0 found from the advRob start."""

from __future__ import annotations

import numpy as np
import pytest

from navigation.navigator import Navigator
from slam import pipeline
from slam.config import RunConfig


@pytest.mark.parametrize("line_drift", ["mean", "walk"])
def test_ekf_drives_the_small_room_mission(line_drift):
    ratios = []
    for seed in range(4):
        loc_cfg = {"pose_source": "ekf", "line_drift": line_drift}
        cfg = RunConfig(scene="small_room", seed=seed, localisation=loc_cfg)
        result = pipeline.run(cfg)
        m = result.metrics()
        loc = m["localisation"]
        assert m["goals_reached"] == m["goals_total"] and m["collisions"] == 0
        # 2-4 lines and 58-66 single echoes fused on this short mission, either way of
        # carrying the lines' drift (without the echoes, measured in an earlier session:
        # 4-7 lines, an ATE of 2.6-4.2 cm and 0.34-0.71 of dead reckoning).
        assert loc["line_updates"] >= 2 and loc["echo_updates"] >= 40
        assert loc["ekf_ate_rmse_m"] < 0.03  # measured 1.3-1.8 cm
        ratios.append(loc["ekf_ate_rmse_m"] / loc["odometry_ate_rmse_m"])
        ok = np.all(np.isfinite(result.ekf_cov), axis=(1, 2))
        assert np.all(np.linalg.eigvalsh(result.ekf_cov[ok]) > 0)  # stays positive definite
    assert np.median(ratios) < 0.35  # measured 0.15-0.30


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


def test_goals_are_also_judged_by_where_the_robot_truly_ended():
    """The navigator says "reached" on the pose it drives with; the metrics add where the true
    pose was when the step ended, and count the goals truly within the arrival radius."""
    from navigation.navigator import StepOutcome

    t = 0.05 * np.arange(201)  # 10 s
    truth = np.zeros((201, 3))
    truth[:, 0] = 0.1 * t  # 1 m east by 10 s, heading 0
    steps = [
        StepOutcome("near", "goal", "reached", 0.0, 2.0),  # truly at x = 0.2
        StepOutcome("door", "door", "reached", 2.0, 4.0),
        StepOutcome("off", "goal", "reached", 4.0, 8.0),  # truly at x = 0.8
        StepOutcome("late", "goal", "timeout", 8.0, 10.0),
        StepOutcome("never", "goal"),
    ]
    goals = [
        np.array([0.25, 0.1, np.radians(10.0)]),
        None,
        np.array([0.4, 0.0, 0.0]),
        np.array([1.0, 0.0, 0.0]),
        np.array([2.0, 0.0, 0.0]),
    ]
    result = pipeline.RunResult(
        t=t,
        truth_f0=truth,
        wheel_cmd=np.zeros((201, 2)),
        outcomes=steps,
        collisions=0,
        collision_steps=0,
        wall_time_s=1.0,
        complete=False,
        scene_name="synthetic",
        seed=0,
        goal_poses=goals,
    )
    m = result.metrics()
    assert m["goals_reached"] == 2 and m["true_arrival_m"] == pipeline.TRUE_ARRIVAL_M
    assert m["goals_reached_true"] == 1  # "off" ended 0.4 m from its goal
    mission = {s["name"]: s for s in m["mission"]}
    assert mission["near"]["true_distance_m"] == pytest.approx(np.hypot(0.05, 0.1), abs=1e-4)
    assert mission["near"]["true_heading_error_deg"] == pytest.approx(-10.0, abs=1e-3)
    assert mission["off"]["true_distance_m"] == pytest.approx(0.4, abs=1e-4)
    assert mission["late"]["true_distance_m"] == pytest.approx(0.0, abs=1e-4)  # not "reached"
    assert mission["door"]["true_distance_m"] is None  # a door pass has no goal posture
    assert mission["never"]["true_distance_m"] is None
