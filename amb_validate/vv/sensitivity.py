"""The budget of ``sensitivity --model``: the measured ISO 14839-3 sensitivity against the linear model's.

Both sides are read on the same lines, the frequencies where the measurement is valid (excited and
coherent): the peak |S| over them and its frequency.  The model's S is closed form (no integration), so its
numerical uncertainty is its output grid: u_num is the change when the model is read on a 10× finer grid
over the same band instead of on the measured lines.  u_input: the ensemble of linear loops over the
uncertain inputs; u_D: the H1 estimate's random error (coherence, averages), the probes' calibration
(S = 1 + (1 + δ)(S − 1) when the sensed displacement reads 1 + δ too large) and the line spacing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from amb_validate.vv.budget import DEFAULT_K
from amb_validate.vv.core import Stopwatch, assemble, budget_settings, ensemble, make_budget, numerical_terms, variant
from amb_validate.vv.ensemble import DEFAULT_MEMBERS, DEFAULT_SEED
from amb_validate.vv.measurement import sensitivity_terms
from amb_validate.vv.quantities import SensitivitySide, evaluate, quantities_of

#: the model's finer grid: this many times the measured lines over the same band
GRID_FACTOR = 10


@dataclass
class SensitivityMember:
    """One member's work: the linear loop of the member's parameters at the running speed, its S_ii read on
    the measured lines (``frequency`` [Hz], ``valid`` per loop)."""

    omega: float
    blocks: str
    frequency: np.ndarray
    valid: dict
    names: tuple

    def side(self, params, frequency=None, valid=None) -> SensitivitySide:
        from amb_validate.stability.loop import LOOP_KEYS, linear_loop

        f = self.frequency if frequency is None else frequency
        loop = linear_loop(params, self.omega, blocks=self.blocks)
        s = loop.sensitivity(2j * np.pi * np.asarray(f, dtype=float))
        diag = np.diagonal(s, axis1=-2, axis2=-1)
        return SensitivitySide(f, {k: diag[:, j] for j, k in enumerate(LOOP_KEYS) if k in self.valid},
                               self.valid if valid is None else valid)

    def fine(self, params) -> dict:
        """The quantities of the model read on :data:`GRID_FACTOR` × finer lines over each loop's valid band."""
        values = {}
        for key, ok in self.valid.items():
            if not np.any(ok):
                continue
            band = self.frequency[ok]
            n = int(GRID_FACTOR * max(np.count_nonzero(ok), 2))
            grid = np.linspace(float(band.min()), float(band.max()), n)
            s = self.side(params, grid).S[key]
            one = SensitivitySide(grid, {key: s}, {key: np.ones(n, bool)})
            values.update(evaluate("sensitivity", one, None, self.names))
        return values

    def evaluate(self, params) -> dict:
        return evaluate("sensitivity", self.side(params), None, self.names)


def sensitivity_budget(estimate, params, *, rpm: float, blocks: str = "none", record_attrs=None,
                       members: int = DEFAULT_MEMBERS, seed: int = DEFAULT_SEED, k: float = DEFAULT_K,
                       engine: str = "serial", scheduler=None, workers=None, client=None):
    """The :class:`ValidationBudget` of a measured sensitivity ``estimate``
    (:class:`amb_validate.stability.measured.SensitivityEstimate`) against the linear model of ``params`` at
    ``rpm`` [r/min] (``blocks``: "none" or "pinned"); ``record_attrs`` the recording's attrs (its rig's
    [uncertainty])."""
    from amb_validate.stability.measured import Z_BOUND
    from amb_validate.vv.uncertainty import resolve_inputs

    clock = Stopwatch()
    record = xr.Dataset(attrs=dict(record_attrs or {}))
    inputs = resolve_inputs(params, record)
    names = tuple(q.name for q in quantities_of("sensitivity", set(inputs.known)))
    data = estimate.data
    which = "h2" if estimate.settings.get("estimator") == "H2" else "h1"
    freq = data["frequency"].values
    loops = [str(k) for k in data["loop"].values if np.any(data["valid"].sel(loop=k).values)]
    valid = {k: data["valid"].sel(loop=k).values.astype(bool) for k in loops}
    meas = SensitivitySide(freq, {k: data[which].sel(loop=k).values for k in loops}, valid)
    settings = SensitivityMember(omega=float(rpm) * math.pi / 30.0, blocks=blocks, frequency=freq, valid=valid,
                                 names=names)
    D = evaluate("sensitivity", meas, None, names)
    S = settings.evaluate(params)
    clock.lap("S and D")
    grid_notes: list = []
    variants = {"grid": variant(lambda: settings.fine(params), grid_notes, "model on a finer grid")}
    clock.lap("u_num")
    ens = ensemble(settings, params, inputs, members=members, seed=seed, engine=engine, scheduler=scheduler,
                   workers=workers, client=client)
    clock.lap("u_input")
    z = float(estimate.settings.get("bound_z", Z_BOUND))
    errors = {}
    for key in loops:
        mag = np.abs(data["h1"].sel(loop=key).values)
        upper = data["magnitude_upper"].sel(loop=key).values
        with np.errstate(divide="ignore", invalid="ignore"):
            errors[key] = np.where(mag > 0, (upper / mag - 1.0) / z, np.nan)
    d_terms = sensitivity_terms(meas, names, random_error=errors, probe_input=inputs.probe_sensitivity(), seed=seed)
    clock.lap("u_D")
    entries = assemble("sensitivity", S, D, num_terms=numerical_terms(S, variants), ens=ens, d_terms=d_terms, k=k)
    notes = [f"both sides read on the measured lines ({estimate.settings.get('resolution_hz', math.nan):.3g} Hz apart) "
             "where the measurement is valid"] + grid_notes + list(inputs.notes)
    if ens["failures"]:
        notes.append(f"{len(ens['failures'])} of {members} members failed: {ens['failures'][0][1]}")
    settings_doc = budget_settings(kind="sensitivity", members=members, seed=seed, k=k, engine=engine,
                                   scheduler=scheduler, ens=ens, inputs=inputs,
                                   extra={"u_num": {"grid_factor": GRID_FACTOR}, "rpm": float(rpm), "blocks": blocks})
    return make_budget(entries, inputs, settings_doc, notes, clock.done())


__all__ = ["sensitivity_budget", "SensitivityMember", "GRID_FACTOR"]
