"""How good are the wall segmenters on simulated sonar data? ``python -m slam.linetrials``.

The default mission's wheel commands (seed 0; or a configuration's, ``--config``) are replayed
through the simulator with other seeds (so the sonar and slip noise differ; the path stays
close); the scan buffer is registered by odometry and limited exactly as the localiser's (its
tracking limits from the moment the replayed run found F0). Every ``every_steps`` the buffer
is segmented by

- ``hough``: the sonar Hough vote with tangent points (``slam.hough``; each wall refitted with
  the drift its returns share when the configuration's ``localisation.line_drift`` is 'walk'),
- ``ransac``: RANSAC on the echoes placed on their beam axes,
- ``split_merge``: split-and-merge on the same points ordered by bearing from the robot,

and each extracted line is compared, in the current base frame, with the true surfaces the
sonars can see. With ``--registration true`` the buffer is registered by the true poses instead:
what is left is the segmenter's own error (range noise, cones, the vote), without the odometry's
drift between a return and now. With ``--routes K`` the routes of K seeds are pooled (the
configuration's seed and the next ones, each route that seed's run, replayed ``--runs`` times):
the default mission's spread over its seeds, with a route-by-route table and an interval from
resampling the routes.

A line is a true positive if some true segment lies within ``tol_deg`` and ``tol_m`` of it and
overlaps its extent; otherwise it is a false positive. For true positives with at least 20
supporting points the angle and distance errors are collected, and the angle variance each line
claims: the tables give its median and the mean of (error / claimed sigma)^2, 1 when the claims
are right (split-and-merge's points carry no covariance: its claim is a nominal 1 cm per
point). The same is reported for the lines of walls in view (a return among the newest
``extract_every_steps`` readings; the others are the buffer's memory of walls the robot has
left, their error mostly the odometry's drift since), for the lines the localiser's EKF would
take (at least ``update_min_points`` returns, ``update_min_length_m`` long, within the sonars'
reach plus ``update_reach_margin_m`` and with ``update_min_new_points`` returns among the
newest ``extract_every_steps`` readings: a wall whose returns are all older was fused before),
and each false positive is put down to the overlapping true segment nearest to it (in units of
the tolerances): its angle off (the distance within ``tol_m``: mostly short lines), its
distance off (the angle within ``tol_deg``: a face in front of another, an echo smear), or no
surface within both (on the default mission mostly short lines across a corner or an edge,
whose returns all come from one point).
"""

from __future__ import annotations

import math
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, fields
from typing import NamedTuple

import numpy as np

from sim import geometry as geo
from sim.cli import OneLineParser, fail, markdown_table
from sim.scene import SceneError
from sim.simulator import Simulator
from slam import pipeline
from slam.config import ConfigError, RunConfig, load_config
from slam.hough import drift_refit, hough_lines
from slam.lines import Line
from slam.odometry import Odometry
from slam.scan import ScanBuffer, ScanConfig
from slam.segment import SegmentConfig, ransac, split_and_merge

METHODS = ("hough", "ransac", "split_merge")


FP_CAUSES = ("angle", "distance", "no surface")


@dataclass
class MethodStats:
    """One segmenter's lines: how many, the false positives and their causes (``FP_CAUSES``),
    and the true positives' angle [rad] and distance [m] errors, the angle variance each line
    claimed [rad^2], its length [m] and whether it was in view (a return among the newest
    readings)."""

    lines: int = 0
    false_positives: int = 0
    alpha_err: list[float] = field(default_factory=list)
    r_err: list[float] = field(default_factory=list)
    alpha_var: list[float] = field(default_factory=list)
    length: list[float] = field(default_factory=list)
    seen: list[bool] = field(default_factory=list)
    causes: Counter = field(default_factory=Counter)

    def add(
        self, truth: tuple[str, float, float], min_points: int, line: Line, seen: bool = True
    ) -> None:
        """Count one line judged by ``_judge``; its errors are kept with ``min_points``;
        ``seen``: whether it was in view."""
        kind, da, dr = truth
        self.lines += 1
        if kind != "true":
            self.false_positives += 1
            self.causes[kind] += 1
        elif line.n_points >= min_points:
            self.alpha_err.append(da)
            self.r_err.append(dr)
            self.alpha_var.append(float(line.cov[0, 0]))
            self.length.append(line.length)
            self.seen.append(seen)

    def merge(self, other: MethodStats) -> None:
        """Add ``other``'s lines to these (the statistics of several routes pooled): every
        field is a count, a list or a Counter, so each adds."""
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))

    def row(self, name: str) -> dict:
        a, r = np.degrees(np.array(self.alpha_err)), np.array(self.r_err)
        var = np.array(self.alpha_var)
        return {
            "method": name,
            "lines": self.lines,
            "false_positive_rate": self.false_positives / max(self.lines, 1),
            "n_walls_20pts": len(a),
            "alpha_bias_deg": float(np.mean(a)) if len(a) else math.nan,
            "sigma_alpha_deg": float(np.std(a)) if len(a) else math.nan,
            "r_bias_m": float(np.mean(r)) if len(r) else math.nan,
            "sigma_r_m": float(np.std(r)) if len(r) else math.nan,
            # What the lines claimed: their median sigma_alpha, and the mean of (error /
            # sigma)^2 (1 if the claims are right; errors beyond the tolerance are not true
            # positives, so it reads low when the spread reaches the tolerance).
            "claimed_sigma_alpha_deg": (
                math.degrees(math.sqrt(np.median(var))) if len(var) else math.nan
            ),
            "alpha_nees": float(np.mean(np.radians(a) ** 2 / var)) if len(var) else math.nan,
            **{f"fp_{c.replace(' ', '_')}": self.causes[c] for c in FP_CAUSES},
        }


class Tables(NamedTuple):
    """``evaluate``'s statistics, each per segmenter: every line, the lines the EKF would
    take, and the lines of walls in view (a return among the newest readings)."""

    every: dict[str, MethodStats]
    taken: dict[str, MethodStats]
    in_view: dict[str, MethodStats]


def pooled(tables: list[Tables]) -> Tables:
    """The statistics of several ``evaluate`` calls (routes) as one."""
    out = Tables(*({m: MethodStats() for m in METHODS} for _ in Tables._fields))
    for t in tables:
        for mine, theirs in zip(out, t, strict=True):
            for m in METHODS:
                mine[m].merge(theirs[m])
    return out


def _true_lines_base(
    scene, pose: np.ndarray, reach: float
) -> list[tuple[float, float, np.ndarray]]:
    """(alpha, r, endpoints (2, 2)) in the base frame of the sonar-visible segments near."""
    inv = geo.inverse(pose)
    a = geo.transform_points(inv, scene.sonar.a)
    b = geo.transform_points(inv, scene.sonar.b)
    out = []
    for p, q in zip(a, b, strict=True):
        if min(np.hypot(*p), np.hypot(*q), _seg_dist(p, q)) > reach:
            continue
        d = q - p
        n = np.array([d[1], -d[0]]) / np.hypot(*d)
        r = float(p @ n)
        if r < 0:
            n, r = -n, -r
        out.append((math.atan2(n[1], n[0]), r, np.array([p, q])))
    return out


def _newest(bp, idx: np.ndarray, readings: int) -> int:
    """How many of the returns ``idx`` were taken in the newest ``readings`` readings (the
    localiser's returns since its last extraction, at its cadence)."""
    return int((bp.age[idx] < readings).sum())


def _seg_dist(p, q) -> float:
    d = q - p
    t = np.clip(-(p @ d) / (d @ d), 0.0, 1.0)
    return float(np.hypot(*(p + t * d)))


def _judge(line: Line, truths, tol_alpha: float, tol_r: float) -> tuple[str, float, float]:
    """("true", angle error, distance error) against the overlapping true segment within the
    tolerances nearest in distance; otherwise a false positive's cause (``FP_CAUSES``) and its
    errors against the overlapping segment nearest in tolerance units (nan: none overlaps,
    counted as "no surface")."""
    best, near = None, None
    along = np.array([-math.sin(line.alpha), math.cos(line.alpha)])
    for alpha, r, ends in truths:
        t = ends @ along
        if t.max() < line.t0 - 0.1 or t.min() > line.t1 + 0.1:
            continue
        da, dr = geo.wrap_angle(line.alpha - alpha), line.r - r
        off = max(abs(da) / tol_alpha, abs(dr) / tol_r)
        if off <= 1.0 and (best is None or abs(dr) < abs(best[2])):
            best = ("true", da, dr)
        if near is None or off < near[0]:
            near = (off, da, dr)
    if best is not None:
        return best
    if near is None:
        return ("no surface", math.nan, math.nan)
    _, da, dr = near
    angle_off, r_off = abs(da) > tol_alpha, abs(dr) > tol_r
    return ("no surface" if angle_off and r_off else "angle" if angle_off else "distance", da, dr)


def evaluate(
    n_runs: int,
    every_steps: int = 40,
    seed0: int = 1,
    tol_deg: float = 3.0,
    tol_m: float = 0.05,
    max_steps: int | None = None,
    registration: str = "odometry",
    cfg: RunConfig | None = None,
    scan: ScanConfig | None = None,
) -> Tables:
    """The segmenters' statistics over all their lines, over the lines the EKF would take and over
    the lines with a return among the newest ``extract_every_steps`` readings, those of
    walls in view (``markdown`` prints them). ``cfg`` (default: the defaults) gives the
    mission replayed (its run, seed and localiser), the Hough vote, the segments' minimum
    size and the thresholds of the lines the EKF takes; ``scan`` the buffer segmented
    (default: ``cfg``'s, the localiser's), so that another buffer is judged on the same
    path. As the localiser's, the buffer keeps its tracking limits from the moment the
    replayed run found F0."""
    if registration not in ("odometry", "true"):
        raise ValueError(f"registration must be 'odometry' or 'true', not {registration!r}")
    cfg = cfg or RunConfig()
    if max_steps is not None:
        cfg = cfg.model_copy(update={"duration_s": max_steps * cfg.sim.dt_s})
    prepared = pipeline.prepare(cfg)
    replayed = pipeline.run(cfg, prepared=prepared)
    commands = replayed.wheel_cmd
    scene, robot, loc = prepared.scene, cfg.robot, cfg.localisation
    seg = SegmentConfig(min_points=loc.segment.min_points, min_length_m=loc.segment.min_length_m)
    stats = {m: MethodStats() for m in METHODS}
    usable = {m: MethodStats() for m in METHODS}
    in_view = {m: MethodStats() for m in METHODS}
    rng_methods = np.random.default_rng(seed0)
    no_drift = np.zeros((3, 3))
    for run in range(n_runs):
        sim = Simulator(scene, robot, cfg.sim, np.random.default_rng(seed0 + run))
        frame = sim.reset()
        odo = Odometry(robot, loc.odometry, frame.true_pose)
        odo.update(frame.wheel_angles)
        buf = ScanBuffer(scan or loc.scan, robot.sonar_xy, robot.sonar_yaw)
        tracking = False
        for k, cmd in enumerate(commands):
            frame = sim.step(cmd)
            if not tracking and frame.t >= replayed.f0_found_t:
                buf.track()  # as the localiser's buffer, once F0 was found (never if it wasn't)
                tracking = True
            odo.update(frame.wheel_angles)
            pose, cov = (
                (odo.pose, odo.cov) if registration == "odometry" else (frame.true_pose, no_drift)
            )
            buf.add(pose, cov, frame.sonar_ranges)
            if k % every_steps or k == 0:
                continue
            bp = buf.points(pose, cov)
            if len(bp.ranges) < seg.min_points:
                continue
            bearing = np.arctan2(bp.pts[:, 1], bp.pts[:, 0])
            order = np.argsort(bearing)
            votes = hough_lines(bp, loc.hough, seg)
            if loc.line_drift == "walk":  # as the localiser refits them
                walls = [drift_refit(s.line, bp, s.indices, loc.hough.sigma_range_m) for s in votes]
            else:
                walls = [s.line for s in votes]
            rs = ransac(bp.pts, bp.cov, seg, rng_methods)
            sm = split_and_merge(bp.pts[order], None, seg)
            found = {
                "hough": list(zip(walls, [s.indices for s in votes], strict=True)),
                "ransac": [(s.line, s.indices) for s in rs],
                "split_merge": [(s.line, order[s.indices]) for s in sm],
            }
            truths = _true_lines_base(scene, frame.true_pose, 4.0)
            for name, lines in found.items():
                for ln, idx in lines:
                    truth = _judge(ln, truths, math.radians(tol_deg), tol_m)
                    newest = _newest(bp, idx, loc.extract_every_steps)
                    stats[name].add(truth, 20, ln, seen=newest > 0)
                    if newest:
                        in_view[name].add(truth, 20, ln)
                    if loc.takes(ln, newest, cfg.sim.sonar.range_max_m):
                        usable[name].add(truth, 0, ln)
    return Tables(stats, usable, in_view)


def evaluate_routes(
    n_routes: int,
    n_runs: int,
    every_steps: int = 40,
    registration: str = "odometry",
    cfg: RunConfig | None = None,
    scan: ScanConfig | None = None,
    workers: int = 1,
) -> list[tuple[int, Tables]]:
    """``evaluate`` on the routes of ``n_routes`` seeds of ``cfg``'s mission, its own seed
    first and then the next ones: each route is that seed's run, replayed ``n_runs`` times.
    Returns (seed, statistics) per route; ``workers`` processes share the routes."""
    cfg = cfg or RunConfig()
    seeds = [cfg.seed + i for i in range(n_routes)]
    kw = dict(every_steps=every_steps, registration=registration, scan=scan)
    runs = [(n_runs, cfg.model_copy(update={"seed": s})) for s in seeds]
    if workers <= 1 or n_routes == 1:
        return [(s, evaluate(n, cfg=c, **kw)) for s, (n, c) in zip(seeds, runs, strict=True)]
    with ProcessPoolExecutor(max_workers=min(workers, n_routes)) as pool:
        futures = [pool.submit(evaluate, n, cfg=c, **kw) for n, c in runs]
        return [(s, f.result()) for s, f in zip(seeds, futures, strict=True)]


def route_interval(
    routes: list[tuple[int, Tables]], n_boot: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """The 95 % interval of the pooled Hough walls' sigma_alpha [deg] (all lines, >= 20
    points) when the routes are resampled with replacement: how much the figure owes to the
    routes drawn."""
    errs = [np.degrees(np.asarray(t.every["hough"].alpha_err)) for _, t in routes]
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, len(errs), size=(n_boot, len(errs)))
    sigma = [np.std(np.concatenate([errs[i] for i in d])) for d in draws]
    lo, hi = np.percentile(sigma, [2.5, 97.5])
    return float(lo), float(hi)


def routes_markdown(routes: list[tuple[int, Tables]]) -> str:
    """One row per route: its Hough walls' sigma_alpha over all lines, the lines of walls in
    view and the lines the EKF would take, and sigma_r over all lines."""
    header = ["route seed", "walls with >= 20 points", "sigma_alpha: all", "in view"]
    header += ["the EKF's", "sigma_r: all"]
    rows = []
    for seed, t in routes:
        every, view, taken = (
            table["hough"].row("hough") for table in (t.every, t.in_view, t.taken)
        )
        rows.append(
            [seed, every["n_walls_20pts"]]
            + [f"{r['sigma_alpha_deg']:.2f} deg" for r in (every, view, taken)]
            + [f"{100 * every['sigma_r_m']:.2f} cm"]
        )
    return markdown_table(header, rows)


SHORT_M = 0.5  # the breakdown's short walls: under this long


def breakdown(st: MethodStats) -> list[dict]:
    """The walls with >= 20 points split by length (``SHORT_M``) and by whether they were in
    view: for each part its share of the walls, its RMS angle error [deg], its share of the
    squared angle error and its mean (error / claimed sigma)^2."""
    a, var = np.degrees(np.asarray(st.alpha_err)), np.degrees(np.sqrt(st.alpha_var)) ** 2
    long, seen = np.asarray(st.length) >= SHORT_M, np.asarray(st.seen, dtype=bool)
    total = max(float(np.sum(a**2)), 1e-300)
    rows = []
    for name, part in (
        (f"{SHORT_M:g} m and longer, in view", long & seen),
        (f"{SHORT_M:g} m and longer, left", long & ~seen),
        (f"shorter than {SHORT_M:g} m, in view", ~long & seen),
        (f"shorter than {SHORT_M:g} m, left", ~long & ~seen),
    ):
        e = a[part]
        rows.append(
            {
                "walls": name,
                "n": int(part.sum()),
                "share": float(part.mean()) if len(a) else math.nan,
                "rms_deg": float(np.sqrt(np.mean(e**2))) if len(e) else math.nan,
                "error_share": float(np.sum(e**2)) / total,
                "alpha_nees": float(np.mean(e**2 / var[part])) if len(e) else math.nan,
            }
        )
    return rows


def markdown(stats: Tables, cfg: RunConfig | None = None) -> str:
    """Four tables: every line and the lines of walls in view (errors over true positives
    with >= 20 points), and the lines the EKF would take (errors over all their true
    positives), with the false positives' causes; then the Hough walls of the first split by
    length and view (``breakdown``). ``cfg``: the configuration ``evaluate`` took
    them with (default: the defaults)."""
    loc = (cfg or RunConfig()).localisation
    taken = f">= {loc.update_min_points} points, >= {loc.update_min_length_m:g} m, in reach"
    taken += f", >= {loc.update_min_new_points} of the newest {loc.extract_every_steps} readings"
    in_view = f"lines with a return among the newest {loc.extract_every_steps} readings (in view)"
    out = []
    for title, counted, table in (
        ("all lines", "walls with >= 20 points", stats.every),
        (in_view, "walls with >= 20 points", stats.in_view),
        (f"lines the EKF would take ({taken})", "walls", stats.taken),
    ):
        header = ["segmenter", "lines", "false positives"]
        header += ["of them: angle off / distance off / no surface", counted]
        header += ["alpha bias", "sigma_alpha", "r bias", "sigma_r"]
        header += ["claimed sigma_alpha (median)", "(alpha error / claimed sigma)^2"]
        rows = []
        for name, st in table.items():
            r = st.row(name)
            causes = " / ".join(str(st.causes[c]) for c in FP_CAUSES)
            rows.append(
                [
                    name,
                    r["lines"],
                    f"{100 * r['false_positive_rate']:.0f} %",
                    causes,
                    r["n_walls_20pts"],
                    f"{r['alpha_bias_deg']:+.2f} deg",
                    f"{r['sigma_alpha_deg']:.2f} deg",
                    f"{100 * r['r_bias_m']:+.2f} cm",
                    f"{100 * r['sigma_r_m']:.2f} cm",
                    f"{r['claimed_sigma_alpha_deg']:.2f} deg",
                    f"{r['alpha_nees']:.2f}",
                ]
            )
        out.append(f"{title}:\n\n" + markdown_table(header, rows))
    parts = [
        [
            b["walls"],
            b["n"],
            f"{100 * b['share']:.0f} %",
            f"{b['rms_deg']:.2f} deg",
            f"{100 * b['error_share']:.0f} %",
            f"{b['alpha_nees']:.2f}",
        ]
        for b in breakdown(stats.every["hough"])
    ]
    header = ["walls", "n", "share", "RMS alpha error", "of the squared error"]
    header += ["(alpha error / claimed sigma)^2"]
    title = "hough, all lines' walls with >= 20 points, by length and view (in view: as above)"
    out.append(f"{title}:\n\n" + markdown_table(header, parts))
    return "\n\n".join(out)


def main(argv: list[str] | None = None) -> int:

    p = OneLineParser(prog="python -m slam.linetrials", description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=5, help="replays of the mission (of each route)")
    p.add_argument(
        "--routes",
        type=int,
        default=1,
        metavar="K",
        help="pool the routes of K seeds: the configuration's seed and the next K - 1, each "
        "that seed's run of the mission, replayed --runs times (default 1)",
    )
    p.add_argument(
        "--workers", type=int, default=2, help="local processes sharing the routes (default 2)"
    )
    p.add_argument("--every", type=int, default=40, help="segment the buffer every N steps")
    p.add_argument(
        "--registration",
        choices=("odometry", "true"),
        default="odometry",
        help="register the buffer by odometry, as the localiser does, or by the true poses "
        "(the segmenter's own error)",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="run configuration YAML (default: the defaults): its mission and seed are "
        "replayed, with its scan buffer, Hough vote and line thresholds",
    )
    p.add_argument(
        "--buffer-m",
        type=float,
        metavar="M",
        help="segment a buffer of this much travel all along the same path (default: the "
        "localiser's, with its own limits once F0 is known)",
    )
    p.add_argument(
        "--buffer-turn-rad",
        type=float,
        metavar="RAD",
        help="... and of this much turning",
    )
    args = p.parse_args(argv)
    if args.runs <= 0 or args.every <= 0 or args.routes <= 0 or args.workers <= 0:
        p.error("--runs, --routes, --workers and --every must be positive")
    try:
        cfg = load_config(args.config)
    except (SceneError, ConfigError) as e:
        return fail(str(e))
    scan = cfg.localisation.scan
    for flag, key in (("buffer_m", "length_m"), ("buffer_turn_rad", "turn_rad")):
        value = getattr(args, flag)
        if value is not None:
            if not (math.isfinite(value) and value > 0):
                p.error(f"--{flag.replace('_', '-')} must be a positive number, not {value}")
            scan = scan.model_copy(update={key: value, f"track_{key}": value})
    kw = dict(registration=args.registration, cfg=cfg, scan=scan)
    if args.routes == 1:
        print(markdown(evaluate(args.runs, args.every, **kw), cfg))
        return 0
    routes = evaluate_routes(args.routes, args.runs, args.every, **kw, workers=args.workers)
    first, last = routes[0][0], routes[-1][0]
    print(f"the routes of seeds {first}-{last}, {args.runs} replays each, pooled:\n")
    print(markdown(pooled([t for _, t in routes]), cfg))
    lo, hi = route_interval(routes)
    print(f"\nper route (Hough):\n\n{routes_markdown(routes)}\n")
    print(f"Hough sigma_alpha over all lines, the routes resampled: 95 % in {lo:.2f}-{hi:.2f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
