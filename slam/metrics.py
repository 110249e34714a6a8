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
