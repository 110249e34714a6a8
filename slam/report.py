"""Evaluating run folders: reading them, the accuracy table, the Markdown report, the figures.

``load_run`` reads what ``python -m slam.run`` wrote (the TUM trajectories matched to
``truth.tum`` by time, the EKF's covariances, ``metrics.json``, ``config.yaml``);
``evaluate_run`` gives one row per estimate (the metrics of ``slam.evaluation`` plus the run's
own figures); ``report_markdown`` and ``figures`` turn rows into what goes in a report;
``write_tables`` writes ``results.csv`` and ``results.json``. ``python -m slam.evaluate`` is
the command-line front end.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from sim.cli import markdown_table
from sim.scene import SceneError
from slam.config import load_config
from slam.files import atomic_write_bytes, atomic_write_text
from slam.sweep import label as grid_label

ESTIMATES = ("odometry", "ekf", "graph")
LABELS = {"truth": "truth", "odometry": "dead reckoning", "ekf": "EKF", "graph": "pose graph"}
COLOURS = {"truth": "#d62728", "odometry": "#bcbd22", "ekf": "#1f77b4", "graph": "#2ca02c"}


# ---------------------------------------------------------------------------------------------
# Reading a run folder
# ---------------------------------------------------------------------------------------------
def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise SceneError(f"{path}: cannot read: {e.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise SceneError(f"{path}: not valid JSON (truncated?)") from None
    if not isinstance(data, dict):
        raise SceneError(f"{path}: expected a JSON object")
    return data


def _read_tum(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from slam.trajectory import read_tum

    try:
        t, poses = read_tum(path)
    except OSError as e:
        raise SceneError(f"{path}: cannot read: {e.strerror}") from None
    except (ValueError, UnicodeDecodeError) as e:
        raise SceneError(str(e) if str(path) in str(e) else f"{path}: {e}") from None
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(poses))):
        raise SceneError(f"{path}: non-finite values")
    return t, poses


def load_run(folder: Path) -> dict:
    """A run folder's truth, estimates (aligned to the truth's times; NaN where absent),
    metrics and configuration."""
    if not folder.is_dir():
        raise SceneError(f"{folder}: not a run folder")
    t, truth = _read_tum(folder / "truth.tum")
    if len(t) < 2:
        raise SceneError(f"{folder / 'truth.tum'}: fewer than two poses")
    run = {
        "folder": folder,
        "t": t,
        "truth": truth,
        "metrics": _read_json(folder / "metrics.json"),
        "config": load_config(folder / "config.yaml"),
        "ekf_cov": np.full((len(t), 3, 3), np.nan),
    }
    for name in ESTIMATES:
        path = folder / f"{name}.tum"
        est = np.full_like(truth, np.nan)
        if path.exists():
            te, pe = _read_tum(path)
            idx = np.searchsorted(t, te - 1e-6)
            ok = (idx < len(t)) & (np.abs(t[np.minimum(idx, len(t) - 1)] - te) < 1e-4)
            est[idx[ok]] = pe[ok]
            if name == "ekf":
                run["ekf_cov"] = _read_cov(folder / "ekf_cov.npy", len(te), idx, ok, len(t))
        run[name] = est
    run["map"] = _read_map(folder)
    return run


def _read_map(folder: Path):
    """(map metadata, log-odds) of a run folder, None when it has no map; bad files raise
    one-line SceneErrors here, before anything is written."""
    lo_path, map_yaml = folder / "logodds.npy", folder / "map.yaml"
    if not (lo_path.exists() and map_yaml.exists()):
        return None
    from slam.mapio import load_map

    meta = load_map(map_yaml)
    try:
        lo = np.load(lo_path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SceneError(f"{lo_path}: not a readable .npy file ({type(e).__name__})") from None
    if lo.ndim != 2 or not np.isfinite(lo).all():
        raise SceneError(f"{lo_path}: expected a finite 2-D log-odds grid, got shape {lo.shape}")
    return meta, lo


def _read_cov(path: Path, n_lines: int, idx, ok, n: int) -> np.ndarray:
    """The EKF covariances (one per line of ekf.tum) on the truth's time grid; NaN if the
    file is absent (older run folders)."""
    out = np.full((n, 3, 3), np.nan)
    if not path.exists():
        return out
    try:
        cov = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise SceneError(f"{path}: not a readable .npy file ({type(e).__name__})") from None
    if cov.shape != (n_lines, 3, 3):
        raise SceneError(f"{path}: expected {n_lines} 3 x 3 covariances, got shape {cov.shape}")
    out[idx[ok]] = cov[ok]
    return out


# ---------------------------------------------------------------------------------------------
# Metrics
# ---------------------------------------------------------------------------------------------
def _common_steps(run: dict) -> tuple[list[str], np.ndarray]:
    """The estimates present in ``run`` and the steps where every one of them exists (once
    F0 is known): what the accuracy figures are computed over."""
    present = [n for n in ESTIMATES if np.isfinite(run[n]).any()]
    if not present:
        return present, np.zeros(len(run["t"]), dtype=bool)
    return present, np.all([np.all(np.isfinite(run[n]), axis=1) for n in present], axis=0)


def evaluate_run(run: dict, align: str, rpe_m: float, rpe_s: float) -> list[dict]:
    """One row per estimate present in the run."""
    from slam.evaluation import ate, rpe

    m = run["metrics"]
    loc = m.get("localisation") or {}
    mapping = m.get("mapping") or {}
    combo = run.get("combination") or {}
    common = {
        "run": run["folder"].name,
        "combination": "; ".join(f"{k}={grid_label(v)}" for k, v in combo.items()),
        "scene": m.get("scene"),
        "seed": m.get("seed"),
        "complete": m.get("complete"),
        "goals_reached": m.get("goals_reached"),
        "goals_total": m.get("goals_total"),
        "goals_reached_true": m.get("goals_reached_true"),
        "collisions": m.get("collisions"),
        "sim_time_s": m.get("sim_time_s"),
        "path_length_m": m.get("path_length_m"),
        "f0_origin_error_m": loc.get("f0_origin_error_m"),
        "f0_axis_error_deg": loc.get("f0_axis_error_deg"),
    }
    # Every estimate over the same steps: those where all of them exist (F0 known).
    present, common_rows = _common_steps(run)
    if not present:
        return []
    rows = []
    for name in present:
        est = np.where(common_rows[:, None], run[name], np.nan)
        row = {**common, "estimate": name}
        row.update(ate(est, run["truth"], align).summary())
        row.update(rpe(run["t"], est, run["truth"], rpe_m, "m").summary())
        row.update(rpe(run["t"], est, run["truth"], rpe_s, "s").summary())
        row["nees_mean"] = {
            "ekf": loc.get("nees_mean"),
            "graph": mapping.get("graph_nees_mean"),
        }.get(name)
        if name == "ekf":
            row["nis_mean"] = loc.get("nis_mean")
            row["line_updates"] = loc.get("line_updates")
        q = (mapping.get("map_quality") or {}).get(name) or {}
        for k in ("f1", "precision", "recall", "chamfer_m", "coverage"):
            row[f"map_{k}"] = q.get(k)
        rows.append(row)
    return rows


def _num(v) -> float:
    return float(v) if isinstance(v, int | float) else math.nan


def _true_arrival_lines(runs: list[dict]) -> list[str]:
    """Where the reached goals truly were: the navigator judges "reached" on the pose it
    drives with, the true pose may be elsewhere. A summary line, and a table per goal when
    there are several (runs written before this check: nothing)."""
    by_goal: dict[str, list[float]] = {}
    for r in runs:
        for s in r["metrics"].get("mission") or []:
            d = s.get("true_distance_m")
            if s.get("kind") == "goal" and s.get("status") == "reached" and math.isfinite(_num(d)):
                by_goal.setdefault(s.get("name", "?"), []).append(float(d))
    if not by_goal:
        return []
    radius = next(
        (_num(r["metrics"]["true_arrival_m"]) for r in runs if "true_arrival_m" in r["metrics"]),
        math.nan,
    )
    d = np.concatenate([np.array(v) for v in by_goal.values()])
    out = [
        f"Reached goals by the true pose ({len(d)}): within {radius:g} m "
        f"{int(np.sum(d <= radius))}, within 0.1 m {int(np.sum(d <= 0.1))}; true distance "
        f"median {100 * np.median(d):.1f} cm, 90th percentile {100 * np.percentile(d, 90):.1f} "
        f"cm, worst {100 * d.max():.1f} cm.",
        "",
    ]
    if len(by_goal) > 1:
        rows = [
            [
                name,
                len(v),
                int(np.sum(np.array(v) <= radius)),
                f"{100 * np.median(v):.1f}",
                f"{100 * max(v):.1f}",
            ]
            for name, v in by_goal.items()
        ]
        header = ["goal", "reached", f"truly within {radius:g} m", "median [cm]", "worst [cm]"]
        out += [markdown_table(header, rows), ""]
    return out


def error_over_time(runs: list[dict], window_s: float = 20.0) -> dict[str, np.ndarray]:
    """Where in a run the error lies: per estimate, an array (runs, windows) of each run's
    RMS position error over consecutive ``window_s`` windows from the first step where every
    estimate exists (F0 known; NaN where a run has no step in a window). Key ``"start_s"``:
    the windows' starts, since that step."""
    if window_s <= 0:
        raise ValueError("window_s must be positive")
    per: dict[str, list[np.ndarray]] = {name: [] for name in ESTIMATES}
    n_win = 0
    binned = []
    for run in runs:
        present, common = _common_steps(run)
        if not common.any():
            continue
        t = run["t"][common]
        k = np.floor((t - t[0]) / window_s).astype(int)
        n_win = max(n_win, int(k[-1]) + 1)
        binned.append((run, present, common, k))
    for run, present, common, k in binned:
        for name in ESTIMATES:
            row = np.full(n_win, np.nan)
            if name in present:
                d = run[name][common, :2] - run["truth"][common, :2]
                sq = np.bincount(k, weights=np.einsum("ij,ij->i", d, d), minlength=n_win)
                n = np.bincount(k, minlength=n_win)
                with np.errstate(invalid="ignore", divide="ignore"):
                    row = np.where(n > 0, np.sqrt(sq / n), np.nan)
            per[name].append(row)
    out = {name: np.array(v) for name, v in per.items() if v and np.isfinite(v).any()}
    out["start_s"] = window_s * np.arange(n_win)
    return out


def summary_table(rows: list[dict], keys: list[tuple[str, str, str]]) -> str:
    """Markdown: one line per estimate, ``median (min-max)`` of each key."""
    lines = []
    for name in ESTIMATES:
        sel = [r for r in rows if r["estimate"] == name]
        if not sel:
            continue
        cells = []
        for key, _, fmt in keys:
            v = np.array([_num(r.get(key)) for r in sel])
            v = v[np.isfinite(v)]
            cells.append(
                "–"
                if len(v) == 0
                else f"{np.median(v):{fmt}} ({v.min():{fmt}}–{v.max():{fmt}})"
                if len(v) > 1
                else f"{v[0]:{fmt}}"
            )
        lines.append([LABELS[name], *cells])
    return markdown_table(["estimate", *(label for _, label, _ in keys)], lines)


def report_markdown(
    rows: list[dict],
    runs: list[dict],
    align: str,
    rpe_m: float,
    rpe_s: float,
    figures: list[str],
) -> str:
    """The Markdown report of ``rows`` (from ``evaluate_run``) over ``runs``."""
    from slam.evaluation import nees_band

    n_runs = len(runs)
    goals = sum(_num(r["metrics"].get("goals_reached")) for r in runs)
    total = sum(_num(r["metrics"].get("goals_total")) for r in runs)
    coll = sum(_num(r["metrics"].get("collisions")) for r in runs)
    out = [
        "# Evaluation",
        "",
        f"{n_runs} run(s); goals reached {goals:.0f} / {total:.0f}; collisions {coll:.0f}. "
        f"ATE alignment: {align}. Figures: median (min–max) over the runs.",
        "",
        *_true_arrival_lines(runs),
        "## Trajectory error",
        "",
        summary_table(
            rows,
            [
                ("ate_rmse_m", "ATE RMSE [m]", ".3f"),
                ("ate_max_m", "ATE max [m]", ".3f"),
                ("ate_yaw_rmse_deg", "yaw RMSE [deg]", ".2f"),
                (f"rpe_{rpe_m:g}m_trans_rmse_m", f"RPE {rpe_m:g} m [m]", ".3f"),
                (f"rpe_{rpe_m:g}m_yaw_rmse_deg", f"RPE {rpe_m:g} m yaw [deg]", ".2f"),
                (f"rpe_{rpe_s:g}s_trans_rmse_m", f"RPE {rpe_s:g} s [m]", ".3f"),
            ],
        ),
        "",
    ]
    oracle = np.array(
        [_num(r["metrics"].get("localisation", {}).get("echo_oracle_ate_rmse_m")) for r in runs]
    )
    if np.isfinite(oracle).any():
        out += [
            "The echo oracle — told the true pose at every reading with an echo, dead "
            "reckoning in between, over the EKF's steps (what the echo-free stretches alone "
            "cost: a sonar filter learns less from an echo than the whole pose) — has an ATE "
            f"RMSE of {np.nanmedian(oracle):.3f} m ({np.nanmin(oracle):.3f}–"
            f"{np.nanmax(oracle):.3f}).",
            "",
        ]
    window = 20.0
    profile = error_over_time(runs, window)
    names = [n for n in ESTIMATES if n in profile]
    if names:
        table = []
        for j, start in enumerate(profile["start_s"]):
            cells = []
            for name in names:
                v = profile[name][:, j]
                v = v[np.isfinite(v)]
                cells.append(f"{np.median(v):.3f} ({v.max():.3f})" if len(v) else "–")
            n = int(np.isfinite(profile[names[0]][:, j]).sum())
            table.append([f"{start:.0f}–{start + window:.0f}", n, *cells])
        header = ["since F0 [s]", "runs", *(f"{LABELS[n]} [m]" for n in names)]
        out += [
            "## Error over time",
            "",
            f"Each run's RMS position error over {window:.0f} s windows from the first step "
            "with every estimate (F0 known): median (worst) over the runs.",
            "",
            markdown_table(header, table),
            "",
        ]
    out += [
        "## Consistency",
        "",
    ]
    for name in ("ekf", "graph"):
        v = np.array([_num(r.get("nees_mean")) for r in rows if r["estimate"] == name])
        v = v[np.isfinite(v)]
        if len(v):
            lo, hi = nees_band(len(v), 3)
            inside = "inside" if lo <= v.mean() <= hi else "outside"
            out.append(
                f"- {LABELS[name]}: time-averaged NEES, mean over {len(v)} run(s) "
                f"{v.mean():.2f}, two-sided 95 % band [{lo:.2f}, {hi:.2f}] ({inside})."
            )
    ekf = [r for r in rows if r["estimate"] == "ekf"]
    n_upd = np.array([_num(r.get("line_updates")) for r in ekf])
    nis = np.array([_num(r.get("nis_mean")) for r in ekf])
    ok = np.isfinite(n_upd) & np.isfinite(nis) & (n_upd > 0)
    if ok.any():
        total = int(n_upd[ok].sum())
        mean = float(np.sum(nis[ok] * n_upd[ok]) / total)
        lo, hi = nees_band(total, 2)  # each line update: a 2-dof innovation
        inside = "inside" if lo <= mean <= hi else "outside"
        out.append(
            f"- EKF line updates: mean NIS over {total} updates {mean:.2f}, two-sided 95 % "
            f"band [{lo:.2f}, {hi:.2f}] ({inside}; the gate, 9.21, cuts the tail, so a mean "
            "below the band is expected)."
        )
    out += [
        "",
        "## Maps (against the scene rasterised at sonar height, 1-cell tolerance)",
        "",
        summary_table(
            rows,
            [
                ("map_f1", "F1", ".3f"),
                ("map_precision", "precision", ".3f"),
                ("map_recall", "recall", ".3f"),
                ("map_chamfer_m", "chamfer [m]", ".3f"),
                ("map_coverage", "coverage", ".3f"),
            ],
        ),
        "",
    ]
    f0 = np.array(
        [_num(r["metrics"].get("localisation", {}).get("f0_origin_error_m")) for r in runs]
    )
    if np.isfinite(f0).any():
        ax = np.array(
            [_num(r["metrics"].get("localisation", {}).get("f0_axis_error_deg")) for r in runs]
        )
        out += [
            "## F0",
            "",
            f"Origin error median {100 * np.nanmedian(f0):.1f} cm (worst "
            f"{100 * np.nanmax(f0):.1f} cm), axis error median {np.nanmedian(ax):.2f} deg (worst "
            f"{np.nanmax(ax):.2f} deg); within 3 cm and 1 deg: "
            f"{int(np.sum((f0 <= 0.03) & (ax <= 1.0)))} of {int(np.isfinite(f0).sum())}.",
            "",
        ]
    combos = list(dict.fromkeys(r["combination"] for r in rows if r.get("combination")))
    if combos:
        table = []
        for c in combos:
            for name in ESTIMATES:
                sel = [r for r in rows if r["combination"] == c and r["estimate"] == name]
                if not sel:
                    continue
                v = np.array([_num(r["ate_rmse_m"]) for r in sel])
                g = sum(_num(r["goals_reached"]) for r in sel)
                gt = sum(_num(r["goals_total"]) for r in sel)
                col = sum(_num(r["collisions"]) for r in sel)
                true = sum(_num(r.get("goals_reached_true")) for r in sel)
                table.append(
                    [
                        c,
                        LABELS[name],
                        len(sel),
                        f"{np.nanmedian(v):.3f} ({np.nanmin(v):.3f}–{np.nanmax(v):.3f})",
                        f"{g:.0f}/{gt:.0f}",
                        "n/a" if math.isnan(true) else f"{true:.0f}",
                        f"{col:.0f}",
                    ]
                )
        header = [
            "combination",
            "estimate",
            "runs",
            "ATE RMSE [m]",
            "goals",
            "truly reached",
            "collisions",
        ]
        out += ["## Per combination", "", markdown_table(header, table), ""]
    if figures:
        out += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    out += [
        "## Runs",
        "",
        "| run | seed | goals | truly within the arrival radius | collisions | sim time [s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in runs:
        m = r["metrics"]
        true = m.get("goals_reached_true")
        out.append(
            f"| {r['folder'].name} | {m.get('seed')} | {m.get('goals_reached')}/"
            f"{m.get('goals_total')} | {'n/a' if true is None else true} | "
            f"{m.get('collisions')} | {m.get('sim_time_s')} |"
        )
    return "\n".join(out) + "\n"


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------
def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    return buf.getvalue()


def figures(runs: list[dict], rows: list[dict], out: Path) -> list[str]:
    """trajectories.png, errors.png (the first run) and, for several runs, ate.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim import geometry as geo
    from sim.compiled import compile_scene
    from sim.scene import load_scene, resolve_scene_path

    names = []
    run = runs[0]
    cfg = run["config"]
    path = resolve_scene_path(cfg.scene)
    scene = compile_scene(load_scene(path), cfg.robot, str(path))
    to_f0 = geo.inverse(scene.f0_pose)
    a = geo.transform_points(to_f0, scene.sonar.a)
    b = geo.transform_points(to_f0, scene.sonar.b)

    fig, ax = plt.subplots(figsize=(8, 6))
    for p, q in zip(a, b, strict=True):
        ax.plot([p[0], q[0]], [p[1], q[1]], color="0.55", lw=0.8)
    for name in ("truth", *ESTIMATES):
        poses = run[name]
        ok = np.all(np.isfinite(poses), axis=1)
        if ok.any():
            ax.plot(*poses[ok, :2].T, color=COLOURS[name], lw=1.0, label=LABELS[name])
    ax.set_aspect("equal")
    ax.set_xlabel("$x_0$ [m]")
    ax.set_ylabel("$y_0$ [m]")
    ax.set_title(f"Trajectories in F0, {run['folder'].name} (scene {scene.name})")
    ax.legend(loc="best", fontsize=8)
    atomic_write_bytes(out / "trajectories.png", _png(fig))
    plt.close(fig)
    names.append("trajectories.png")

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = run["t"]
    sd = np.sqrt(np.maximum(np.diagonal(run["ekf_cov"], axis1=1, axis2=2), 0.0))
    plotted = False
    for name in ESTIMATES:
        poses = run[name]
        if not np.isfinite(poses).any():
            continue
        plotted = True
        e = poses - run["truth"]
        e[:, 2] = np.degrees(geo.wrap_angle(e[:, 2]))
        for k, axis in enumerate(axes):
            axis.plot(t, e[:, k], color=COLOURS[name], lw=0.9, label=LABELS[name])
    if np.isfinite(sd).any():
        bound = 3.0 * sd * np.array([1.0, 1.0, 180.0 / math.pi])
        for k, axis in enumerate(axes):
            axis.fill_between(
                t,
                -bound[:, k],
                bound[:, k],
                color=COLOURS["ekf"],
                alpha=0.15,
                lw=0,
                label="EKF 3σ" if k == 0 else None,
            )
    for axis, label in zip(
        axes, ("$x_0$ error [m]", "$y_0$ error [m]", "heading error [deg]"), strict=True
    ):
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[-1].set_xlabel("simulated time [s]")
    if plotted:
        axes[0].legend(loc="upper left", fontsize=8, ncol=4)
    else:
        axes[0].text(
            0.5,
            0.5,
            "no estimate in F0 (F0 was not found)",
            ha="center",
            transform=axes[0].transAxes,
        )
    axes[0].set_title(f"Errors against the true pose (F0), {run['folder'].name}")
    atomic_write_bytes(out / "errors.png", _png(fig))
    plt.close(fig)
    names.append("errors.png")

    if run["map"] is not None:
        from slam.grid import make_grid
        from slam.mapquality import reference

        meta, lo = run["map"]
        grid = make_grid(cfg.grid, scene.f0_extent(), cfg.robot, cfg.sim.sonar)
        if lo.shape == grid.logodds.shape:
            ref = reference(scene, grid)
            x0, y0 = meta.origin[:2]
            ext = (x0, x0 + lo.shape[1] * meta.resolution, y0, y0 + lo.shape[0] * meta.resolution)
            fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 5), sharey=True)
            p = 1.0 - 1.0 / (1.0 + np.exp(lo.astype(float)))
            a1.imshow(1.0 - p, origin="lower", extent=ext, cmap="gray", vmin=0, vmax=1)
            a1.set_title(f"occupancy grid ({run['folder'].name}; grey: unknown)")
            truth_img = np.where(ref.occupied, 0.0, np.where(ref.free, 1.0, 0.5))
            a2.imshow(truth_img, origin="lower", extent=ext, cmap="gray", vmin=0, vmax=1)
            a2.set_title("the scene at sonar height (reference)")
            for axis in (a1, a2):
                axis.set_xlabel("$x_0$ [m]")
            a1.set_ylabel("$y_0$ [m]")
            atomic_write_bytes(out / "map.png", _png(fig))
            plt.close(fig)
            names.append("map.png")

    data, labels = [], []
    for name in ESTIMATES:
        v = [_num(r["ate_rmse_m"]) for r in rows if r["estimate"] == name]
        if v:
            data.append(v)
            labels.append(LABELS[name])
    if len(runs) > 1 and data:  # no box without an estimate (runs that never found F0)
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.boxplot(data, tick_labels=labels)
        ax.set_ylabel("ATE RMSE [m]")
        ax.set_title(f"ATE over {len(runs)} runs")
        ax.grid(alpha=0.3, axis="y")
        atomic_write_bytes(out / "ate.png", _png(fig))
        plt.close(fig)
        names.append("ate.png")
    return names


def write_tables(rows: list[dict], out: Path) -> None:
    """``results.csv`` (one row per run and estimate) and ``results.json`` (NaN as null)."""
    if rows:
        buf = io.StringIO()
        keys = list(dict.fromkeys(k for r in rows for k in r))
        w = csv.DictWriter(buf, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
        atomic_write_text(out / "results.csv", buf.getvalue())
    clean = [
        {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()}
        for r in rows
    ]
    atomic_write_text(out / "results.json", json.dumps(clean, indent=2) + "\n")
