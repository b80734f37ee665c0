""":func:`calibrate` (observations or files and a Params → :class:`~amb_validate.model_fit.result.Calibration`)
and :func:`calibrate_files`, what ``amb-validate calibrate`` does (files, rig, parameter file, model
options, blocks from what the recordings say), so that Python gets the CLI's numbers.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from amb_validate.errors import InputError, ParameterError
from amb_validate.model_fit.data import Observation, load_observation
from amb_validate.model_fit.fit import fit_observations
from amb_validate.model_fit.forward import predict
from amb_validate.model_fit.parameters import UNBALANCE, parse_fit
from amb_validate.model_fit.result import Calibration


def _check_data(observations, names, params) -> None:
    kinds = {o.kind for o in observations}
    if UNBALANCE in names and kinds == {"sensitivity"}:
        raise ParameterError("--fit unbalance: the unbalance needs a 1X recording (a run-up, a coast-down or a steady "
                             "recording with a keyphasor); sensitivity recordings carry none")
    laws = params.options.amb_force_law
    if "sensitivity" in kinds and laws not in ("pid", "pid_nonlinear"):
        raise ParameterError(f"a sensitivity recording needs a time-domain controller model (amb_force_law pid or "
                             f"pid_nonlinear): eq. 5/6 ({laws}) evaluate the controller at the shaft speed only, "
                             "so they have no loop to compare with S(jw); give --model-option amb_force_law=pid")
    for o in observations:
        if o.n_points == 0:
            raise InputError(f"{o.source}: no usable point to fit (no valid 1X vector or sensitivity line)")


def calibrate(recordings, params, fit, *, blocks: bool = True, rig=None, window=None, notes=None,
              params_source: str = "") -> Calibration:
    """Fit the model parameters ``fit`` to the recordings (docs/calibration.md).

    Parameters
    ----------
    recordings : paths or :class:`~amb_validate.model_fit.data.Observation` objects (a run-up or
        coast-down: its 1X Bode; a steady recording: its 1X; an injection recording: its sensitivity)
    params : Params  the model to calibrate (its law, options, geometry)
    fit : "kp,kd" or a list of names (:data:`~amb_validate.model_fit.parameters.FITTABLE`, and
        ``unbalance``)
    blocks : the rig had assault blocks (pinned to their walls: added mass) or none
    rig : rig file for raw recordings (default: found beside each file)
    window : (t0, t1) [s] of the 1X recordings (default: all of each)

    Returns
    -------
    Calibration

    Raises
    ------
    ParameterError  a name that is not a fittable parameter, a parameter the recordings cannot inform
    InputError  a recording's problem (no keyphasor for a 1X fit, no usable point)
    """
    names = parse_fit(fit)
    observations = [r if isinstance(r, Observation) else load_observation(r, rig=rig, window=window)
                    for r in recordings]
    if not observations:
        raise InputError("calibrate needs at least one recording")
    _check_data(observations, names, params)
    outcome = fit_observations(observations, params, names, blocks=bool(blocks))
    after = outcome.params_after
    u_after = complex(*outcome.unbalance) if outcome.unbalance is not None else 0j
    u_before = complex(*outcome.unbalance_start) if outcome.unbalance_start is not None else 0j
    cal = Calibration(observations=observations, names=names, blocks=bool(blocks), params_before=params,
                      params_after=after, outcome=outcome, before=[], after=[], unbalance_before=u_before,
                      params_source=params_source or params.source_file, notes=list(notes or []))
    changes = cal.parameter_changes()
    if "unbalance_eccentricity" in changes:
        after = after.replace(rotor__unbalance_eccentricity=changes["unbalance_eccentricity"],
                              rotor__unbalance_phase=changes["unbalance_phase"])
        cal.params_after = after
    cal.before = [predict(params, o, u_before, blocks=bool(blocks)) for o in observations]
    cal.after = [predict(outcome.params_after, o, u_after, blocks=bool(blocks)) for o in observations]
    cal.notes += _stability_notes(cal)
    return cal


def _stability_notes(cal: Calibration) -> list:
    """A note when the calibrated model's linear loop is unstable at a recording's speed (blocks off)."""
    from amb_validate.stability.loop import linear_loop

    notes = []
    for obs in cal.observations:
        w = float(np.max(obs.omega))
        try:
            lam = linear_loop(cal.params_after, w, blocks="pinned" if cal.blocks else "none").poles()
        except ParameterError as exc:
            notes.append(f"the calibrated model has no linear loop at {w * 30 / math.pi:.0f} r/min: {exc}")
            continue
        if np.max(lam.real) > 1e-9 * np.max(np.abs(lam)):
            notes.append(f"the calibrated model's loop is UNSTABLE at {w * 30 / math.pi:.0f} r/min (eigenvalue "
                         f"{lam[np.argmax(lam.real)]:.4g} 1/s): the fit matched the data with a model that cannot "
                         "run; check the fitted names and the data")
    return notes


def calibrate_files(measured, *, fit, rig=None, params=None, blocks: bool | None = None,
                    model_options: dict | None = None, allow_outside_ranges: bool = False,
                    window=None) -> Calibration:
    """What ``amb-validate calibrate`` computes: the recordings ``measured`` (one path or several), the
    parameter file ``params`` (default the bundled paper.toml) with ``model_options`` on top and the
    recordings' own settings underneath (:func:`amb_validate.records.matched_model`: a synthetic recording
    says how it was made), ``blocks`` (default: the rig file's ``[model]``, else what the recordings say, else
    blocks).  Without ``params``: the rig file's ``[model] params``, else the bundled paper.toml.

    Raises
    ------
    ParameterError, InputError  as :func:`calibrate`; recordings that say different things about the model
    """
    from amb_validate.model.params import DEFAULT_PARAMS_FILE, Params
    from amb_validate.records import matched_model

    paths = [measured] if isinstance(measured, (str, Path)) else list(measured)
    if not paths:
        raise InputError("calibrate needs at least one recording")
    names = parse_fit(fit)  # a bad name is refused before any file is read
    observations, notes, used = [], [], []
    model, chosen = None, None
    for path in paths:
        obs = load_observation(path, rig=rig, window=window)
        observations.append(obs)
        import json

        import xarray as xr

        # the recording's settings and its rig's [model]: the one precedence of every command (flags > the rig
        # file's [model] > the recording > the package; records.model_setup)
        record = xr.Dataset(attrs={"recorded_settings": json.dumps(obs.settings.get("recorded_settings") or {}),
                                   "calibration": obs.settings.get("calibration") or "{}"})
        m, b, opts = matched_model(record, params, model_options, blocks, notes=notes, purpose="calibration",
                                   allow_outside_ranges=allow_outside_ranges)
        if model is not None and (m.options != model.options or b != chosen):
            raise InputError(f"{path}: its recorded settings (blocks {'yes' if b else 'no'}, options {opts}) differ "
                             f"from the first recording's; calibrate them separately or give --blocks/--model-option")
        model, chosen = m, b
        used.append(opts)
    source = str(params) if params is not None and not isinstance(params, Params) else \
        (model.source_file or str(DEFAULT_PARAMS_FILE))
    cal = calibrate(observations, model, names, blocks=chosen, notes=list(dict.fromkeys(notes)), params_source=source)
    cal.settings = {"model_options": used[0], "blocks": chosen, "rig": None if rig is None else str(rig)}
    return cal


__all__ = ["calibrate", "calibrate_files"]
