"""The notebooks: jupytext sources paired with their ``.ipynb``; they are executed once, by the docs build (tests/docs/test_site.py)."""

import jupytext
import nbformat
from helpers import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.py"))


def test_each_notebook_is_paired_with_its_jupytext_source_and_stored_without_outputs():
    """The ``py:percent`` file is the source of truth; the ``.ipynb`` beside it must hold the same cells, without outputs."""
    assert [p.stem for p in NOTEBOOKS] == [p.stem for p in sorted((ROOT / "notebooks").glob("*.ipynb"))]
    for path in NOTEBOOKS:
        source = jupytext.read(path)
        stored = nbformat.read(path.with_suffix(".ipynb"), as_version=4)
        pairs = list(zip([(c.cell_type, c.source) for c in source.cells], [(c.cell_type, c.source) for c in stored.cells]))
        assert len(source.cells) == len(stored.cells) and all(a == b for a, b in pairs), (
            f"{path.name} and its .ipynb differ: run jupytext --sync {path.relative_to(ROOT)}"
        )
        assert all(not c.get("outputs") for c in stored.cells if c.cell_type == "code"), f"store {path.stem}.ipynb without outputs"
        assert sum(c.cell_type == "markdown" for c in source.cells) >= 3, f"{path.name} explains itself in prose"


def test_there_is_a_quickstart():
    assert any(p.name == "01_quickstart.py" for p in NOTEBOOKS) and len(NOTEBOOKS) == 7
