"""The gains study: what each case of the practical does, measured on the P3-DX's kinematics."""

from __future__ import annotations

import subprocess
import sys

from navigation.gains import builtin_study_path, load_study, run_study, summary_rows


def test_the_three_cases_behave_as_the_conditions_say():
    study = load_study(builtin_study_path())
    rows = {r["case"]: r for r in summary_rows(study, run_study(study))}
    a, b, c, c2 = rows["A"], rows["B"], rows["C"], rows["C'"]
    n = a["starts"]
    assert n == 64
    # A: every condition holds; every start converges, alpha never leaves its interval.
    assert a["locally_stable"] and a["strong_margin"] > 0
    assert a["converged"] == n and a["runs_alpha_left_interval"] == 0
    assert a["time_max_s"] < 12.0 and a["final_rho_median_m"] < 0.01
    # B: locally stable, strong condition violated: converges, but slower, and alpha can
    # leave its interval (the robot would have to turn round).
    assert b["locally_stable"] and b["strong_margin"] < 0
    assert b["converged"] == n and b["time_max_s"] > a["time_max_s"]
    assert b["runs_alpha_left_interval"] >= 1
    # C (k_beta > 0): unstable; the heading is never fixed.
    assert not c["locally_stable"] and c["converged"] <= n // 10
    assert c["final_dtheta_median_deg"] > 90
    # C' (k_alpha < k_rho): unstable; alpha leaves its interval in most runs.
    assert not c2["locally_stable"] and c2["runs_alpha_left_interval"] > n // 2
    assert c2["converged"] < n


def test_the_cli_writes_the_table_and_the_figure(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "navigation.gains", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "| A | 3, 8, -1.5 | yes |" in (tmp_path / "gains.md").read_text()
    assert len((tmp_path / "gains.csv").read_text().splitlines()) == 1 + 4 * 64
    assert (tmp_path / "gains.png").read_bytes().startswith(b"\x89PNG")


def test_a_bad_study_file_gives_one_line(tmp_path):
    bad = tmp_path / "study.yaml"
    bad.write_text("cases:\n  - name: X\n    gains: {k_rho: 3, k_alpha: 8, k_beta: 1.5}\n")
    proc = subprocess.run(
        [sys.executable, "-m", "navigation.gains", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "not stable" in proc.stderr and str(bad) in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
