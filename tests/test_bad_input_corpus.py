"""Bad inputs across the command lines that the per-module tests do not already cover:
unreadable or binary files, output paths that cannot be written, truncated map files and a
recording given to the evaluator, bad scenario files, out-of-range ports. Every case ends with
exit code 2, one line on stderr naming the file or field, no traceback, and every file that
existed before is unchanged. (The corpus as a whole: these plus the scene, config, argument,
run-folder, sweep and map-file cases of tests/sim/test_scene.py, tests/slam/test_run.py,
test_evaluate.py, test_sweep.py and test_mapio.py.)"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest


def _cli(module: str, *args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", module, *map(str, args)], capture_output=True, text=True, cwd=cwd
    )


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus") / "run"
    proc = _cli("slam.run", "--scene", "small_room", "--duration", "20", "--out", out, "-q")
    assert proc.returncode == 0, proc.stderr
    return out


def _snapshot(root: Path) -> dict[Path, bytes | None]:
    """Every path below ``root``, with the content of the files (None for folders)."""
    return {p: p.read_bytes() if p.is_file() else None for p in sorted(root.rglob("*"))}


def _case_config_is_a_folder(tmp):
    (tmp / "cfg").mkdir()
    return "slam.run", ["--config", tmp / "cfg", "--out", tmp / "o"], "cfg"


def _case_config_is_binary(tmp):
    (tmp / "cfg.yaml").write_bytes(b"\xff\xfe\x00binary\x00")
    return "slam.run", ["--config", tmp / "cfg.yaml", "--out", tmp / "o"], "cfg.yaml"


def _case_relocalisation_without_its_divergence_window(tmp):
    (tmp / "cfg.yaml").write_text("localisation:\n  relocalise_heading: true\n")
    return (
        "slam.run",
        ["--config", tmp / "cfg.yaml", "--out", tmp / "o"],
        "relocalise_heading needs divergence_fresh_readings",
    )


def _case_out_is_a_file(tmp):
    (tmp / "taken").write_text("keep me\n")
    return (
        "slam.run",
        ["--scene", "small_room", "--out", tmp / "taken"],
        "exists and is not a folder",
    )


def _case_out_below_a_file(tmp):
    (tmp / "taken").write_text("keep me\n")
    return "slam.run", ["--scene", "small_room", "--out", tmp / "taken" / "run"], "cannot create"


def _case_port_out_of_range(tmp):
    return (
        "slam.run",
        ["--backend", "coppeliasim", "--port", "70000", "--out", tmp / "o"],
        "coppelia.port",
    )


def _case_scene_is_a_folder(tmp):
    (tmp / "scene.yaml").mkdir()
    return "sim", ["check", tmp / "scene.yaml"], "scene.yaml"


def _case_render_to_a_folder_that_is_a_file(tmp):
    (tmp / "taken").write_text("keep me\n")
    return "sim", ["render", "small_room", tmp / "taken" / "top.png"], "top.png"


def _case_gains_study_unknown_key(tmp):
    (tmp / "study.yaml").write_text("casez: []\n")
    return "navigation.gains", [tmp / "study.yaml", "--out", tmp / "o"], "study.yaml"


def _case_gains_study_missing(tmp):
    return "navigation.gains", [tmp / "nope.yaml", "--out", tmp / "o"], "nope.yaml"


def _case_evaluator_given_a_recording(tmp, run_folder):
    rrd = tmp / "run.rrd"
    rrd.write_bytes((run_folder / "run.rrd").read_bytes()[:1000])  # truncated
    return "slam.evaluate", [rrd, "--out", tmp / "o"], "run.rrd"


def _evaluate_with(tmp, run_folder, name: str, content: bytes):
    """The evaluator on a copy of the run folder whose file ``name`` holds ``content``."""
    folder = tmp / "run"
    shutil.copytree(run_folder, folder)
    (folder / name).write_bytes(content)
    return "slam.evaluate", [folder, "--out", tmp / "o"], name


def _case_truncated_logodds(tmp, run_folder):
    data = (run_folder / "logodds.npy").read_bytes()
    return _evaluate_with(tmp, run_folder, "logodds.npy", data[: len(data) // 2])


def _case_truncated_map_yaml(tmp, run_folder):
    return _evaluate_with(
        tmp, run_folder, "map.yaml", b"image: map.pgm\nresolution: 0.05\norigin: [0.0, "
    )


def _case_truncated_map_pgm(tmp, run_folder):
    return _evaluate_with(tmp, run_folder, "map.pgm", (run_folder / "map.pgm").read_bytes()[:20])


def _case_truncated_covariances(tmp, run_folder):
    return _evaluate_with(
        tmp, run_folder, "ekf_cov.npy", (run_folder / "ekf_cov.npy").read_bytes()[:200]
    )


CASES = [
    _case_config_is_a_folder,
    _case_config_is_binary,
    _case_relocalisation_without_its_divergence_window,
    _case_out_is_a_file,
    _case_out_below_a_file,
    _case_port_out_of_range,
    _case_scene_is_a_folder,
    _case_render_to_a_folder_that_is_a_file,
    _case_gains_study_unknown_key,
    _case_gains_study_missing,
    _case_evaluator_given_a_recording,
    _case_truncated_logodds,
    _case_truncated_map_yaml,
    _case_truncated_map_pgm,
    _case_truncated_covariances,
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.__name__.removeprefix("_case_"))
def test_bad_input_gives_one_line_exit_2_and_damages_nothing(case, tmp_path, run_folder):
    needs_run = "run_folder" in case.__code__.co_varnames[: case.__code__.co_argcount]
    module, args, names = case(tmp_path, run_folder) if needs_run else case(tmp_path)
    before = _snapshot(tmp_path)
    proc = _cli(module, *args)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert names in lines[0], lines[0]
    assert _snapshot(tmp_path) == before  # nothing written, nothing changed
