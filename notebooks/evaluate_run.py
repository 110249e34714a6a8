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
# # Evaluate a run folder
#
# Load what `python -m slam.run` wrote and reproduce its figures: the trajectories in F0, the
# errors against the true pose with the EKF's 3σ band, the occupancy map beside the scene, and
# the accuracy table, with `slam.report` (`python -m slam.evaluate` does the same for many
# runs at once).
#
# Set `RUN` to a folder, e.g. `"../runs/latest"`. Left empty, the notebook makes a small one
# first (the small room, 1 s of wall time) so that it runs anywhere.

# %%
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Image, Markdown, display

from slam import report as ev
from slam.evaluation import ate, rpe

RUN = ""

if not RUN:
    from slam import pipeline
    from slam.config import RunConfig

    RUN = Path(tempfile.mkdtemp()) / "small_room_seed_0"
    RUN.mkdir()
    cfg = RunConfig(scene="small_room", seed=0, localisation={"pose_source": "ekf"})
    pipeline.write_outputs(pipeline.run(cfg), cfg, RUN)
run = ev.load_run(Path(RUN))
print(sorted(p.name for p in Path(RUN).iterdir()))

# %% [markdown]
# ## Accuracy

# %%
rows = ev.evaluate_run(run, align="none", rpe_m=1.0, rpe_s=10.0)
cols = [
    "estimate",
    "ate_rmse_m",
    "ate_max_m",
    "ate_yaw_rmse_deg",
    "rpe_1m_trans_rmse_m",
    "rpe_1m_yaw_rmse_deg",
    "nees_mean",
    "map_f1",
    "map_chamfer_m",
]
lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
for r in rows:
    lines.append(
        "| "
        + " | ".join(f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols)
        + " |"
    )
display(Markdown("\n".join(lines)))

# %% [markdown]
# The same numbers by hand, with an explicit SE(2) alignment for comparison (F0 is observable,
# so the default is no alignment; aligning can only lower the ATE):

# %%
for name in ("odometry", "ekf", "graph"):
    est = run[name]
    plain, aligned = ate(est, run["truth"]), ate(est, run["truth"], align="se2")
    r = rpe(run["t"], est, run["truth"], 1.0, "m")
    print(
        f"{name:>9}: ATE {plain.rmse_m:.4f} m (SE(2)-aligned {aligned.rmse_m:.4f} m, "
        f"rotation {np.degrees(aligned.alignment.rotation_rad):+.2f} deg); RPE 1 m "
        f"{r.trans_rmse_m:.4f} m / {r.yaw_rmse_deg:.2f} deg over {r.n} pairs"
    )
    assert aligned.rmse_m <= plain.rmse_m + 1e-12

# %% [markdown]
# ## Figures

# %%
out = Path(tempfile.mkdtemp())
for name in ev.figures([run], rows, out):
    display(Image(filename=str(out / name)))

# %% [markdown]
# ## The map files
#
# `map.pgm` + `map.yaml` load back exactly as nav2 reads them (`slam.mapio.load_map`):
# 100 occupied, 0 free, −1 unknown.

# %%
from slam.mapio import load_map  # noqa: E402

m = load_map(Path(RUN) / "map.yaml")
values, counts = np.unique(m.data, return_counts=True)
print(
    dict(zip(values.tolist(), counts.tolist(), strict=True)), "cells;", m.resolution, "m per cell"
)
fig, ax = plt.subplots(figsize=(5, 5))
h, w = m.data.shape
ext = (m.origin[0], m.origin[0] + w * m.resolution, m.origin[1], m.origin[1] + h * m.resolution)
ax.imshow(np.where(m.data < 0, 0.5, 1 - m.data / 100), origin="lower", extent=ext, cmap="gray")
ax.set(xlabel="$x_0$ [m]", ylabel="$y_0$ [m]", title="map.pgm as nav2 reads it")
