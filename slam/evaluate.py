"""``python -m slam.evaluate``: accuracy over run folders, or over a sweep of seeds it runs.

    python -m slam.evaluate runs/2026-12-14_10-00-00 runs/latest     # evaluate run folders
    python -m slam.evaluate --seeds 20 --workers 2                   # run 20 seeds, evaluate

For each run and each estimate in it (odometry, EKF, pose graph: TUM files in F0, matched to
``truth.tum`` by time, all over the steps where every estimate exists, i.e. once F0 is known):
ATE (``--align none`` by default: F0 is observable) and RPE over a distance and a time,
translation and yaw separately (``slam.evaluation``), plus what the run's ``metrics.json``
says (goals, collisions, F0 error, NEES, map quality). Written to ``--out`` (default
``evaluations/<timestamp>``): ``results.csv`` and ``results.json`` (one row per run and
estimate), ``report.md`` (medians and ranges, the NEES consistency band) and PNG figures
(trajectories over the scene, errors with the EKF's 3-sigma bounds, the map beside the scene,
the ATE over runs). A sweep's seeds come from ``numpy.random.SeedSequence(root).spawn(n)``;
each run's folder (``runs/seed_NNN``) records its own in ``config.yaml``.

Bad input ends with one line on stderr and exit code 2; nothing already written is changed.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import io
import json
import math
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from pathlib import Path

import numpy as np

from sim.scene import SceneError
from slam.config import ConfigError, load_config
from slam.files import atomic_write_bytes, atomic_write_text
from slam.run import StopOnSignal
from slam.sweep import Job, load_sweep, seed_jobs
from slam.sweep import label as grid_label

EXIT_BAD_INPUT = 2
ESTIMATES = ("odometry", "ekf", "graph")
LABELS = {"truth": "truth", "odometry": "dead reckoning", "ekf": "EKF", "graph": "pose graph"}
COLOURS = {"truth": "#d62728", "odometry": "#bcbd22", "ekf": "#1f77b4", "graph": "#2ca02c"}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m slam.evaluate",
        description="Accuracy (ATE, RPE, NEES, map quality, goals) over run folders, or over "
        "a sweep of seeds of a mission that it runs first.",
    )
    p.add_argument("runs", nargs="*", type=Path, help="run folders written by slam.run")
    p.add_argument("--seeds", type=int, metavar="N", help="run N seeds first (a sweep)")
    p.add_argument(
        "--sweep",
        type=Path,
        metavar="FILE",
        help="run the sweep a YAML file describes first (seeds x configuration grid; see "
        "slam/sweep.py)",
    )
    p.add_argument("--root-seed", type=int, default=0, help="root of the sweep's seeds")
    p.add_argument("--config", type=Path, help="run configuration YAML for the sweep")
    p.add_argument("--scene", help="scene of the sweep (default: the config's)")
    p.add_argument("--duration", type=float, metavar="SECONDS", help="longest simulated time")
    p.add_argument("--workers", type=int, default=2, help="local processes for the sweep")
    dask = p.add_mutually_exclusive_group()
    dask.add_argument(
        "--scheduler", metavar="ADDRESS", help="run the sweep on this Dask scheduler instead"
    )
    dask.add_argument(
        "--dask-local",
        type=int,
        metavar="N",
        help="start a Dask LocalCluster of N worker processes on 127.0.0.1 for the sweep",
    )
    p.add_argument("--rrd", action="store_true", help="write each sweep run's run.rrd")
    p.add_argument("--align", choices=["none", "se2", "origin"], default="none")
    p.add_argument("--rpe-m", type=float, default=1.0, metavar="M", help="RPE distance [m]")
    p.add_argument("--rpe-s", type=float, default=10.0, metavar="S", help="RPE time [s]")
    p.add_argument("--out", type=Path, help="output folder (default: evaluations/<timestamp>)")
    p.add_argument("--force", action="store_true", help="write into an existing --out")
    p.add_argument("--no-figures", action="store_true", help="tables only")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    return p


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
    return run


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
        "collisions": m.get("collisions"),
        "sim_time_s": m.get("sim_time_s"),
        "path_length_m": m.get("path_length_m"),
        "f0_origin_error_m": loc.get("f0_origin_error_m"),
        "f0_axis_error_deg": loc.get("f0_axis_error_deg"),
    }
    # Every estimate over the same steps: those where all of them exist (F0 known).
    present = [n for n in ESTIMATES if np.isfinite(run[n]).any()]
    if not present:
        return []
    common_rows = np.all([np.all(np.isfinite(run[n]), axis=1) for n in present], axis=0)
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
    return float(v) if isinstance(v, int | float) and v is not None else math.nan


def summary_table(rows: list[dict], keys: list[tuple[str, str, str]]) -> str:
    """Markdown: one line per estimate, ``median (min-max)`` of each key."""
    head = "| estimate | " + " | ".join(label for _, label, _ in keys) + " |"
    lines = [head, "|" + "---|" * (len(keys) + 1)]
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
        lines.append(f"| {LABELS[name]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report_markdown(rows: list[dict], runs: list[dict], args, figures: list[str]) -> str:
    from slam.evaluation import nees_band

    n_runs = len(runs)
    goals = sum(_num(r["metrics"].get("goals_reached")) for r in runs)
    total = sum(_num(r["metrics"].get("goals_total")) for r in runs)
    coll = sum(_num(r["metrics"].get("collisions")) for r in runs)
    out = [
        "# Evaluation",
        "",
        f"{n_runs} run(s); goals reached {goals:.0f} / {total:.0f}; collisions {coll:.0f}. "
        f"ATE alignment: {args.align}. Figures: median (min–max) over the runs.",
        "",
        "## Trajectory error",
        "",
        summary_table(
            rows,
            [
                ("ate_rmse_m", "ATE RMSE [m]", ".3f"),
                ("ate_max_m", "ATE max [m]", ".3f"),
                ("ate_yaw_rmse_deg", "yaw RMSE [deg]", ".2f"),
                (f"rpe_{args.rpe_m:g}m_trans_rmse_m", f"RPE {args.rpe_m:g} m [m]", ".3f"),
                (f"rpe_{args.rpe_m:g}m_yaw_rmse_deg", f"RPE {args.rpe_m:g} m yaw [deg]", ".2f"),
                (f"rpe_{args.rpe_s:g}s_trans_rmse_m", f"RPE {args.rpe_s:g} s [m]", ".3f"),
            ],
        ),
        "",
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
        out += [
            "## Per combination",
            "",
            "| combination | estimate | runs | ATE RMSE [m] | goals | collisions |",
            "|---|---|---|---|---|---|",
        ]
        for c in combos:
            for name in ESTIMATES:
                sel = [r for r in rows if r["combination"] == c and r["estimate"] == name]
                if not sel:
                    continue
                v = np.array([_num(r["ate_rmse_m"]) for r in sel])
                g = sum(_num(r["goals_reached"]) for r in sel)
                gt = sum(_num(r["goals_total"]) for r in sel)
                col = sum(_num(r["collisions"]) for r in sel)
                out.append(
                    f"| {c} | {LABELS[name]} | {len(sel)} | {np.nanmedian(v):.3f} "
                    f"({np.nanmin(v):.3f}–{np.nanmax(v):.3f}) | {g:.0f}/{gt:.0f} | {col:.0f} |"
                )
        out.append("")
    if figures:
        out += ["## Figures", ""] + [f"![{f}]({f})" for f in figures] + [""]
    out += [
        "## Runs",
        "",
        "| run | seed | goals | collisions | sim time [s] |",
        "|---|---|---|---|---|",
    ]
    for r in runs:
        m = r["metrics"]
        out.append(
            f"| {r['folder'].name} | {m.get('seed')} | {m.get('goals_reached')}/"
            f"{m.get('goals_total')} | {m.get('collisions')} | {m.get('sim_time_s')} |"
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
    for name in ESTIMATES:
        poses = run[name]
        if not np.isfinite(poses).any():
            continue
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
    axes[0].legend(loc="upper left", fontsize=8, ncol=4)
    axes[0].set_title(f"Errors against the true pose (F0), {run['folder'].name}")
    atomic_write_bytes(out / "errors.png", _png(fig))
    plt.close(fig)
    names.append("errors.png")

    lo_path = run["folder"] / "logodds.npy"
    map_yaml = run["folder"] / "map.yaml"
    if lo_path.exists() and map_yaml.exists():
        from slam.grid import make_grid
        from slam.mapio import load_map
        from slam.mapquality import reference

        meta = load_map(map_yaml)
        lo = np.load(lo_path, allow_pickle=False)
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

    if len(runs) > 1:
        fig, ax = plt.subplots(figsize=(6, 4))
        data, labels = [], []
        for name in ESTIMATES:
            v = [_num(r["ate_rmse_m"]) for r in rows if r["estimate"] == name]
            if v:
                data.append(v)
                labels.append(LABELS[name])
        ax.boxplot(data, tick_labels=labels)
        ax.set_ylabel("ATE RMSE [m]")
        ax.set_title(f"ATE over {len(runs)} runs")
        ax.grid(alpha=0.3, axis="y")
        atomic_write_bytes(out / "ate.png", _png(fig))
        plt.close(fig)
        names.append("ate.png")
    return names


# ---------------------------------------------------------------------------------------------
# Sweeps
# ---------------------------------------------------------------------------------------------
def _run_one(cfg_json: str, out_dir: str, rrd: bool) -> str:
    """One sweep run in a worker process; returns its folder."""
    from slam import pipeline
    from slam.config import RunConfig
    from slam.logger import NullLogger, RerunLogger

    cfg = RunConfig.model_validate_json(cfg_json)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    logger = RerunLogger(out / "run.rrd", cfg.log.path_every_steps) if rrd else NullLogger()
    result = pipeline.run(cfg, logger)
    pipeline.write_outputs(result, cfg, out)
    return out_dir


def _sweep_config(args):
    base = load_config(args.config, {"scene": args.scene, "duration_s": args.duration})
    return base.model_copy(update={"log": base.log.model_copy(update={"rrd": args.rrd})})


def sweep_jobs(args) -> list[Job]:
    """The runs ``--seeds`` or ``--sweep`` ask for (validated, nothing run yet)."""
    if args.sweep is not None:
        jobs = load_sweep(args.sweep, {"scene": args.scene, "duration_s": args.duration})
    else:
        jobs = seed_jobs(_sweep_config(args), args.seeds, args.root_seed)
    log = {"rrd": args.rrd}
    return [
        Job(
            j.cfg.model_copy(update={"log": j.cfg.log.model_copy(update=log)}),
            j.combination,
            j.name,
        )
        for j in jobs
    ]


def _ignore_interrupts() -> None:
    """Worker processes finish the run they have: the parent decides when to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def run_sweep(args, jobs: list[Job], out: Path, stop=None) -> list[Path]:
    """Run the jobs; returns the folders of the runs that finished. With ``stop`` (polled
    twice a second) true, no new run starts and those under way finish."""
    from tqdm import tqdm

    tasks = [(j.cfg.model_dump_json(), str(out / "runs" / j.name)) for j in jobs]
    bar = tqdm(total=len(tasks), unit="run", disable=args.quiet or None)
    done: list[Path] = []
    stopped = stop or (lambda: False)
    if args.scheduler is not None or args.dask_local is not None:
        from dask.distributed import Client

        cluster = make_local_cluster(args.dask_local) if args.dask_local is not None else None
        try:
            with Client(args.scheduler if cluster is None else cluster, timeout="20s") as client:
                pending = {
                    client.submit(_run_one, cfg, folder, args.rrd, pure=False)
                    for cfg, folder in tasks
                }
                while pending:
                    time.sleep(0.2)  # dask's wait() raises on a timeout: poll instead
                    finished = {f for f in pending if f.done()}
                    pending -= finished
                    for f in finished:
                        done.append(Path(f.result()))
                        bar.update()
                    if stopped():
                        client.cancel([f for f in pending if f.status == "pending"])
                        pending = {f for f in pending if f.status not in ("cancelled",)}
        finally:
            if cluster is not None:
                cluster.close()
    else:
        with ProcessPoolExecutor(
            max_workers=max(1, args.workers), initializer=_ignore_interrupts
        ) as pool:
            pending = {pool.submit(_run_one, cfg, folder, args.rrd) for cfg, folder in tasks}
            while pending:
                finished, pending = wait_futures(pending, timeout=0.5, return_when=FIRST_COMPLETED)
                for f in finished:
                    if not f.cancelled():
                        done.append(Path(f.result()))
                        bar.update()
                if stopped():
                    for f in pending:
                        f.cancel()  # the ones not started yet
                    pending = {f for f in pending if not f.cancelled()}
    bar.close()
    return sorted(done)


def make_local_cluster(n_workers: int):
    """A Dask LocalCluster of ``n_workers`` single-threaded processes, scheduler and workers
    on the loopback interface only, no dashboard."""
    from dask.distributed import LocalCluster

    return LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    )


# ---------------------------------------------------------------------------------------------
def _out_dir(args) -> Path:
    if args.out is not None:
        return args.out
    stamp = dt.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    return Path("evaluations") / stamp


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    sweeping = args.seeds is not None or args.sweep is not None
    if not sweeping and not args.runs:
        return _fail("give run folders, or --seeds N or --sweep FILE to run a sweep")
    if sweeping and args.runs:
        return _fail("give either run folders or a sweep (--seeds, --sweep), not both")
    if args.seeds is not None and args.sweep is not None:
        return _fail("--seeds and --sweep: give one (a sweep file sets its own seeds)")
    if args.seeds is not None and args.seeds < 1:
        return _fail(f"--seeds: expected a positive number, got {args.seeds}")
    for name, v in (("--rpe-m", args.rpe_m), ("--rpe-s", args.rpe_s)):
        if not (math.isfinite(v) and v > 0):
            return _fail(f"{name}: expected a positive number, got {v}")
    if args.workers < 1:
        return _fail(f"--workers: expected a positive number, got {args.workers}")
    if args.dask_local is not None and args.dask_local < 1:
        return _fail(f"--dask-local: expected a positive number, got {args.dask_local}")
    if (args.scheduler or args.dask_local) and not sweeping:
        return _fail("--scheduler and --dask-local run sweeps: give --seeds or --sweep")
    out = _out_dir(args)
    try:
        runs = [load_run(p) for p in args.runs]  # check every folder before writing anything
        if out.exists() and not args.force:
            raise SceneError(f"--out {out}: folder exists; pass --force to write into it")
        jobs, interrupted = [], None
        if sweeping:
            from slam import pipeline

            # Refuse a bad config, sweep file, scene or mission before writing anything.
            jobs = sweep_jobs(args)
            for cfg in {j.cfg.model_dump_json(exclude={"seed"}): j.cfg for j in jobs}.values():
                pipeline.prepare(cfg)
        out.mkdir(parents=True, exist_ok=True)
        if jobs:
            atomic_write_text(
                out / "sweep.json",
                json.dumps({j.name: {"seed": j.cfg.seed, **j.combination} for j in jobs}, indent=2)
                + "\n",
            )
            try:
                with StopOnSignal() as stop:
                    finished = run_sweep(args, jobs, out, stop)
            except KeyboardInterrupt:
                print(
                    f"{out}: stopped at once by a second interrupt; runs under way are "
                    "incomplete and nothing was evaluated",
                    file=sys.stderr,
                )
                return 128 + signal.SIGINT
            interrupted = stop.signum
            runs = [load_run(p) for p in finished]
            labels = {j.name: j.combination for j in jobs}
            for r in runs:
                r["combination"] = labels.get(r["folder"].name, {})
    except (SceneError, ConfigError) as e:
        return _fail(str(e))
    except OSError as e:
        return _fail(f"--out {out}: {e.strerror}")
    rows = [row for r in runs for row in evaluate_run(r, args.align, args.rpe_m, args.rpe_s)]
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
    figs = [] if args.no_figures or not runs else figures(runs, rows, out)
    report = report_markdown(rows, runs, args, figs)
    if interrupted is not None:
        report = report.replace(
            "# Evaluation\n",
            f"# Evaluation\n\n**Interrupted**: {len(runs)} of {len(jobs)} runs finished; "
            "the others did not start.\n",
            1,
        )
    atomic_write_text(out / "report.md", report)
    if not args.quiet:
        for name in ESTIMATES:
            v = [r["ate_rmse_m"] for r in rows if r["estimate"] == name]
            if v:
                print(
                    f"{LABELS[name]:>15}: ATE RMSE median {np.median(v):.3f} m, "
                    f"worst {np.max(v):.3f} m over {len(v)} run(s)"
                )
        print(f"report: {out / 'report.md'}")
    if interrupted is not None:
        print(
            f"interrupted: {len(runs)} of {len(jobs)} runs finished and evaluated", file=sys.stderr
        )
        return 128 + interrupted
    return 0


if __name__ == "__main__":
    sys.exit(main())
