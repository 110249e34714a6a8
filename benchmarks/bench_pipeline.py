"""The whole pipeline's speed, `.rrd` size, and how time and memory scale with mission length.

* Real-time factor of the default mission (seed 0, dt = 0.05 s, one core): simulated time over
  the wall time of the step loop (simulator, navigator, odometry, line extraction, EKF, grid,
  iSAM2, logger), without and with the `.rrd`; the whole run (with the final batch
  optimisation, the map rebuilt from its poses and the map-quality evaluation) beside it.
  Targets: >= 100x without the `.rrd`, >= 50x with it.
* `.rrd` size per simulated minute with the default logging. Target: <= 2 MB/min.
* Scaling: the tour driven 1, 2 and 4 times in a row (one bootstrap), each in a fresh process,
  in three interleaved rounds (the fastest of each kept): wall time per simulated second should
  stay within 10 % of the single tour's, and the peak RSS flat; then a one-hour mission (20
  tours) without `.rrd`, whose peak RSS must stay under 400 MB. Its time is reported per
  simulated second against the single tour's and, for the laps after the first (which has the
  bootstrap), against the second lap's.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import json
import math
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).parent))
from _machine import machine_line, verdict

from sim.scene import resolve_scene_path
from slam import pipeline
from slam.config import RunConfig
from slam.logger import RerunLogger

TARGET_RTF, TARGET_RTF_RRD, TARGET_MB_PER_MIN, TARGET_RSS_MB = 100.0, 50.0, 2.0, 400.0
LAPS = (1, 2, 4)
HOUR_LAPS = 20  # 20 tours: about an hour simulated (the laps differ in length)
SCALING_ROUNDS = 3


def real_time(repeats: int = 3) -> None:
    cfg = RunConfig()
    prepared = pipeline.prepare(cfg)
    online, whole = [], []
    for _ in range(repeats):
        r = pipeline.run(cfg, prepared=prepared)
        online.append(r.t[-1] / r.online_wall_time_s)
        whole.append(r.t[-1] / r.wall_time_s)
    sim_s = float(r.t[-1])
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "run.rrd"
        logged = pipeline.run(cfg, RerunLogger(path, cfg.log.path_every_steps), prepared=prepared)
        rrd_mb = path.stat().st_size / 1e6
    mb_per_min = rrd_mb / (sim_s / 60.0)
    rtf, rtf_rrd = max(online), logged.t[-1] / logged.online_wall_time_s
    print(f"default mission: {sim_s:.1f} s simulated, {len(r.t)} steps; best of {repeats}")
    print(
        f"step loop without .rrd: {rtf:.1f}x real time ({1e3 * sim_s / rtf / len(r.t):.2f} ms/step)"
        f", target >= {TARGET_RTF:.0f}x: {verdict(rtf >= TARGET_RTF)}"
    )
    print(
        f"step loop with .rrd: {rtf_rrd:.1f}x real time, target >= {TARGET_RTF_RRD:.0f}x: "
        f"{verdict(rtf_rrd >= TARGET_RTF_RRD)}"
    )
    print(
        f"whole run (+ batch LM, map from graph poses, map evaluation): {max(whole):.1f}x without "
        f".rrd, {logged.t[-1] / logged.wall_time_s:.1f}x with"
    )
    print(
        f".rrd: {rrd_mb:.2f} MB for {sim_s / 60:.2f} simulated min = "
        f"{mb_per_min:.2f} MB/min, target <= {TARGET_MB_PER_MIN}: "
        f"{verdict(mb_per_min <= TARGET_MB_PER_MIN)}"
    )


def _scene_with_laps(folder: Path) -> Path:
    """The advRob scene with missions ``laps_N``: the tour's steps N times after one bootstrap."""
    data = yaml.safe_load(resolve_scene_path("advrob").read_text(encoding="utf-8"))
    tour = next(m for m in data["missions"] if m["name"] == "tour")
    for n in (*LAPS, HOUR_LAPS):
        data["missions"].append({**tour, "name": f"laps_{n}", "steps": tour["steps"] * n})
    path = folder / "advrob_laps.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def _status_mb(*keys: str) -> dict[str, float]:
    """Fields of ``/proc/self/status`` in MB (``VmHWM``, ``RssAnon``, ...; NaN if absent or
    not on Linux)."""
    found = dict.fromkeys(keys, math.nan)
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key in found:
                    found[key] = int(value.split()[0]) / 1024.0
    except OSError:
        pass
    return found


def _peak_rss_mb() -> float:
    """This process's peak resident set size. On Linux the high-water mark of its own address
    space (``VmHWM``): ``getrusage``'s ``ru_maxrss`` of a process started by fork or vfork and
    exec keeps the parent's peak when that was higher, so a child of the benchmark would
    report the benchmark's own peak (that happened: 307 and 416 MB for every mission length)."""
    peak = _status_mb("VmHWM")["VmHWM"]
    return (
        peak if math.isfinite(peak) else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    )


def _rss_now_mb() -> tuple[float, float]:
    """This process's resident set now, (anonymous, file-backed) in MB. The file-backed part
    is the mapped pages of the shared libraries (LLVM, GTSAM, Rerun, OpenCV, ...), which the
    kernel may fault in generously: on the 2026-12-16 machine, just after the install, 246 of
    a single tour's 405 MB, against an anonymous 159 MB."""
    parts = _status_mb("RssAnon", "RssFile")
    return parts["RssAnon"], parts["RssFile"]


def child(scene: str, laps: int) -> None:
    """One mission of ``laps`` tours in this process; prints its figures as JSON."""
    cfg = RunConfig(scene=scene, mission=f"laps_{laps}", duration_s=400.0 * laps)
    r = pipeline.run(cfg)
    rss_mb = _peak_rss_mb()
    anon_mb, file_mb = _rss_now_mb()
    goals = sum(s.status == "reached" for s in r.goals)
    print(
        json.dumps(
            {
                "laps": laps,
                "sim_s": float(r.t[-1]),
                "online_s": r.online_wall_time_s,
                "whole_s": r.wall_time_s,
                "rss_mb": rss_mb,
                "anon_mb": anon_mb,
                "file_mb": file_mb,
                "goals": f"{goals}/{len(r.goals)}",
                "collisions": r.collisions,
            }
        )
    )


def _run_child(scene: Path, laps: int) -> dict:
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, __file__, "--child", str(scene), str(laps)],
        check=True,
        capture_output=True,
        text=True,
    )
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["process_s"] = time.perf_counter() - t0
    return res


def scaling() -> None:
    with tempfile.TemporaryDirectory() as d:
        scene = _scene_with_laps(Path(d))
        # The short missions in interleaved rounds, each lap count's fastest kept: this
        # machine's speed moves by 10-30 % over minutes, which one run each would measure.
        rounds = [[_run_child(scene, n) for n in LAPS] for _ in range(SCALING_ROUNDS)]
        rows = [min(runs, key=lambda r: r["online_s"]) for runs in zip(*rounds, strict=True)]
        rows.append(_run_child(scene, HOUR_LAPS))
    base = rows[0]["online_s"] / rows[0]["sim_s"]
    base_whole = rows[0]["whole_s"] / rows[0]["sim_s"]

    # The first tour includes the bootstrap (about 40 s of wall following, which costs less
    # per simulated second than the tour's goals and door passes); the laps after it do not.
    # The marginal cost of the laps beyond the first, against that of the second, shows
    # whether anything grows with the mission.
    def marginal(r):
        return (r["online_s"] - rows[0]["online_s"]) / (r["sim_s"] - rows[0]["sim_s"])

    print(
        "laps | simulated s | step loop s | per sim s vs 1 lap | marginal ms per sim s "
        "(vs lap 2) | whole run s | per sim s vs 1 lap | peak RSS MB | at the end: anon / "
        "file MB | goals | collisions"
    )
    for r in rows:
        m = (
            f"{1e3 * marginal(r):.2f} ({marginal(r) / marginal(rows[1]):.3f})"
            if r is not rows[0]
            else "-"
        )
        print(
            f"{r['laps']:>4} | {r['sim_s']:>11.1f} | {r['online_s']:>11.2f} | "
            f"{r['online_s'] / r['sim_s'] / base:>18.3f} | {m:>28} | {r['whole_s']:>11.2f} | "
            f"{r['whole_s'] / r['sim_s'] / base_whole:>18.3f} | {r['rss_mb']:>11.0f} | "
            f"{r['anon_mb']:>9.0f} / {r['file_mb']:<4.0f} | {r['goals']:>5} | {r['collisions']}"
        )
    short = [r for r in rows if r["laps"] in LAPS]
    linear = all(abs(r["online_s"] / r["sim_s"] / base - 1.0) <= 0.10 for r in short)
    hour = rows[-1]
    print(
        f"doubling and quadrupling the mission: time per simulated second within 10 % of the "
        f"single tour's: {verdict(linear)}; the {HOUR_LAPS}-tour mission "
        f"({hour['sim_s'] / 60:.0f} simulated minutes): "
        f"{hour['online_s'] / hour['sim_s'] / base:.3f} of the single tour's per simulated "
        f"second, its laps after the first "
        f"{marginal(hour) / marginal(rows[1]):.3f} of the second lap's; peak RSS "
        f"{hour['rss_mb']:.0f} MB, target < {TARGET_RSS_MB:.0f} for an hour: "
        f"{verdict(hour['rss_mb'] < TARGET_RSS_MB)} (at its end {hour['anon_mb']:.0f} MB "
        f"anonymous, {hour['file_mb']:.0f} MB of mapped files)"
    )


def main() -> None:
    print(machine_line())
    real_time()
    scaling()


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        child(sys.argv[2], int(sys.argv[3]))
    else:
        main()
