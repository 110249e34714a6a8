"""The confirmed-echo filter: spikes never pass, short losses are bridged, real changes pass."""

from __future__ import annotations

import numpy as np
import pytest

from slam.sonarfilter import ConfirmedEcho

INF = np.inf


def _feed(values):
    f = ConfirmedEcho(window=4, tol_m=0.1)
    return [float(f(np.array([v]))[0]) for v in values]


def test_an_isolated_spike_is_never_reported():
    assert _feed([INF, INF, 0.3, INF, INF, INF]) == [INF] * 6


def test_a_wall_is_reported_one_period_late_and_held_over_two_losses():
    out = _feed([0.80, 0.79, INF, INF, 0.77, 0.76])
    assert out == [INF, 0.79, 0.79, 0.79, 0.77, 0.76]


def test_a_vanishing_surface_is_dropped_after_the_window():
    assert _feed([0.5, 0.5, 0.5, INF, INF, INF])[-1] == INF


def test_a_spike_in_front_of_a_wall_is_ignored():
    assert _feed([0.80, 0.79, 0.2, 0.78])[2:] == [0.79, 0.78]


def test_statistics_under_faults():
    """A static wall at 0.6 m with 30 % losses and 5 % uniform spikes in [0.05, 0.5] (28.5 %
    and 5.0 % of the raw readings): 11.0 % losses and 0.50 % spikes are left."""
    rng = np.random.default_rng(0)
    n, s = 20_000, 16
    r = np.full((n, s), 0.6) + rng.normal(0, 0.005, (n, s))
    r[rng.random((n, s)) < 0.3] = INF
    spike = rng.random((n, s)) < 0.05
    r[spike] = rng.uniform(0.05, 0.5, (n, s))[spike]
    f = ConfirmedEcho()
    out = np.array([f(row) for row in r])[10:]
    assert np.isinf(out).mean() < 0.12
    assert (out < 0.55).mean() < 0.006


def test_window_must_hold_two():
    with pytest.raises(ValueError):
        ConfirmedEcho(window=1)
