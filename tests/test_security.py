"""No unsafe deserialisation or evaluation in the sources, and servers on loopback only."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(
    p
    for d in ("sim", "navigation", "slam", "benchmarks", "notebooks")
    for p in (ROOT / d).glob("**/*.py")
    if ".peers" not in p.parts  # the peers' benchmark-only environment
)
FORBIDDEN = {
    r"\bimport pickle\b|\bpickle\.load": "pickle",
    r"(?<![.\w])eval\(|(?<![.\w])exec\(": "eval/exec",
    r"yaml\.load\(|yaml\.unsafe_load|yaml\.full_load": "yaml.load (use safe_load)",
    r"allow_pickle\s*=\s*True": "np.load with pickles",
    r"shell\s*=\s*True": "a shell",
}


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_unsafe_calls(path):
    text = path.read_text(encoding="utf-8")
    for pattern, what in FORBIDDEN.items():
        assert not re.search(pattern, text), f"{path.name} uses {what}"


def test_the_fake_coppeliasim_listens_on_loopback_only():
    """(The Dask LocalCluster's sockets are checked in tests/slam/test_evaluate.py.)"""
    zmq = pytest.importorskip("zmq")
    from sim.coppelia_fake import FakeCoppelia

    server = FakeCoppelia(lambda: None)
    try:
        endpoint = server._sock.getsockopt(zmq.LAST_ENDPOINT).decode()
        assert endpoint == f"tcp://127.0.0.1:{server.port}"
    finally:
        server.close()
