"""Line fitting: the book's fixture, covariance against Monte Carlo, invariances, the batched
fit against the single one."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from slam.lines import fit_line, fit_line_cartesian, fit_lines, line_in_frame, polar_to_points

# Siegwart & Nourbakhsh, Table 4.2: 17 points at theta = 0, 5, ..., 80 deg.
RHO = np.array(
    [
        0.5197,
        0.4404,
        0.4850,
        0.4222,
        0.4132,
        0.4371,
        0.3912,
        0.3949,
        0.3919,
        0.4276,
        0.4075,
        0.3956,
        0.4053,
        0.4752,
        0.5032,
        0.5273,
        0.4879,
    ]
)
THETA = np.radians(np.arange(0, 85, 5))


def test_book_fixture():
    pts, _ = polar_to_points(RHO, THETA, 0.01, math.radians(0.5))
    line = fit_line(pts)
    assert line.r == pytest.approx(0.400, abs=5e-4)
    assert math.degrees(line.alpha) == pytest.approx(37.96, abs=0.01)
    assert line.n_points == 17 and line.length > 0


def test_propagated_covariance_matches_monte_carlo():
    s_rho, s_theta = 0.01, math.radians(0.5)
    pts, cov = polar_to_points(RHO, THETA, s_rho, s_theta)
    line = fit_line(pts, cov)
    rng = np.random.default_rng(0)
    samples = []
    for _ in range(10_000):
        p, c = polar_to_points(
            RHO + s_rho * rng.standard_normal(17),
            THETA + s_theta * rng.standard_normal(17),
            s_rho,
            s_theta,
        )
        fit = fit_line(p, c)
        samples.append([fit.alpha, fit.r])
    mc = np.cov(np.array(samples).T)
    assert math.sqrt(line.cov[0, 0]) == pytest.approx(math.sqrt(mc[0, 0]), rel=0.10)
    assert math.sqrt(line.cov[1, 1]) == pytest.approx(math.sqrt(mc[1, 1]), rel=0.10)
    assert line.cov[0, 1] == pytest.approx(mc[0, 1], rel=0.25, abs=1e-7)
    # The reference's own figures: 0.636 deg and 2.27 mm.
    assert math.degrees(math.sqrt(line.cov[0, 0])) == pytest.approx(0.636, abs=0.01)
    assert math.sqrt(line.cov[1, 1]) == pytest.approx(0.00227, abs=5e-5)


@given(dx=st.floats(-3, 3), dy=st.floats(-3, 3), rot=st.floats(-math.pi, math.pi))
def test_fit_is_invariant_to_rigid_motion(dx, dy, rot):
    pts, cov = polar_to_points(RHO, THETA, 0.01, math.radians(0.5))
    base = fit_line(pts, cov)
    R = np.array([[math.cos(rot), -math.sin(rot)], [math.sin(rot), math.cos(rot)]])
    moved = fit_line(pts @ R.T + [dx, dy], R[None] @ cov @ R.T[None])
    want = line_in_frame(base, np.array([dx, dy, rot]))
    assert math.remainder(moved.alpha - want[0], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert moved.r == pytest.approx(want[1], abs=1e-9)
    # Alpha's variance does not move; r's does with the lever arm, so compare the angle only.
    assert moved.cov[0, 0] == pytest.approx(base.cov[0, 0], rel=1e-6)


@given(
    cuts=st.lists(st.integers(0, 16), min_size=2, max_size=8),
    weighted=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_fit_lines_is_fit_line_on_each_piece(cuts, weighted, seed):
    rng = np.random.default_rng(seed)
    pts, cov = polar_to_points(RHO, THETA, rng.uniform(0.005, 0.02, 17), math.radians(0.5))
    pieces = [
        np.arange(min(a, b), max(a, b) + 1) for a, b in zip(cuts[::2], cuts[1::2], strict=False)
    ]
    pieces = [p for p in pieces if len(p) >= 2] + [rng.permutation(17)[:5]]  # any index set
    cov = cov if weighted else None
    for got, want in zip(fit_lines(pts, cov, pieces), pieces, strict=True):
        ref = fit_line(pts[want], None if cov is None else cov[want])
        assert got.alpha == pytest.approx(ref.alpha, abs=1e-9)
        assert (got.r, got.t0, got.t1) == pytest.approx((ref.r, ref.t0, ref.t1), abs=1e-9)
        np.testing.assert_allclose(got.cov, ref.cov, rtol=1e-7, atol=1e-15)
        assert got.n_points == ref.n_points


def test_cartesian_regression_is_biased_on_steep_noisy_lines():
    rng = np.random.default_rng(3)
    t = np.linspace(-1, 1, 40)
    true_alpha = math.radians(30.0)
    n = np.array([math.cos(true_alpha), math.sin(true_alpha)])
    d = np.array([-math.sin(true_alpha), math.cos(true_alpha)])
    pts = 2.0 * n + t[:, None] * d + 0.03 * rng.standard_normal((40, 2))
    tls, ols = fit_line(pts), fit_line_cartesian(pts)
    assert abs(tls.alpha - true_alpha) < abs(ols.alpha - true_alpha) + 0.02
    assert tls.r == pytest.approx(2.0, abs=0.02)
    assert np.all(np.isnan(ols.cov))  # no covariance claimed for the comparison method
