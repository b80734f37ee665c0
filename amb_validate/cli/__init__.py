"""Command-line interface: ``amb-validate`` (also ``python -m amb_validate``).

Thin by design: each command parses its options, calls the public API and turns the library's own
errors (:class:`amb_validate.errors.AmbValidateError`) into one clean line on stderr and exit code 2.
Anything else escaping is a bug and keeps its traceback.

One module per command (``info.py``, ``compare.py``, ...); each defines a click command and is
registered below with ``cli.add_command``.  Shared option parsers and the error handling live in
``_common.py``.
"""

from __future__ import annotations

import click

from amb_validate.cli._common import (
    EXIT_BAD_INPUT,
    EXIT_OK,
    EXIT_TOLERANCE_EXCEEDED,
    HELP_WIDTH,
    _OneLineUsageErrors,
    exit_interrupted,
    finished,
    install_signal_handlers,
)

__all__ = ["cli", "main", "EXIT_OK", "EXIT_TOLERANCE_EXCEEDED", "EXIT_BAD_INPUT"]


@click.group(cls=_OneLineUsageErrors,
             context_settings={"help_option_names": ["-h", "--help"], "max_content_width": HELP_WIDTH})
@click.version_option(package_name="amb_validate")
def cli():
    """Read AMB rig recordings, simulate the reference model and compare the two."""


def main(argv=None):
    """Entry point of the console script: a signal at any moment ends it with its one line and 130/143."""
    install_signal_handlers()
    try:
        cli.main(args=argv, prog_name="amb-validate")
    except KeyboardInterrupt as exc:  # in our own error handling, after the command
        exit_interrupted(exc)
    finally:
        finished()


def _register():
    from amb_validate.cli import (balance, calibrate, compare, identify, info, reproduce, rig, runup, sensitivity,
                                  simulate, stability, sweep, synth)

    for module in (info, compare, synth, simulate, rig, runup, sweep, identify, balance, calibrate, reproduce,
                   stability, sensitivity):
        cli.add_command(module.command)


_register()
