"""Command-line interface: ``amb-validate`` (also ``python -m amb_validate``).

Thin by design: each command parses its options, calls the public API and turns the library's own
errors (:class:`amb_validate.errors.AmbValidateError`) into one clean line on stderr and exit code 2.
Anything else escaping is a bug and keeps its traceback.
"""

from __future__ import annotations

import functools
import sys
import warnings

import click

from amb_validate.errors import AmbValidateError, AmbValidateWarning

EXIT_OK = 0
EXIT_TOLERANCE_EXCEEDED = 1
EXIT_BAD_INPUT = 2


def _clean_errors(func):
    """Run a command body; library errors become ``amb-validate: error: ...`` and exit 2."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings():
            warnings.simplefilter("always", AmbValidateWarning)
            warnings.showwarning = _show_warning
            try:
                return func(*args, **kwargs)
            except AmbValidateError as exc:
                click.echo(f"amb-validate: error: {exc}", err=True)
                sys.exit(EXIT_BAD_INPUT)
            except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
                click.echo(f"amb-validate: error: {exc.filename or ''}: {exc.strerror}", err=True)
                sys.exit(EXIT_BAD_INPUT)

    return wrapper


def _show_warning(message, category, filename, lineno, file=None, line=None):
    click.echo(f"amb-validate: warning: {message}", err=True)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="amb_validate")
def cli():
    """Read AMB rig recordings, simulate the reference model and compare the two."""


def main(argv=None):
    """Entry point of the console script."""
    cli.main(args=argv, prog_name="amb-validate")


# --- commands -------------------------------------------------------------------------------
# Each command: @cli.command(...) + @_clean_errors, options parsed here, work done by the library.
# (Edit only your own command's block; add new ones above the END marker with str_replace.)

# --- END of commands ---
