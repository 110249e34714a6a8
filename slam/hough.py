"""Sonar wall extraction by a Hough vote over wall normals (Tardós et al., IJRR 2002).

A sonar return says "the closest surface point in my cone is at range r". If a planar wall's
normal lies inside the cone, that closest point is the foot of the normal, so the wall is the
line with normal angle phi and distance rho = s . n(phi) + r from the base origin, for the
sensor position s. Each return therefore votes, for every phi inside its cone, for the line
tangent to its arc at bearing phi. The returns of one wall, taken from several sensor poses,
agree only at the wall's true (phi, rho); returns of walls seen obliquely (normal outside the
cone) spread their votes and never pile up.

A peak's supporting returns are those whose cone contains the peak normal and whose tangent
line lies within ``support_m`` of the peak; their tangent points s + r n(phi) lie on the wall,
without the bias of putting every echo on the beam axis, and are refined by the weighted polar
fit of ``slam.lines`` (range noise across the wall, odometry drift). ``drift_refit`` fits a
wall again with the drift its returns share (a random walk back from now), not as independent.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from pydantic import Field

from sim.strict import StrictModel
from slam.lines import Line, _fit_kernel
from slam.scan import BufferPoints
from slam.segment import Segment, SegmentConfig, _largest_run, merge_collinear


class HoughConfig(StrictModel):
    phi_step_deg: float = Field(1.0, gt=0)
    rho_step_m: float = Field(0.01, gt=0)
    rho_max_m: float = Field(6.0, gt=0)
    cone_half_angle_deg: float = Field(15.0, gt=0, lt=90)
    support_m: float = Field(0.025, gt=0, description="tangent line within this of the peak")
    sigma_range_m: float = Field(0.01, gt=0, description="range noise assumed per return")


@numba.njit(cache=True, nogil=True)
def _vote_kernel(sensor_xy, sensor_yaw, ranges, offsets, phi_step, rho_step, n_phi, n_rho):
    """Each return's votes: the flat accumulator cell (N, P) of every normal angle it votes
    for (-1 beyond ``n_rho``), and the accumulator (n_phi, n_used), whose rho columns stop
    one past the farthest vote (the peak search scans all of it). Normal angle phi falls in
    bin floor((phi + pi) / phi_step) modulo n_phi; the normal at yaw + offset is the beam's
    turned by the offset (no trigonometry per vote)."""
    n, p = ranges.shape[0], offsets.shape[0]
    cos_off, sin_off = np.cos(offsets), np.sin(offsets)
    inv_step, half_turn = 1.0 / phi_step, 0.5 * n_phi
    cells = np.empty((n, p), dtype=np.int64)  # phi bin * n_rho + rho bin, or -1
    j_max = -1
    for k in range(n):
        c0, s0 = math.cos(sensor_yaw[k]), math.sin(sensor_yaw[k])
        sx, sy, r = sensor_xy[k, 0], sensor_xy[k, 1], ranges[k]
        u0 = (sensor_yaw[k] + math.pi) * inv_step
        for m in range(p):
            c = c0 * cos_off[m] - s0 * sin_off[m]
            s = s0 * cos_off[m] + c0 * sin_off[m]
            rho = sx * c + sy * s + r
            u = u0 + offsets[m] * inv_step
            if rho < 0.0:  # the line's normal points the other way
                rho, u = -rho, u + half_turn
            j = math.floor(rho / rho_step)
            if j >= n_rho:
                cells[k, m] = -1
                continue
            cells[k, m] = (math.floor(u) % n_phi) * n_rho + j
            j_max = max(j_max, j)
    n_used = j_max + 2 if j_max >= 0 else 1
    acc = np.zeros(n_phi * n_used, dtype=np.int64)
    for k in range(n):
        for m in range(p):
            c = cells[k, m]
            if c >= 0:
                c = (c // n_rho) * n_used + c % n_rho
                cells[k, m] = c
                acc[c] += 1
    return cells, acc.reshape(n_phi, n_used)


@numba.njit(cache=True, nogil=True)
def _take_support(
    acc, n_rho, row_best, dirty, flat, sensor_xy, beam, ranges, active, nx, ny, rho_pk,
    cos_cone, support,
):  # fmt: skip
    """The active returns that support the line (n, rho_pk), in index order, and the side each
    sees it from (+1: along n, -1: the flipped normal); their votes are taken out of the
    accumulator (flat view of ``n_rho`` columns; a row whose first maximum ``row_best`` loses
    one is marked ``dirty``) and they are made inactive, so the next peak is another wall.

    A return supports the line if the line's normal, pointing from the sonar to the wall, lies
    in its cone and its tangent line is the peak's. That normal is n, or -n when the base
    origin lies beyond the wall (then the vote was flipped)."""
    n = ranges.shape[0]
    idx = np.empty(n, dtype=np.int64)
    side = np.empty(n)
    m = 0
    for k in range(n):
        if not active[k]:
            continue
        sn = sensor_xy[k, 0] * nx + sensor_xy[k, 1] * ny
        cos_off = beam[k, 0] * nx + beam[k, 1] * ny  # cosine of the beam's angle to n
        if cos_off >= cos_cone and abs(sn + ranges[k] - rho_pk) < support:
            side[m] = 1.0
        elif cos_off <= -cos_cone and abs(sn - ranges[k] - rho_pk) < support:
            side[m] = -1.0
        else:
            continue
        idx[m] = k
        m += 1
        active[k] = False
        for j in range(flat.shape[1]):
            c = flat[k, j]
            if c >= 0:
                acc[c] -= 1
                row = c // n_rho
                if c - row * n_rho == row_best[row]:
                    dirty[row] = True
    return idx[:m], side[:m]


@numba.njit(cache=True, nogil=True)
def _peak(acc, row_best, dirty):
    """The strongest cell (the first in row-major order) and the votes in its 3 x 3
    neighbourhood (wrapping in phi): a wall's votes fall into one cell or its neighbours.
    ``row_best`` holds each row's first maximum, searched again for the ``dirty`` rows only
    (taking votes out of a row elsewhere leaves its first maximum where it was)."""
    n_phi, n_rho = acc.shape
    for r in range(n_phi):
        if dirty[r]:
            b = 0
            for c in range(1, n_rho):
                if acc[r, c] > acc[r, b]:
                    b = c
            row_best[r] = b
            dirty[r] = False
    i = 0
    for r in range(1, n_phi):
        if acc[r, row_best[r]] > acc[i, row_best[i]]:
            i = r
    j = row_best[i]
    total = 0
    for di in (-1, 0, 1):
        row = (i + di) % n_phi
        for jj in range(max(j - 1, 0), min(j + 2, n_rho)):
            total += acc[row, jj]
    return i, j, total


@numba.njit(cache=True, nogil=True)
def _extract(acc, flat, sensor_xy, beam, ranges, drift_var, step, rho_step, cos_cone, support,
             sigma_range, max_gap, min_points, min_length, max_lines):  # fmt: skip
    """The peak search: up to ``max_lines`` walls, strongest first. Each peak's supporting
    returns (``_take_support``) are placed at their tangent points on the peak's line, the
    longest gap-free run of them is kept and fitted (``fit_line``'s weighted TLS, each point's
    covariance the range noise across the wall plus its drift). Returns the lines (K, 7:
    alpha, r, C_aa, C_ar, C_rr, t0, t1), their returns (concatenated, with counts) and every
    return's tangent point on the wall it went to (zero if none)."""
    n = ranges.shape[0]
    active = np.ones(n, dtype=np.bool_)
    n_active = n
    tangents = np.zeros((n, 2))
    lines = np.empty((max_lines, 7))
    members = np.empty(n, dtype=np.int64)
    counts = np.empty(max_lines, dtype=np.int64)
    k_out, m_out = 0, 0
    flat_acc = acc.reshape(-1)
    n_phi, n_rho = acc.shape
    row_best = np.zeros(n_phi, dtype=np.int64)
    dirty = np.ones(n_phi, dtype=np.bool_)
    for _ in range(4 * max_lines):
        if k_out >= max_lines or n_active < min_points:
            break
        pi, pj, strength = _peak(acc, row_best, dirty)
        if strength < min_points:
            break
        phi_pk = -math.pi + (pi + 0.5) * step
        rho_pk = (pj + 0.5) * rho_step
        nx, ny = math.cos(phi_pk), math.sin(phi_pk)
        idx, side = _take_support(
            flat_acc, n_rho, row_best, dirty, flat, sensor_xy, beam, ranges, active, nx, ny,
            rho_pk, cos_cone, support,
        )  # fmt: skip
        n_active -= idx.shape[0]
        if idx.shape[0] == 0:
            # Only smoothing made this a peak: clear its neighbourhood and look again.
            acc[max(pi - 1, 0) : pi + 2, max(pj - 1, 0) : pj + 2] = 0
            dirty[max(pi - 1, 0) : pi + 2] = True
            continue
        pts = np.empty((idx.shape[0], 2))
        along = np.empty(idx.shape[0])
        for m in range(idx.shape[0]):
            k = idx[m]
            pts[m, 0] = sensor_xy[k, 0] + side[m] * ranges[k] * nx
            pts[m, 1] = sensor_xy[k, 1] + side[m] * ranges[k] * ny
            along[m] = -pts[m, 0] * ny + pts[m, 1] * nx
        run = _largest_run(along, max_gap)
        if run.shape[0] < min_points:
            continue
        idx, pts = idx[run], pts[run]
        cov = np.empty((idx.shape[0], 2, 2))
        s2 = sigma_range * sigma_range
        for m in range(idx.shape[0]):
            iso = drift_var[idx[m]] + 1e-6
            cov[m, 0, 0] = s2 * nx * nx + iso
            cov[m, 0, 1] = cov[m, 1, 0] = s2 * nx * ny
            cov[m, 1, 1] = s2 * ny * ny + iso
        line = _fit_kernel(pts, cov, True)
        if line[6] - line[5] >= min_length:
            for c in range(7):
                lines[k_out, c] = line[c]
            counts[k_out] = idx.shape[0]
            members[m_out : m_out + idx.shape[0]] = idx
            tangents[idx] = pts
            k_out += 1
            m_out += idx.shape[0]
    return lines[:k_out], members[:m_out], counts[:k_out], tangents


def hough_lines(bp: BufferPoints, hough: HoughConfig, seg: SegmentConfig) -> list[Segment]:
    """Walls in a sonar buffer; segments index the buffer's returns."""
    if len(bp.ranges) < seg.min_points:
        return []
    half = math.radians(hough.cone_half_angle_deg)
    step = math.radians(hough.phi_step_deg)
    offsets = np.arange(-half, half + 1e-9, step)
    flat, acc = _vote_kernel(
        bp.sensor_xy,
        bp.sensor_yaw,
        bp.ranges,
        offsets,
        step,
        hough.rho_step_m,
        round(360.0 / hough.phi_step_deg),
        round(hough.rho_max_m / hough.rho_step_m),
    )
    beam = np.column_stack([np.cos(bp.sensor_yaw), np.sin(bp.sensor_yaw)])
    lines, members, counts, tangents = _extract(
        acc, flat, bp.sensor_xy, beam, bp.ranges, bp.drift_var, step, hough.rho_step_m,
        math.cos(half + step), hough.support_m, hough.sigma_range_m, seg.max_gap_m,
        seg.min_points, seg.min_length_m, seg.max_lines,
    )  # fmt: skip
    if len(lines) == 0:
        return []
    out = [
        Segment(Line(a, r, np.array([[caa, car], [car, crr]]), len(idx), t0, t1), idx)
        for (a, r, caa, car, crr, t0, t1), idx in zip(
            lines.tolist(), np.split(members, np.cumsum(counts)[:-1]), strict=True
        )
    ]
    # Merging refits on raw points: each return's tangent point on its own wall.
    return merge_collinear(tangents, None, out, seg) if len(out) > 1 else out


def drift_refit(line: Line, bp: BufferPoints, idx: np.ndarray, sigma_range_m: float) -> Line:
    """The wall ``line`` refitted to its returns ``idx`` with the odometry drift they share.

    An error in the relative pose between a return's capture and now moves its sensor
    position in the current base frame; the buffer's returns of one wall share most of that
    error (a return taken longer ago has all the drift of a newer one, and more), so a fit that
    treats them as independent weights the oldest returns, the longest lever, most and hands
    their drift to the wall. Seen from its returns, the wall drifts: its angle as a random walk
    whose variance grows with the heading drift since capture, its distance with the position
    drift across it. A Kalman pass over the returns, oldest first, with the tangent model
    r - n(alpha) . s = +/-range (``sigma_range_m`` per return), estimates the wall as it is
    now, and its covariance includes the drift the returns share: the generalised least
    squares of the correlated returns, linearised about ``line`` and relinearised once."""
    if len(idx) == 0:
        return line
    d = bp.drift_pos[idx]
    alpha, r, caa, car, crr = _walk_kernel(
        line.alpha,
        line.r,
        bp.sensor_xy[idx],
        bp.ranges[idx],
        bp.drift_th[idx],
        d[:, 0, 0],
        d[:, 0, 1],
        d[:, 1, 1],
        sigma_range_m * sigma_range_m,
    )
    if r < 0.0:
        alpha, r, car = alpha + math.pi, -r, -car
    alpha = math.atan2(math.sin(alpha), math.cos(alpha))
    cov = np.array([[caa, car], [car, crr]])
    return Line(alpha, r, cov, line.n_points, line.t0, line.t1)


@numba.njit(cache=True, nogil=True)
def _walk_kernel(alpha, r, sensor_xy, ranges, var_th, dxx, dxy, dyy, var_range):
    """``drift_refit``'s arithmetic: two passes of the filter on the error state (d alpha,
    d r), each linearised about the line of the pass before; returns alpha, r, C_aa, C_ar,
    C_rr. The prior is wide (0.5 rad, 0.5 m): the returns alone place the wall."""
    order = np.argsort(-var_th, kind="mergesort")  # oldest first
    for _ in range(2):
        c, s = math.cos(alpha), math.sin(alpha)
        x0 = x1 = 0.0
        p00, p01, p11 = 0.25, 0.0, 0.25
        first = order[0]
        u_prev = var_th[first]
        v_prev = c * c * dxx[first] + 2.0 * c * s * dxy[first] + s * s * dyy[first]
        for k in order:
            u = var_th[k]
            v = c * c * dxx[k] + 2.0 * c * s * dxy[k] + s * s * dyy[k]
            p00 += max(u_prev - u, 0.0)  # the drift between this return and the one before
            p11 += max(v_prev - v, 0.0)
            u_prev, v_prev = u, v
            h = r - (c * sensor_xy[k, 0] + s * sensor_xy[k, 1])
            z = ranges[k] if h >= 0.0 else -ranges[k]
            ha = s * sensor_xy[k, 0] - c * sensor_xy[k, 1]  # dh / d alpha; dh / dr = 1
            innovation = z - h - (ha * x0 + x1)
            ph0, ph1 = p00 * ha + p01, p01 * ha + p11
            gain = 1.0 / (ha * ph0 + ph1 + var_range)
            k0, k1 = ph0 * gain, ph1 * gain
            x0 += k0 * innovation
            x1 += k1 * innovation
            p00, p01, p11 = p00 - k0 * ph0, p01 - k0 * ph1, p11 - k1 * ph1
        p00 += max(u_prev, 0.0)  # from the newest return to now
        p11 += max(v_prev, 0.0)
        alpha, r = alpha + x0, r + x1
    return alpha, r, p00, p01, p11
