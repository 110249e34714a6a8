"""Line fitting: weighted total least squares in polar form (alpha, r) with its covariance.

A line is {p : p . (cos alpha, sin alpha) = r}, r >= 0, alpha in (-pi, pi] (Arras & Siegwart
1997; Siegwart & Nourbakhsh 1st ed. section 4.3.1.1, eqs 4.63-4.78). From the weighted centroid
(xm, ym) and scatter sums S_xx, S_yy, S_xy:

    alpha = 1/2 atan2(-2 S_xy, S_yy - S_xx),    r = xm cos(alpha) + ym sin(alpha)

(then r < 0 is turned into r > 0 by alpha += pi). This is the closed form of eq. 4.73-4.74
with the quadrant resolved. The covariance of (alpha, r) is the first-order propagation
C = sum_i J_i Sigma_i J_i^T of each point's 2 x 2 covariance Sigma_i through the analytic
Jacobian J_i = d(alpha, r)/d(x_i, y_i); the weights are refined once to 1/(n^T Sigma_i n), the
variance of each point's distance to the line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from sim.geometry import wrap_angle


@dataclass(frozen=True)
class Line:
    """A fitted line: ``alpha`` [rad], ``r`` [m] >= 0, covariance ``cov`` (2 x 2) of (alpha, r),
    and the extent of its supporting points along the line (``t0`` <= ``t1``, [m] from the foot
    of the normal)."""

    alpha: float
    r: float
    cov: np.ndarray
    n_points: int
    t0: float = 0.0
    t1: float = 0.0

    @property
    def normal(self) -> np.ndarray:
        return np.array([math.cos(self.alpha), math.sin(self.alpha)])

    @property
    def length(self) -> float:
        return self.t1 - self.t0

    def endpoints(self) -> np.ndarray:
        """The segment covered by the supporting points, (2, 2)."""
        n = self.normal
        foot, along = self.r * n, np.array([-n[1], n[0]])
        return np.array([foot + self.t0 * along, foot + self.t1 * along])

    def distances(self, pts: np.ndarray) -> np.ndarray:
        """Signed orthogonal distances of points (N, 2) to the line."""
        return pts @ self.normal - self.r


def polar_to_points(
    rho: np.ndarray,
    theta: np.ndarray,
    sigma_rho: float | np.ndarray,
    sigma_theta: float | np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 2) and their covariances (N, 2, 2) from polar readings with sigmas."""
    rho, theta = np.asarray(rho, float), np.asarray(theta, float)
    c, s = np.cos(theta), np.sin(theta)
    pts = np.column_stack([rho * c, rho * s])
    var_r = np.broadcast_to(np.asarray(sigma_rho, float) ** 2, rho.shape)
    var_t = np.broadcast_to(np.asarray(sigma_theta, float) ** 2, rho.shape)
    J = np.empty((len(rho), 2, 2))
    J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1] = c, -rho * s, s, rho * c
    cov = (
        J @ (np.eye(2)[None] * np.stack([var_r, var_t], axis=1)[:, :, None]) @ J.transpose(0, 2, 1)
    )
    return pts, cov


class _Moments(NamedTuple):
    """Weighted centroid and second moments of a point set, and the line they give."""

    alpha: float
    r: float
    centroid: np.ndarray  # (2,)
    W: float  # sum of the weights
    d: np.ndarray  # (N, 2) points minus the centroid
    sxx: float
    syy: float
    sxy: float


def _fit_weighted(pts: np.ndarray, w: np.ndarray) -> _Moments:
    W = float(w.sum())
    m = (w @ pts) / W
    d = pts - m
    wdx = w * d[:, 0]
    sxx, sxy, syy = float(wdx @ d[:, 0]), float(wdx @ d[:, 1]), float((w * d[:, 1]) @ d[:, 1])
    alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)
    r = m[0] * math.cos(alpha) + m[1] * math.sin(alpha)
    if r < 0:
        r, alpha = -r, alpha + math.pi
    return _Moments(wrap_angle(alpha), r, m, W, d, sxx, syy, sxy)


def _fit_cov(f: _Moments, w: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Covariance (2 x 2) of (alpha, r): sum over the points of J_i cov_i J_i^T, with J_i =
    d(alpha, r)/d(x_i, y_i) (rows alpha, r; columns x, y) and each cov_i symmetric."""
    dx, dy = f.d[:, 0], f.d[:, 1]
    num, den = -2.0 * f.sxy, f.syy - f.sxx
    q = num * num + den * den
    da_dnum, da_dden = 0.5 * den / q, -0.5 * num / q
    a = da_dnum * (-2.0 * w * dy) + da_dden * (-2.0 * w * dx)  # d alpha / d x_i
    b = da_dnum * (-2.0 * w * dx) + da_dden * (2.0 * w * dy)  # d alpha / d y_i
    c_, s_ = math.cos(f.alpha), math.sin(f.alpha)
    lever = -f.centroid[0] * s_ + f.centroid[1] * c_
    c = w * (c_ / f.W) + lever * a  # d r / d x_i
    d = w * (s_ / f.W) + lever * b  # d r / d y_i
    p, o, t = cov[:, 0, 0], 0.5 * (cov[:, 0, 1] + cov[:, 1, 0]), cov[:, 1, 1]
    c00 = (a * a) @ p + 2.0 * ((a * b) @ o) + (b * b) @ t
    c01 = (a * c) @ p + (a * d + b * c) @ o + (b * d) @ t
    c11 = (c * c) @ p + 2.0 * ((c * d) @ o) + (d * d) @ t
    return np.array([[c00, c01], [c01, c11]])


def fit_line(pts: np.ndarray, cov: np.ndarray | None = None, refine: bool = True) -> Line:
    """Weighted total least squares fit of points (N >= 2, 2) with covariances (N, 2, 2).

    Without covariances every point gets weight 1 and an isotropic 1 cm standard deviation for
    the covariance of the result.
    """
    pts = np.asarray(pts, dtype=float)
    if len(pts) < 2:
        raise ValueError("a line needs at least 2 points")
    if cov is None:
        cov = np.broadcast_to(np.eye(2) * 1e-4, (len(pts), 2, 2))
        refine = False
    w = np.ones(len(pts))
    f = _fit_weighted(pts, w)
    if refine:
        n = np.array([math.cos(f.alpha), math.sin(f.alpha)])
        w = 1.0 / np.maximum((cov @ n) @ n, 1e-12)
        f = _fit_weighted(pts, w)
    along = pts @ np.array([-math.sin(f.alpha), math.cos(f.alpha)])
    return Line(f.alpha, f.r, _fit_cov(f, w, cov), len(pts), float(along.min()), float(along.max()))


def fit_line_cartesian(pts: np.ndarray) -> Line:
    """Ordinary least squares y = a + b x (or x = a + b y when the points are steep), turned
    into (alpha, r). Errors are taken in one coordinate only: for comparison with TLS."""
    pts = np.asarray(pts, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    steep = np.ptp(y) > np.ptp(x)
    u, v = (y, x) if steep else (x, y)
    b, a = np.polyfit(u, v, 1)
    # v = a + b u  <=>  -b u + v = a; normal (-b, 1) in (u, v) coordinates.
    nu, nv = -b, 1.0
    norm = math.hypot(nu, nv)
    nx, ny = (nv, nu) if steep else (nu, nv)
    alpha, r = math.atan2(ny / norm, nx / norm), a / norm
    if r < 0:
        alpha, r = alpha + math.pi, -r
    alpha = wrap_angle(alpha)
    along = pts @ np.array([-math.sin(alpha), math.cos(alpha)])
    return Line(alpha, r, np.full((2, 2), np.nan), len(pts), float(along.min()), float(along.max()))


def line_in_frame(line: Line, pose: np.ndarray) -> tuple[float, float]:
    """(alpha, r) of a line given in frame ``pose`` (pose of that frame in the parent),
    expressed in the parent frame."""
    alpha = line.alpha + pose[2]
    r = line.r + pose[0] * math.cos(alpha) + pose[1] * math.sin(alpha)
    if r < 0:
        return wrap_angle(alpha + math.pi), -r
    return wrap_angle(alpha), r


def fit_lines(pts: np.ndarray, cov: np.ndarray | None, pieces: list[np.ndarray]) -> list[Line]:
    """``fit_line`` on each of ``pieces`` (index arrays into ``pts``, each of >= 2 points), all
    at once: every per-point quantity is computed for all pieces together and summed piece by
    piece with ``np.add.reduceat``. The same fit, to rounding (tests); for one piece
    ``fit_line`` is faster."""
    if not pieces:
        return []
    pts = np.asarray(pts, dtype=float)
    n_pts = np.array([len(p) for p in pieces])
    if n_pts.min() < 2:
        raise ValueError("a line needs at least 2 points")
    idx = np.concatenate(pieces)
    start = np.concatenate([[0], np.cumsum(n_pts)[:-1]])
    seg = np.repeat(np.arange(len(pieces)), n_pts)  # piece of each gathered point

    def total(v):
        return np.add.reduceat(v, start, axis=-1)

    x, y = pts[idx, 0], pts[idx, 1]
    if cov is None:  # as fit_line: unit weights, 1 cm isotropic for the covariance
        p = t = np.full(len(idx), 1e-4)
        o = np.zeros(len(idx))
    else:
        c = np.asarray(cov, dtype=float)[idx]
        p, o, t = c[:, 0, 0], 0.5 * (c[:, 0, 1] + c[:, 1, 0]), c[:, 1, 1]

    def moments(w):
        W, sx, sy = total(np.stack([w, w * x, w * y]))
        mx, my = sx / W, sy / W
        dx, dy = x - mx[seg], y - my[seg]
        wdx, wdy = w * dx, w * dy
        sxx, sxy, syy = total(np.stack([wdx * dx, wdx * dy, wdy * dy]))
        alpha = 0.5 * np.arctan2(-2.0 * sxy, syy - sxx)
        r = mx * np.cos(alpha) + my * np.sin(alpha)
        flip = r < 0
        r, alpha = np.where(flip, -r, r), np.where(flip, alpha + math.pi, alpha)
        alpha = np.remainder(alpha + math.pi, 2 * math.pi) - math.pi  # wrap_angle
        return W, mx, my, dx, dy, sxx, syy, sxy, alpha, r

    w = np.ones(len(idx))
    W, mx, my, dx, dy, sxx, syy, sxy, alpha, r = moments(w)
    if cov is not None:  # refined weights 1 / (n^T Sigma_i n): each point's variance across
        n0, n1 = np.cos(alpha)[seg], np.sin(alpha)[seg]
        w = 1.0 / np.maximum(p * n0 * n0 + 2.0 * o * n0 * n1 + t * n1 * n1, 1e-12)
        W, mx, my, dx, dy, sxx, syy, sxy, alpha, r = moments(w)
    # Covariance: sum over the points of J_i Sigma_i J_i^T, J_i = d(alpha, r)/d(x_i, y_i).
    num, den = -2.0 * sxy, syy - sxx
    q = num * num + den * den
    da_dnum, da_dden = (0.5 * den / q)[seg], (-0.5 * num / q)[seg]
    ca, sa = np.cos(alpha), np.sin(alpha)
    a = da_dnum * (-2.0 * w * dy) + da_dden * (-2.0 * w * dx)  # d alpha / d x_i
    b = da_dnum * (-2.0 * w * dx) + da_dden * (2.0 * w * dy)  # d alpha / d y_i
    lever = (-mx * sa + my * ca)[seg]
    c = w * (ca / W)[seg] + lever * a  # d r / d x_i
    d = w * (sa / W)[seg] + lever * b  # d r / d y_i
    c00, c01, c11 = total(
        np.stack(
            [
                a * a * p + 2.0 * a * b * o + b * b * t,
                a * c * p + (a * d + b * c) * o + b * d * t,
                c * c * p + 2.0 * c * d * o + d * d * t,
            ]
        )
    )
    along = x * -sa[seg] + y * ca[seg]
    t0, t1 = np.minimum.reduceat(along, start), np.maximum.reduceat(along, start)
    return [
        Line(
            float(alpha[k]),
            float(r[k]),
            np.array([[c00[k], c01[k]], [c01[k], c11[k]]]),
            int(n_pts[k]),
            float(t0[k]),
            float(t1[k]),
        )
        for k in range(len(pieces))
    ]
