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


# --- issue 22: the shared model inputs of every command that models the rig -----------------------------

def _walk(group, path=()):
    """Every command of the click group, with its path (from the group itself, not a hand list)."""
    import click

    for name, command in group.commands.items():
        if isinstance(command, click.Group):
            yield from _walk(command, (*path, name))
        else:
            yield (*path, name), command


def _flags(command) -> set:
    import click

    return {opt for p in command.params if isinstance(p, click.Option) for opt in (*p.opts, *p.secondary_opts)}


def test_every_command_that_takes_params_takes_allow_outside_ranges():
    """A command that reads a parameter file must let a rig outside the physical limits run (issue 22).
    Reference: the click group itself (a new command is in this list without anyone editing it)."""
    from amb_validate.cli import cli

    table = {" ".join(path): _flags(cmd) for path, cmd in _walk(cli)}
    with_params = sorted(name for name, flags in table.items() if "--params" in flags)
    # the walk found the commands the issue names (so the check below cannot pass on nothing)
    assert set(with_params) >= {"compare", "identify", "runup", "sensitivity", "stability", "simulate", "synth",
                                "sweep", "reproduce", "rig check"}, with_params
    missing = [name for name in with_params if "--allow-outside-ranges" not in table[name]]
    assert missing == [], f"commands with --params but no --allow-outside-ranges: {missing}"


def test_every_command_that_models_a_rig_reads_the_rig_file():
    """The commands that model the machine take the shared model inputs (cli._common.model_inputs):
    --params, --rig (rig check: its argument), --model-option, --allow-outside-ranges."""
    from amb_validate.cli import cli

    table = {" ".join(path): _flags(cmd) for path, cmd in _walk(cli)}
    modelling = [name for name, flags in table.items() if "--model-option" in flags]
    assert set(modelling) >= {"compare", "identify", "runup", "sensitivity", "stability", "simulate", "synth",
                              "sweep", "rig check"}
    for name in modelling:
        need = {"--params", "--allow-outside-ranges"} | ({"--rig"} if name != "rig check" else set())
        assert need <= table[name], (name, need - table[name])


def test_model_inputs_passes_the_flags_a_new_command_needs():
    """The decorator a new command uses (calibrate, balance): its function receives the five values, the
    choice form of --blocks arrives as True/False (reference: the values typed)."""
    import click
    from click.testing import CliRunner

    from amb_validate.cli._common import model_flags, model_inputs

    seen = {}

    @click.command()
    @model_inputs(blocks="choice")
    def cmd(params_path, rig_path, allow_outside_ranges, model_option_items, blocks):
        seen.update(model_flags(params_path, rig_path, model_option_items, blocks, allow_outside_ranges))

    r = CliRunner().invoke(cmd, ["--params", "p.toml", "--rig", "r.toml", "--allow-outside-ranges",
                                 "--model-option", "amb_force_law=pid", "--blocks", "pinned"])
    assert r.exit_code == 0, r.output
    assert seen == {"params": "p.toml", "rig": "r.toml", "model_options": {"amb_force_law": "pid"}, "blocks": True,
                    "allow_outside_ranges": True}
    CliRunner().invoke(cmd, [])
    assert seen["blocks"] is None and seen["params"] is None and seen["allow_outside_ranges"] is False
