"""The shared CLI plumbing (cli/_common.py): click's own usage errors in the project's one-line form."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from amb_validate.cli import cli


def run_cli(*args):
    result = CliRunner().invoke(cli, list(map(str, args)))
    return result.exit_code, result.output, result.exception


def assert_one_error_line(code, output, exception, *fragments):
    assert code == 2, output
    assert isinstance(exception, SystemExit), f"not a clean exit: {exception!r}"
    errors = [line for line in output.splitlines() if line.startswith("amb-validate: error:")]
    assert len(errors) == 1, output
    assert "Traceback" not in output
    for fragment in fragments:
        assert fragment in errors[0], errors[0]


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
