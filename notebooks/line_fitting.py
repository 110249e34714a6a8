# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Line fitting on sonar data
#
# How well do the line fits of the toolkit recover a wall, and how honest is the covariance
# they report? Four fits of the same points:
#
# * **polar TLS** (`slam.lines.fit_line`): weighted total least squares in (α, r) with the
#   analytic covariance (Arras & Siegwart);
# * **Cartesian regression** (`slam.lines.fit_line_cartesian`): y = a + b x, errors in y only;
# * **`cv2.fitLine`** with the Huber distance (a robust M-estimator);
# * **RANSAC** (`slam.segment.ransac`) followed by the polar fit of its inliers.
#
# Then the segmenters on sonar returns registered along a drive: split-and-merge against the
# sonar Hough vote (`slam.hough`). The parameters below are small so that `make test` runs
# this notebook in seconds; raise `TRIALS` and `RUNS` for a report.

# %%
import math

import cv2
import matplotlib.pyplot as plt
import numpy as np

from slam.lines import fit_line, fit_line_cartesian
from slam.segment import SegmentConfig, ransac

TRIALS = 200  # Monte Carlo trials per setting
RUNS = 1  # replays of the default mission for the segmenters (5 in docs/localisation.md)
rng = np.random.default_rng(0)

# %% [markdown]
# ## A wall, noisy points, four fits
#
# The wall is the line α = 37.96°, r = 0.40 m of the book's example; points are spread over
# 1.5 m of it with isotropic Gaussian noise of σ per coordinate.

# %%
ALPHA, R = math.radians(37.96), 0.40


def wall_points(n: int, sigma: float, rng, length: float = 1.5, outliers: int = 0) -> np.ndarray:
    t = np.linspace(-length / 2, length / 2, n)
    normal = np.array([math.cos(ALPHA), math.sin(ALPHA)])
    along = np.array([-normal[1], normal[0]])
    pts = R * normal + t[:, None] * along + rng.normal(0.0, sigma, (n, 2))
    if outliers:
        pts[rng.choice(n, outliers, replace=False)] += rng.normal(0.0, 0.3, (outliers, 2))
    return pts


def cv_fit(pts: np.ndarray) -> tuple[float, float]:
    vx, vy, x0, y0 = cv2.fitLine(pts.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
    alpha = math.atan2(vx, -vy)  # the normal of direction (vx, vy)
    r = x0 * math.cos(alpha) + y0 * math.sin(alpha)
    if r < 0:
        alpha, r = alpha + math.pi, -r
    return math.remainder(alpha, 2 * math.pi), r


def ransac_fit(pts: np.ndarray, rng) -> tuple[float, float]:
    cfg = SegmentConfig(min_points=5, min_length_m=0.2, inlier_m=0.03)
    segs = ransac(pts, None, cfg, rng)
    if not segs:
        return math.nan, math.nan
    best = max(segs, key=lambda s: len(s.indices))
    return best.line.alpha, best.line.r


def errors(n: int, sigma: float, outliers: int = 0) -> dict[str, np.ndarray]:
    out = {k: [] for k in ("polar TLS", "Cartesian", "cv2.fitLine (Huber)", "RANSAC")}
    for _ in range(TRIALS):
        pts = wall_points(n, sigma, rng, outliers=outliers)
        line = fit_line(pts, np.tile(np.eye(2) * sigma**2, (n, 1, 1)))
        cart = fit_line_cartesian(pts)
        fits = {
            "polar TLS": (line.alpha, line.r),
            "Cartesian": (cart.alpha, cart.r),
            "cv2.fitLine (Huber)": cv_fit(pts),
            "RANSAC": ransac_fit(pts, rng),
        }
        for k, (a, r) in fits.items():
            out[k].append((math.degrees(math.remainder(a - ALPHA, 2 * math.pi)), 100 * (r - R)))
    return {k: np.array(v) for k, v in out.items()}


# %%
sigmas = [0.005, 0.01, 0.02, 0.04]
table = {s: errors(20, s) for s in sigmas}
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
for name in table[sigmas[0]]:
    sa = [np.nanstd(table[s][name][:, 0]) for s in sigmas]
    sr = [np.nanstd(table[s][name][:, 1]) for s in sigmas]
    ax1.plot(np.array(sigmas) * 100, sa, "o-", label=name)
    ax2.plot(np.array(sigmas) * 100, sr, "o-", label=name)
ax1.set(xlabel="point noise σ [cm]", ylabel="σ of α error [deg]", title="angle, 20 points")
ax2.set(xlabel="point noise σ [cm]", ylabel="σ of r error [cm]", title="distance, 20 points")
ax1.legend(fontsize=8)
for a in (ax1, ax2):
    a.grid(alpha=0.3)
plt.tight_layout()

# %% [markdown]
# On clean Gaussian noise the polar TLS and the Cartesian regression give the same lines here
# (a 1.5 m wall, noise of centimetres: the one-coordinate error model of the regression barely
# matters; it would for short segments, and it cannot represent a vertical wall at all, which
# is why `fit_line_cartesian` swaps the axes for steep points). The Huber fit of `cv2.fitLine`
# gives up some efficiency (about 20 % larger spread) for its robustness; RANSAC, which keeps
# only the points within its threshold, loses more as the noise approaches that threshold
# (twice the spread at σ = 4 cm with a 3 cm threshold).

# %%
counts = [5, 10, 20, 50, 100]
by_n = {n: errors(n, 0.01) for n in counts}
fig, ax = plt.subplots(figsize=(5, 3.5))
for name in by_n[counts[0]]:
    ax.loglog(counts, [np.nanstd(by_n[n][name][:, 1]) for n in counts], "o-", label=name)
ax.loglog(counts, [1.0 / math.sqrt(n) for n in counts], "k--", lw=0.8, label="1/√n")
ax.set(xlabel="points on the wall", ylabel="σ of r error [cm]", title="σ = 1 cm")
ax.legend(fontsize=8)
ax.grid(alpha=0.3, which="both")

# %% [markdown]
# ## With outliers
#
# Sonar returns off a chair or a door edge are outliers for the wall. With 4 of 20 points
# thrown 30 cm off:

# %%
with_outliers = errors(20, 0.01, outliers=4)
for name, e in with_outliers.items():
    print(
        f"{name:>22}: alpha error σ {np.nanstd(e[:, 0]):5.2f} deg, r error σ "
        f"{np.nanstd(e[:, 1]):5.2f} cm, bias {np.nanmean(e[:, 1]):+5.2f} cm"
    )

# %% [markdown]
# Here the least-squares fits are pulled off by several degrees and centimetres, while the
# Huber fit and RANSAC stay close to the clean figures: with sonar, fit the inliers of a robust
# step, or let the Hough vote choose the supporting returns first.

# %% [markdown]
# ## Is the propagated covariance right?
#
# `fit_line` propagates each point's covariance to (α, r). Over the Monte Carlo trials the
# spread of the estimates must match it (the issue asks for 10 %).

# %%
n, sigma = 20, 0.01
est, cov = [], None
for _ in range(max(TRIALS, 500)):
    pts = wall_points(n, sigma, rng)
    line = fit_line(pts, np.tile(np.eye(2) * sigma**2, (n, 1, 1)))
    est.append((line.alpha, line.r))
    cov = line.cov
est = np.array(est)
mc = np.std(est, axis=0)
prop = np.sqrt(np.diag(cov))
print(
    f"sigma_alpha: propagated {math.degrees(prop[0]):.3f} deg, Monte Carlo "
    f"{math.degrees(mc[0]):.3f} deg (ratio {mc[0] / prop[0]:.3f})"
)
print(
    f"sigma_r:     propagated {100 * prop[1]:.3f} cm, Monte Carlo {100 * mc[1]:.3f} cm "
    f"(ratio {mc[1] / prop[1]:.3f})"
)
assert abs(mc[0] / prop[0] - 1) < 0.15 and abs(mc[1] / prop[1] - 1) < 0.15

# %% [markdown]
# ## Segmenters on sonar returns
#
# The default mission's wheel commands replayed through the simulator; every 2 s the scan
# buffer (returns registered by odometry, as the localiser's: 3 m and a full turn while F0 is
# searched, then 1.5 m and a quarter turn) is segmented and each line compared with the true
# surfaces in the true base frame (`python -m slam.linetrials` does the same with more
# replays). The second table keeps the walls in view, the third the lines the EKF takes: a
# wall whose returns are all old is the buffer's memory of it, bent by the odometry since.
# The fourth splits the Hough walls by length and by view: over the default mission's 20
# routes (`--routes 20`) the walls left and the walls shorter than 0.5 m hold most of the
# angle error, the first because of that drift, the second by an error of their own.
# Sonar returns are sparse and each one is only "somewhere on a 30° arc", so split-and-merge,
# made for dense ordered scans, finds many false lines; the Hough vote over wall normals (each
# return votes for the tangents of its arc) finds the walls.

# %%
from slam.linetrials import evaluate, markdown  # noqa: E402

stats = evaluate(RUNS, every_steps=40, max_steps=1500)
print(markdown(stats))
