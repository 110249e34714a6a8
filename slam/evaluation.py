"""Trajectory accuracy in SE(2): absolute and relative pose errors, alignment, consistency.

Functions take arrays and return result objects; they never modify their inputs. Poses are
``(N, 3)`` ``[x, y, theta]`` rows, matched by index (both trajectories sampled at the same
times, as the run folders' TUM files are); rows where the estimate is not finite are left out.

* ``ate``: absolute trajectory error, after an explicit alignment: ``"none"`` (the default:
  F0 is observable, so the estimate is already in the reference frame), ``"se2"`` (the
  rotation and translation that minimise the position error, closed form: Umeyama restricted to
  SO(2)) or ``"origin"`` (the first poses made equal). A degenerate path (all positions on one
  line, fewer than 3 poses) falls back from ``"se2"`` to ``"origin"``, as evo's SE(3) version
  cannot.
* ``rpe``: relative pose error over pairs ``(i, j)`` a distance (travelled along the reference
  path), a time or a number of frames apart: the error of the estimated motion
  ``(E_i^-1 E_j)`` against the true one ``(T_i^-1 T_j)``, translation and yaw separately.
* ``nees_band``: the two-sided chi-square band of a time-averaged NEES over several runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from sim import geometry as geo


@dataclass(frozen=True)
class Alignment:
    """The rigid motion applied to the estimate: p' = R(rotation) p + translation."""

    method: str
    rotation_rad: float = 0.0
    translation: tuple[float, float] = (0.0, 0.0)

    def apply(self, poses: np.ndarray) -> np.ndarray:
        pose = np.array([*self.translation, self.rotation_rad])
        return geo.transform_poses(pose, np.asarray(poses, dtype=float))


@dataclass(frozen=True)
class ATEResult:
    rmse_m: float
    mean_m: float
    median_m: float
    max_m: float
    yaw_rmse_deg: float
    n: int
    alignment: Alignment
    errors_m: np.ndarray = field(repr=False)  # (n,) position error of each used pose
    yaw_errors_deg: np.ndarray = field(repr=False)  # (n,) signed

    def summary(self) -> dict:
        return {
            "ate_rmse_m": self.rmse_m,
            "ate_mean_m": self.mean_m,
            "ate_median_m": self.median_m,
            "ate_max_m": self.max_m,
            "ate_yaw_rmse_deg": self.yaw_rmse_deg,
            "ate_poses": self.n,
            "alignment": self.alignment.method,
        }


@dataclass(frozen=True)
class RPEResult:
    delta: float
    unit: str  # m | s | frames
    trans_rmse_m: float
    trans_mean_m: float
    yaw_rmse_deg: float
    yaw_mean_deg: float
    n: int

    def summary(self, prefix: str = "rpe") -> dict:
        tag = f"{prefix}_{self.delta:g}{self.unit}"
        return {
            f"{tag}_trans_rmse_m": self.trans_rmse_m,
            f"{tag}_yaw_rmse_deg": self.yaw_rmse_deg,
            f"{tag}_pairs": self.n,
        }


def _finite_rows(est: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est = np.asarray(est, dtype=float)
    truth = np.asarray(truth, dtype=float)
    if est.shape != truth.shape or est.ndim != 2 or est.shape[1] != 3:
        raise ValueError(f"expected two (N, 3) pose arrays, got {est.shape} and {truth.shape}")
    ok = np.all(np.isfinite(est), axis=1) & np.all(np.isfinite(truth), axis=1)
    return est[ok], truth[ok]


def align_se2(est: np.ndarray, truth: np.ndarray) -> Alignment:
    """The rotation and translation that bring ``est``'s positions closest to ``truth``'s
    (least squares); ``origin`` alignment when the positions do not span two dimensions."""
    est, truth = _finite_rows(est, truth)
    if len(est) == 0:
        return Alignment("none")
    a = est[:, :2] - est[:, :2].mean(axis=0)
    b = truth[:, :2] - truth[:, :2].mean(axis=0)
    if len(est) < 3 or np.linalg.matrix_rank(a, tol=1e-9 * max(1.0, np.abs(a).max())) < 2:
        return align_origin(est, truth)
    # Maximise sum b_i . R a_i: theta = atan2(sum a x b, sum a . b).
    cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    dot = float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    th = math.atan2(cross, dot)
    R = geo.rot2(th)
    t = truth[:, :2].mean(axis=0) - R @ est[:, :2].mean(axis=0)
    return Alignment("se2", th, (float(t[0]), float(t[1])))


def align_origin(est: np.ndarray, truth: np.ndarray) -> Alignment:
    """The rigid motion that puts the first estimated pose on the first true one."""
    est, truth = _finite_rows(est, truth)
    if len(est) == 0:
        return Alignment("none")
    corr = geo.compose(truth[0], geo.inverse(est[0]))
    return Alignment("origin", float(corr[2]), (float(corr[0]), float(corr[1])))


def ate(est: np.ndarray, truth: np.ndarray, align: str = "none") -> ATEResult:
    """Absolute trajectory error of ``est`` against ``truth`` (rows matched by index)."""
    est, truth = _finite_rows(est, truth)
    if align == "none":
        al = Alignment("none")
    elif align == "se2":
        al = align_se2(est, truth)
    elif align == "origin":
        al = align_origin(est, truth)
    else:
        raise ValueError(f"align: expected none, se2 or origin, got {align!r}")
    if len(est) == 0:
        nan = math.nan
        return ATEResult(nan, nan, nan, nan, nan, 0, al, np.zeros(0), np.zeros(0))
    moved = al.apply(est)
    d = np.hypot(*(moved[:, :2] - truth[:, :2]).T)
    yaw = np.degrees(geo.wrap_angle(moved[:, 2] - truth[:, 2]))
    return ATEResult(
        float(np.sqrt(np.mean(d * d))),
        float(np.mean(d)),
        float(np.median(d)),
        float(np.max(d)),
        float(np.sqrt(np.mean(yaw * yaw))),
        len(d),
        al,
        d,
        yaw,
    )


def _pairs(t: np.ndarray, truth: np.ndarray, delta: float, unit: str) -> tuple:
    n = len(truth)
    i = np.arange(n)
    if unit == "frames":
        k = round(delta)
        if k < 1:
            raise ValueError("delta: at least one frame")
        j = i + k
    elif unit in ("m", "s"):
        if unit == "m":
            step = np.hypot(*np.diff(truth[:, :2], axis=0).T)
            s = np.concatenate([[0.0], np.cumsum(step)])
        else:
            s = np.asarray(t, dtype=float)
        # The first pose at least delta further on (up to rounding: 20 steps of 0.05 s are 1 s).
        j = np.searchsorted(s, s + delta * (1.0 - 1e-9), side="left")
    else:
        raise ValueError(f"unit: expected m, s or frames, got {unit!r}")
    keep = j < n
    return i[keep], j[keep]


def rpe(
    t: np.ndarray, est: np.ndarray, truth: np.ndarray, delta: float, unit: str = "m"
) -> RPEResult:
    """Relative pose error over pairs ``delta`` metres (along the true path), seconds or
    frames apart. Pairs with a non-finite estimate at either end are left out."""
    if not delta > 0:
        raise ValueError(f"delta: expected a positive number, got {delta!r}")
    est = np.asarray(est, dtype=float)
    truth = np.asarray(truth, dtype=float)
    i, j = _pairs(t, truth, delta, unit)
    ok = np.all(np.isfinite(est[i]), axis=1) & np.all(np.isfinite(est[j]), axis=1)
    i, j = i[ok], j[ok]
    if len(i) == 0:
        return RPEResult(delta, unit, math.nan, math.nan, math.nan, math.nan, 0)
    rel_e = geo.between_many(est[i], est[j])
    rel_t = geo.between_many(truth[i], truth[j])
    err = geo.between_many(rel_t, rel_e)
    tr = np.hypot(err[:, 0], err[:, 1])
    yaw = np.degrees(np.abs(geo.wrap_angle(err[:, 2])))
    return RPEResult(
        delta,
        unit,
        float(np.sqrt(np.mean(tr * tr))),
        float(np.mean(tr)),
        float(np.sqrt(np.mean(yaw * yaw))),
        float(np.mean(yaw)),
        len(i),
    )


def nees_band(n_runs: int, dof: int = 3, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided band for the mean of ``n_runs`` independent ``dof``-dimensional normalised
    errors (a time-averaged NEES per run, or the NIS of single updates): the sum is chi-square
    with n_runs * dof degrees of freedom (Bar-Shalom)."""
    if n_runs < 1:
        raise ValueError("n_runs: at least one run")
    k = n_runs * dof
    lo, hi = stats.chi2.ppf([(1 - confidence) / 2, (1 + confidence) / 2], k)
    return float(lo / n_runs), float(hi / n_runs)
