"""Figures of the numerical study (:mod:`amb_validate.study.numerics`); matplotlib imported inside.

Every function takes the Dataset the study returns and gives a :class:`matplotlib.figure.Figure`.
Reductions are shown in %, the paper's simulated 35 % as a red line and its measured 30 % dotted.
"""

from __future__ import annotations

import numpy as np

from amb_validate.plot import new_figure

#: line style per solver family
FAMILY_STYLE = {
    "ode45": dict(color="tab:blue", marker="o"),
    "ode45, no events": dict(color="tab:cyan", marker="s"),
    "rkf45": dict(color="tab:purple", marker="D"),
    "scaled": dict(color="tab:orange", marker="^"),
    "rk4": dict(color="tab:green", marker="o"),
}


def _paper_lines(ax, paper_sim=0.35, paper_meas=0.30):
    ax.axhline(100 * paper_sim, color="red", lw=1.2, label="paper, simulated 35 %")
    ax.axhline(100 * paper_meas, color="red", lw=0.8, ls=":", label="paper, measured 30 %")
    ax.axhline(0.0, color="0.5", lw=0.6)


def _band(ax, x, red, style, label, *, n_ok=None, n=None):
    """Median line and 5–95 % band of red(setting, member) over members; hollow markers where some
    members diverged, nothing where all did."""
    med = np.nanmedian(red, axis=1) if red.size else np.array([])
    with np.errstate(all="ignore"):
        lo = np.nanpercentile(red, 5, axis=1)
        hi = np.nanpercentile(red, 95, axis=1)
    ax.fill_between(x, 100 * lo, 100 * hi, color=style["color"], alpha=0.18, lw=0)
    ax.plot(x, 100 * med, color=style["color"], marker=style["marker"], ms=4, lw=1.3, label=label)
    if n_ok is not None:
        partial = (n_ok < n) & (n_ok > 0)
        ax.plot(x[partial], 100 * med[partial], ls="none", marker=style["marker"], ms=8, mfc="white",
                mec=style["color"])


def _grid_figure(nrows, ncols):
    """A figure of nrows × ncols panels with room on top for a title line and a legend line."""
    height = 2.3 * nrows + 1.3
    fig, axes = new_figure(nrows, ncols, figsize=(11.0, height))
    fig.subplots_adjust(left=0.08, right=0.98, top=1 - 1.15 / height, bottom=0.55 / height, hspace=0.45,
                        wspace=0.18)
    return fig, axes, height


def _title_and_legend(fig, axes, height, title, ncol):
    fig.text(0.5, 1 - 0.12 / height, title, ha="center", va="top", fontsize=10)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 1 - 0.38 / height), ncol=ncol,
               fontsize=8, frameon=False)


def _finish_panel(ax, ds, r, w, start, values, *, first_col, last_row, xlabel, conv_label="converged median"):
    """Converged median, the paper's lines, y limits, title and axis labels of one reading × window panel."""
    conv = _converged(ds)
    if conv is not None:
        c = float(ds["reduction"].sel(reading=r, start=start, window=w, setting=conv).median())
        ax.axhline(100 * c, color="k", ls="--", lw=0.9, label=conv_label)
    _paper_lines(ax)
    _limits(ax, values)
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{r}, window {w}", fontsize=9)
    if first_col:
        ax.set_ylabel("reduction [%]")
    if last_row:
        ax.set_xlabel(xlabel)


def _limits(ax, values):
    v = 100 * np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    lo = min(-10.0, np.percentile(v, 2) - 5) if v.size else -10.0
    hi = max(45.0, np.percentile(v, 98) + 5) if v.size else 45.0
    ax.set_ylim(max(lo, -150.0), min(hi, 150.0))


def plot_reduction_vs_tolerance(ds, *, start: str = "centred", families=("ode45", "ode45, no events", "rkf45", "scaled")):
    """Reduction (median, 5–95 % band over the ensemble) against rtol, per reading (rows) and window
    (columns), for the variable-step families; the converged median as a black dashed line."""
    readings = list(ds["reading"].values)
    windows = list(ds["window"].values)
    fig, axes, height = _grid_figure(len(readings), len(windows))
    for i, r in enumerate(readings):
        for j, w in enumerate(windows):
            ax = axes[i, j]
            sub = ds["reduction"].sel(reading=r, start=start, window=w)
            for fam in families:
                sel = sub.where(sub["family"] == fam, drop=True)
                if sel.sizes.get("setting", 0) == 0:
                    continue
                x = np.asarray(sel["rtol"].values)
                _band(ax, x, np.asarray(sel.values), FAMILY_STYLE[fam], fam)
            _finish_panel(ax, ds, r, w, start, sub.values, first_col=j == 0, last_row=i == len(readings) - 1,
                          xlabel="rtol (atol = 1e-3 rtol; scaled: project pairs)  — loose → tight")
            ax.set_xscale("log")
            ax.invert_xaxis()
    _title_and_legend(fig, axes, height, f"'Reduction' 1 − pp_with/pp_without against tolerance, start {start} "
                      f"(median and 5–95 % band of {ds.sizes['member']} members)", 4)
    return fig


def plot_reduction_vs_rk4_step(ds, *, start: str = "centred", stability_limit: float | None = None):
    """Reduction against the classic RK4 step [µs], per reading and window; the pinned-contact linear
    stability limit 2√2/ω_c as a vertical line; hollow markers where members diverged, and the number
    of diverged pairs above each step."""
    readings = list(ds["reading"].values)
    windows = list(ds["window"].values)
    fig, axes, height = _grid_figure(len(readings), len(windows))
    style = FAMILY_STYLE["rk4"]
    for i, r in enumerate(readings):
        for j, w in enumerate(windows):
            ax = axes[i, j]
            sub = ds["reduction"].sel(reading=r, start=start, window=w)
            sel = sub.where(sub["family"] == "rk4", drop=True)
            x = 1e6 * np.asarray(sel["step"].values)
            vals = np.asarray(sel.values)
            n_ok = np.isfinite(vals).sum(axis=1)
            _band(ax, x, vals, style, "RK4, fixed step", n_ok=n_ok, n=vals.shape[1])
            _finish_panel(ax, ds, r, w, start, vals, first_col=j == 0, last_row=i == len(readings) - 1,
                          xlabel="RK4 step h [µs], linear  — large → small   (n✗: pairs that diverged)",
                          conv_label="converged median (DOPRI5)")
            if stability_limit is not None:
                ax.axvline(1e6 * stability_limit, color="0.3", ls="-.", lw=0.9, label="linear stability limit 2√2/ω_c")
            for m, (xi, k) in enumerate(zip(x, vals.shape[1] - n_ok)):
                if k:  # staggered, so that neighbouring steps' counts do not overlap
                    ax.text(xi, 0.97 - 0.1 * (m % 2), f"{k}✗", ha="center", va="top", fontsize=7,
                            color="firebrick", transform=ax.get_xaxis_transform())
            ax.set_xticks(x)
            ax.set_xticklabels([f"{v:g}" for v in x], fontsize=7)
            ax.set_xlim(x.max() + 0.4, 0.0)
    _title_and_legend(fig, axes, height, f"'Reduction' against the classic RK4 step, start {start} (median and "
                      f"5–95 % of the members that ran; hollow: some diverged)", 5)
    return fig


def plot_restitution(rest, *, stability_limit: float | None = None):
    """Effective restitution of one impact: against the RK4 step (left: median over the onset phase and
    its min–max band) and the DOPRI5/RKF45 rtol (right: medians; impacts that came out faster than
    2 v_in are listed), the one-DOF reference dashed."""
    fig, axes = new_figure(1, 2, figsize=(11.0, 4.2))
    fig.subplots_adjust(top=0.85, bottom=0.13, wspace=0.22)
    speeds = np.asarray(rest["speed"].values)
    colors = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]
    e = rest["restitution"]
    for iv, v in enumerate(speeds):
        c = colors[iv % len(colors)]
        ref = float(rest["reference"][iv])
        tc = float(rest["contact_time"][iv])
        sel = e.isel(speed=iv).where(e["family"] == "rk4", drop=True)
        x = 1e6 * np.asarray(sel["step"].values)
        vals = np.asarray(sel.values)
        axes[0, 0].fill_between(x, np.nanmin(vals, axis=1), np.nanmax(vals, axis=1), color=c, alpha=0.18, lw=0)
        axes[0, 0].plot(x, np.nanmedian(vals, axis=1), color=c, marker="o", ms=3,
                        label=f"v_in = {v:g} m/s (contact {tc * 1e6:.1f} µs)")
        axes[0, 0].axhline(ref, color=c, ls="--", lw=0.8)
        for fam, mk, ls in (("ode45", "o", "-"), ("ode45, no events", "s", "--"), ("rkf45", "D", ":")):
            sel = e.isel(speed=iv).where(e["family"] == fam, drop=True)
            if sel.sizes.get("setting", 0) == 0:
                continue
            x = np.asarray(sel["rtol"].values)
            vals = np.asarray(sel.values)
            axes[0, 1].plot(x, np.nanmedian(vals, axis=1), color=c, marker=mk, ms=3, ls=ls,
                            label=f"{fam}, v_in = {v:g} m/s")
        axes[0, 1].axhline(ref, color=c, ls="--", lw=0.8)
    if stability_limit is not None:
        axes[0, 0].axvline(1e6 * stability_limit, color="0.3", ls="-.", lw=0.9, label="pinned-contact RK4 limit")
    axes[0, 0].set_xticks(np.arange(0, 9))
    axes[0, 0].set_xlim(0.0, 8.3)
    # the variable-step panel: y clipped to [0, 2]; impacts that came out faster than 2 v_in are listed
    axes[0, 1].set_ylim(0.0, 2.0)
    wild = []
    for s_label in e["setting"].values:
        fam = str(e["family"].sel(setting=s_label).values)
        if fam == "rk4":
            continue
        for iv, v in enumerate(speeds):
            mx = float(np.nanmax(e.sel(setting=s_label).isel(speed=iv).values))
            if mx > 2.0:
                wild.append(f"{s_label}, v_in {v:g} m/s: max e = {mx:.1f}")
    if wild:
        axes[0, 1].text(0.02, 0.02, "off scale (e > 2, block ejected):\n" + "\n".join(wild), transform=axes[0, 1].transAxes,
                        fontsize=6, va="bottom", ha="left", color="firebrick")
    axes[0, 0].set_xlabel("RK4 step h [µs] (linear)")
    axes[0, 0].set_ylabel("restitution v_out / v_in")
    axes[0, 0].set_title("classic RK4 (band: over the onset phase in the step)", fontsize=9)
    axes[0, 1].set_xscale("log")
    axes[0, 1].invert_xaxis()
    axes[0, 1].set_xlabel("rtol (uniform SI tolerances, atol = 1e-3 rtol)")
    axes[0, 1].set_title("DOPRI5 (ode45-like) and RKF45: median over the onset phase", fontsize=9)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    axes[0, 1].legend(fontsize=6, loc="upper right", ncol=1)
    for ax in axes[0]:
        ax.grid(True, alpha=0.3)
    fig.suptitle("One block thrown at a fixed hole wall: effective restitution vs solver "
                 "(dashed: one-DOF reference, single_impact)", fontsize=10)
    return fig


def plot_mechanism(ds, *, window: str = "0-0.1 s", mode_omega=None, laws=(("eq. 5 (K, C)", "physical"),
                                                                        ("eq. 6 (K_d spring)", "paper_literal"))):
    """The no-block run under loose steps.  Left and middle: its p-p (start centred, lifted) relative to
    the converged one against rtol, per force law (the no-block model depends only on the law; ``laws``
    names a reading of each) and solver family; right: |R(iz)| of RK4, DOPRI5 and Fehlberg's 4th-order
    solution on the imaginary axis, with z = (mean no-block step)·``mode_omega`` [rad/s] of the eq. 6
    run marked at rtol 1e-2 and 1e-3."""
    from amb_validate.study.numerics import dopri5_amplification, rk4_amplification, rkf45_amplification

    fig, axes = new_figure(1, 3, figsize=(13.0, 4.4))
    fig.subplots_adjust(left=0.06, right=0.99, top=0.85, bottom=0.14, wspace=0.27)
    conv = _converged(ds)
    colors = ("tab:blue", "tab:red")
    fam_ls = (("ode45", "-"), ("scaled", "--"), ("rkf45", ":"))
    for col, start in enumerate(("centred", "lifted")):
        ax = axes[0, col]
        if start not in list(ds["start"].values):
            continue
        for (label, rname), color in zip(laws, colors):
            if rname not in list(ds["reading"].values):
                continue
            pw = ds["pp_without"].sel(reading=rname, start=start, window=window).median("member")
            ref = float(pw.sel(setting=conv)) if conv is not None else np.nan
            for fam, ls in fam_ls:
                sel = pw.where(pw["family"] == fam, drop=True)
                ax.plot(sel["rtol"].values, np.asarray(sel.values) / ref, color=color, ls=ls, marker=".",
                        label=f"{label}, {fam}")
        ax.axhline(1.0, color="0.5", lw=0.7)
        ax.set_xscale("log")
        ax.invert_xaxis()
        ax.set_xlabel("rtol — loose → tight")
        ax.set_ylabel("p-p without blocks / converged")
        ax.set_title(f"no-block run, start {start}, window {window}", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    z = np.linspace(0.01, 3.4, 400)
    ax = axes[0, 2]
    ax.plot(z, rk4_amplification(z), color="tab:green", label="RK4: 1+w+…+w⁴/24")
    ax.plot(z, dopri5_amplification(z), color="tab:orange", label="DOPRI5 (ode45): …+w⁵/120+w⁶/600")
    ax.plot(z, rkf45_amplification(z), color="tab:purple", label="Fehlberg 4th order: …+w⁵/104")
    eq6 = laws[-1][1]
    if mode_omega is not None and eq6 in list(ds["reading"].values):
        steps = ds["steps_without"].sel(reading=eq6, start="centred").median("member")
        t_end = float(ds.attrs.get("t_end", 0.1))
        amp = {"ode45": dopri5_amplification, "scaled": dopri5_amplification, "rkf45": rkf45_amplification}
        marks = {"ode45": "o", "scaled": "v", "rkf45": "D"}
        for fam in ("ode45", "scaled", "rkf45"):
            for rt, mfc in ((1e-2, "none"), (1e-3, None)):
                sel = steps.where((steps["family"] == fam) & (np.abs(np.log10(steps["rtol"]) - np.log10(rt)) < 0.01),
                                  drop=True)
                if sel.sizes.get("setting", 0) == 0:
                    continue
                zz = t_end / float(sel.values[0]) * mode_omega
                ax.plot([zz], [amp[fam](zz)], ls="none", marker=marks[fam], color="k", ms=6,
                        mfc=mfc if mfc else "k", label=f"eq. 6 no-block mean step: {fam} rtol {rt:.0e}")
    ax.axhline(1.0, color="0.5", lw=0.7)
    ax.set_ylim(0.95, 1.05)
    ax.set_xlabel("z = h·ω (step × mode frequency [rad/s])")
    ax.set_ylabel("|R(iz)|: amplitude factor per step")
    ax.set_title("|R(iz)| on the imaginary axis (> 1 pumps energy)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=6.5, loc="lower left")
    fig.suptitle("Why loose steps inflate the no-block run of the undamped eq. 6 law (and not of eq. 5)", fontsize=10)
    return fig


def _converged(ds):
    from amb_validate.study.numerics import CONVERGED

    return CONVERGED.label if CONVERGED.label in list(ds["setting"].values) else None


__all__ = ["plot_reduction_vs_tolerance", "plot_reduction_vs_rk4_step", "plot_restitution", "plot_mechanism"]


#: colour per variant of the fine map (amb_validate.study.finemap.VARIANTS)
VARIANT_STYLE = {"rkf45/dense": dict(color="tab:purple", marker="D"),
                 "dopri5-max/dense": dict(color="tab:blue", marker="o"),
                 "dopri5-max/refine4": dict(color="tab:cyan", marker="s"),
                 "dopri5-max/refine1": dict(color="tab:olive", marker="v"),
                 "dopri5-rms/dense": dict(color="tab:orange", marker="^")}


def plot_finemap(ds, *, reading: str, start: str, window: str = "0-0.1 s", converged=None, band=(0.25, 0.40),
                 fraction: float = 0.8):
    """The fine map of the integration artefact (:func:`amb_validate.study.finemap.load_map`) for one
    reading and start: reduction median (line) with its 5–95 % band over the members against rtol (atol
    scaled with it), one panel per MaxStep, one colour per integrator/output; large filled markers where
    at least ``fraction`` of the members fall in ``band`` (25–40 %).  The paper's 35 % and 30 % and the
    converged median (``converged``: the members' converged reductions) are drawn in."""
    from amb_validate.study.finemap import VARIANT_LABELS

    sub = ds.sel(reading=reading, start=start, window=window)
    msteps = [m for m in sub["max_step"].values if np.isfinite(sub["reduction"].sel(max_step=m).values).any()]
    fig, axes = new_figure(1, len(msteps), figsize=(max(8.0, 4.0 * len(msteps)), 4.8), sharey=True)
    x = np.asarray(sub["rtol"].values, dtype=float)
    for ax, ms in zip(axes[0], msteps):
        _paper_lines(ax)
        ax.axhspan(100 * band[0], 100 * band[1], color="0.85", alpha=0.5, lw=0,
                   label=f"{100 * band[0]:.0f}–{100 * band[1]:.0f} %")
        if converged is not None:
            ax.axhline(100 * float(np.nanmedian(converged)), color="k", ls="--", lw=1.0,
                       label=f"converged median {100 * float(np.nanmedian(converged)):+.1f} %")
        for var in sub["variant"].values:
            red = sub["reduction"].sel(variant=var, max_step=ms).values  # (rtol, member)
            have = np.isfinite(red).any(axis=1)
            if not have.any():
                continue
            red = red[have]
            style = VARIANT_STYLE[str(var)]
            xv = x[have]
            _band(ax, xv, red, style, VARIANT_LABELS[str(var)])
            ok = np.isfinite(red)
            share = ((red >= band[0]) & (red <= band[1]) & ok).sum(axis=1) / np.maximum(ok.sum(axis=1), 1)
            hit = share >= fraction
            ax.plot(xv[hit], 100 * np.nanmedian(red[hit], axis=1), ls="none", marker=style["marker"], ms=10,
                    color=style["color"], alpha=0.6)
        ax.set_xscale("log")
        ax.set_xlim(0.85 * x.min(), 1.15 * x.max())
        ax.set_xlabel("rtol (atol = 1e-3·rtol, SI units)")
        ax.set_title("no MaxStep" if not np.isfinite(ms) else f"MaxStep {1e3 * ms:g} ms", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel(f"p-p reduction {window}, 1 − with/without [%]")
    lo, hi = axes[0, 0].get_ylim()
    axes[0, 0].set_ylim(max(min(lo, -20.0), -60.0), min(max(hi, 60.0), 100.0))
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    fig.suptitle(f"Integration artefact: {reading}, start {start}, {sub.sizes['member']} members per point\n"
                 f"line: median, shade: 5–95 % of the members; large markers: ≥ {100 * fraction:.0f} % of the "
                 f"members in {100 * band[0]:.0f}–{100 * band[1]:.0f} %", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.33, top=0.85, wspace=0.08)
    return fig


def plot_finemap_overview(ds, readings, starts, *, max_step=float("inf"), window: str = "0-0.1 s", converged=None,
                          band=(0.25, 0.40)):
    """The fine map at one MaxStep for several readings (rows) and starts (columns): median and 5–95 %
    band against rtol per integrator/output, the paper's 35 % and 30 %, the converged median
    (``converged``: {(reading, start): member reductions})."""
    from amb_validate.study.finemap import VARIANT_LABELS

    fig, axes = new_figure(len(readings), len(starts), figsize=(5.0 * len(starts), 2.6 * len(readings) + 1.2),
                           sharex=True, sharey=True)
    for i, rd in enumerate(readings):
        for j, st in enumerate(starts):
            ax = axes[i, j]
            sub = ds.sel(reading=rd, start=st, window=window, max_step=max_step)
            x = np.asarray(sub["rtol"].values, dtype=float)
            _paper_lines(ax)
            ax.axhspan(100 * band[0], 100 * band[1], color="0.85", alpha=0.5, lw=0,
                       label=f"{100 * band[0]:.0f}–{100 * band[1]:.0f} %")
            if converged is not None and (rd, st) in converged:
                c = 100 * float(np.nanmedian(converged[(rd, st)]))
                ax.axhline(c, color="k", ls="--", lw=1.0, label="converged median")
            for var in sub["variant"].values:
                red = sub["reduction"].sel(variant=var).values
                have = np.isfinite(red).any(axis=1)
                if have.any():
                    _band(ax, x[have], red[have], VARIANT_STYLE[str(var)], VARIANT_LABELS[str(var)])
            ax.set_xscale("log")
            ax.set_ylim(-60.0, 80.0)  # the negative tails of some readings (down to −400 %) clipped
            ax.set_title(f"{rd}, {st}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            if i == len(readings) - 1:
                ax.set_xlabel("rtol (atol = 1e-3·rtol)")
            if j == 0:
                ax.set_ylabel("reduction 0–0.1 s [%]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8, frameon=False)
    ms = "no MaxStep" if not np.isfinite(max_step) else f"MaxStep {1e3 * max_step:g} ms"
    fig.suptitle(f"Integration artefact, the other eq. 6 readings ({ms}): median and 5–95 % of the members "
                 "(axes clipped at −60 %)", fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.13, top=0.93, wspace=0.08, hspace=0.3)
    return fig
