"""Size limits (amb_validate/limits.py): every size a user can type is bounded, a size *at* its limit allowed.

Reference: what a limit is, the largest size that runs (docs/limits.md's table of bounds); one above it is
refused in one line naming the environment variable that raises it.
"""

from __future__ import annotations

import pytest

from amb_validate.errors import InputError
from amb_validate.limits import LIMITS, check_size, env_name, limit


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_a_size_at_its_limit_runs_and_one_above_is_refused(name):
    bound = limit(name)
    assert check_size(name, bound, f"--{name} {bound}") == bound
    with pytest.raises(InputError, match=env_name(name)):
        check_size(name, bound + 1, f"--{name} {bound + 1}")


def test_the_environment_raises_a_limit(monkeypatch):
    monkeypatch.setenv(env_name("members"), "200000")
    assert check_size("members", 150_000, "--members 150000") == 150_000
    monkeypatch.setenv(env_name("members"), "0")
    with pytest.raises(InputError, match="must be at least 1"):
        limit("members")
