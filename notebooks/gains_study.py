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
# # The gains study
#
# The practical's posture controller, v = k_ρ ρ and ω = k_α α + k_β β (Siegwart & Nourbakhsh,
# §3.6.2), is locally exponentially stable when k_ρ > 0, k_β < 0 and k_α − k_ρ > 0, and
# *strongly* stable (α never leaves its interval, so the robot never has to change its driving
# direction) when also k_α + (5/3) k_β − (2/π) k_ρ > 0. The study (`python -m navigation.gains`,
# cases in `navigation/scenarios/gains_study.yaml`) runs the law alone on the P3-DX's
# kinematics with its wheel limits, from 16 starts on a 1 m ring (the book's figure) and 48
# random ones 1–3 m away:
#
# * **A**: the book's gains (3, 8, −1.5), every condition holds;
# * **B**: (3, 4, −1.5), locally stable but the strong condition violated;
# * **C**: (3, 8, +1.5), unstable (k_β > 0);
# * **C′**: (3, 2, −1.5), unstable (k_α < k_ρ).

# %%
import math

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from navigation.gains import (
    builtin_study_path,
    figure,
    load_study,
    markdown,
    run_study,
    summary_rows,
)

study = load_study(builtin_study_path())
results = run_study(study)
rows = summary_rows(study, results)
display(Markdown(markdown(rows)))

# %%
fig = figure(study, results)

# %% [markdown]
# What the table shows:
#
# * **A** converges from every start, and α never leaves its interval: the robot drives the
#   whole way in the direction it started with.
# * **B** still converges from every start (local stability), but more slowly, and α leaves
#   its interval in some runs: the strong condition is sufficient, not necessary, and once it
#   is violated nothing guarantees the direction any more.
# * **C** reaches the goal position but never fixes the heading (k_β > 0 turns β the wrong
#   way): the final heading error is large.
# * **C′** (k_α < k_ρ) lets α grow: the robot circles and often leaves its interval; some
#   starts converge late, others not at all within 30 s.

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
for case in study.cases:
    times = np.array([t.time_s for t in results[case.name]])
    ax.hist(
        times[np.isfinite(times)],
        bins=np.arange(0, 31, 1),
        histtype="step",
        lw=1.5,
        label=f"{case.name} ({np.isfinite(times).sum()}/{len(times)} converged)",
    )
ax.set(xlabel="time to converge [s]", ylabel="starts", title="Convergence time per case")
ax.legend(fontsize=8)
ax.grid(alpha=0.3)

# %%
a = {r["case"]: r for r in rows}
assert a["A"]["converged"] == a["A"]["starts"] and a["A"]["runs_alpha_left_interval"] == 0
assert a["C"]["final_dtheta_median_deg"] > 90
print(
    "strong-stability margins:",
    {c.name: round(c.gains.stability().strong_margin, 2) for c in study.cases},
)
print(
    "largest final heading error of case C: "
    f"{max(t.final_dtheta_deg for t in results['C']):.0f} deg; of case A: "
    f"{max(t.final_dtheta_deg for t in results['A']):.2f} deg"
)
print(
    f"(goal {study.goal}, {len(results['A'])} starts, dt {study.dt_s} s, wheel limit "
    f"{math.degrees(12.0):.0f} deg/s)"
)
