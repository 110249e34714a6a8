"""The gains study of the practical: the posture controller with gains that meet or break the
stability conditions, from many starts, on the P3-DX's kinematics (wheel limits, no noise, no
obstacles, true pose).

    python -m navigation.gains                  # the built-in study, scenarios/gains_study.yaml
    python -m navigation.gains my_study.yaml --out gains/

Per case: how many starts converge (rho < tol and |dtheta| < tol within the duration), the
time they take, the final errors, and in how many runs alpha leaves its interval I1 (I2 when
reversing), i.e. the robot would have to change its driving direction (the strong condition
says never; the law keeps the direction it started with). The law runs alone: no turn in
place, which would otherwise finish the heading for gains that cannot. Writes ``gains.md``
(table), ``gains.csv`` (one row per start) and ``gains.png`` (trajectories, one panel per
case).
"""

from __future__ import annotations

import csv
import io
import math
import sys
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from pydantic import Field, ValidationError

from navigation.kinematics import body_twist, wheel_command
from navigation.posture import PostureConfig, PostureController, PostureGains
from sim.cli import OneLineParser, fail, markdown_table
from sim.robot import RobotSpec
from sim.scene import SceneError, format_validation_error, read_yaml
from sim.strict import StrictModel


class Pose(StrictModel):
    x: float
    y: float
    yaw_deg: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, math.radians(self.yaw_deg)])


class Ring(StrictModel):
    n: int = Field(16, ge=0)
    radius_m: float = Field(1.0, gt=0)
    yaw_deg: float = 0.0


class RandomStarts(StrictModel):
    n: int = Field(48, ge=0)
    seed: int = Field(0, ge=0)
    min_m: float = Field(1.0, gt=0)
    max_m: float = Field(3.0, gt=0)


class Starts(StrictModel):
    ring: Ring = Ring()
    random: RandomStarts = RandomStarts()


class Case(StrictModel):
    name: str
    description: str = ""
    gains: PostureGains


class Study(StrictModel):
    goal: Pose = Pose(x=0.0, y=0.0)
    starts: Starts = Starts()
    controller: PostureConfig = PostureConfig(v_max_m_s=0.5, omega_max_rad_s=1.5)
    duration_s: float = Field(30.0, gt=0)
    dt_s: float = Field(0.05, gt=0)
    cases: list[Case] = Field(min_length=1)


def builtin_study_path() -> Path:
    return Path(str(resources.files("navigation") / "scenarios" / "gains_study.yaml"))


def load_study(path: Path) -> Study:
    data = read_yaml(path, "gains study")
    try:
        return Study.model_validate(data)
    except ValidationError as e:
        raise SceneError(format_validation_error(str(path), e)) from None


def start_poses(study: Study) -> np.ndarray:
    """The starts (N, 3), around the goal: the ring, then the seeded random ones."""
    g = study.goal.as_array()
    ring = study.starts.ring
    a = np.linspace(0, 2 * math.pi, ring.n, endpoint=False)
    out = [
        np.column_stack(
            [
                g[0] + ring.radius_m * np.cos(a),
                g[1] + ring.radius_m * np.sin(a),
                np.full(ring.n, math.radians(ring.yaw_deg)),
            ]
        )
    ]
    r = study.starts.random
    rng = np.random.default_rng(r.seed)
    d = rng.uniform(r.min_m, r.max_m, r.n)
    b = rng.uniform(-math.pi, math.pi, r.n)
    th = rng.uniform(-math.pi, math.pi, r.n)
    out.append(np.column_stack([g[0] + d * np.cos(b), g[1] + d * np.sin(b), th]))
    return np.vstack(out)


@dataclass(frozen=True)
class Trial:
    start: np.ndarray
    converged: bool
    time_s: float  # to convergence (NaN if it did not)
    final_rho_m: float
    final_dtheta_deg: float
    reversals: int  # changes of the driving direction
    alpha_exits: int  # times alpha left its interval I1 (or I2 when reversing)
    path: np.ndarray  # (K, 3)


def simulate(
    gains: PostureGains,
    start: np.ndarray,
    goal: np.ndarray,
    cfg: PostureConfig,
    robot: RobotSpec,
    duration_s: float,
    dt: float,
) -> Trial:
    """One start: the closed loop on the robot's kinematics (wheel limits), integrated at the
    axle centre as the simulator does."""
    law = cfg.model_copy(update={"gains": gains, "turn_in_place": False})
    ctl = PostureController(law, robot.axle_offset_m)
    ctl.set_goal(goal)
    d = robot.axle_offset_m
    p = np.asarray(start, dtype=float).copy()
    path = [p.copy()]
    last, reversals, exits, t = 0, 0, 0, 0.0
    out = ctl(p)
    outside = abs(out.alpha) > math.pi / 2
    while not out.reached and t < duration_s:
        wheels = wheel_command(out.v, out.omega, robot)
        v, w = body_twist(wheels, robot)
        if abs(v) > 1e-6:
            s = 1 if v > 0 else -1
            reversals += last != 0 and s != last
            last = s
        ax, ay = p[0] + d * math.cos(p[2]), p[1] + d * math.sin(p[2])
        mid = p[2] + 0.5 * w * dt
        ax, ay = ax + v * dt * math.cos(mid), ay + v * dt * math.sin(mid)
        th = p[2] + w * dt
        p = np.array(
            [ax - d * math.cos(th), ay - d * math.sin(th), math.remainder(th, 2 * math.pi)]
        )
        path.append(p.copy())
        t += dt
        if not np.all(np.isfinite(p)) or math.hypot(p[0] - goal[0], p[1] - goal[1]) > 100:
            break  # diverged
        out = ctl(p)
        now_outside = abs(out.alpha) > math.pi / 2
        exits += now_outside and not outside
        outside = now_outside
    rho = math.hypot(p[0] - goal[0], p[1] - goal[1])
    dth = math.degrees(abs(math.remainder(p[2] - goal[2], 2 * math.pi)))
    return Trial(
        start,
        out.reached,
        t if out.reached else math.nan,
        rho,
        dth,
        reversals,
        exits,
        np.array(path),
    )


def run_study(study: Study, robot: RobotSpec | None = None) -> dict[str, list[Trial]]:
    robot = robot or RobotSpec()
    goal = study.goal.as_array()
    starts = start_poses(study)
    return {
        c.name: [
            simulate(c.gains, s, goal, study.controller, robot, study.duration_s, study.dt_s)
            for s in starts
        ]
        for c in study.cases
    }


def summary_rows(study: Study, results: dict[str, list[Trial]]) -> list[dict]:
    rows = []
    for case in study.cases:
        trials = results[case.name]
        rep = case.gains.stability()
        times = np.array([t.time_s for t in trials if t.converged])
        rows.append(
            {
                "case": case.name,
                "k_rho": case.gains.k_rho,
                "k_alpha": case.gains.k_alpha,
                "k_beta": case.gains.k_beta,
                "locally_stable": rep.locally_stable,
                "strong_margin": rep.strong_margin,
                "converged": sum(t.converged for t in trials),
                "starts": len(trials),
                "time_median_s": float(np.median(times)) if len(times) else math.nan,
                "time_max_s": float(np.max(times)) if len(times) else math.nan,
                "final_rho_median_m": float(np.median([t.final_rho_m for t in trials])),
                "final_dtheta_median_deg": float(np.median([t.final_dtheta_deg for t in trials])),
                "runs_with_reversal": sum(t.reversals > 0 for t in trials),
                "runs_alpha_left_interval": sum(t.alpha_exits > 0 for t in trials),
                "description": case.description,
            }
        )
    return rows


def markdown(rows: list[dict]) -> str:
    header = [
        "case",
        "k_rho, k_alpha, k_beta",
        "locally stable",
        "strong margin",
        "converged",
        "time median / max [s]",
        "final rho median [m]",
        "final dtheta median [deg]",
        "runs where alpha leaves its interval",
    ]
    return (
        markdown_table(
            header,
            [
                [
                    r["case"],
                    f"{r['k_rho']:g}, {r['k_alpha']:g}, {r['k_beta']:g}",
                    "yes" if r["locally_stable"] else "no",
                    f"{r['strong_margin']:+.2f}",
                    f"{r['converged']}/{r['starts']}",
                    f"{r['time_median_s']:.2f} / {r['time_max_s']:.2f}",
                    f"{r['final_rho_median_m']:.3g}",
                    f"{r['final_dtheta_median_deg']:.3g}",
                    r["runs_alpha_left_interval"],
                ]
                for r in rows
            ],
        )
        + "\n"
    )


def figure(study: Study, results: dict[str, list[Trial]]):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(study.cases)
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.4), squeeze=False)
    g = study.goal.as_array()
    ring = study.starts.ring.n
    for ax, case in zip(axes[0], study.cases, strict=True):
        for trial in results[case.name][:ring]:  # the ring: the book's figure
            colour = "tab:green" if trial.converged else "tab:red"
            ax.plot(*trial.path[:, :2].T, color=colour, lw=0.8)
            ax.plot(*trial.start[:2], "o", ms=2.5, color="0.3")
        ax.arrow(g[0], g[1], 0.25 * math.cos(g[2]), 0.25 * math.sin(g[2]), width=0.01, color="k")
        rep = case.gains.stability()
        ax.set_title(
            f"case {case.name}: k = ({case.gains.k_rho:g}, {case.gains.k_alpha:g}, "
            f"{case.gains.k_beta:g})\nstrong margin {rep.strong_margin:+.2f}",
            fontsize=9,
        )
        r = 1.6 * study.starts.ring.radius_m
        ax.set_xlim(g[0] - r, g[0] + r)
        ax.set_ylim(g[1] - r, g[1] + r)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("y [m]")
    fig.suptitle("Posture control from 16 starts 1 m from the goal (green: converged)", fontsize=10)
    return fig


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m navigation.gains", description=__doc__.split("\n\n")[0])
    p.add_argument("study", nargs="?", type=Path, help="study YAML (default: the built-in one)")
    p.add_argument("--out", type=Path, help="write gains.md, gains.csv and gains.png here")
    args = p.parse_args(argv)
    try:
        study = load_study(args.study or builtin_study_path())
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
    except SceneError as e:
        return fail(str(e))
    except OSError as e:
        return fail(f"--out {args.out}: {e.strerror}")
    results = run_study(study)
    rows = summary_rows(study, results)
    table = markdown(rows)
    print(table, end="")
    if args.out is not None:
        from slam.files import atomic_write_bytes, atomic_write_text

        atomic_write_text(args.out / "gains.md", table)
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(
            [
                "case",
                "x0",
                "y0",
                "theta0_deg",
                "converged",
                "time_s",
                "final_rho_m",
                "final_dtheta_deg",
                "reversals",
            ]
        )
        for case, trials in results.items():
            for t in trials:
                w.writerow(
                    [
                        case,
                        f"{t.start[0]:.4f}",
                        f"{t.start[1]:.4f}",
                        f"{math.degrees(t.start[2]):.2f}",
                        t.converged,
                        f"{t.time_s:.3f}",
                        f"{t.final_rho_m:.5f}",
                        f"{t.final_dtheta_deg:.4f}",
                        t.reversals,
                    ]
                )
        atomic_write_text(args.out / "gains.csv", buf.getvalue())
        fig = figure(study, results)
        png = io.BytesIO()
        fig.savefig(png, format="png", dpi=120, bbox_inches="tight")
        atomic_write_bytes(args.out / "gains.png", png.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
