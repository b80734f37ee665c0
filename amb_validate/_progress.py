"""The progress bar of a command's few long steps (reading, simulating, writing ...), on stderr."""

from __future__ import annotations

import contextlib
import sys


class Steps:
    """Names the step under way on the bar (:meth:`start`) and counts it when it is done (:meth:`done`)."""

    def __init__(self, bar):
        self._bar = bar

    def start(self, what: str) -> None:
        self._bar.set_postfix_str(what)
        self._bar.update(0)

    def done(self) -> None:
        self._bar.update(1)


@contextlib.contextmanager
def step_bar(total: int, desc: str, progress: bool | None = None):
    """A tqdm bar of ``total`` steps on stderr, yielding :class:`Steps`; ``progress`` None shows it when
    stderr is a terminal (tqdm's ``disable=None``), True always, False never."""
    from tqdm import tqdm

    with tqdm(total=total, desc=desc, unit="step", file=sys.stderr, leave=False,
              disable=None if progress is None else not progress) as bar:
        yield Steps(bar)
