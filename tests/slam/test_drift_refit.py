"""``slam.hough.drift_refit``: a wall refitted to returns whose registration drifts."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from slam.hough import drift_refit
from slam.lines import Line
from slam.scan import BufferPoints

HEADING_VAR_PER_M = 4.56e-4  # the default drive's slip: 2 x 2.5e-5 m^2/m over a 0.331 m track
WALL_R, SENSOR_Y, SIGMA = 0.6, 0.15, 0.005


def _returns(rng, drift: bool, n: int = 80, length: float = 2.0):
    """A side sonar 0.15 m left of the path sees the wall y = 0.6 while the robot drives the
    last ``length`` metres to the origin along x. Registered by odometry, each sensor position
    is turned about the robot's current position by the heading drift since its capture: a
    random walk back from now (0 at now) of variance HEADING_VAR_PER_M per metre. Returns the
    buffer points and the drift variance the odometry assigns them."""
    x = np.linspace(-length, 0.0, n)
    var = HEADING_VAR_PER_M * -x
    step = np.sqrt(np.diff(var[::-1], prepend=0.0))
    turn = np.cumsum(step * rng.standard_normal(n))[::-1] if drift else np.zeros(n)
    c, s = np.cos(turn), np.sin(turn)
    sensor = np.column_stack([c * x - s * SENSOR_Y, s * x + c * SENSOR_Y])
    ranges = WALL_R - SENSOR_Y + SIGMA * rng.standard_normal(n)
    zeros = np.zeros(n, dtype=int)
    bp = BufferPoints(
        np.zeros((n, 2)),
        np.zeros((n, 2, 2)),
        zeros,
        zeros,
        sensor,
        np.full(n, math.pi / 2),
        ranges,
        np.zeros((n, 2, 2)),
        var if drift else np.zeros(n),
        zeros,
    )
    return bp, var


def _refits(drift: bool, trials: int = 400):
    """(alpha error, sigma_alpha, r error, sigma_r) of the refit and of the same fit that takes
    the returns as independent, over ``trials`` seeded draws."""
    rng = np.random.default_rng(7)
    guess = Line(math.pi / 2 + 0.02, WALL_R + 0.02, np.eye(2), 80, -2.0, 0.0)
    walk, plain = [], []
    for _ in range(trials):
        bp, var = _returns(rng, drift)
        idx = np.arange(len(bp.ranges))
        independent = dataclasses.replace(bp, drift_th=np.zeros_like(var))
        for out, line in (
            (walk, drift_refit(guess, bp, idx, SIGMA)),
            (plain, drift_refit(guess, independent, idx, SIGMA)),
        ):
            out.append(
                (
                    line.alpha - math.pi / 2,
                    math.sqrt(line.cov[0, 0]),
                    line.r - WALL_R,
                    math.sqrt(line.cov[1, 1]),
                )
            )
    return np.array(walk), np.array(plain)


def test_without_drift_the_refit_is_the_tangent_fit_with_its_spread():
    walk, _ = _refits(drift=False)
    for err, sigma in ((walk[:, 0], walk[:, 1]), (walk[:, 2], walk[:, 3])):
        assert abs(err.mean()) < 3 * err.std() / math.sqrt(len(err))  # unbiased
        assert abs(err.std() / sigma.mean() - 1.0) < 0.1  # the covariance is the spread


def test_the_refit_carries_the_drift_its_returns_share():
    walk, plain = _refits(drift=True)
    rms_walk, rms_plain = np.sqrt(np.mean(walk[:, 0] ** 2)), np.sqrt(np.mean(plain[:, 0] ** 2))
    # The independent fit leans on the oldest returns, the longest lever and the most drift;
    # the refit on the newer ones, as far as their lever allows.
    assert rms_walk < 0.6 * rms_plain
    assert 0.8 < np.mean((walk[:, 0] / walk[:, 1]) ** 2) < 1.25  # consistent
    assert np.mean((plain[:, 0] / plain[:, 1]) ** 2) > 100  # far too sure of itself
    assert 0.8 < np.mean((walk[:, 2] / walk[:, 3]) ** 2) < 1.25
