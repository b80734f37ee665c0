"""The CLI as a whole (``cli/__init__.py``, ``cli/_common.py``): every command's --help within 100
columns, one name for the model options (``--model-option``; ``--option`` a hidden deprecated alias),
the cold-start line, and the package's own conveniences (``dir()``, no compare <-> report cycle)."""

from __future__ import annotations

import os
import subprocess
import sys

import click
import pytest
from click.testing import CliRunner

from amb_validate.cli import cli


def all_commands(group=cli, path=()):
    for name, command in group.commands.items():
        yield (*path, name)
        if isinstance(command, click.Group):
            yield from all_commands(command, (*path, name))


COMMANDS = list(all_commands())


def test_every_command_is_listed():
    assert {c[0] for c in COMMANDS} >= {"info", "compare", "simulate", "synth", "rig"} and ("rig", "init") in COMMANDS


@pytest.mark.parametrize("command", [(), *COMMANDS], ids=lambda c: " ".join(c) or "amb-validate")
def test_help_lines_fit_in_100_columns_on_a_wide_terminal(command):
    result = CliRunner().invoke(cli, [*command, "--help"], env={"COLUMNS": "250"})  # a wide terminal
    assert result.exit_code == 0, result.output
    longest = max(result.output.splitlines(), key=len)
    assert len(longest) <= 100, longest


def test_readme_synopsis_lists_every_option_of_every_command(repo_root):
    """README's command synopsis names every visible option of every command (hidden aliases excepted)."""
    readme = (repo_root / "README.md").read_text(encoding="utf-8")
    synopsis = readme[readme.index("## Command line"):readme.index("Exit codes:")]
    for path in COMMANDS:
        command = cli
        for name in path:
            command = command.commands[name]
        if isinstance(command, click.Group):
            continue
        line = next((ln for ln in synopsis.splitlines() if ln.lstrip().startswith(f"amb-validate {' '.join(path)} ")),
                    None)
        assert line is not None, f"no synopsis line for {' '.join(path)}"
        block = synopsis[synopsis.index(line):].split("\namb-validate ")[0]
        for param in command.params:
            if isinstance(param, click.Option) and not param.hidden:
                for opt in param.opts + param.secondary_opts:
                    if opt.startswith("--") and opt != "--help":
                        assert opt in block, f"{' '.join(path)}: {opt} missing from README's synopsis"


@pytest.mark.parametrize("command", ["simulate", "synth", "compare"])
def test_one_name_for_model_options_everywhere(command):
    result = CliRunner().invoke(cli, [command, "--help"])
    assert "--model-option" in result.output and "--option " not in result.output


def test_the_old_option_name_still_works_with_a_deprecation_warning(tmp_path, monkeypatch):
    import importlib

    sim = importlib.import_module("amb_validate.sim.simulate")
    seen = {}

    def fake_simulate(params, **kw):
        seen["law"] = params.options.amb_force_law
        seen["rotate"] = params.options.holes_rotate
        raise SystemExit(0)

    monkeypatch.setattr(sim, "simulate", fake_simulate)
    result = CliRunner().invoke(cli, ["simulate", "--option", "amb_force_law=pid", "--model-option",
                                      "holes_rotate=false", "--out", str(tmp_path / "x.nc")])
    assert result.exit_code == 0, result.output
    assert seen == {"law": "pid", "rotate": False}
    assert "--option is deprecated; use --model-option" in result.stderr


def test_cold_numba_cache_prints_one_line(tmp_path, monkeypatch):
    """A fresh cache directory is cold (then the first run compiles, ~10 s, and now says so)."""
    code = "from amb_validate.sim._jit_cache import cache_is_cold; print(cache_is_cold())"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty_cache"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.strip() == "True", out.stderr
    import amb_validate.sim._jit_cache as jit

    monkeypatch.setattr(jit, "cache_is_cold", lambda: True)
    import importlib

    sim = importlib.import_module("amb_validate.sim.simulate")
    monkeypatch.setattr(sim, "simulate", lambda *a, **k: (_ for _ in ()).throw(SystemExit(0)))
    result = CliRunner().invoke(cli, ["simulate", "--out", str(tmp_path / "x.nc")])
    assert result.stderr.count("compiling the simulator once, ~15 s") == 1


def test_dir_lists_the_lazy_public_names():
    import amb_validate

    names = dir(amb_validate)
    assert {"read", "load_rig", "simulate_matched", "compare", "compare_files", "load_record"} <= set(names)


def test_report_does_not_import_compare():
    """report/text.py took ROLES from compare.py (a compare <-> report cycle); the shared names live in
    amb_validate.roles now."""
    code = "import sys, amb_validate.report.text; print('amb_validate.compare' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.stdout.strip() == "False", out.stderr
