"""The README's Python snippets run, and what they and the README's prose say they give is what they give
(issue 26: the README promised a mean position of -5.32 µm where its own snippet gave -3.29 µm).

Reference: the README itself — each ``# -> TEXT`` comment of a ``python`` block must appear in what the
block prints, and the figures the prose quotes from the main job (``compare ... --sim``) must be the
ones the README's own ``compare_files`` call returns (rounded as the README writes them)."""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text(encoding="utf-8")


def python_blocks(text: str) -> list[str]:
    """The ```python blocks of a Markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def expected_lines(block: str) -> list[str]:
    """The ``# -> TEXT`` promises of a block."""
    return [m.strip() for m in re.findall(r"#\s*->\s*(.+)$", block, flags=re.M)]


@pytest.fixture(scope="module")
def readme_run(tmp_path_factory):
    """Every python block of the README run in order in one namespace, in a fresh folder holding only a
    link to the repository's data/ (so ``out/...`` lands there): (namespace, printed text per block)."""
    work = tmp_path_factory.mktemp("readme")
    (work / "data").symlink_to(REPO / "data", target_is_directory=True)
    here = os.getcwd()
    namespace: dict = {"__name__": "__readme__"}
    printed = []
    os.chdir(work)
    try:
        for block in python_blocks(README):
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                exec(compile(block, "README.md", "exec"), namespace)  # noqa: S102 - the README is the test
            printed.append(out.getvalue())
    finally:
        os.chdir(here)
        import matplotlib.pyplot as plt

        plt.close("all")
    return namespace, printed


def test_every_readme_snippet_prints_what_it_promises(readme_run):
    _ns, printed = readme_run
    blocks = python_blocks(README)
    assert blocks, "the README has no python block"
    assert any(expected_lines(b) for b in blocks), "no '# -> ' promise in the README's python blocks"
    for block, text in zip(blocks, printed):
        for line in expected_lines(block):
            assert line in text, f"README promises {line!r}; the snippet printed:\n{text[-2000:]}"


def _number(pattern: str) -> tuple[float, ...]:
    m = re.search(pattern, README.replace("\n", " "))
    assert m, f"README no longer says {pattern!r}"
    return tuple(float(g) for g in m.groups())


def test_the_figures_the_readme_quotes_from_the_main_job(readme_run):
    """The prose under "Two commands": 1X amplitude and phase, mean positions, raw p-p (the README's
    ``compare_files(..., simulate=True)``, the main job's numbers), and the eq. 5 mean-position gap."""
    import math

    import amb_validate as av

    cmp = readme_run[0]["cmp"]
    m, s = cmp.metrics["measured"], cmp.metrics["simulated"]
    a_meas, a_sim, lag = _number(r"\(([\d.]+) against ([\d.]+) µm 0-pk left x, phase lag ([\d.]+)° both\)")
    assert (round(m["amplitude_1x_m"]["left"]["x"] * 1e6, 2), round(s["amplitude_1x_m"]["left"]["x"] * 1e6, 2)) \
        == (a_meas, a_sim)
    assert round(math.degrees(m["phase_1x_rad"]["left"]["x"]), 1) == lag
    assert round(math.degrees(s["phase_1x_rad"]["left"]["x"]), 1) == lag
    (apart,) = _number(r"in mean position \(([\d.]+) µm apart\)")
    diffs = [abs(v) for p in cmp.differences["mean_position_difference_m"].values() for v in p.values()]
    assert round(max(diffs) * 1e6, 2) == apart
    p_meas, p_sim = _number(r"\(([\d.]+) against ([\d.]+) µm left x\) because")
    assert (round(m["ptp_m"]["left"]["x"] * 1e6, 2), round(s["ptp_m"]["left"]["x"] * 1e6, 2)) == (p_meas, p_sim)
    (gap,) = _number(r"the mean positions differ by ([\d.]+) µm")
    eq5 = av.compare_files(REPO / "data" / "recordings" / "rig12k_blocks.tdms", simulate=True,
                           model_options={"amb_force_law": "stiffness_damping"})
    diffs = [abs(v) for p in eq5.differences["mean_position_difference_m"].values() for v in p.values()]
    assert round(max(diffs) * 1e6, 2) == gap
