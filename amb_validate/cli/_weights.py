"""``--add-weight G:MM:DEG[:PLANE]`` (repeatable): masses added to the model's unbalance, the option ``synth``
and ``simulate`` share (a trial or a correction weight, as ``balance`` takes them)."""

from __future__ import annotations

import click

HELP = ("Add a mass to the rotor's unbalance, repeatable: grams, radius [mm], angle [deg] from the keyphasor mark "
        "in the direction of rotation, plane z [mm] from the centre of mass (+ towards the right bearing; default 0), "
        "e.g. 0.5:30:0 (a trial weight) or 1:30:90:-100 --add-weight 1:30:270:100 (a couple).")


def add_weight_option(command):
    return click.option("--add-weight", "add_weights", multiple=True, metavar="G:MM:DEG[:PLANE]", help=HELP)(command)


def apply_weights(params, items):
    """``params`` (a Params, a path or None) with the ``--add-weight`` masses; unchanged (the same object or
    path) without any."""
    if not items:
        return params
    from amb_validate.balance.weights import Weight, with_weights
    from amb_validate.model.params import Params, load_params

    p = params if isinstance(params, Params) else load_params(params)
    return with_weights(p, [Weight.parse(item, "--add-weight") for item in items])
