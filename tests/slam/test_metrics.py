"""The run metrics' echo oracle: the true pose at every reading with an echo, odometry between."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import geometry as geo
from slam import metrics as mx


def _straight(n: int, heading: float = 0.0) -> np.ndarray:
    k = np.arange(n) * 0.1
    return np.column_stack([k * math.cos(heading), k * math.sin(heading), np.full(n, heading)])


def test_echo_oracle_is_exact_where_the_odometry_is_exact_in_any_frame():
    truth = _straight(11)
    odometry = geo.transform_poses(np.array([2.0, -1.0, 0.5]), truth)  # another frame
    err = mx.echo_oracle_errors(truth, odometry, np.zeros(11, bool), np.ones(11, bool))
    np.testing.assert_allclose(err, 0.0, atol=1e-12)


def test_echo_oracle_drifts_from_the_last_echo():
    truth = _straight(11)
    # The odometry turns 1 deg per reading where the robot drove straight.
    odometry = [np.array([5.0, 5.0, 1.0])]
    for _ in range(10):
        odometry.append(geo.compose(odometry[-1], np.array([0.1, 0.0, math.radians(1.0)])))
    odometry = np.array(odometry)
    echo = np.zeros(11, bool)
    echo[5] = True
    ok = np.ones(11, bool)
    ok[:2] = False  # no estimate yet: not judged; the first judged row is told
    err = mx.echo_oracle_errors(truth, odometry, echo, ok)
    assert np.all(np.isnan(err[:2]))
    for k in range(2, 11):
        j = 5 if k >= 5 else 2  # the last row told
        p = geo.compose(truth[j], geo.compose(geo.inverse(odometry[j]), odometry[k]))
        assert err[k] == pytest.approx(math.hypot(*(p[:2] - truth[k, :2])), abs=1e-12)
    assert err[10] > 0.01  # 5 readings of drift
    # An echo at every row tells the oracle everything.
    every = mx.echo_oracle_errors(truth, odometry, np.ones(11, bool), ok)
    np.testing.assert_allclose(every[2:], 0.0, atol=1e-12)
