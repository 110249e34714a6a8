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

import numba
import numpy as np

from sim.geometry import TWO_PI, wrap_angle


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


@numba.njit(cache=True, nogil=True)
def _moments(pts, w):
    """Weighted centroid (xm, ym), the weights' sum and the scatter sums S_xx, S_yy, S_xy of
    points (N, 2), and the line (alpha, r) they give."""
    W = xm = ym = 0.0
    for i in range(pts.shape[0]):
        W += w[i]
        xm += w[i] * pts[i, 0]
        ym += w[i] * pts[i, 1]
    xm, ym = xm / W, ym / W
    sxx = syy = sxy = 0.0
    for i in range(pts.shape[0]):
        dx, dy = pts[i, 0] - xm, pts[i, 1] - ym
        sxx += w[i] * dx * dx
        sxy += w[i] * dx * dy
        syy += w[i] * dy * dy
    alpha = 0.5 * math.atan2(-2.0 * sxy, syy - sxx)
    r = xm * math.cos(alpha) + ym * math.sin(alpha)
    if r < 0:
        r, alpha = -r, alpha + math.pi
    a = alpha + math.pi  # in [pi/2, 5 pi/2]: wrapped to (-pi, pi] as wrap_angle does
    if a >= TWO_PI:
        a -= TWO_PI
    return a - math.pi, r, xm, ym, W, sxx, syy, sxy


@numba.njit(cache=True, nogil=True)
def _fit_kernel(pts, cov, refine):
    """``fit_line`` on points (N, 2) with covariances (N, 2, 2): (alpha, r, C_aa, C_ar, C_rr,
    t0, t1). C = sum_i J_i cov_i J_i^T with J_i = d(alpha, r)/d(x_i, y_i), each cov_i taken
    symmetric."""
    n = pts.shape[0]
    w = np.ones(n)
    alpha, r, xm, ym, W, sxx, syy, sxy = _moments(pts, w)
    if refine:
        c_, s_ = math.cos(alpha), math.sin(alpha)
        for i in range(n):
            o = 0.5 * (cov[i, 0, 1] + cov[i, 1, 0])
            var = c_ * c_ * cov[i, 0, 0] + 2.0 * c_ * s_ * o + s_ * s_ * cov[i, 1, 1]
            w[i] = 1.0 / max(var, 1e-12)
        alpha, r, xm, ym, W, sxx, syy, sxy = _moments(pts, w)
    num, den = -2.0 * sxy, syy - sxx
    q = num * num + den * den
    da_dnum, da_dden = 0.5 * den / q, -0.5 * num / q
    c_, s_ = math.cos(alpha), math.sin(alpha)
    lever = -xm * s_ + ym * c_
    c00 = c01 = c11 = 0.0
    t0, t1 = math.inf, -math.inf
    for i in range(n):
        dx, dy = pts[i, 0] - xm, pts[i, 1] - ym
        a = da_dnum * (-2.0 * w[i] * dy) + da_dden * (-2.0 * w[i] * dx)  # d alpha / d x_i
        b = da_dnum * (-2.0 * w[i] * dx) + da_dden * (2.0 * w[i] * dy)  # d alpha / d y_i
        c = w[i] * (c_ / W) + lever * a  # d r / d x_i
        d = w[i] * (s_ / W) + lever * b  # d r / d y_i
        p, o, t = cov[i, 0, 0], 0.5 * (cov[i, 0, 1] + cov[i, 1, 0]), cov[i, 1, 1]
        c00 += a * a * p + 2.0 * a * b * o + b * b * t
        c01 += a * c * p + (a * d + b * c) * o + b * d * t
        c11 += c * c * p + 2.0 * c * d * o + d * d * t
        along = -pts[i, 0] * s_ + pts[i, 1] * c_
        t0, t1 = min(t0, along), max(t1, along)
    return alpha, r, c00, c01, c11, t0, t1


def fit_line(pts: np.ndarray, cov: np.ndarray | None = None, refine: bool = True) -> Line:
    """Weighted total least squares fit of points (N >= 2, 2) with covariances (N, 2, 2).

    Without covariances every point gets weight 1 and an isotropic 1 cm standard deviation for
    the covariance of the result.
    """
    pts = np.ascontiguousarray(pts, dtype=float)
    if len(pts) < 2:
        raise ValueError("a line needs at least 2 points")
    if cov is None:
        cov = np.zeros((len(pts), 2, 2))
        cov[:, 0, 0] = cov[:, 1, 1] = 1e-4
        refine = False
    alpha, r, c00, c01, c11, t0, t1 = _fit_kernel(
        pts, np.ascontiguousarray(cov, dtype=float), refine
    )
    return Line(alpha, r, np.array([[c00, c01], [c01, c11]]), len(pts), t0, t1)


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
