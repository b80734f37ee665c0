"""Shared pieces of the command-line interface: error handling, exit codes, option parsers.

Every command module imports from here; nothing here computes a result (that is the library's job).
"""

from __future__ import annotations

import functools
import signal
import sys
import threading
import warnings

import click

from amb_validate._atomic import release_claims, shown
from amb_validate.errors import AmbValidateError, AmbValidateWarning

EXIT_OK = 0
EXIT_TOLERANCE_EXCEEDED = 1
EXIT_BAD_INPUT = 2
#: exit status after Ctrl-C / SIGINT and after SIGTERM (128 + signal number, as a shell reports a process
#: killed by it): every command, whatever it was doing
EXIT_INTERRUPTED = 128 + signal.SIGINT
EXIT_TERMINATED = 128 + signal.SIGTERM
#: --help text is wrapped to at most this many columns (a test checks every command)
HELP_WIDTH = 100


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C, so that every ``finally`` runs (temporary files
    and folders of the atomic writers are removed) before the process ends."""


#: set once the command has returned: a signal then ends the process at once (its outputs are complete)
_FINISHED = {"done": False}

#: the one line a signal ends a command with (the files: atomic writers leave whole outputs or none)
SIGNAL_MESSAGES = {signal.SIGINT: "interrupted (Ctrl-C); no partial output left",
                   signal.SIGTERM: "terminated (SIGTERM); no partial output left"}


def _signal_of(interrupt: BaseException) -> int:
    return signal.SIGTERM if isinstance(interrupt, Terminated) else signal.SIGINT


def exit_interrupted(interrupt: BaseException, message: str | None = None):
    """End the command after a signal: its one line on stderr, exit 130 (SIGINT) or 143 (SIGTERM)."""
    signum = _signal_of(interrupt)
    click.echo(f"amb-validate: {message or SIGNAL_MESSAGES[signum]}", err=True)
    sys.exit(128 + signum)


def _exit_now(signum: int) -> None:
    """A signal after the command returned (exit handlers, the interpreter's teardown): the outputs are
    written and whole; say so and end with the signal's code (raising here would land in an exit
    handler, which Python ignores: the run then exited 0)."""
    import os

    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed stream: nothing more to say
            pass
    try:
        os.write(2, f"amb-validate: {SIGNAL_MESSAGES.get(signum, 'signal')} (it came after the command had "
                    "finished)\n".encode())
    except OSError:
        pass
    os._exit(128 + signum)


def _on_signal(signum, frame):
    """SIGTERM -> :class:`Terminated`, SIGINT -> KeyboardInterrupt; held while an atomic write must not be
    cut (:func:`amb_validate._atomic.hold_signals`), raised again when it ends; after the command, the
    end at once (:func:`_exit_now`)."""
    from amb_validate import _atomic

    if _FINISHED["done"]:
        _exit_now(signum)
    if _atomic.signals_held():
        _atomic.hold_signal(signum)
        return
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _redeliver_swallowed_interrupt(unraisable) -> None:
    """``sys.unraisablehook``: an interrupt raised while Python ran a finaliser or a weakref callback
    (``Exception ignored in: <WeakKeyDictionary ...>``) is swallowed there, and the run went on; deliver
    the signal again from a helper thread a moment later, so that it reaches the main program once the
    callback has returned (delivered at once, it would land in this hook and be swallowed again)."""
    import _thread

    exc = unraisable.exc_value
    if isinstance(exc, KeyboardInterrupt):
        signum = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        if _FINISHED["done"] or sys.is_finalizing():  # an exit handler: no main program left to deliver to
            _exit_now(signum)
        timer = threading.Timer(0.01, _thread.interrupt_main, args=(signum,))
        timer.daemon = True
        timer.start()
        return
    sys.__unraisablehook__(unraisable)


def install_signal_handlers() -> None:
    """Handle SIGTERM as Ctrl-C (the default action kills the process at once and leaves temporary
    files behind), never lose either to a finaliser, and hold both while an output file is renamed or
    a netCDF file written.  Only the console entry point calls this: a library does not take over signals."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_signal)
        signal.signal(signal.SIGINT, _on_signal)
        sys.unraisablehook = _redeliver_swallowed_interrupt


def _clean_errors(func):
    """Run a command body; library errors become ``amb-validate: error: ...`` and exit 2; a signal (or an
    error a signal caused) its one line and exit 130 / 143 (:func:`exit_interrupted`)."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with warnings.catch_warnings():
            warnings.simplefilter("always", AmbValidateWarning)
            warnings.showwarning = _show_warning
            try:
                return _run_reporting_errors(func, args, kwargs)
            except KeyboardInterrupt as exc:
                exit_interrupted(exc)
            finally:
                release_claims()  # the command's outputs are written (or not): other runs may take them

    return wrapper


def _run_reporting_errors(func, args, kwargs):
    try:
        return func(*args, **kwargs)
    except (AmbValidateError, OSError) as exc:
        _raise_interrupt_behind(exc)  # an error that a signal caused is the signal
        if isinstance(exc, AmbValidateError):
            click.echo(f"amb-validate: error: {exc}", err=True)
        else:  # missing file, a directory or a file where the other is wanted, disk full
            where = f"{shown(exc.filename)}: " if exc.filename else ""
            click.echo(f"amb-validate: error: {where}{exc.strerror or exc}", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except RecursionError:  # a structure nested beyond what any file of ours has (TOML, JSON)
        click.echo("amb-validate: error: an input is nested too deeply to read (a corrupt or "
                   "hostile file?)", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except MemoryError:
        click.echo("amb-validate: error: out of memory: an input or a requested size is too large "
                   "(see docs/limits.md)", err=True)
        sys.exit(EXIT_BAD_INPUT)
    except Exception as exc:  # a bug keeps its traceback, unless a signal caused it
        _raise_interrupt_behind(exc)
        raise


def finished() -> None:
    """The command has returned: from now on a signal ends the process at once (:func:`_exit_now`)."""
    _FINISHED["done"] = True


def _raise_interrupt_behind(exc: BaseException) -> None:
    """Raise the KeyboardInterrupt (Ctrl-C, or SIGTERM as :class:`Terminated`) that caused ``exc``, if
    one did: numba's dispatcher turns an interrupt that lands in a kernel call into ``SystemError: ...
    returned a result with an exception set``, an extension module's import into ``ImportError:
    initialization failed``, a reader into its own error; each keeps the interrupt as its cause."""
    from amb_validate._atomic import interrupt_in

    interrupt = interrupt_in(exc)
    if interrupt is not None:
        raise interrupt


def _note_cold_start() -> None:
    """One line on stderr before a simulation that will first compile the kernels (cold numba cache)."""
    from amb_validate.sim._jit_cache import cache_is_cold

    if cache_is_cold():
        click.echo("amb-validate: compiling the simulator once, ~15 s (cached for later runs)", err=True)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    click.echo(f"amb-validate: warning: {message}", err=True)


_NO_ARGS_IS_HELP = getattr(click.exceptions, "NoArgsIsHelpError", ())  # click >= 8.2


class _OneLineUsageErrors(click.Group):
    """Click's own usage errors (a non-number for a float option, a directory where a file is wanted, a
    missing argument) in the project's form: one ``amb-validate: error:`` line and exit code 2, like
    the library's errors, instead of click's three lines of usage."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            code = super().main(args, prog_name, complete_var, False, **extra)
        except _NO_ARGS_IS_HELP as exc:  # bare `amb-validate`: the help text, as click shows it
            exc.show()
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            where = f"{exc.ctx.command_path}: " if getattr(exc, "ctx", None) is not None else ""
            hint = f" (see {exc.ctx.command_path} --help)" if isinstance(exc, click.UsageError) and exc.ctx else ""
            click.echo(f"amb-validate: error: {where}{' '.join(exc.format_message().split())}{hint}", err=True)
            sys.exit(EXIT_BAD_INPUT if isinstance(exc, click.UsageError) else exc.exit_code)
        except click.Abort as exc:  # click's form of a KeyboardInterrupt in the command (the cause)
            from amb_validate._atomic import interrupt_in

            interrupt = interrupt_in(exc.__cause__ or exc.__context__)
            if interrupt is None:
                click.echo("Aborted!", err=True)
                sys.exit(1)
            exit_interrupted(interrupt)
        except KeyboardInterrupt as exc:  # outside the command (click's own set-up or teardown)
            exit_interrupted(exc)
        except Exception as exc:
            from amb_validate._atomic import interrupt_in

            interrupt = interrupt_in(exc)
            if interrupt is None:
                raise
            exit_interrupted(interrupt)
        sys.exit(code if isinstance(code, int) else 0)



def _parse_model_options(items, flag: str = "--model-option") -> dict:
    """``NAME=VALUE`` strings -> dict of model options (``ModelOptions``); true/false become booleans."""
    from amb_validate.errors import ParameterError

    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ParameterError(f"{flag} {item!r}: expected NAME=VALUE, e.g. amb_force_law=pid_nonlinear")
        text = value.strip()
        out[name.strip()] = {"true": True, "false": False}.get(text.lower(), text)
    return out


def _csv_options(command):
    """--csv-rate / --csv-channels: what a CSV export without a header (or a time column) does not say."""
    command = click.option("--csv-channels", "csv_channels", default=None, metavar="NAME,NAME,...",
                           help="CSV: the channel names of the columns, comma-separated (default: the header's).")(command)
    return click.option("--csv-rate", "csv_rate", type=float, default=None, metavar="HZ",
                        help="CSV: the sample rate [Hz] (needed unless the header names a time column).")(command)


def _csv_settings(csv_rate, csv_channels) -> dict | None:
    """The --csv-rate/--csv-channels pair as the library's ``csv`` argument (checked per file there:
    :func:`amb_validate.records.read_options_for`)."""
    channels = [c.strip() for c in (csv_channels or "").split(",") if c.strip()]
    if csv_rate is None and not channels:
        return None
    kwargs = {}  # what is missing (a header-less file, no time column) the reader names, with these flags
    if csv_rate is not None:
        kwargs["sample_rate"] = csv_rate
    if channels:
        kwargs["channels"] = channels
    return kwargs


def _deprecated_option(ctx, param, value):
    """``--option``, the old name of ``--model-option`` (simulate, synth): still accepted, with a warning."""
    if value:
        click.echo("amb-validate: warning: --option is deprecated; use --model-option KEY=VALUE", err=True)
        ctx.meta["deprecated_model_options"] = tuple(value)
        if "model_option_items" in ctx.params:
            ctx.params["model_option_items"] = tuple(ctx.params["model_option_items"]) + tuple(value)
    return value


def _merge_model_options(ctx, param, value):
    return tuple(value) + tuple(ctx.meta.get("deprecated_model_options", ()))


def _model_option(command=None, *, help_text=None):
    """``--model-option KEY=VALUE`` (repeatable), the one name every command uses for model options;
    ``--option`` is a hidden deprecated alias.  Use as ``@_model_option`` or ``@_model_option(help_text=...)``."""
    if command is None:
        return lambda cmd: _model_option(cmd, help_text=help_text)
    command = click.option("--option", "deprecated_option_items", multiple=True, hidden=True, expose_value=False,
                           callback=_deprecated_option)(command)
    return click.option("--model-option", "model_option_items", multiple=True, metavar="KEY=VALUE",
                        callback=_merge_model_options,
                        help=help_text or ("Override a model option of the parameter file, repeatable, e.g. "
                                           "amb_force_law=pid_nonlinear (docs/model_equations.md)."))(command)


def _allow_outside_ranges_option(command):
    """``--allow-outside-ranges``: run a parameter file with values outside their physical ranges
    (paper.toml's [ranges] and the [assumed] ranges); the outputs' provenance lists them."""
    return click.option("--allow-outside-ranges", "allow_outside_ranges", is_flag=True,
                        help="Run parameter values outside their physical range (recorded in the outputs' "
                             "provenance); impossible sets are refused all the same.")(command)


#: what --blocks of the stability-type commands takes (the linear loop: blocks not modelled, or pinned mass)
BLOCK_CHOICES = ("none", "pinned")


def _blocks_choice(ctx, param, value):
    """``--blocks none|pinned`` -> False/True (None: not given), the form :func:`model_setup` takes."""
    return None if value is None else value == "pinned"


def model_inputs(command=None, *, rig: bool = True, blocks: str | None = "flag", params_help: str | None = None,
                 rig_help: str | None = None, blocks_help: str | None = None, model_option_help: str | None = None):
    """The model inputs every command that runs the model shares, as one decorator: ``--params FILE``,
    ``--rig FILE`` (``rig=False``: the command takes the rig otherwise), ``--allow-outside-ranges``,
    ``--model-option KEY=VALUE`` (repeatable) and the blocks setting (``blocks="flag"``:
    ``--blocks/--no-blocks``; ``"choice"``: ``--blocks none|pinned``, the linear loop's; None: no blocks
    option).  The command function receives ``params_path``, ``rig_path``, ``allow_outside_ranges``,
    ``model_option_items`` and ``blocks`` (True/False, None when not given), which go to
    :func:`amb_validate.records.model_setup` (flags > rig file ``[model]`` > recording > package):

        @click.command("balance")
        @click.argument("measured")
        @model_inputs
        @_clean_errors
        def command(measured, params_path, rig_path, allow_outside_ranges, model_option_items, blocks):
            record = load_record(measured, rig_path)
            setup = model_setup(record, **model_flags(params_path, None, model_option_items, blocks,
                                                      allow_outside_ranges))
            echo_notes(setup.notes)

    Use as ``@model_inputs`` or ``@model_inputs(rig=False, ...)``.
    """
    if command is None:
        return lambda cmd: model_inputs(cmd, rig=rig, blocks=blocks, params_help=params_help, rig_help=rig_help,
                                        blocks_help=blocks_help, model_option_help=model_option_help)
    if blocks == "flag":
        command = click.option("--blocks/--no-blocks", "blocks", default=None,
                               help=blocks_help or ("Assault blocks fitted / not fitted (default: the rig file's "
                                                    "[model], else what the recording says, else fitted)."))(command)
    elif blocks == "choice":
        command = click.option("--blocks", "blocks", type=click.Choice(BLOCK_CHOICES), default=None,
                               callback=_blocks_choice,
                               help=blocks_help or ("Assault blocks: not modelled, or pinned to their hole walls "
                                                    "(added mass); default: the rig file's [model] blocks, else "
                                                    "none."))(command)
    elif blocks is not None:
        raise ValueError(f"blocks={blocks!r}: 'flag', 'choice' or None")
    command = _allow_outside_ranges_option(command)
    command = _model_option(command, help_text=model_option_help)
    if rig:
        command = click.option("--rig", "rig_path", type=click.Path(path_type=str), default=None,
                               help=rig_help or ("Rig file (TOML): probes, and its [model] section describing the "
                                                 "machine (params, blocks, force law, clearance, running speed; "
                                                 "docs/rigs.md)."))(command)
    else:
        command = _no_rig_path(command)
    return click.option("--params", "params_path", type=click.Path(dir_okay=False, path_type=str), default=None,
                        help=params_help or ("Model parameter file (TOML); default: the rig file's [model] params, "
                                             "else the bundled paper.toml."))(command)


def _no_rig_path(command):
    """Commands whose rig comes otherwise (an argument) still receive ``rig_path`` = None."""
    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        kwargs.setdefault("rig_path", None)
        return command(*args, **kwargs)
    return wrapper


def model_flags(params_path, rig_path, model_option_items, blocks, allow_outside_ranges) -> dict:
    """The :func:`model_inputs` flags as keyword arguments of :func:`amb_validate.records.model_setup` (and of
    the library functions that call it: ``compare_files``, ``runup_files``, ``stability_files``, ...)."""
    return {"params": params_path, "rig": rig_path, "model_options": _parse_model_options(model_option_items),
            "blocks": blocks, "allow_outside_ranges": bool(allow_outside_ranges)}


def echo_notes(notes) -> None:
    """Each note as one ``note: ...`` line on stdout (where a setting came from, a value outside its
    plausible range)."""
    for note in notes:
        click.echo(f"note: {note}")


def _params_for(params_path, allow_outside_ranges: bool, options=None):
    """What the library's ``params=`` gets: the path (or None: the bundled file) as the user gave it, or,
    with --allow-outside-ranges, the loaded Params that allow them."""
    if not allow_outside_ranges:
        return params_path
    from amb_validate.model.params import load_params

    return load_params(params_path, options=options, allow_outside_ranges=True)


def _parse_window(text):
    """``T0:T1`` [s] -> (t0, t1); one clear error otherwise."""
    from amb_validate.errors import InputError

    if text is None:
        return None
    try:
        t0, t1 = (float(v) for v in text.split(":"))
    except ValueError:
        raise InputError(f"--window {text!r}: expected T0:T1 in seconds, e.g. 0.02:0.1") from None
    return t0, t1


def _parse_tolerances(items) -> dict:
    from amb_validate.errors import InputError

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--tolerance {item!r}: expected KEY=VALUE, e.g. ptp_rel=0.1")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise InputError(f"--tolerance {item!r}: {value!r} is not a number") from None
    return out
