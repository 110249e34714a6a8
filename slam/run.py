"""``python -m slam.run``: simulate a mission and write a run folder.

The folder (``runs/<timestamp>/`` by default) holds the effective ``config.yaml`` (it alone
reproduces the run), ``run.rrd`` (open it with ``rerun run.rrd``), the trajectories in F0 as
TUM files (``truth``, ``odometry``, ``ekf`` with ``ekf_cov.npy``, ``graph``), the map
(``map.pgm``/``map.yaml``, ``map_scale.png``/``map_scale.yaml``, ``logodds.npy``) and
``metrics.json``. Bad input (scene, config, arguments) ends
with one line on stderr and exit code 2; nothing that already exists is overwritten unless
``--force`` is given. SIGINT or SIGTERM stop the run after the current step: everything up to
there is written (``metrics.json`` says ``"complete": false, "interrupted": true``, the
``.rrd`` is closed properly) and the exit code is 128 + the signal (130, 143).
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import signal
import sys
from pathlib import Path

from sim.cli import OneLineParser, StopOnSignal, fail
from sim.coppelia import CoppeliaError
from sim.scene import SceneError
from slam.config import ConfigError, load_config, parse_config
from slam.localizer import POSE_SOURCES


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog="python -m slam.run",
        description="Simulate the P3-DX on a scene and write a run folder "
        "(config.yaml, run.rrd, truth.tum, metrics.json).",
    )
    p.add_argument(
        "--scene",
        help="built-in scene name (advrob, small_room) or a scene YAML path (default: advrob)",
    )
    p.add_argument(
        "--config",
        type=Path,
        help="run configuration YAML; command-line options "
        "override it (a run folder's config.yaml reproduces that run)",
    )
    p.add_argument("--seed", type=int, help="root random seed (default 0)")
    p.add_argument(
        "--duration",
        type=float,
        metavar="SECONDS",
        help="longest simulated time in seconds (default 600)",
    )
    p.add_argument("--mission", help="mission name from the scene file (default: its first)")
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="run folder to create (default: runs/<timestamp>)"
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into --out even if it exists (files of the same name are replaced)",
    )
    p.add_argument(
        "--pose-source",
        choices=POSE_SOURCES,
        help="what the robot drives with: its EKF estimate (default), the true pose (an "
        "oracle) or dead reckoning",
    )
    p.add_argument("--no-rrd", action="store_true", help="do not write run.rrd")
    p.add_argument(
        "--backend",
        choices=("builtin", "coppeliasim"),
        help="the robot: the built-in simulator (default) or a running CoppeliaSim with "
        "advRob.ttt open (ZeroMQ remote API; needs the 'coppelia' extra)",
    )
    p.add_argument("--host", help="CoppeliaSim host (default 127.0.0.1)")
    p.add_argument("--port", type=int, help="CoppeliaSim ZeroMQ remote API port (default 23000)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no summary")
    return p


def _out_dir(args) -> Path:
    if args.out is not None:
        return args.out
    stamp = dt.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    out = Path("runs") / stamp
    n = 1
    while out.exists():
        n += 1
        out = Path("runs") / f"{stamp}_{n}"
    return out


def _check_out_dir(out: Path, force: bool) -> None:
    """Refuse an output path that is a file, or an existing folder without ``--force``."""
    if out.exists():
        if not out.is_dir():
            raise SceneError(f"--out {out}: exists and is not a folder")
        if not force:
            raise SceneError(f"--out {out}: folder exists; pass --force to write into it")


def _make_out_dir(out: Path, force: bool) -> None:
    _check_out_dir(out, force)
    try:
        out.mkdir(parents=True, exist_ok=force)
    except OSError as e:
        raise SceneError(f"--out {out}: cannot create the folder: {e.strerror}") from None
    if not os.access(out, os.W_OK):
        raise SceneError(f"--out {out}: folder is not writable")


def _ended_early(out: Path, why: str, code: int) -> int:
    print(f"{out}: {why}; what was done is written (metrics.json: complete false)", file=sys.stderr)
    return code


def _link_latest(out: Path) -> None:
    """runs/latest -> the newest default run folder (best effort)."""
    latest = out.parent / "latest"
    try:
        if latest.is_symlink() or not latest.exists():
            latest.unlink(missing_ok=True)
            latest.symlink_to(out.name, target_is_directory=True)
    except OSError:
        pass


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    overrides = {
        "scene": args.scene,
        "seed": args.seed,
        "duration_s": args.duration,
        "mission": args.mission,
        "backend": args.backend,
        "localisation.pose_source": args.pose_source,
    }
    coppelia = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
    try:
        cfg = load_config(args.config, overrides)
        if args.no_rrd:
            cfg = cfg.model_copy(update={"log": cfg.log.model_copy(update={"rrd": False})})
        if coppelia:
            cfg = parse_config(
                {**cfg.model_dump(), "coppelia": {**cfg.coppelia.model_dump(), **coppelia}},
                "command line",
            )
        from slam import pipeline  # heavy imports only once the input is known to be good

        prepared = pipeline.prepare(cfg)  # refuse a bad scene or mission before writing
        out = _out_dir(args)
        _check_out_dir(out, args.force)  # before CoppeliaSim is started
        backend = pipeline.make_backend(cfg, prepared)  # connects to CoppeliaSim if asked
        _make_out_dir(out, args.force)
    except (SceneError, ConfigError, CoppeliaError) as e:
        return fail(str(e))

    from slam.logger import NullLogger, RerunLogger

    logger = RerunLogger(out / "run.rrd", cfg.log.path_every_steps) if cfg.log.rrd else NullLogger()
    try:
        with StopOnSignal() as stop:
            result = pipeline.run(
                cfg, logger, progress=not args.quiet, prepared=prepared, stop=stop, backend=backend
            )
            pipeline.write_outputs(result, cfg, out)
    except (SceneError, ConfigError, CoppeliaError) as e:
        return fail(str(e))
    except KeyboardInterrupt:
        print(
            f"{out}: stopped at once by a second interrupt; the outputs are not written",
            file=sys.stderr,
        )
        return 128 + signal.SIGINT
    if stop.signum is not None:
        return _ended_early(out, f"interrupted at t = {result.t[-1]:.2f} s", 128 + stop.signum)
    if result.backend_error is not None:
        return _ended_early(out, result.backend_error, 1)
    if args.out is None:
        _link_latest(out)
    if not args.quiet:
        m = result.metrics()
        print(
            f"{out}: {m['goals_reached']}/{m['goals_total']} goals reached "
            f"({m['goals_reached_true']} within {m['true_arrival_m']:g} m by the true pose), "
            f"{m['collisions']} collisions, {m['sim_time_s']:.1f} s simulated in "
            f"{m['wall_time_s']:.2f} s ({m['real_time_factor']:.0f}x real time)"
        )
        if cfg.log.rrd:
            viewer = Path(sys.executable).parent / "rerun"
            viewer_cmd = str(viewer) if viewer.exists() else "rerun"
            print(f"view it with: {viewer_cmd} {out / 'run.rrd'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
