"""The notebooks are jupytext pairs: each .ipynb holds exactly the cells of its .py (no
outputs), so that what `make test` executes is what is reviewed."""

from __future__ import annotations

from pathlib import Path

import jupytext
import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
PAIRS = sorted(NOTEBOOKS.glob("*.py"))


def test_the_three_notebooks_are_there():
    assert {p.stem for p in PAIRS} == {"line_fitting", "gains_study", "evaluate_run"}


@pytest.mark.parametrize("py", PAIRS, ids=lambda p: p.stem)
def test_each_pair_is_in_sync(py):
    ipynb = py.with_suffix(".ipynb")
    assert ipynb.exists(), f"{ipynb.name} missing: run jupytext --sync {py.name}"
    a = jupytext.read(py)
    b = jupytext.read(ipynb)
    cells_a = [(c.cell_type, c.source.strip()) for c in a.cells]
    cells_b = [(c.cell_type, c.source.strip()) for c in b.cells]
    assert cells_a == cells_b, f"{py.name} and {ipynb.name} differ: run jupytext --sync"
    assert all(not c.get("outputs") for c in b.cells if c.cell_type == "code")
