"""Atomic writes (amb_validate/_atomic.py): errors name the target, no temporary file is left behind."""

from __future__ import annotations

import pytest

from amb_validate.errors import InputError


def test_output_file_name_taken_by_a_directory_names_the_target(tmp_path):
    # the error used to name the temporary file (".report.html.0oecpzvs.tmp: Is a directory")
    from amb_validate._atomic import write_atomic

    target = tmp_path / "report.html"
    target.mkdir()
    with pytest.raises(InputError, match=r"report\.html: is a directory"):
        write_atomic(target, "x")
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]  # no temporary file left behind
