"""Every notebook in notebooks/ runs from a clean kernel (nbclient), shows the figures it draws, and is
committed without outputs.

Reference for the figure check: what Jupyter and ``nbconvert --to html`` render as a picture is an
``image/png`` (or ``image/svg+xml``) output of the cell; a figure that reached the notebook only as
``text/plain`` (``<Figure size 1200x380 with 2 Axes>``, issue 14 A) is no picture.  A *figure cell* is a
code cell whose source draws one: it calls a plotting function or method (``plot_*(``, ``.plot(``,
``.figures(``, ``new_figure(``) or is tagged ``figure`` in its metadata; each must hold at least one image.
"""

from __future__ import annotations

import functools
import json
import re
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
IMAGE_TYPES = ("image/png", "image/svg+xml")
_DRAWS = re.compile(r"(\bplot_\w+\(|\.plot\(|\.figures\(|\bnew_figure\()")


def figure_cells(cells) -> list:
    """Indices of the code cells that draw a figure (module docstring)."""
    return [i for i, c in enumerate(cells) if c.get("cell_type") == "code"
            and ("figure" in (c.get("metadata", {}).get("tags") or []) or _DRAWS.search("".join(c.get("source", ""))))]


def images_in(cell) -> int:
    return sum(t in o.get("data", {}) for o in cell.get("outputs", []) for t in IMAGE_TYPES)


@functools.cache
def _executed(path: Path):
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}},
                            extra_arguments=["--HistoryManager.enabled=False"])
    client.execute()  # raises CellExecutionError naming the cell on any error
    return nb


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_is_committed_without_outputs(path):
    cells = json.loads(path.read_text())["cells"]
    assert not [c for c in cells if c.get("cell_type") == "code" and (c.get("outputs") or c.get("execution_count"))]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_committed_cell_has_an_id(path):
    """nbformat 4.5 requires a cell id (the reader adds missing ones and warns MissingIDFieldWarning into
    the test output, issue 14 F). Reference: the committed JSON itself, not what the reader repairs."""
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert (doc["nbformat"], doc["nbformat_minor"]) >= (4, 5)
    assert [i for i, c in enumerate(doc["cells"]) if not c.get("id")] == []


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_draws_figures(path):
    """Every notebook shows at least one figure (so the image check below cannot pass on nothing)."""
    assert figure_cells(json.loads(path.read_text())["cells"])


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_from_a_clean_kernel(path):
    nb = _executed(path)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_figure_cell_shows_an_image(path):
    nb = _executed(path)
    missing = [i for i in figure_cells(nb.cells) if images_in(nb.cells[i]) < 1]
    assert not missing, f"{path.name}: figure cells without an image output: {missing}"


def test_a_package_figure_displays_as_png_without_pyplot():
    """The mechanism behind the notebook check, in-process: IPython's display formatter (the one Jupyter
    uses) turns a package figure into image/png without pyplot or %matplotlib inline; a plain
    matplotlib Figure gives text only (the bug)."""
    from IPython.core.formatters import DisplayFormatter
    from matplotlib.figure import Figure

    from amb_validate.plot import Figures, figure_png, new_figure

    fig, ax = new_figure()
    ax[0, 0].plot([0, 1], [1, 0])
    data, _ = DisplayFormatter().format(fig)
    assert data["image/png"][:8] == b"\x89PNG\r\n\x1a\n"
    assert data["image/png"] == figure_png(fig)
    plain, _ = DisplayFormatter().format(Figure())
    assert "image/png" not in plain            # what the notebooks showed before
    assert isinstance(Figures(a=fig), dict) and hasattr(Figures, "_ipython_display_")
