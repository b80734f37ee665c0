"""The options of the validation budget every comparing command shares (compare, runup, sensitivity):
``--no-validation``, ``--members``, ``--coverage``, ``--scheduler`` (and ``--unbalance-from`` where a
simulation is run), parsed into what the library's ``validation=`` takes (docs/validation.md)."""

from __future__ import annotations

import click


def validation_options(command=None, *, unbalance: bool = True):
    """Decorator adding the budget's options (``@validation_options`` or ``@validation_options(unbalance=False)``)."""
    if command is None:
        return lambda cmd: validation_options(cmd, unbalance=unbalance)
    if unbalance:
        command = click.option(
            "--unbalance-from", "unbalance_from", type=click.Path(dir_okay=True, path_type=str), default=None,
            metavar="REC", help="Identify the unbalance on REC, another (steady) recording of the same rotor, and "
                                "validate the quantities that depend on it (1X at a speed, p-p) with its interval.")(command)
    command = click.option("--scheduler", "validation_scheduler", default=None, metavar="tcp://HOST:PORT",
                           help="Run the budget's ensemble on this dask scheduler (default: in this process; "
                                "the numbers are the same).")(command)
    command = click.option("--coverage", "validation_k", type=float, default=2.0, show_default=True, metavar="K",
                           help="Coverage factor k of the verdict: consistent when |E| <= k u_val (ASME V&V 20).")(command)
    command = click.option("--members", "validation_members", type=float, default=32, show_default=True, metavar="N",
                           help="Members of the budget's Latin-hypercube ensemble over the uncertain inputs.")(command)
    return click.option("--no-validation", "no_validation", is_flag=True,
                        help="Skip the validation budget (its ensemble) for a quick look.")(command)


def validation_from(no_validation: bool, members, k, scheduler, unbalance_from=None):
    """The library's ``validation=`` argument, checked (one clean line on a bad value)."""
    from amb_validate.vv.files import validation_options as build

    if no_validation:
        return build(False)
    return build({"members": members, "k": k, "scheduler": scheduler, "unbalance_from": unbalance_from})


__all__ = ["validation_options", "validation_from"]
