"""The notebooks are jupytext pairs kept as their ``.py`` (percent format) side: `make test`
writes the ``.ipynb`` side from it and executes that, so what runs is what is reviewed."""

from __future__ import annotations

from pathlib import Path

import jupytext
import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
PAIRS = sorted(NOTEBOOKS.glob("*.py"))


def test_the_three_notebooks_are_there():
    assert {p.stem for p in PAIRS} == {"line_fitting", "gains_study", "evaluate_run"}


@pytest.mark.parametrize("py", PAIRS, ids=lambda p: p.stem)
def test_each_is_a_paired_percent_notebook(py):
    nb = jupytext.read(py)
    assert nb.metadata["jupytext"]["formats"] == "ipynb,py:percent"
    kinds = [c.cell_type for c in nb.cells]
    assert kinds[0] == "markdown" and kinds.count("code") >= 3
    ipynb = py.with_suffix(".ipynb")
    if ipynb.exists():  # written by make test, or by Jupyter: the same cells
        other = jupytext.read(ipynb)
        assert [c.source.strip() for c in other.cells] == [c.source.strip() for c in nb.cells], (
            f"{ipynb.name} is older than {py.name}: run jupytext --sync {py.name}"
        )
