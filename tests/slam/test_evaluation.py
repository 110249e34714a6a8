"""Trajectory metrics on cases with known answers: offset, rotation, linear drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import geometry as geo
from slam.evaluation import align_se2, ate, nees_band, rpe


def _loop(n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """A 4 x 2 m ellipse driven at constant speed, heading along the path; times at 20 Hz."""
    s = np.linspace(0, 2 * math.pi, n, endpoint=False)
    x, y = 2.0 * np.cos(s) + 3.0, 1.0 * np.sin(s) + 2.0
    th = np.arctan2(np.cos(s), -2.0 * np.sin(s))
    return np.arange(n) * 0.05, np.column_stack([x, y, th])


def test_a_constant_offset():
    t, truth = _loop()
    est = truth + np.array([0.3, -0.4, 0.0])
    before = est.copy()
    assert ate(est, truth).rmse_m == pytest.approx(0.5)
    assert ate(est, truth, align="se2").rmse_m == pytest.approx(0.0, abs=1e-12)
    r = rpe(t, est, truth, 1.0, "m")
    assert r.trans_rmse_m == pytest.approx(0.0, abs=1e-12) and r.n > 300
    np.testing.assert_array_equal(est, before)  # inputs are not modified


def test_a_known_rotation_is_recovered_by_the_alignment():
    t, truth = _loop()
    phi = math.radians(30)
    est = geo.transform_poses(np.array([1.0, -0.5, phi]), truth)
    res = ate(est, truth, align="se2")
    assert res.rmse_m == pytest.approx(0.0, abs=1e-9)
    assert res.yaw_rmse_deg == pytest.approx(0.0, abs=1e-9)
    assert res.alignment.rotation_rad == pytest.approx(-phi)
    # Without alignment: every point is off by |R p + t - p|.
    expected = np.hypot(*(est[:, :2] - truth[:, :2]).T)
    assert ate(est, truth).rmse_m == pytest.approx(float(np.sqrt(np.mean(expected**2))))
    assert ate(est, truth).yaw_rmse_deg == pytest.approx(30.0)
    # A rigid motion of the whole trajectory leaves every relative motion exact.
    r = rpe(t, est, truth, 10, "frames")
    assert r.trans_rmse_m == pytest.approx(0.0, abs=1e-9)
    assert r.yaw_rmse_deg == pytest.approx(0.0, abs=1e-9)


def test_a_linear_drift():
    t, truth = _loop()
    v = np.array([0.01, -0.02])  # m/s, in the world frame
    w = math.radians(0.5)  # rad/s of heading drift
    est = truth.copy()
    est[:, :2] += v * t[:, None]
    est[:, 2] = geo.wrap_angle(est[:, 2] + w * t)
    speed = float(np.hypot(*v))
    assert ate(est, truth).rmse_m == pytest.approx(speed * math.sqrt(np.mean(t**2)))
    # Over 2 s every pair's translation error is |v| 2 s; the yaw error is w 2 s.
    r = rpe(t, est, truth, 2.0, "s")
    assert r.yaw_rmse_deg == pytest.approx(math.degrees(w * 2.0), rel=1e-9)
    # The relative translation of the estimate is rotated by the heading drift too:
    # err = R(-dth_true)(R(w t_i) (p_j - p_i) + v dt) - (p_j - p_i) in frame i.
    i = np.arange(len(t) - 40)
    j = i + 40
    d_true = geo.between_many(truth[i], truth[j])
    d_est = geo.between_many(est[i], est[j])
    exp = geo.between_many(d_true, d_est)
    assert r.trans_rmse_m == pytest.approx(float(np.sqrt(np.mean(np.sum(exp[:, :2] ** 2, 1)))))
    assert r.n == len(i)


def test_rpe_over_distance_pairs_poses_a_path_length_apart():
    t, truth = _loop()
    step = np.hypot(*np.diff(truth[:, :2], axis=0).T)
    est = truth.copy()
    est[200:, 0] += 0.1  # one 10 cm jump halfway
    r = rpe(t, est, truth, 1.0, "m")
    # Only the pairs that straddle the jump see it, each by exactly 0.1 m.
    s = np.concatenate([[0.0], np.cumsum(step)])
    j = np.searchsorted(s, s + 1.0 - 1e-9)
    i = np.arange(len(s))[j < len(s)]
    straddling = int(np.sum((i < 200) & (j[j < len(s)] >= 200)))
    assert r.n == len(i)
    assert r.trans_mean_m == pytest.approx(0.1 * straddling / r.n, rel=1e-9)


def test_a_straight_path_falls_back_to_origin_alignment():
    x = np.linspace(0, 5, 50)
    truth = np.column_stack([x, np.zeros(50), np.zeros(50)])
    est = geo.transform_poses(np.array([0.2, 0.1, 0.05]), truth)
    al = align_se2(est, truth)
    assert al.method == "origin"
    assert ate(est, truth, align="se2").rmse_m == pytest.approx(0.0, abs=1e-9)


def test_non_finite_rows_are_left_out_and_bad_arguments_refused():
    t, truth = _loop(50)
    est = truth + np.array([0.1, 0.0, 0.0])
    est[:10] = np.nan
    res = ate(est, truth)
    assert res.n == 40 and res.rmse_m == pytest.approx(0.1)
    with pytest.raises(ValueError, match="align"):
        ate(est, truth, align="sim3")
    with pytest.raises(ValueError, match="delta"):
        rpe(t, est, truth, 0.0)
    with pytest.raises(ValueError, match="unit"):
        rpe(t, est, truth, 1.0, "km")


def test_nees_band_of_twenty_runs():
    lo, hi = nees_band(20, 3)
    assert lo == pytest.approx(2.024, abs=1e-3) and hi == pytest.approx(4.165, abs=1e-3)
