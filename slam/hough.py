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
fit of ``slam.lines`` (range noise across the wall, odometry drift).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from pydantic import Field

from sim.geometry import TWO_PI as _TWO_PI
from sim.strict import StrictModel
from slam.lines import fit_line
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
def _vote_kernel(sensor_xy, sensor_yaw, ranges, offsets, phi_step_deg, rho_step, n_phi, n_rho):
    """Each return's votes: the flat accumulator cell (N, P) of every normal angle it votes
    for (-1 beyond ``n_rho``), and the accumulator (n_phi, n_used), whose rho columns stop
    one past the farthest vote (the peak search scans all of it)."""
    n, p = ranges.shape[0], offsets.shape[0]
    ii = np.empty((n, p), dtype=np.int64)
    jj = np.empty((n, p), dtype=np.int64)
    j_max = -1
    for k in range(n):
        sx, sy, yaw, r = sensor_xy[k, 0], sensor_xy[k, 1], sensor_yaw[k], ranges[k]
        for m in range(p):
            phi = yaw + offsets[m]
            rho = sx * math.cos(phi) + sy * math.sin(phi) + r
            if rho < 0.0:  # the line's normal points the other way
                phi = phi + math.pi
                rho = -rho
            # Bin of the normal angle counted from -180 deg, modulo a full turn.
            w = (phi + math.pi) % _TWO_PI
            if w <= 0.0:
                w += _TWO_PI
            deg = (w - math.pi) * (180.0 / math.pi)
            ii[k, m] = math.floor((deg + 180.0) / phi_step_deg) % n_phi
            j = math.floor(rho / rho_step)
            jj[k, m] = j
            if j < n_rho and j > j_max:
                j_max = j
    n_used = j_max + 2 if j_max >= 0 else 1
    flat = np.full((n, p), -1, dtype=np.int64)
    acc = np.zeros(n_phi * n_used, dtype=np.int64)
    for k in range(n):
        for m in range(p):
            if jj[k, m] < n_rho:
                c = ii[k, m] * n_used + jj[k, m]
                flat[k, m] = c
                acc[c] += 1
    return flat, acc.reshape(n_phi, n_used)


@numba.njit(cache=True, nogil=True)
def _take_support(acc, flat, sensor_xy, beam, ranges, active, nx, ny, rho_pk, cos_cone, support):
    """The active returns that support the line (n, rho_pk), in index order, and the side each
    sees it from (+1: along n, -1: the flipped normal); their votes are taken out of the
    accumulator (flat view) and they are made inactive, so the next peak is another wall.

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
            if flat[k, j] >= 0:
                acc[flat[k, j]] -= 1
    return idx[:m], side[:m]


def _peak(acc: np.ndarray) -> tuple[int, int, float]:
    """The strongest cell and the votes in its 3 x 3 neighbourhood (wrapping in phi): a
    wall's votes fall into one cell or its neighbours."""
    i, j = np.unravel_index(int(np.argmax(acc)), acc.shape)
    n_phi = acc.shape[0]
    rows = [(i - 1) % n_phi, i, (i + 1) % n_phi]
    return int(i), int(j), float(acc[rows, max(j - 1, 0) : j + 2].sum())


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
        hough.phi_step_deg,
        hough.rho_step_m,
        round(360.0 / hough.phi_step_deg),
        round(hough.rho_max_m / hough.rho_step_m),
    )
    active = np.ones(len(bp.ranges), dtype=bool)
    tangents = np.zeros((len(bp.ranges), 2))
    drift_var = bp.drift_var
    beam = np.column_stack([np.cos(bp.sensor_yaw), np.sin(bp.sensor_yaw)])
    cos_cone = math.cos(half + step)
    out: list[Segment] = []
    for _ in range(4 * seg.max_lines):
        if len(out) >= seg.max_lines or active.sum() < seg.min_points:
            break
        pi, pj, strength = _peak(acc)
        if strength < seg.min_points:
            break
        phi_pk = -math.pi + (pi + 0.5) * step
        rho_pk = (pj + 0.5) * hough.rho_step_m
        n = np.array([math.cos(phi_pk), math.sin(phi_pk)])
        idx, side = _take_support(
            acc.reshape(-1), flat, bp.sensor_xy, beam, bp.ranges, active,
            n[0], n[1], rho_pk, cos_cone, hough.support_m,
        )  # fmt: skip
        if len(idx) == 0:
            # Only smoothing made this a peak: clear its neighbourhood and look again.
            acc[max(pi - 1, 0) : pi + 2, max(pj - 1, 0) : pj + 2] = 0
            continue
        pts = bp.sensor_xy[idx] + (side * bp.ranges[idx])[:, None] * n
        along = pts @ np.array([-n[1], n[0]])
        run = _largest_run(along, seg.max_gap_m)
        idx, pts = idx[run], pts[run]
        if len(idx) < seg.min_points:
            continue
        cov = (hough.sigma_range_m**2 * n[:, None] * n[None, :])[None] + (
            drift_var[idx, None, None] + 1e-6
        ) * np.eye(2)[None]
        line = fit_line(pts, cov)
        if line.length >= seg.min_length_m:
            out.append(Segment(line, idx))
            tangents[idx] = pts
    # Merging refits on raw points: each return's tangent point on its own wall.
    return merge_collinear(tangents, None, out, seg) if len(out) > 1 else out
