"""Segmentation: which points belong to which wall.

- ``split_and_merge`` for ordered points (a scan): split recursively at the point farthest
  from the chord while it is farther than ``split_m``, then merge neighbours that fit one line.
- ``ransac`` for unordered points (a sonar buffer): repeatedly fit the line supported by the
  most points within ``inlier_m``, refit it by weighted TLS, remove its points.
- ``merge_collinear``: join segments whose (alpha, r) differ by less than a Mahalanobis
  threshold and refit them on their raw points.

Every segment keeps at least ``min_points`` points and ``min_length_m`` of extent. The
points are assumed gap-free along a segment within ``max_gap_m``; a larger gap splits it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from pydantic import Field

from sim.geometry import wrap_angle
from sim.strict import StrictModel
from slam.lines import Line, fit_line, fit_lines


class SegmentConfig(StrictModel):
    min_points: int = Field(8, ge=2)
    min_length_m: float = Field(0.4, ge=0)
    max_gap_m: float = Field(0.5, gt=0, description="a larger gap along a line splits it")
    inlier_m: float = Field(0.04, gt=0, description="RANSAC: distance to count as support")
    ransac_trials: int = Field(200, ge=1)
    max_lines: int = Field(8, ge=1)
    split_m: float = Field(0.05, gt=0, description="split-and-merge: split threshold")
    merge_chi2: float = Field(9.21, gt=0, description="merge two lines closer than this")


@dataclass(frozen=True)
class Segment:
    line: Line
    indices: np.ndarray  # of the supporting points


def _fit(pts, cov, idx) -> Line:
    return fit_line(pts[idx], None if cov is None else cov[idx])


@numba.njit(cache=True, nogil=True)
def _largest_run(along, max_gap):
    """Indices (into ``along``) of the longest run without a gap larger than ``max_gap``, in
    the order along the line (the first of equally long runs)."""
    order = np.argsort(along)
    best_lo, best_n, lo = 0, 0, 0
    for k in range(1, order.shape[0] + 1):
        if k == order.shape[0] or along[order[k]] - along[order[k - 1]] > max_gap:
            if k - lo > best_n:
                best_lo, best_n = lo, k - lo
            lo = k
    return order[best_lo : best_lo + best_n]


def _accept(line: Line, cfg: SegmentConfig) -> bool:
    return line.n_points >= cfg.min_points and line.length >= cfg.min_length_m


def ransac(
    pts: np.ndarray, cov: np.ndarray | None, cfg: SegmentConfig, rng: np.random.Generator
) -> list[Segment]:
    """Lines in unordered points (N, 2) with covariances (N, 2, 2) or None."""
    remaining = np.arange(len(pts))
    out: list[Segment] = []
    while len(remaining) >= cfg.min_points and len(out) < cfg.max_lines:
        p = pts[remaining]
        i = rng.integers(0, len(p), cfg.ransac_trials)
        j = rng.integers(0, len(p), cfg.ransac_trials)
        keep = i != j
        a, b = p[i[keep]], p[j[keep]]
        d = b - a
        norm = np.hypot(d[:, 0], d[:, 1])
        ok = norm > 1e-6
        a, d, norm = a[ok], d[ok], norm[ok]
        if len(a) == 0:
            break
        n = np.column_stack([-d[:, 1], d[:, 0]]) / norm[:, None]
        dist = np.abs(np.einsum("tk,tnk->tn", n, p[None, :, :] - a[:, None, :]))
        support = (dist < cfg.inlier_m).sum(axis=1)
        best = int(np.argmax(support))
        inl = remaining[dist[best] < cfg.inlier_m]
        if len(inl) < cfg.min_points:
            break
        line = _fit(pts, cov, inl)
        # Refit on the points of the refined line, then keep its longest gap-free run.
        inl = remaining[np.abs(line.distances(p)) < cfg.inlier_m]
        if len(inl) < 2:
            break
        line = _fit(pts, cov, inl)
        along = pts[inl] @ np.array([-math.sin(line.alpha), math.cos(line.alpha)])
        run = inl[_largest_run(along, cfg.max_gap_m)]
        remaining = np.setdiff1d(remaining, run)
        if len(run) < 2:
            continue
        line = _fit(pts, cov, run)
        if _accept(line, cfg):
            out.append(Segment(line, run))
    return merge_collinear(pts, cov, out, cfg)


@numba.njit(cache=True, nogil=True)
def _split(pts, split_m, max_gap_m):
    """The pieces [lo, hi) of split-and-merge's split step over ordered points (N, 2): a
    piece is split at its point farthest from its chord while that is farther than
    ``split_m`` (the point goes to both halves), else at its largest gap while that exceeds
    ``max_gap_m``. Pieces come in the order a last-in-first-out stack yields them."""
    n = pts.shape[0]
    step = np.empty(max(n - 1, 0))  # step[i]: from point i to point i + 1
    for i in range(n - 1):
        step[i] = math.hypot(pts[i + 1, 0] - pts[i, 0], pts[i + 1, 1] - pts[i, 1])
    stack = np.empty((2 * n + 2, 2), dtype=np.int64)
    out = np.empty((n + 1, 2), dtype=np.int64)
    stack[0, 0], stack[0, 1] = 0, n
    top, n_out = 1, 0
    while top > 0:
        top -= 1
        lo, hi = stack[top, 0], stack[top, 1]
        if hi - lo < 2:
            continue
        a0, a1 = pts[lo, 0], pts[lo, 1]
        d0, d1 = pts[hi - 1, 0] - a0, pts[hi - 1, 1] - a1
        norm = math.hypot(d0, d1)
        k, far = 0, -1.0
        for i in range(lo, hi):
            if norm < 1e-9:
                dist = math.hypot(pts[i, 0] - a0, pts[i, 1] - a1)
            else:
                dist = abs((pts[i, 0] - a0) * -d1 + (pts[i, 1] - a1) * d0) / norm
            if dist > far:
                k, far = i - lo, dist
        g, widest = 0, -1.0
        for i in range(lo, hi - 1):
            if step[i] > widest:
                g, widest = i - lo, step[i]
        if far > split_m and 0 < k < hi - lo - 1:
            stack[top, 0], stack[top, 1] = lo, lo + k + 1
            stack[top + 1, 0], stack[top + 1, 1] = lo + k, hi
            top += 2
        elif widest > max_gap_m:
            stack[top, 0], stack[top, 1] = lo, lo + g + 1
            stack[top + 1, 0], stack[top + 1, 1] = lo + g + 1, hi
            top += 2
        else:
            out[n_out, 0], out[n_out, 1] = lo, hi
            n_out += 1
    return out[:n_out]


def split_and_merge(pts: np.ndarray, cov: np.ndarray | None, cfg: SegmentConfig) -> list[Segment]:
    """Lines in ordered points (N, 2), e.g. by bearing around the robot."""
    pts = np.ascontiguousarray(pts, dtype=float)
    pieces = [np.arange(lo, hi) for lo, hi in _split(pts, cfg.split_m, cfg.max_gap_m)]
    lines = fit_lines(pts, cov, pieces)  # every piece in one pass
    segments = [Segment(line, idx) for line, idx in zip(lines, pieces, strict=True)]
    merged = merge_collinear(pts, cov, segments, cfg)
    return [s for s in merged if _accept(s.line, cfg)]


def _mahalanobis2(a: Line, b: Line) -> float:
    v0, v1 = wrap_angle(a.alpha - b.alpha), a.r - b.r
    (s00, s01), (s10, s11) = (a.cov + b.cov).tolist()
    det = s00 * s11 - s01 * s10  # v^T S^-1 v for the 2 x 2 S, in closed form
    return (s11 * v0 * v0 - (s01 + s10) * v0 * v1 + s00 * v1 * v1) / det


def merge_collinear(
    pts: np.ndarray, cov: np.ndarray | None, segments: list[Segment], cfg: SegmentConfig
) -> list[Segment]:
    """Join pairs whose (alpha, r) agree within ``merge_chi2`` and whose extents touch: the
    first such pair (in list order) is refitted as one, and the search starts again (pairs
    of unchanged segments already found apart are not tested twice)."""
    segs = list(segments)
    apart: set[tuple[int, int]] = set()  # id() pairs of segments tested and not merged
    made: list[Segment] = []  # the merged segments, kept alive so that no id() is reused
    merged = True
    while merged and len(segs) > 1:
        merged = False
        for i in range(len(segs)):
            for j in range(i + 1, len(segs)):
                key = (id(segs[i]), id(segs[j]))
                if key in apart:
                    continue
                a, b = segs[i].line, segs[j].line
                gap = max(a.t0, b.t0) - min(a.t1, b.t1)
                if gap > cfg.max_gap_m or _mahalanobis2(a, b) > cfg.merge_chi2:
                    apart.add(key)
                    continue
                both = np.zeros(len(pts), dtype=bool)
                both[segs[i].indices] = both[segs[j].indices] = True
                idx = np.flatnonzero(both)  # the union, sorted
                segs[i] = Segment(_fit(pts, cov, idx), idx)
                made.append(segs[i])
                del segs[j]
                merged = True
                break
            if merged:
                break
    return segs
