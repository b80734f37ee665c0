"""Measured versus simulated: align two records, compute every metric on both, their differences, the
reduction with assault blocks, and a verdict against user tolerances.

Alignment (what :func:`compare` does before any metric)
------------------------------------------------------
1. **Common sample rate.**  When the records' sample rates differ (by more than 1e-9 relative), the
   faster one is resampled to the slower rate: ``scipy.signal.resample_poly`` (anti-aliased polyphase
   filter, ``padtype="line"``) when the ratio is a fraction with a denominator <= 1000, else an
   8th-order Butterworth low-pass at 0.4 x the new rate (zero phase, ``sosfiltfilt``) followed by
   linear interpolation.  ``rotor_angle`` is interpolated linearly (it is smooth).  Comparing a 1 MHz
   simulation with a 25 kHz measurement on the simulation's own grid would credit the simulation
   with peaks the DAQ cannot see.
2. **Steady-state window.**  The same time window ``(t0, t1)`` [s] is applied to every record's own
   time coordinate; by default ``t0 = settle`` (0.02 s) and ``t1`` = the end of the record.  0.02 s
   is enough only for the frequency-domain force laws (slowest closed-loop time constant 1.5 ms with
   ``stiffness_damping``); the PID laws' integral mode decays with ~0.14 s, so a simulation with
   ``pid``/``pid_nonlinear`` started from rest needs a run-in (:func:`simulate_matched` and
   :func:`compare_files` simulate 1 s first, ``run_in``) or a later window.
3. **Whole revolutions, 1X phase reference.**  Each record is cut to whole revolutions, from one
   keyphasor mark (``rotor_angle`` = 0 mod 2 pi, the shaft angle for a simulation) to a later one, and
   all records keep the same number of revolutions (the smallest available), so that window
   peak-to-peak values (which grow with the number of revolutions when amplitudes vary from cycle to
   cycle) are compared like for like and the traces overlay in phase when plotted from the window
   start.  Without ``rotor_angle`` revolutions are blocks of ``fs / f`` samples from the first sample
   in the window (``f`` from ``speed_rpm``), and 1X phases are not comparable (reported as NaN).

Differences (always *simulated relative to measured*)
-----------------------------------------------------
``ptp_rel``            S(p-p) over the window: ``sim / meas - 1`` per probe [-]
``ptp_rev_mean_rel``   mean of the per-revolution p-p: ``sim / meas - 1`` [-]
``smax_rel``           ISO 7919-1 S_max per plane: ``sim / meas - 1`` [-]
``amplitude_1x_rel``   1X amplitude (zero-to-peak): ``sim / meas - 1`` [-]
``phase_1x_error_rad`` 1X phase lag ``sim - meas`` wrapped to (-pi, pi] [rad]
``semi_major_rel``     1X ellipse semi-major axis per plane ``sim / meas - 1`` [-]
``semi_minor_rel``     1X ellipse semi-minor axis per plane ``sim / meas - 1`` [-]
``tilt_error_rad``     ellipse tilt ``sim - meas`` wrapped to (-pi/2, pi/2] (a tilt is an axis) [rad];
                       NaN (not compared) when either orbit has ``1 - b/a < 0.05`` (nearly round)
``mean_position_difference_m``
                       mean (static) position ``sim - meas`` [m]
``amplitude_2x_rel``   2X amplitude ``sim / meas - 1`` [-]
``broadband_rms_rel``  non-synchronous RMS (Welch PSD with every order line removed,
                       :func:`amb_validate.metrics.spectra.broadband_rms`) ``sim / meas - 1`` [-]: the
                       content impacts add between the orders (a noise-free simulation without impacts
                       reads about -100 %)
``lsd_db``             log-spectral distance [dB] between the Welch PSDs (both with the measured
                       record's default segment length, Hann, 50 % overlap):
                       ``sqrt(mean_f (10 log10(P_sim(f) / P_meas(f)))^2)`` over the band
                       ``[0.25 X, min(10 X, fs/2)]``, each PSD floored at ``-80 dB`` below the
                       larger of the two PSD maxima in the band (so bins where both spectra are at the
                       noise floor of a double-precision simulation do not dominate).  0 dB for identical
                       spectra; a uniform amplitude ratio ``a`` over bins above the floor gives
                       ``|20 log10 a|``.

Reductions (with two records per side)
--------------------------------------
With ``baseline_measured`` (and/or ``baseline_simulated``) = the record *without* assault blocks, the
reduction of a metric is ``1 - with / without`` per side, as in the paper, whose values for the
left-journal x-direction peak-to-peak are shown alongside (:data:`PAPER_PTP_REDUCTION`, quoted, never
adjusted).

Tolerances and verdict
----------------------
``tolerances`` maps keys of :data:`TOLERANCE_KEYS` to limits, e.g. ``{"ptp_rel": 0.1,
"phase_deg": 10}``.  Each check takes the largest absolute value over the selected channels and
passes when it is <= the limit; undefined values (the tilt of a round orbit) are listed as
``not_available`` and not counted, and a check with no defined value fails.  No tolerances: no
verdict (``Comparison.verdict is None``).
"""

from __future__ import annotations

import copy
import json
import math
import sys
import types
import warnings
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import xarray as xr

from amb_validate.errors import DataQualityWarning, InputError
from amb_validate.metrics import nested_dict
from amb_validate.metrics.orbit import ellipse_1x, mean_position
from amb_validate.metrics.ptp import peak_to_peak, peak_to_peak_per_revolution, revolutions, smax
from amb_validate.metrics.spectra import amplitude_spectrum, broadband_rms, order_amplitudes, psd
from amb_validate.roles import ROLES

__all__ = [
    "compare",
    "compare_files",
    "Comparison",
    "reduction",
    "TOLERANCE_KEYS",
    "PAPER_PTP_REDUCTION",
    "DEFAULT_SETTLE",
    "SCHEMA",
]

SCHEMA = "amb_validate.compare/1"

#: Default start of the steady-state window [s] (see the module docstring).
DEFAULT_SETTLE = 0.02
#: Log-spectral-distance band in shaft orders, and the PSD floor relative to the larger maximum [dB].
LSD_BAND_ORDERS = (0.25, 10.0)
LSD_FLOOR_DB = -80.0
#: Highest shaft order kept of the amplitude spectra (plots, netCDF file).
SPECTRUM_MAX_ORDER = 20.0
#: Smallest ellipticity 1 - b/a of both 1X orbits for which their tilt error is reported (a round
#: orbit has no major axis: its tilt is noise).
TILT_MIN_ELLIPTICITY = 0.05
#: Relative speed difference above which compare() warns that the records are not at the same speed.
SPEED_MISMATCH = 0.01
#: Largest relative difference, revolution by revolution, between a measured record's speed and its
#: simulation's speed at the same instants before compare() warns (a run-up compared with a
#: constant-speed run).  1 %, as between mean speeds: in the paper model (eq. 5) 1 % of speed moves the
#: 1X amplitude by 0.87 % and its phase by 0.89° at 12 000 r/min; at the peak of a lightly damped critical
#: speed (kd/10: ζ = 0.057, half-power band 11.7 % of the speed) 1 % is a twelfth of the band: −1.4 % in
#: amplitude, 9.7° in phase (closed form, docs/compare.md).
SPEED_PROFILE_MISMATCH = 0.01


#: The paper's peak-to-peak reductions (left journal, x direction, 12 000 r/min), quoted from the text.
PAPER_PTP_REDUCTION = {
    "reference": (
        "Zhu Yili, Zhang Yongchun, 'Influences of Assault Blocks on Rotor Vibrations in AMB System', "
        "Changzhou Institute of Technology"
    ),
    "channel": "left.x",
    "speed_rpm": 12000.0,
    "simulated": 0.35,
    "measured": 0.30,
    "quote_simulated": (
        "Sec. 4 (Fig. 5, left journal, X direction, 0-0.1 s, 12 000 r/min): "
        "'the vibration amplitude has been reduced by about 35%'"
    ),
    "quote_measured": (
        "Sec. 5 (Fig. 7, left radial sensor, X direction, 12 000 r/min): "
        "'the peak to peak amplitude has been reduced about 30%'"
    ),
}

# metric name -> how its tolerance is checked: (difference variable, scale to the tolerance's unit,
# description).  A list of variables means the check takes the worst of them.
TOLERANCE_KEYS = {
    "ptp_rel": (["ptp_rel"], 1.0, "relative S(p-p) error over the window, |sim/meas - 1| [-]"),
    "ptp_rev_rel": (["ptp_rev_mean_rel"], 1.0, "relative error of the mean per-revolution p-p [-]"),
    "smax_rel": (["smax_rel"], 1.0, "relative ISO S_max error per plane [-]"),
    "amp_1x_rel": (["amplitude_1x_rel"], 1.0, "relative 1X amplitude error [-]"),
    "phase_deg": (["phase_1x_error_rad"], 180.0 / math.pi, "1X phase error, wrapped to +-180 [deg]"),
    "semi_axes_rel": (["semi_major_rel", "semi_minor_rel"], 1.0, "relative error of the 1X ellipse semi-axes [-]"),
    "tilt_deg": (["tilt_error_rad"], 180.0 / math.pi, "1X ellipse tilt error, wrapped to +-90 [deg]"),
    "mean_offset_m": (["mean_position_difference_m"], 1.0, "difference of the mean (static) positions [m]"),
    "lsd_db": (["lsd_db"], 1.0, "log-spectral distance of the PSDs over the band [dB]"),
    "reduction_abs": (["reduction_ptp_difference"], 1.0,
                      "difference of the p-p reductions, |r_sim - r_meas| (needs both baselines) [-]"),
}

# Metrics whose reduction (1 - with / without) is reported.
_REDUCED = ("ptp", "ptp_rev_mean", "smax", "amplitude_1x")


# ------------------------------------------------------------------------------------------------
# Public API
# ------------------------------------------------------------------------------------------------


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
        differences = _differences(metrics["measured"], metrics["simulated"])
        differences["lsd_db"] = _lsd(records_for_psd["measured"], records_for_psd["simulated"], options)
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
    return cmp


def reduction(without, with_blocks, **kw) -> dict:
    """Reduction ``1 - with / without`` of the headline metrics between two records of one kind.

    A convenience around :func:`compare` (``with_blocks`` as the main record, ``without`` as its
    baseline); same keywords.  Returns ``{metric: {plane: {axis: r}}}`` (per-plane metrics
    ``{plane: r}``), ``r`` a fraction [-] (0.3 = 30 % smaller with blocks).
    """
    cmp = compare(with_blocks, baseline_measured=without, **kw)
    return cmp.reductions["measured"]


def compare_files(
    measured,
    *,
    simulate: bool = False,
    simulated=None,
    baseline=None,
    rig=None,
    params=None,
    model_options=None,
    blocks: bool | None = None,
    identified: bool = False,
    run_in: float | None = None,
    rpm: float | None = None,
    window=None,
    settle: float = DEFAULT_SETTLE,
    tolerances=None,
    channels=None,
    csv=None,
    out=None,
    progress: bool | None = None,
    argv=None,
) -> "Comparison":
    """Compare recording files with the reference model or with each other: what ``amb-validate
    compare`` does, so that Python gets the command's numbers.

    Parameters
    ----------
    measured : path or xarray.Dataset
        The recording (any file :func:`amb_validate.records.load_record` reads, or a record).
    simulate : bool
        Run the reference model matched to ``measured`` (:func:`amb_validate.sim.simulate.simulate_matched`)
        and, with ``baseline``, matched to the baseline without blocks.
    simulated : path or xarray.Dataset, optional
        Compare with this record instead (a saved simulation, a second recording); not with ``simulate``.
    baseline : path or xarray.Dataset, optional
        The same rig *without* assault blocks: reductions ``1 - with / without``.
    rig : Rig or path, optional
        For raw recordings; default: beside the file, in its properties, or its channel names
        (:func:`amb_validate.records.find_rig`).
    params : Params or path, optional
        Model parameters (default: the bundled ``paper.toml``); a :class:`Params` object is simulated as
        it is (e.g. identified parameters), with ``model_options`` on top.
    model_options : dict, optional
        Overrides of the model options.  Defaults: those the recording says it was made with
        (``amb-validate synth`` records them), then the parameter file's.
    blocks : bool, optional
        Simulate ``measured`` with assault blocks (None: what the recording says it had, else True).
        With ``baseline``, ``measured`` is the run with blocks.
    identified : bool
        With ``simulate``: first identify ``measured``'s unbalance (:func:`amb_validate.ident.identify`,
        the Kalman filter of ``amb-validate identify``) and simulate with it (``Params.with_identified``);
        a note gives the estimate.
    run_in : float, optional
        Simulated time [s] before the record, discarded (default
        :data:`amb_validate.sim.simulate.DEFAULT_RUN_IN`, 1 s).
    rpm : float, optional
        Shaft speed [r/min] of recordings without a keyphasor.
    window, settle, tolerances, channels
        As in :func:`compare`.
    csv : dict, optional
        ``{"sample_rate": HZ, "channels": [...]}`` for header-less CSV files.
    out : path, optional
        Write the report folder here (:meth:`Comparison.save`); checked before anything is computed.
    progress : bool, optional
        tqdm bar of the steps on stderr (default: when stderr is a terminal).
    argv : list of str, optional
        The command line recorded in the provenance (default ``sys.argv``).

    Returns
    -------
    Comparison
        With ``provenance`` filled and ``options["notes"]``: which rig each record used and where the
        simulation settings came from (also printed in :meth:`Comparison.table`).
    """
    from tqdm import tqdm

    from amb_validate.report.provenance import collect

    if simulate and simulated is not None:
        raise InputError("--sim and --simulated exclude each other (run the model, or compare with a file)")
    if tolerances and not (simulate or simulated is not None):
        raise InputError("--tolerance needs something to compare with: add --sim or --simulated FILE")
    if model_options and not simulate:
        raise InputError("--model-option needs --sim (it changes the model that is run)")
    if blocks is not None and not simulate:
        raise InputError("--blocks/--no-blocks need --sim (they say what to simulate)")
    if identified and not simulate:
        raise InputError("--identified needs --sim (it changes the model that is run)")
    if blocks is False and baseline is not None:
        raise InputError("--no-blocks needs --sim and no --baseline (with --baseline, MEASURED is the run with blocks)")
    if simulate and run_in is not None:
        from amb_validate.sim.simulate import MAX_RUN_IN

        if not 0 <= float(run_in) <= MAX_RUN_IN:
            raise InputError(f"--run-in {run_in:g}: must be a time from 0 to {MAX_RUN_IN:g} s (the PID transient "
                             "it lets settle decays with ~0.14 s)")
    steps = 2 + (baseline is not None) + simulate * (1 + (baseline is not None) + bool(identified)) + (out is not None)
    with tqdm(total=steps, desc="compare", unit="step", file=sys.stderr, leave=False,
              disable=None if progress is None else not progress) as bar:
        def step(what):
            bar.set_postfix_str(what)
            bar.update(0)

        step("reading")
        notes = []
        meas = _record(measured, rig, rpm, csv, "measured", notes)
        bar.update(1)
        base = sim = base_sim = None
        if baseline is not None:
            step("reading baseline")
            base = _record(baseline, rig, rpm, csv, "baseline_measured", notes)
            bar.update(1)
        if simulated is not None:
            sim = _record(simulated, rig, rpm, csv, "simulated", notes)
        model, used_options = None, None
        if simulate:
            model, blocks, used_options = _matched_model(meas, params, model_options, blocks, notes,
                                                         baseline=base)
        if out is not None:
            from amb_validate.report.html import check_report_folder

            check_report_folder(out, _input_files(meas, base, sim, model))  # before the simulation, not after
        if simulate and identified:
            from amb_validate.ident import identified_params

            step("identifying the unbalance")
            model, ident = identified_params(meas, model, blocks=blocks, window=window)
            notes.append(f"--identified: simulating with the unbalance the Kalman filter found: {ident!r}")
            bar.update(1)
        if simulate:
            from amb_validate.sim.simulate import DEFAULT_RUN_IN, simulate_matched

            run_in = DEFAULT_RUN_IN if run_in is None else float(run_in)
            step("simulating with blocks" if blocks else "simulating without blocks")
            sim = simulate_matched(meas, model, blocks=blocks, window=window, rpm=rpm, run_in=run_in).to_dataset()
            bar.update(1)
            if base is not None:
                step("simulating without blocks")
                base_sim = simulate_matched(base, model, blocks=False, window=window, rpm=rpm,
                                            run_in=run_in).to_dataset()
                bar.update(1)
        step("comparing")
        cmp = compare(meas, sim, baseline_measured=base, baseline_simulated=base_sim, window=window,
                      settle=settle, tolerances=tolerances or None, channels=list(channels or []) or None)
        bar.update(1)
        cmp.options["notes"] = notes
        options = {"sim": bool(simulate), "identified": bool(identified), "run_in_s": run_in if simulate else None,
                   "model_options": dict(model_options or {}),
                   "model_options_used": used_options,
                   "blocks": blocks if simulate else None, "window": window, "settle": settle, "rpm": rpm,
                   "tolerances": dict(tolerances or {}), "channels": list(channels or []),
                   "alignment": {k: v for k, v in cmp.options.items() if k != "notes"}, "notes": notes}
        rig_file = next((r.attrs.get("rig_file") for r in (meas, base, sim) if r is not None and r.attrs.get("rig_file")),
                        None)
        cmp.provenance = collect({"measured": _path_of(measured), "baseline_measured": _path_of(baseline),
                                  "simulated": _path_of(simulated)},
                                 params=model.source_file if model is not None else None, rig=rig_file,
                                 options=options, argv=argv)
        if out is not None:
            step("writing report")
            cmp.save(out, provenance=cmp.provenance)
            bar.update(1)
    return cmp


def _path_of(item):
    return None if item is None or isinstance(item, xr.Dataset) else str(item)


def _record(item, rig, rpm, csv, role, notes) -> xr.Dataset:
    """A record for ``role`` from a path (:func:`amb_validate.records.load_record`) or a Dataset; notes
    which rig it went through."""
    from amb_validate.records import load_record

    ds = item if isinstance(item, xr.Dataset) else load_record(item, rig, rpm=rpm, csv=csv)
    if ds.attrs.get("rig_source"):
        notes.append(f"{role}: rig from {ds.attrs['rig_source']}")
    try:
        rig_file = json.loads(ds.attrs.get("calibration") or "{}").get("rig_file")
    except ValueError:
        rig_file = None
    if rig_file:
        ds.attrs["rig_file"] = rig_file
    return ds


def _recorded(ds) -> dict:
    try:
        return json.loads(ds.attrs.get("recorded_settings") or "{}")
    except ValueError:
        return {}


def _matched_model(meas, params, model_options, blocks, notes, *, baseline=None):
    """(Params with the options in force, blocks, the options used): the recording's own settings
    (``recorded_settings``, from ``amb-validate synth``) are the defaults, the caller's override them.
    With a baseline, MEASURED is the run with blocks whatever it says (a contradiction is warned)."""
    from amb_validate.model.params import Params, load_params

    recorded = _recorded(meas)
    if baseline is not None:
        for ds, expected, role in ((meas, True, "MEASURED"), (baseline, False, "--baseline")):
            said = _recorded(ds).get("blocks")
            if said is not None and said != expected:
                warnings.warn(f"{_name(ds, role)}: its properties say it was made {'with' if said else 'without'} "
                              f"assault blocks, but {role} is the run {'with' if expected else 'without'} them",
                              DataQualityWarning, stacklevel=4)
        recorded.pop("blocks", None)
    used = {**recorded.get("model_options", {}), **dict(model_options or {})}
    if isinstance(params, Params):
        model = params.replace(options=params.options.replace(**used)) if used else params
    else:
        model = load_params(params, options=used or None)
    from_file = []
    if blocks is None and "blocks" in recorded:
        blocks = bool(recorded["blocks"])
        from_file.append(f"blocks {'yes' if blocks else 'no'}")
    inherited = {k: v for k, v in recorded.get("model_options", {}).items() if k not in (model_options or {})}
    from_file += [f"{k}={v}" for k, v in inherited.items()]
    if from_file:
        notes.append(f"simulation: {', '.join(from_file)} from MEASURED's properties (how it was made); "
                     "override with --blocks/--no-blocks, --model-option KEY=VALUE")
    return model, (True if blocks is None else blocks), used


def _input_files(*records) -> list:
    """Every file a comparison reads: the records' sources and rig files, and the parameter file."""
    files = []
    for r in records:
        if r is None:
            continue
        if isinstance(r, xr.Dataset):
            files += [r.attrs.get("source_file"), r.attrs.get("rig_file")]
        else:  # Params
            files.append(r.source_file)
    return [f for f in files if f and not str(f).startswith("<")]


@dataclass
class Comparison:
    """Result of :func:`compare`.  Numbers are SI (m, rad) or dimensionless fractions; nested plain
    dicts ``{plane: {axis: value}}`` (per-plane metrics ``{plane: value}``), NaN stored as None.

    Attributes
    ----------
    metrics : dict
        ``{role: {name: nested}}``, role in ``measured, simulated, baseline_measured,
        baseline_simulated``; names ``ptp_m``, ``ptp_rev_mean_m``, ``ptp_rev_std_m``, ``ptp_rev_max_m``,
        ``ptp_rev_min_m``, ``smax_m``, ``mean_position_m``, ``amplitude_1x_m``, ``phase_1x_rad``,
        ``semi_major_m``, ``semi_minor_m``, ``tilt_rad``, ``whirl``, ``amplitude_2x_m``,
        ``amplitude_3x_m``, ``broadband_rms_m``.
    differences : dict or None
        Simulated relative to measured (names in the module docstring); None without a simulation.
    reductions : dict or None
        ``{"measured"|"simulated": {metric: nested}}`` fractions ``1 - with / without``.
    per_revolution : dict
        ``{role: {plane: {axis: [p-p of each revolution]}}}`` [m].
    tolerances, verdict : dict or None
        The limits asked for and ``{"passed": bool, "checks": [...]}``.
    options : dict
        How the records were aligned (window per role, revolutions, sample rate, resampling, band).
    sources : dict
        ``{role: source file}``.
    paper : dict
        :data:`PAPER_PTP_REDUCTION`.
    provenance : dict
        Filled by :meth:`save` / the CLI (package versions, files and their sha256, command line).
    aligned, padded, spectra : dict
        The aligned records (whole revolutions, common rate; ``padded`` with one more sample at each
        end, as the per-revolution metrics need) and their amplitude spectra, for the plots; not part
        of the JSON (empty after :meth:`from_json`).
    """

    metrics: dict
    differences: dict | None
    reductions: dict | None
    per_revolution: dict
    tolerances: dict | None
    options: dict
    sources: dict
    paper: dict
    verdict: dict | None = None
    provenance: dict = field(default_factory=dict)
    aligned: dict = field(default_factory=dict, repr=False)
    padded: dict = field(default_factory=dict, repr=False)
    spectra: dict = field(default_factory=dict, repr=False)

    @property
    def passed(self) -> bool | None:
        """True / False when tolerances were given, None otherwise."""
        return None if self.verdict is None else bool(self.verdict["passed"])

    @property
    def roles(self) -> list:
        return [r for r in ROLES if r in self.metrics]

    # -- serialisation --------------------------------------------------------------------------

    def to_dict(self) -> dict:
        """Everything but the traces, as plain JSON-ready Python objects."""
        return copy.deepcopy({
            "schema": SCHEMA,
            "sources": self.sources,
            "options": self.options,
            "metrics": self.metrics,
            "differences": self.differences,
            "reductions": self.reductions,
            "per_revolution": self.per_revolution,
            "paper": self.paper,
            "tolerances": self.tolerances,
            "verdict": self.verdict,
            "provenance": self.provenance,
        })

    def to_json(self, indent=1) -> str:
        """JSON text of :meth:`to_dict` (NaN as null, strict JSON)."""
        return json.dumps(_json_safe(self.to_dict()), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict) -> "Comparison":
        if d.get("schema") != SCHEMA:
            raise InputError(f"not a comparison of schema {SCHEMA!r} (schema = {d.get('schema')!r})")
        return cls(
            metrics=d["metrics"], differences=d["differences"], reductions=d["reductions"],
            per_revolution=d["per_revolution"], tolerances=d["tolerances"], options=d["options"],
            sources=d["sources"], paper=d["paper"], verdict=d["verdict"], provenance=d.get("provenance") or {},
        )

    @classmethod
    def from_json(cls, text: str) -> "Comparison":
        """Inverse of :meth:`to_json` (the traces and spectra are not stored, so trace, orbit and
        spectrum plots are unavailable on the result)."""
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"comparison JSON is malformed: {exc}") from None
        return cls.from_dict(d)

    def to_dataset(self) -> xr.Dataset:
        """The numbers as one netCDF-safe Dataset.

        Variables ``<metric>(role, plane[, axis])``, ``diff_<name>(plane[, axis])``,
        ``reduction_<metric>(side, plane[, axis])``, ``ptp_per_revolution(role, plane, axis,
        revolution)``, ``spectrum_<role>(frequency_<role>, plane, axis)``; attrs ``verdict``,
        ``tolerances``, ``options``, ``sources``, ``paper``, ``provenance`` (JSON strings).
        """
        out = xr.Dataset()
        roles = self.roles
        for name in self.metrics[roles[0]]:
            if name == "whirl":
                continue
            arrays = [_from_nested(self.metrics[r][name]) for r in roles]
            out[name] = xr.concat(arrays, dim="role").assign_coords(role=roles)
        out["whirl"] = xr.concat([_from_nested(self.metrics[r]["whirl"]).astype(str) for r in roles],
                                 dim="role").assign_coords(role=roles)
        for name, nested in (self.differences or {}).items():
            out[f"diff_{name}"] = _from_nested(nested)
        if self.reductions:
            sides = list(self.reductions)
            for name in self.reductions[sides[0]]:
                arrays = [_from_nested(self.reductions[s][name]) for s in sides]
                out[f"reduction_{name}"] = xr.concat(arrays, dim="side").assign_coords(side=sides)
        out["ptp_per_revolution"] = xr.concat(
            [_from_nested(self.per_revolution[r]) for r in roles], dim="role").assign_coords(role=roles)
        out["ptp_per_revolution"].attrs["units"] = "m"
        for role, spec in self.spectra.items():
            out[f"spectrum_{role}"] = spec.rename(frequency=f"frequency_{role}")
        for key in ("verdict", "tolerances", "options", "sources", "paper", "provenance"):
            out.attrs[key] = json.dumps(_json_safe(getattr(self, key)))
        out.attrs["schema"] = SCHEMA
        return out

    # -- display and output ---------------------------------------------------------------------

    def __repr__(self) -> str:
        from amb_validate.report.text import summary_text

        return summary_text(self)

    def _repr_html_(self) -> str:
        from amb_validate.report.html import summary_html

        return summary_html(self)

    def table(self, channels=None) -> str:
        """The at-a-glance text table (µm, degrees, %) the CLI prints; ``channels`` (``"plane.axis"``)
        restricts its rows."""
        from amb_validate.report.text import format_table

        return format_table(self, channels)

    def plot(self) -> dict:
        """Figures ``{name: matplotlib Figure}``: ``traces``, ``orbits``, ``spectra`` (need the aligned
        records, i.e. not after :meth:`from_json`) and ``ptp_per_revolution``."""
        from amb_validate.plot.compare import comparison_figures

        return comparison_figures(self)

    def save(self, directory, *, provenance=None) -> dict:
        """Write ``comparison.json``, ``comparison.nc``, the PNG figures and a self-contained
        ``report.html`` into ``directory`` (created if missing), each atomically; never overwrites
        an input file.  Returns ``{name: path}``."""
        from amb_validate.report.html import save_report

        return save_report(self, directory, provenance=provenance)


# ------------------------------------------------------------------------------------------------
# Input checks
# ------------------------------------------------------------------------------------------------


def _name(ds, role) -> str:
    return str((getattr(ds, "attrs", {}) or {}).get("source_file") or f"<{role} dataset>")


def _check_layout(ds, role) -> None:
    if not isinstance(ds, xr.Dataset):
        raise InputError(f"<{role}>: expected an xarray Dataset in the common data model, got {type(ds).__name__}")
    if "displacement" not in ds.variables:
        raise InputError(f"{_name(ds, role)}: the {role} record has no 'displacement' variable "
                         "(convert raw volts with calibration.to_displacement first)")
    if set(ds["displacement"].dims) != {"time", "plane", "axis"}:
        raise InputError(f"{_name(ds, role)}: displacement must have dims (time, plane, axis), "
                         f"has {ds['displacement'].dims}")
    units = ds["displacement"].attrs.get("units")
    if units is not None and str(units) != "m":  # the common data model is in metres (DESIGN.md)
        raise InputError(f"{_name(ds, role)}: displacement is in {units!r}; the common data model is in "
                         "metres (units = 'm')")
    t = np.asarray(ds["time"].values, dtype=float) if "time" in ds.coords else None
    if t is not None and not (t.size >= 2 and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0)):
        raise InputError(f"{_name(ds, role)}: time must be finite and strictly increasing with at least 2 "
                         "samples")
    if t is not None and _not_uniform(t):
        from amb_validate.metrics._common import non_uniform_message

        raise InputError(non_uniform_message(_name(ds, role), np.diff(t)))
    if "sample_rate" in ds.attrs and _attr_rate(ds) is None and not _is_nan(ds.attrs["sample_rate"]):
        raise InputError(f"{_name(ds, role)}: attribute sample_rate = {ds.attrs['sample_rate']!r} is not a positive "
                         "number of Hz (NaN: none known)")
    rate = _attr_rate(ds)
    if t is not None and rate is not None and not math.isclose(rate * (t[-1] - t[0]) / (t.size - 1), 1.0, rel_tol=1e-6):
        raise InputError(f"{_name(ds, role)}: attribute sample_rate = {rate:g} Hz disagrees with the time "
                         f"coordinate ({(t.size - 1) / (t[-1] - t[0]):.9g} Hz)")
    axes = [str(a) for a in ds["axis"].values]
    if "x" not in axes or "y" not in axes:
        raise InputError(f"{_name(ds, role)}: axis labels must include 'x' and 'y', got {axes}")
    if "rotor_angle" not in ds.variables and ds.attrs.get("speed_rpm") is None:
        raise InputError(f"{_name(ds, role)}: the {role} record has neither 'rotor_angle' nor a "
                         "'speed_rpm' attribute; revolutions cannot be found (give the speed: --rpm on the command line)")


def _not_uniform(t: np.ndarray) -> bool:
    """Sample times whose steps differ from the median step by more than 1e-6 of it (as the metrics)."""
    steps = np.diff(t)
    dt = float(np.median(steps))
    return bool(np.max(np.abs(steps - dt)) > 1e-6 * dt)


def _labels(ds):
    return [str(p) for p in ds["plane"].values], [str(a) for a in ds["axis"].values]


def _check_same_channels(records) -> None:
    ref = _labels(records["measured"])
    for role, ds in records.items():
        if _labels(ds) != ref:
            raise InputError(f"{_name(ds, role)}: planes/axes {_labels(ds)} differ from the measured "
                             f"record's {ref}")


def _check_channels(channels, ds) -> list:
    planes, axes = _labels(ds)
    every = [f"{p}.{a}" for p in planes for a in axes]
    if channels is None:
        return every
    chans = [str(c) for c in ([channels] if isinstance(channels, str) else channels)]
    bad = [c for c in chans if c not in every]
    if bad or not chans:
        raise InputError(f"unknown channel(s) {bad or chans}; use plane.axis among {', '.join(every)}")
    return chans


def _check_tolerances(tolerances, records) -> dict | None:
    if not tolerances:
        return None
    out = {}
    for key, value in dict(tolerances).items():
        if key not in TOLERANCE_KEYS:
            raise InputError(f"unknown tolerance {key!r}; known: {', '.join(TOLERANCE_KEYS)}")
        try:
            limit = float(value)
        except (TypeError, ValueError):
            raise InputError(f"tolerance {key} = {value!r} is not a number") from None
        if not (math.isfinite(limit) and limit >= 0):
            raise InputError(f"tolerance {key} = {value!r} must be a finite number >= 0")
        out[key] = limit
    if "reduction_abs" in out and not {"baseline_measured", "baseline_simulated"} <= set(records):
        raise InputError("tolerance reduction_abs needs both baselines (a measured and a simulated "
                         "record without blocks)")
    if "phase_deg" in out:
        for role in ("measured", "simulated"):
            if role in records and "rotor_angle" not in records[role].variables:
                raise InputError(f"{_name(records[role], role)}: tolerance phase_deg needs a 1X phase "
                                 f"reference, but the {role} record has no rotor_angle (keyphasor)")
    return out


def _is_nan(value) -> bool:
    try:
        return math.isnan(float(value))
    except (TypeError, ValueError):
        return False


def _attr_rate(ds) -> float | None:
    """``attrs["sample_rate"]`` [Hz] when it is a positive finite number (else None: the time says it)."""
    try:
        fs = float(ds.attrs.get("sample_rate"))
    except (TypeError, ValueError):
        return None
    return fs if math.isfinite(fs) and fs > 0 else None


def _sample_rate(ds) -> float:
    fs = _attr_rate(ds)
    if fs is not None:
        return fs
    t = np.asarray(ds["time"].values, dtype=float)
    if t.size < 2:
        raise InputError(f"{_name(ds, 'input')}: fewer than 2 samples")
    return float((t.size - 1) / (t[-1] - t[0]))


# ------------------------------------------------------------------------------------------------
# Alignment
# ------------------------------------------------------------------------------------------------


def _core(ds) -> xr.Dataset:
    """Only what the comparison uses: displacement, rotor_angle and the scalar attrs."""
    keep = ["displacement"] + (["rotor_angle"] if "rotor_angle" in ds.variables else [])
    out = ds[keep].transpose("time", "plane", "axis")
    attrs = {k: v for k, v in ds.attrs.items() if isinstance(v, (str, int, float))}
    out.attrs = attrs
    return out


def resample(ds: xr.Dataset, sample_rate: float) -> xr.Dataset:
    """``displacement`` (and ``rotor_angle``) at ``sample_rate`` [Hz], anti-aliased (module docstring).

    The new time base starts at the record's first sample and never runs past its last.
    """
    fs = _sample_rate(ds)
    t = np.asarray(ds["time"].values, dtype=float)
    x = np.asarray(ds["displacement"].transpose("time", "plane", "axis").values, dtype=float)
    ratio = sample_rate / fs
    frac = Fraction(ratio).limit_denominator(1000)
    if abs(float(frac) - ratio) <= 1e-9 * ratio:
        import scipy.signal

        y = scipy.signal.resample_poly(x, frac.numerator, frac.denominator, axis=0, padtype="line")
        t_new = t[0] + np.arange(y.shape[0]) / sample_rate
        method = f"resample_poly up={frac.numerator} down={frac.denominator}"
    else:
        import scipy.signal

        sos = scipy.signal.butter(8, 0.4 * sample_rate, fs=fs, output="sos")
        xf = scipy.signal.sosfiltfilt(sos, x, axis=0)
        n_new = int(math.floor((t[-1] - t[0]) * sample_rate + 1e-9)) + 1
        t_new = t[0] + np.arange(n_new) / sample_rate
        flat = xf.reshape(x.shape[0], -1)
        y = np.stack([np.interp(t_new, t, flat[:, c]) for c in range(flat.shape[1])], axis=1).reshape(
            (n_new,) + x.shape[1:])
        method = "butterworth-8 low-pass at 0.4 fs_new + linear interpolation"
    keep = t_new <= t[-1] + 1e-12 * max(1.0, abs(t[-1]))
    t_new, y = t_new[keep], y[keep]
    out = xr.Dataset(
        {"displacement": (("time", "plane", "axis"), y, dict(ds["displacement"].attrs))},
        coords={"time": t_new, "plane": ds["plane"].values, "axis": ds["axis"].values},
        attrs=dict(ds.attrs) | {"sample_rate": float(sample_rate), "resampled_from_hz": fs,
                                "resampling": method},
    )
    if "rotor_angle" in ds.variables:
        out["rotor_angle"] = ("time", np.interp(t_new, t, np.asarray(ds["rotor_angle"].values, float)),
                              dict(ds["rotor_angle"].attrs))
    return out


def _revolution_starts(ds, t0, t1, role) -> np.ndarray:
    """Global sample indices of the boundaries of the whole revolutions inside [t0, t1], i.e.
    ``n + 1`` boundaries for ``n`` revolutions -- the revolutions the metrics themselves use
    (:func:`amb_validate.metrics.revolutions`: keyphasor to keyphasor, or blocks of fs/f samples)."""
    t = np.asarray(ds["time"].values, dtype=float)
    inside = np.flatnonzero((t >= t0) & (t <= t1))
    if inside.size < 2:
        raise InputError(f"{_name(ds, role)}: window ({t0:g}, {t1:g}) s holds fewer than 2 samples "
                         f"(record spans {t[0]:g} to {t[-1]:g} s)")
    revs = revolutions(ds, window=(t0, t1))
    if revs.sizes["revolution"] == 0:
        return np.zeros(0, dtype=np.int64)
    return np.append(revs["start_index"].values, revs["stop_index"].values[-1]).astype(np.int64)


def _align(records, fs, window, settle):
    """Resample to ``fs``, cut the window and the same number of whole revolutions from each record.

    Returns ``{role: (exact, padded)}`` and the options dict; ``exact`` holds the whole revolutions
    only, ``padded`` one more sample at each end (for the per-revolution metrics, which detect a
    revolution boundary as a change of turn between two samples).
    """
    resampled = {}
    for role, ds in records.items():
        core = _core(ds)
        if abs(_sample_rate(core) / fs - 1.0) > 1e-9:
            core = resample(core, fs)
        resampled[role] = core
    if window is None:
        if not (math.isfinite(float(settle)) and settle >= 0):
            raise InputError(f"settle must be a time >= 0 [s], got {settle!r}")
        t0, t1 = float(settle), math.inf
    else:
        try:
            t0, t1 = (float(v) for v in window)
        except (TypeError, ValueError):
            raise InputError(f"window must be a pair (t0, t1) [s], got {window!r}") from None
        if not t1 > t0:
            raise InputError(f"window ({t0:g}, {t1:g}) s is empty (t1 must exceed t0)")
    starts = {role: _revolution_starts(ds, t0, t1, role) for role, ds in resampled.items()}
    n_rev = min(s.size - 1 for s in starts.values())
    if n_rev < 1:
        short = min(starts, key=lambda r: starts[r].size)
        raise InputError(f"{_name(records[short], short)}: the window ({t0:g}, {t1:g}) s holds no whole "
                         "revolution; use a longer record or window")
    aligned, windows = {}, {}
    for role, ds in resampled.items():
        i0, i1 = int(starts[role][0]), int(starts[role][n_rev])
        exact = ds.isel(time=slice(i0, i1))
        pad_lo = 1 if ("rotor_angle" in ds.variables and i0 > 0) else 0
        pad_hi = 1 if ("rotor_angle" in ds.variables and i1 < ds.sizes["time"]) else 0
        padded = ds.isel(time=slice(i0 - pad_lo, i1 + pad_hi))
        aligned[role] = (exact, padded)
        t = exact["time"].values
        windows[role] = [float(t[0]), float(t[-1])]
    options = {
        "window_requested_s": None if window is None else [t0, t1],
        "settle_s": float(settle) if window is None else None,
        "window_s": windows,
        "n_revolutions": int(n_rev),
        "sample_rate_hz": float(fs),
        "resampled": {role: ds.attrs.get("resampling") for role, ds in resampled.items()
                      if "resampling" in ds.attrs},
        "kind": {role: str(records[role].attrs.get("kind", "")) for role in resampled},
        "quality_flags": {role: _flag_counts(records[role]) for role in resampled},
        "phase_reference": {role: ("rotor_angle" if "rotor_angle" in ds.variables else "window start")
                            for role, ds in resampled.items()},
        "speed_rpm": {role: _speed_rpm(ex) for role, (ex, _) in aligned.items()},
    }
    return aligned, options


def _flag_counts(ds) -> dict:
    """Non-zero quality-flag counts of a measured record, ``{channel: {flag: count}}`` (from the
    ``quality_flags`` JSON attr that calibration.to_displacement writes; {} when absent)."""
    try:
        flags = json.loads(ds.attrs.get("quality_flags") or "{}")
    except (TypeError, ValueError):
        return {}
    out = {}
    for channel, entry in flags.items() if isinstance(flags, dict) else ():
        counts = {flag: item["count"] for flag, item in (entry.items() if isinstance(entry, dict) else ())
                  if isinstance(item, dict) and item.get("count")}
        if counts:
            out[channel] = counts
    return out


def _speed_rpm(ds) -> float:
    if "rotor_angle" in ds.variables:
        a = np.asarray(ds["rotor_angle"].values, float)
        t = np.asarray(ds["time"].values, float)
        # whole revolutions: angle(t_last + dt) - angle(t0) = 2 pi n; use the slope over the samples
        return float(np.polyfit(t - t[0], a, 1)[0] * 60.0 / (2 * math.pi))
    return float(ds.attrs["speed_rpm"])


def _warn_speed_mismatch(aligned) -> None:
    speeds = {role: _speed_rpm(ex) for role, (ex, _) in aligned.items()}
    ref = speeds["measured"]
    for role, s in speeds.items():
        if abs(s / ref - 1.0) > SPEED_MISMATCH:
            warnings.warn(f"{_name(aligned[role][0], role)}: {role} speed {s:.6g} r/min differs from the "
                          f"measured {ref:.6g} r/min by more than {SPEED_MISMATCH:.0%}",
                          DataQualityWarning, stacklevel=3)


def _revolution_speeds(ds):
    """(mid-times [s], speeds [r/min]) of the whole revolutions of a record with ``rotor_angle``, else None."""
    if "rotor_angle" not in ds.variables:
        return None
    revs = revolutions(ds)
    t = np.asarray(ds["time"].values, float)
    a = np.asarray(ds["rotor_angle"].values, float)
    i0 = revs["start_index"].values - int(np.searchsorted(t, t[0]))
    i1 = np.minimum(revs["stop_index"].values - int(np.searchsorted(t, t[0])), t.size - 1)
    ok = i1 > i0
    i0, i1 = i0[ok], i1[ok]
    return 0.5 * (t[i0] + t[i1]), (a[i1] - a[i0]) / (t[i1] - t[i0]) * 60.0 / (2 * math.pi)


def _warn_speed_profile(aligned) -> None:
    """Warn when a measured record's speed varies and its simulation does not follow it (a run-up compared
    with a constant-speed run): their speeds at the same instants differ by more than SPEED_PROFILE_MISMATCH."""
    for meas_role, sim_role in (("measured", "simulated"), ("baseline_measured", "baseline_simulated")):
        if meas_role not in aligned or sim_role not in aligned:
            continue
        meas, sim = aligned[meas_role][1], aligned[sim_role][1]  # padded: every whole revolution has its ends
        measured = _revolution_speeds(meas)
        if measured is None or measured[1].size < 2:
            continue
        t_m, n_m = measured
        simulated = _revolution_speeds(sim)
        if simulated is None or simulated[1].size < 2:
            n_s = np.full(n_m.shape, _speed_rpm(sim))
        else:
            n_s = np.interp(t_m, *simulated)
        deviation = float(np.max(np.abs(n_s / n_m - 1.0)))
        if deviation <= SPEED_PROFILE_MISMATCH:
            continue
        spread = (n_m.max() - n_m.min()) / n_m.mean()
        how = ("ran through another speed profile" if sim.attrs.get("speed_profile")
               else f"ran at a constant {float(np.mean(n_s)):.6g} r/min (no speed profile)")
        warnings.warn(f"{_name(meas, meas_role)}: the {meas_role} speed varies from {n_m.min():.6g} to {n_m.max():.6g} "
                      f"r/min ({spread:.1%}) over the compared revolutions but the {sim_role} record {how}: up to "
                      f"{deviation:.1%} apart, more than {SPEED_PROFILE_MISMATCH:.0%}; simulate through the "
                      "measured speed (simulate_matched follows it by default)", DataQualityWarning, stacklevel=3)
def _warn_constant_channels(aligned) -> None:
    """A channel holding one value over the window (a dead or railed probe, a zeroed record) has no
    vibration: its relative differences are infinite or undefined -- say so rather than let them pass."""
    for role, (ex, _) in aligned.items():
        x = np.asarray(ex["displacement"].values, dtype=float)
        flat = np.ptp(x, axis=0) == 0
        if flat.any():
            names = [f"{p}.{a}" for (i, p) in enumerate(ex["plane"].values) for (j, a) in enumerate(ex["axis"].values)
                     if flat[i, j]]
            warnings.warn(f"{_name(ex, role)}: {role} channel(s) {', '.join(names)} hold one constant value over the "
                          "window (dead probe?): their relative differences are infinite or undefined",
                          DataQualityWarning, stacklevel=3)


# ------------------------------------------------------------------------------------------------
# Metrics, differences, reductions
# ------------------------------------------------------------------------------------------------


def _side_metrics(exact, padded) -> dict:
    """Every metric of one aligned record (xarray objects; the ``_`` keys are for plots / LSD)."""
    ptp = peak_to_peak(exact)
    per_rev = peak_to_peak_per_revolution(padded)
    s = smax(exact, diameter=False)
    e = ellipse_1x(padded)
    orders = order_amplitudes(padded, orders=(1, 2, 3))["amplitude"]  # 1X in the basis: no leak into 2X
    spec = amplitude_spectrum(exact)
    f1 = float(e.attrs["speed_hz"])
    spec = spec.sel(frequency=slice(0.0, SPECTRUM_MAX_ORDER * f1))  # what the plots and files need
    has_angle = "rotor_angle" in exact.variables
    return {
        "ptp": ptp,
        "ptp_rev_mean": per_rev["mean"],
        "ptp_rev_std": per_rev["std"],
        "ptp_rev_max": per_rev["max"],
        "ptp_rev_min": per_rev["min"],
        "smax": s["smax"],
        "mean_position": mean_position(exact),
        "amplitude_1x": e["amplitude_1x"],
        "phase_1x": e["phase_1x"] if has_angle else xr.full_like(e["phase_1x"], np.nan),
        "semi_major": e["semi_major"],
        "semi_minor": e["semi_minor"],
        "tilt": e["tilt"],
        "whirl": e["whirl"],
        "amplitude_2x": orders.sel(order=2.0, drop=True),
        "amplitude_3x": orders.sel(order=3.0, drop=True),
        "broadband_rms": broadband_rms(exact),
        "_per_revolution": per_rev["ptp"].transpose("plane", "axis", "revolution"),
        "_spectrum": spec,
        "_record": exact,  # the PSDs need a segment length common to both sides: see _lsd
    }


_UNIT_SUFFIX = {
    "ptp": "_m", "ptp_rev_mean": "_m", "ptp_rev_std": "_m", "ptp_rev_max": "_m", "ptp_rev_min": "_m",
    "smax": "_m", "mean_position": "_m", "amplitude_1x": "_m", "phase_1x": "_rad", "semi_major": "_m",
    "semi_minor": "_m", "tilt": "_rad", "whirl": "", "amplitude_2x": "_m", "amplitude_3x": "_m",
    "broadband_rms": "_m",
}


def _wrap(angle, period):
    """Wrap to (-period/2, period/2]."""
    w = np.mod(np.asarray(angle, float) + period / 2, period) - period / 2
    return np.where(w <= -period / 2, w + period, w)


def _rel(sim, meas):
    with np.errstate(divide="ignore", invalid="ignore"):
        return sim / meas - 1.0


def _ellipticity(side):
    """``1 - b / a`` of the 1X ellipse (0 for a circle, 1 for a line)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return 1.0 - side["semi_minor"] / side["semi_major"]


def _tilt_error(m, s):
    """Tilt ``sim - meas`` wrapped to (-pi/2, pi/2]; NaN where either orbit is too round for its
    tilt to mean anything (ellipticity below :data:`TILT_MIN_ELLIPTICITY`)."""
    err = xr.apply_ufunc(_wrap, s["tilt"] - m["tilt"], kwargs={"period": math.pi})
    defined = (_ellipticity(m) >= TILT_MIN_ELLIPTICITY) & (_ellipticity(s) >= TILT_MIN_ELLIPTICITY)
    return err.where(defined)


def _differences(m, s) -> dict:
    out = {
        "ptp_rel": _rel(s["ptp"], m["ptp"]),
        "ptp_rev_mean_rel": _rel(s["ptp_rev_mean"], m["ptp_rev_mean"]),
        "smax_rel": _rel(s["smax"], m["smax"]),
        "amplitude_1x_rel": _rel(s["amplitude_1x"], m["amplitude_1x"]),
        "phase_1x_error_rad": xr.apply_ufunc(_wrap, s["phase_1x"] - m["phase_1x"], kwargs={"period": 2 * math.pi}),
        "semi_major_rel": _rel(s["semi_major"], m["semi_major"]),
        "semi_minor_rel": _rel(s["semi_minor"], m["semi_minor"]),
        "tilt_error_rad": _tilt_error(m, s),
        "mean_position_difference_m": s["mean_position"] - m["mean_position"],
        "amplitude_2x_rel": _rel(s["amplitude_2x"], m["amplitude_2x"]),
        "broadband_rms_rel": _rel(s["broadband_rms"], m["broadband_rms"]),
    }
    for name, da in out.items():
        da.attrs = {"units": "rad" if name.endswith("_rad") else ("m" if name.endswith("_m") else "1")}
    return out


def _lsd(meas: xr.Dataset, sim: xr.Dataset, options: dict) -> xr.DataArray:
    """Log-spectral distance [dB] per probe (definition in the module docstring)."""
    p_m = psd(meas)
    nperseg = min(int(p_m.attrs["nperseg"]), sim.sizes["time"])
    if nperseg != p_m.attrs["nperseg"]:
        p_m = psd(meas, nperseg=nperseg)
    p_s = psd(sim, nperseg=nperseg)
    f1 = options["speed_rpm"]["measured"] / 60.0
    lo = LSD_BAND_ORDERS[0] * f1
    hi = min(LSD_BAND_ORDERS[1] * f1, 0.5 * options["sample_rate_hz"])
    freq = p_m["frequency"].values
    sel = (freq >= lo) & (freq <= hi)
    if np.count_nonzero(sel) < 2:
        raise InputError(f"log-spectral distance: the band {lo:g}-{hi:g} Hz holds fewer than 2 PSD bins")
    a = p_m.values[sel]
    b = p_s.values[sel]
    floor = np.maximum(a.max(axis=0), b.max(axis=0)) * 10.0 ** (LSD_FLOOR_DB / 10.0)
    floor = np.where(floor > 0, floor, np.finfo(float).tiny)  # both spectra zero (constant records): 0 dB, not 0/0
    d = 10.0 * np.log10(np.maximum(b, floor) / np.maximum(a, floor))
    lsd = np.sqrt(np.mean(d * d, axis=0))
    options["lsd"] = {"band_hz": [float(lo), float(hi)], "nperseg": int(nperseg),
                      "resolution_hz": float(p_m.attrs["resolution_hz"]), "floor_db": LSD_FLOOR_DB,
                      "taper": "hann", "overlap": 0.5}
    out = xr.DataArray(lsd, dims=("plane", "axis"), coords={"plane": p_m["plane"].values,
                                                            "axis": p_m["axis"].values})
    out.attrs["units"] = "dB"
    return out


def _reductions(metrics) -> dict | None:
    out = {}
    for side, base in (("measured", "baseline_measured"), ("simulated", "baseline_simulated")):
        if side in metrics and base in metrics:
            out[side] = {name: 1.0 - metrics[side][name] / metrics[base][name] for name in _REDUCED}
    if not out:
        return None
    if len(out) == 2:
        out["reduction_ptp_difference"] = out["simulated"]["ptp"] - out["measured"]["ptp"]
    return out


# ------------------------------------------------------------------------------------------------
# Verdict
# ------------------------------------------------------------------------------------------------


def _values_at(nested, chans):
    """(channel, value) for the selected ``plane.axis`` channels of a nested per-probe dict; a per-plane
    dict gives (plane, value) once per plane."""
    seen = set()
    for c in chans:
        plane, axis = c.split(".", 1)
        v = nested.get(plane)
        if isinstance(v, dict):
            yield c, v.get(axis)
        elif plane not in seen:
            seen.add(plane)
            yield plane, v


def _verdict(cmp: Comparison, tol: dict, chans: list) -> dict:
    checks = []
    for key, limit in tol.items():
        names, scale, description = TOLERANCE_KEYS[key]
        worst_value, worst_channel, missing = -1.0, None, []
        for name in names:
            for chan, v in _values_at(cmp.differences[name], chans):
                if v is None or not math.isfinite(v):
                    missing.append(chan)
                    continue
                if abs(v) * scale > worst_value:
                    worst_value, worst_channel = abs(v) * scale, chan
        # undefined values (e.g. the tilt of a round orbit) are listed, not counted; a check with no
        # defined value at all cannot pass
        ok = worst_channel is not None and worst_value <= limit
        checks.append({
            "key": key, "limit": limit, "value": None if worst_channel is None else worst_value,
            "channel": worst_channel, "passed": bool(ok), "description": description,
            "not_available": sorted(set(missing)),
        })
    return {"passed": all(c["passed"] for c in checks), "checks": checks}


# ------------------------------------------------------------------------------------------------
# Plain nested dicts <-> xarray
# ------------------------------------------------------------------------------------------------


def _to_nested(d: dict) -> dict:
    out = {}
    for name, da in d.items():
        key = name + _UNIT_SUFFIX.get(name, "")
        if "revolution" in da.dims:
            out[key] = {str(p): {str(a): [_plain(v) for v in da.sel(plane=p, axis=a).values]
                                 for a in da["axis"].values} for p in da["plane"].values}
        else:
            out[key] = nested_dict(da)
    return out


def _nest(da: xr.DataArray):
    return _to_nested({"value": da})["value"]


def _plain(v):
    v = v.item() if isinstance(v, np.generic) else v
    return None if isinstance(v, float) and math.isnan(v) else v


def _from_nested(obj) -> xr.DataArray:
    """Inverse of the nesting: {plane: {axis: v | [v...]}} or {plane: v} -> DataArray."""
    planes = list(obj)
    first = obj[planes[0]]
    if isinstance(first, dict):
        axes = list(first)
        if isinstance(first[axes[0]], list):
            data = [[[np.nan if v is None else v for v in obj[p][a]] for a in axes] for p in planes]
            return xr.DataArray(np.asarray(data, float), dims=("plane", "axis", "revolution"),
                                coords={"plane": planes, "axis": axes})
        data = [[_nan(obj[p][a]) for a in axes] for p in planes]
        return xr.DataArray(np.asarray(data), dims=("plane", "axis"), coords={"plane": planes, "axis": axes})
    return xr.DataArray(np.asarray([_nan(obj[p]) for p in planes]), dims=("plane",), coords={"plane": planes})


def _nan(v):
    return np.nan if v is None else v


def _json_safe(obj):
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


class _CallableModule(types.ModuleType):
    """``amb_validate.compare`` names both this module and its function :func:`compare`: once the module is
    imported, Python binds the package attribute to the module, so ``amb_validate.compare(meas, sim)`` (the
    README's API) would fail the second time.  Calling the module calls the function."""

    def __call__(self, *args, **kwargs):
        return compare(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
