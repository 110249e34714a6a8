"""Accuracy figures of one run (SE(2), F0, no alignment: F0 is observable)."""

from __future__ import annotations

import math

import numpy as np

from sim import geometry as geo


def ate_rmse(est: np.ndarray, truth: np.ndarray) -> float:
    """Root mean square position error [m] over the rows where ``est`` is finite."""
    ok = np.all(np.isfinite(est), axis=1)
    if not ok.any():
        return math.nan
    d = est[ok, :2] - truth[ok, :2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def echo_oracle_errors(
    truth: np.ndarray, odometry: np.ndarray, echo: np.ndarray, ok: np.ndarray
) -> np.ndarray:
    """Position errors [m] (N,) of an estimator told the true pose at every reading with an
    echo and dead-reckoning by ``odometry`` in between; NaN where ``ok`` is False. Between two
    echoes no sonar reading carries information (but for the absence of echoes), so this is
    what the echo-free stretches of this path cost a sonar filter fed by this odometry: an
    optimistic reference, since a filter learns less from an echo than the whole pose. The
    first ``ok`` row is told too.

    ``truth``, ``odometry``: (N, 3) poses in one frame each; ``echo``: (N,) any finite range;
    ``ok``: (N,) the rows where the estimate being judged exists."""
    n = len(truth)
    out = np.full(n, np.nan)
    rows = np.nonzero(ok)[0]
    if not len(rows):
        return out
    told = np.zeros(n, dtype=bool)
    told[rows] = echo[rows]
    told[rows[0]] = True
    # The last told row at or before each row (-1 before the first).
    last = np.maximum.accumulate(np.where(told, np.arange(n), -1))[rows]
    o_j, o_k, t_j = odometry[last], odometry[rows], truth[last]
    d = o_k[:, :2] - o_j[:, :2]
    turn = t_j[:, 2] - o_j[:, 2]  # the odometry frame's heading against the truth at j
    c, s = np.cos(turn), np.sin(turn)
    pred = t_j[:, :2] + np.column_stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]])
    out[rows] = np.hypot(*(pred - truth[rows, :2]).T)
    return out


def nees(est: np.ndarray, cov: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared per row (3 dof); NaN where there is no estimate."""
    out = np.full(len(est), np.nan)
    ok = np.all(np.isfinite(est), axis=1)
    e = est[ok] - truth[ok]
    e[:, 2] = geo.wrap_angle(e[:, 2])
    out[ok] = np.einsum("ni,nij,nj->n", e, np.linalg.inv(cov[ok]), e)
    return out


def f0_error(f0_est_world: np.ndarray, f0_true_world: np.ndarray) -> tuple[float, float]:
    """(origin error [m], axis error [deg]) of an estimated F0 against the true one."""
    d = f0_est_world[:2] - f0_true_world[:2]
    return float(math.hypot(*d)), math.degrees(
        abs(geo.wrap_angle(float(f0_est_world[2] - f0_true_world[2])))
    )
