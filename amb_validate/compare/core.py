"""compare(): align the records, compute every metric on each, their differences and reductions, and the verdict (the definitions are in the package docstring, :mod:`amb_validate.compare`).
"""

from __future__ import annotations

from amb_validate.compare.alignment import (
    DEFAULT_SETTLE,
    _align,
    _check_channels,
    _check_layout,
    _check_same_channels,
    _sample_rate,
    _warn_constant_channels,
    _warn_speed_mismatch,
    _warn_speed_profile,
)
from amb_validate.compare.noise import apply_below_noise, floors_to_options, noise_floor, round_orbits
from amb_validate.compare.differences import PAPER_PTP_REDUCTION, _differences, _lsd, _reductions, _side_metrics
from amb_validate.compare.result import Comparison, _nest, _to_nested
from amb_validate.compare.verdict import _check_tolerances, _verdict
from amb_validate.errors import InputError


def compare(
    measured,
    simulated=None,
    *,
    baseline_measured=None,
    baseline_simulated=None,
    window=None,
    settle=DEFAULT_SETTLE,
    tolerances=None,
    channels=None,
    c_min=None,
    c_min_source: str = "",
) -> "Comparison":
    """Compare a measured record with a simulated one (see the module docstring for every definition).

    Parameters
    ----------
    measured : xarray.Dataset
        Common data model (``displacement(time, plane, axis)`` [m], optional ``rotor_angle`` [rad]);
        the reference side.  With assault blocks when baselines are given.
    simulated : xarray.Dataset, optional
        Same layout (e.g. ``simulate_matched(...).to_dataset()``).  None: only the measured side (and
        its reduction against ``baseline_measured``) is summarised.
    baseline_measured, baseline_simulated : xarray.Dataset, optional
        The records without assault blocks, for the reductions ``1 - with / without``.
    window : (float, float), optional
        Time window ``(t0, t1)`` [s] applied to every record's own time; default ``(settle, end)``.
    settle : float
        Start of the default window [s].
    tolerances : dict, optional
        ``{key: limit}`` with keys from :data:`TOLERANCE_KEYS`; gives a verdict.
    channels : sequence of str, optional
        Channels the verdict checks, as ``"plane.axis"`` (e.g. ``["left.x"]``); default all.
    c_min : float, optional
        Touchdown clearance C_min [m]: adds the ISO 14839-2 evaluation of every record
        (:func:`amb_validate.stability.zones.clearance_evaluation`) as ``Comparison.iso14839_2``.
    c_min_source : str
        Where ``c_min`` came from (reported).

    Returns
    -------
    Comparison
    """
    records = {"measured": measured, "simulated": simulated,
               "baseline_measured": baseline_measured, "baseline_simulated": baseline_simulated}
    records = {role: ds for role, ds in records.items() if ds is not None}
    if measured is None:
        raise InputError("compare() needs a measured record (the reference side)")
    if simulated is None and tolerances:
        raise InputError("tolerances need a simulated record to compare with (none was given)")
    for role, ds in records.items():
        _check_layout(ds, role)
    tol = _check_tolerances(tolerances, records)
    _check_same_channels(records)
    chans = _check_channels(channels, records["measured"])

    fs = min(_sample_rate(ds) for ds in records.values())
    aligned, options = _align(records, fs, window, settle)
    _warn_speed_mismatch(aligned)
    _warn_speed_profile(aligned)
    _warn_constant_channels(aligned)

    metrics = {role: _side_metrics(ex, pad) for role, (ex, pad) in aligned.items()}
    per_rev = {role: m.pop("_per_revolution") for role, m in metrics.items()}
    differences = None
    spectra = {role: m.pop("_spectrum") for role, m in metrics.items()}
    records_for_psd = {role: m.pop("_record") for role, m in metrics.items()}
    if simulated is not None:
        floors = noise_floor(records_for_psd["measured"])
        differences = _differences(metrics["measured"], metrics["simulated"])
        differences["lsd_db"] = _lsd(records_for_psd["measured"], records_for_psd["simulated"], options,
                                     noise_psd=floors["noise_psd"])
        options["below_noise"] = apply_below_noise(metrics["measured"], metrics["simulated"], differences, floors)
        plane_floor = floors["amplitude_floor"].max("axis")
        options["below_noise"]["round_orbits"] = {  # every role's orbits without a tilt (the baselines too)
            role: [str(p) for p in r["plane"].values[r.values]]
            for role, r in ((role, round_orbits(m, plane_floor)) for role, m in metrics.items())}
        options["noise_floor"] = floors_to_options(floors)
    reductions = _reductions(metrics)
    if differences is not None and reductions is not None and "reduction_ptp_difference" in reductions:
        differences["reduction_ptp_difference"] = reductions.pop("reduction_ptp_difference")

    cmp = Comparison(
        metrics={role: _to_nested(m) for role, m in metrics.items()},
        differences=None if differences is None else _to_nested(differences),
        reductions=None if reductions is None else {side: _to_nested(r) for side, r in reductions.items()},
        per_revolution={role: _nest(d) for role, d in per_rev.items()},
        tolerances=tol,
        options=options | {"channels_checked": chans},
        sources={role: str(ds.attrs.get("source_file", "")) for role, ds in records.items()},
        paper=dict(PAPER_PTP_REDUCTION),
        aligned={role: ex for role, (ex, _) in aligned.items()},
        padded={role: pad for role, (_, pad) in aligned.items()},
        spectra=spectra,
    )
    cmp.verdict = _verdict(cmp, tol, chans) if tol else None
    if c_min is not None:
        import math
        import warnings

        from amb_validate.errors import DataQualityWarning
        from amb_validate.stability.zones import clearance_evaluation

        if math.isfinite(float(c_min)) and float(c_min) > 0:
            cmp.iso14839_2 = {role: clearance_evaluation(ex, c_min, source=c_min_source)
                              for role, (ex, _) in aligned.items()}
        else:  # the comparison stands without it
            warnings.warn(f"ISO 14839-2 needs the touchdown clearance C_min > 0; {c_min_source or 'the rig'} gives "
                          f"{c_min!r} m: set touchdown_clearance in the rig file", DataQualityWarning, stacklevel=2)
    return cmp


def reduction(without, with_blocks, **kw) -> dict:
    """Reduction ``1 - with / without`` of the headline metrics between two records of one kind.

    A convenience around :func:`compare` (``with_blocks`` as the main record, ``without`` as its
    baseline); same keywords.  Returns ``{metric: {plane: {axis: r}}}`` (per-plane metrics
    ``{plane: r}``), ``r`` a fraction [-] (0.3 = 30 % smaller with blocks).
    """
    cmp = compare(with_blocks, baseline_measured=without, **kw)
    return cmp.reductions["measured"]
