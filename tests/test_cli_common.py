"""The shared CLI plumbing (cli/_common.py): click's own usage errors in the project's one-line form."""

from __future__ import annotations

import pytest

from helpers import assert_one_error_line, run_cli  # tests/helpers.py


@pytest.mark.parametrize("args, fragment", [
    (["simulate", "--rpm", "abc", "--out", "x.nc"], "'--rpm'"),
    (["info", "--bogus", "x.tdms"], "--bogus"),
    (["info"], "Missing argument 'FILE'"),
    (["frobnicate"], "frobnicate"),
])
def test_click_usage_errors_are_one_line(args, fragment):
    # click printed three lines (Usage:, Try ..., Error: ...)
    code, output, exc = run_cli(*args)
    assert_one_error_line(code, output, exc, fragment)
    assert len(output.strip().splitlines()) == 1, output
