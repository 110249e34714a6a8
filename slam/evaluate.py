"""``python -m slam.evaluate``: accuracy over run folders, or over a sweep of seeds it runs.

    python -m slam.evaluate runs/2026-12-14_10-00-00 runs/latest     # evaluate run folders
    python -m slam.evaluate --seeds 20 --workers 2                   # run 20 seeds, evaluate

For each run and each estimate in it (odometry, EKF, pose graph: TUM files in F0, matched to
``truth.tum`` by time, all over the steps where every estimate exists, i.e. once F0 is known):
ATE (``--align none`` by default: F0 is observable) and RPE over a distance and a time,
translation and yaw separately (``slam.evaluation``), plus what the run's ``metrics.json``
says (goals, collisions, F0 error, NEES, map quality). Written to ``--out`` (default
``evaluations/<timestamp>``): ``results.csv`` and ``results.json`` (one row per run and
estimate), ``report.md`` (medians and ranges, the error per 20 s since F0, the NEES
consistency band) and PNG figures
(trajectories over the scene, errors with the EKF's 3-sigma bounds, the map beside the scene,
the ATE over runs). A sweep's seeds come from ``numpy.random.SeedSequence(root).spawn(n)``;
each run's folder (``runs/seed_NNN``) records its own in ``config.yaml``.

Bad input ends with one line on stderr and exit code 2; nothing already written is changed.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from pathlib import Path

import numpy as np

from sim.cli import OneLineParser, StopOnSignal, fail
from sim.scene import SceneError
from slam.config import ConfigError, load_config
from slam.files import atomic_write_text
from slam.localizer import POSE_SOURCES
from slam.report import (
    ESTIMATES,
    LABELS,
    evaluate_run,
    figures,
    load_run,
    report_markdown,
    write_tables,
)
from slam.sweep import Job, load_sweep, seed_jobs


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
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
    p.add_argument(
        "--pose-source",
        choices=POSE_SOURCES,
        help="what the sweep's robots drive with (default: the config's, the EKF)",
    )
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


def _overrides(args) -> dict:
    """The sweep's command-line settings (None: the config's)."""
    return {
        "scene": args.scene,
        "duration_s": args.duration,
        "localisation.pose_source": args.pose_source,
    }


def _sweep_config(args):
    base = load_config(args.config, _overrides(args))
    return base.model_copy(update={"log": base.log.model_copy(update={"rrd": args.rrd})})


def sweep_jobs(args) -> list[Job]:
    """The runs ``--seeds`` or ``--sweep`` ask for (validated, nothing run yet)."""
    if args.sweep is not None:
        jobs = load_sweep(args.sweep, _overrides(args))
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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    sweeping = args.seeds is not None or args.sweep is not None
    if not sweeping and not args.runs:
        return fail("give run folders, or --seeds N or --sweep FILE to run a sweep")
    if sweeping and args.runs:
        return fail("give either run folders or a sweep (--seeds, --sweep), not both")
    if args.seeds is not None and args.sweep is not None:
        return fail("--seeds and --sweep: give one (a sweep file sets its own seeds)")
    if args.seeds is not None and args.seeds < 1:
        return fail(f"--seeds: expected a positive number, got {args.seeds}")
    for name, v in (("--rpe-m", args.rpe_m), ("--rpe-s", args.rpe_s)):
        if not (math.isfinite(v) and v > 0):
            return fail(f"{name}: expected a positive number, got {v}")
    if args.workers < 1:
        return fail(f"--workers: expected a positive number, got {args.workers}")
    if args.dask_local is not None and args.dask_local < 1:
        return fail(f"--dask-local: expected a positive number, got {args.dask_local}")
    if (args.scheduler or args.dask_local) and not sweeping:
        return fail("--scheduler and --dask-local run sweeps: give --seeds or --sweep")
    settings = (
        ("--config", args.config),
        ("--scene", args.scene),
        ("--duration", args.duration),
        ("--pose-source", args.pose_source),
        ("--rrd", args.rrd or None),
    )
    given = [name for name, v in settings if v is not None]
    if given and not sweeping:
        return fail(f"{', '.join(given)}: settings of a sweep; give --seeds or --sweep")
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
        return fail(str(e))
    except OSError as e:
        return fail(f"--out {out}: {e.strerror}")
    rows = [row for r in runs for row in evaluate_run(r, args.align, args.rpe_m, args.rpe_s)]
    write_tables(rows, out)
    figs = [] if args.no_figures or not runs else figures(runs, rows, out)
    report = report_markdown(rows, runs, args.align, args.rpe_m, args.rpe_s, figs)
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
