"""Figures of the reproduction check; matplotlib is imported inside (through ``new_figure``)."""

from __future__ import annotations

import numpy as np

from amb_validate.plot import new_figure


def plot_reproduction(reproduction):
    """Reduction of every member (dots) and the median (bar) per scenario at the converged tolerance [%],
    with the paper's 30–35 % (shaded), each band scenario's regression band (bracket) and, for a
    mechanism scenario, its members at the loose setting (open circles: information, not banded).

    Returns
    -------
    matplotlib.figure.Figure
    """
    results = reproduction.results
    fig, axes = new_figure(1, 1, figsize=(max(8.0, 2.2 * len(results) + 2.0), 4.8))
    ax = axes[0, 0]
    ax.axhspan(30.0, 35.0, color="tab:green", alpha=0.2, label="paper: 30 % measured – 35 % simulated")
    ax.axhline(0.0, color="k", lw=0.6)
    rng = np.random.default_rng(0)  # jitter of the dots only
    banded = loosed = False
    for i, r in enumerate(results):
        red = 100.0 * r.reductions
        ax.scatter(i + rng.uniform(-0.15, 0.15, red.size), red, s=12, color="tab:blue", alpha=0.7,
                   label="members, converged tolerance" if i == 0 else None)
        ax.plot([i - 0.3, i + 0.3], [100.0 * r.median_reduction] * 2, color="tab:red", lw=2.5,
                label="median" if i == 0 else None)
        if r.scenario.band is not None:
            lo, hi = (100.0 * b for b in r.scenario.band)
            ax.plot([i + 0.35, i + 0.4, i + 0.4, i + 0.35], [lo, lo, hi, hi], color="k", lw=1.0,
                    label="regression band" if not banded else None)
            banded = True
        if r.loose_reductions is not None:
            loose = 100.0 * r.loose_reductions
            ax.scatter(i + 0.2 + rng.uniform(-0.08, 0.08, loose.size), loose, s=14, facecolors="none",
                       edgecolors="tab:orange", label=f"loose setting ({r.scenario.loose.solver} rtol "
                       f"{r.scenario.loose.rtol:g}): integration error" if not loosed else None)
            loosed = True
    ax.set_xticks(range(len(results)))
    ax.set_xticklabels([f"{r.scenario.name}\n{r.scenario.reading}\n{r.scenario.start}" for r in results], fontsize=8)
    ax.set_xlim(-0.6, len(results) - 0.4)
    ax.set_ylabel("p-p reduction of left x, 1 − with/without [%]")
    ax.set_title("Reproduction check: the model's p-p reduction\nagainst the paper's 30–35 %", fontsize=11)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.2, top=0.86)
    return fig


def plot_figure5(without, with_blocks, *, title: str = ""):
    """The paper's Fig. 5a/5b for one pair: left x [µm] over 0–0.1 s without and with blocks, p-p in
    each title.  ``without``, ``with_blocks``: SimulationResult (or Datasets in the common data model)."""
    fig, axes = new_figure(1, 2, figsize=(12, 3.8))
    for ax, run, label in zip(axes[0], (without, with_blocks), ("(a) rotor without assault blocks",
                                                                 "(b) rotor with assault blocks")):
        ds = run.to_dataset() if hasattr(run, "to_dataset") else run
        t = np.asarray(ds["time"].values)
        x = np.asarray(ds["displacement"].sel(plane="left", axis="x").values) * 1e6
        ax.plot(t, x, lw=0.7)
        ax.set_title(f"{label}: p-p {np.ptp(x):.2f} µm", fontsize=9)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("left x [µm]")
        ax.grid(True, alpha=0.3)
    lo = min(a.get_ylim()[0] for a in axes[0])
    hi = max(a.get_ylim()[1] for a in axes[0])
    for a in axes[0]:
        a.set_ylim(lo, hi)  # same scale, as a reader compares the two
    if title:
        fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(top=0.8, bottom=0.15)
    return fig


def plot_impacts_and_blocks(with_blocks, *, title: str = ""):
    """Impact timeline (time against block, marker area ∝ peak force) and the block centres relative to
    their hole centres, in the hole's frame [mm], inside the clearance circle."""
    from amb_validate.model.contact import hole_centres

    res = with_blocks
    fig, axes = new_figure(1, 2, figsize=(12, 4.2))
    ax = axes[0, 0]
    if res.impact_time.size:
        size = 5 + 60 * res.impact_peak_force / max(res.impact_peak_force.max(), 1e-30)
        ax.scatter(res.impact_time, res.impact_block, s=size, alpha=0.6)
    ax.set_xlim(float(res.time[0]), float(res.time[-1]))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("block (0–3 left, 4–7 right)")
    ax.set_ylim(-0.5, res.params.blocks.n_blocks - 0.5)
    ax.set_title(f"{res.impact_time.size} impacts (marker area ∝ peak force, max "
                 f"{res.impact_peak_force.max() if res.impact_time.size else 0:.3g} N)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax = axes[0, 1]
    p = res.params
    nb = p.blocks.n_blocks
    pos = res.states[:, 8:8 + 2 * nb].reshape(len(res.time), nb, 2)
    rel = np.empty_like(pos)
    for i, t in enumerate(res.time):
        centres, _ = hole_centres(p, res.states[i, 0:4], res.states[i, 4:8], float(t), res.omega)
        d = pos[i] - centres
        # into the hole's own (turning) frame, so that a pinned block is a dot on the wall
        psi = np.array(p.blocks.hole_angles_left + p.blocks.hole_angles_right) + (
            res.rotor_angle[i] if p.options.holes_rotate else 0.0)
        c, s = np.cos(-psi), np.sin(-psi)
        rel[i, :, 0] = c * d[:, 0] - s * d[:, 1]
        rel[i, :, 1] = s * d[:, 0] + c * d[:, 1]
    cl = p.blocks.clearance * 1e3
    ang = np.linspace(0, 2 * np.pi, 200)
    ax.plot(cl * np.cos(ang), cl * np.sin(ang), "k", lw=0.8, label="allowed disc (R_h − R_s)")
    for k in range(nb):  # a block at rest in its hole is a dot, a moving one a path (start marked)
        ax.plot(rel[:, k, 0] * 1e3, rel[:, k, 1] * 1e3, lw=0.6)
        ax.plot(rel[0, k, 0] * 1e3, rel[0, k, 1] * 1e3, "o", ms=3, color=ax.lines[-1].get_color())
    ax.set_aspect("equal")
    ax.set_xlabel("radial (outwards) [mm]")
    ax.set_ylabel("tangential [mm]")
    ax.set_title("block centres relative to their hole centres" + (" (turning hole frame)" if p.options.holes_rotate
                 else ""), fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(top=0.82, bottom=0.14, wspace=0.3)
    return fig


def plot_orbit_and_spectrum(without, with_blocks, *, title: str = ""):
    """Left-plane orbits [µm] and amplitude spectra of left x [µm] (Hann window) without and with blocks."""
    fig, axes = new_figure(1, 2, figsize=(12, 4.2))
    for run, label in ((without, "without blocks"), (with_blocks, "with blocks")):
        d = run.displacement
        axes[0, 0].plot(d[:, 0, 0] * 1e6, d[:, 0, 1] * 1e6, lw=0.5, label=label)
        x = d[:, 0, 0] - d[:, 0, 0].mean()
        w = np.hanning(x.size)
        spec = 2 * np.abs(np.fft.rfft(x * w)) / w.sum()
        f = np.fft.rfftfreq(x.size, run.time[1] - run.time[0])
        axes[0, 1].semilogy(f, spec * 1e6 + 1e-6, lw=0.7, label=label)
    axes[0, 0].set_aspect("equal", adjustable="datalim")
    axes[0, 0].set_xlabel("left x [µm]")
    axes[0, 0].set_ylabel("left y [µm]")
    axes[0, 0].set_title("orbit, left plane", fontsize=9)
    axes[0, 1].set_xlim(0, 2000)
    axes[0, 1].set_xlabel("frequency [Hz]")
    axes[0, 1].set_ylabel("amplitude of left x [µm]")
    axes[0, 1].set_title("spectrum (1X = 200 Hz at 12 000 r/min)", fontsize=9)
    for a in axes[0]:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(top=0.82, bottom=0.14, wspace=0.3)
    return fig


def plot_readings(rows, names, *, designs=("geometry", "placements", "both")):
    """Median and 5–95 % of the 0–0.1 s reduction per reading, start and design (``study.summary``
    campaign rows at the default tolerance)."""
    fig, axes = new_figure(1, 2, figsize=(13, 7.5))
    colours = ("tab:blue", "tab:orange", "tab:purple")
    for ax, start in zip(axes[0], ("centred", "lifted")):
        for j, (design, colour) in enumerate(zip(designs, colours)):
            ys, med, lo, hi = [], [], [], []
            for i, name in enumerate(names):
                row = next((r for r in rows if r["tolerance"] == "default" and r["reading"] == name
                            and r["start"] == start and r["design"] == design), None)
                if row is None or row["paper"]["n"] < max(1, 0.5 * row["members"]):
                    continue  # most members left the touchdown clearance: no ensemble figure
                ys.append(i + 0.25 * (j - 1))
                med.append(100 * row["paper"]["median"])
                lo.append(100 * row["paper"]["p05"])
                hi.append(100 * row["paper"]["p95"])
            ax.errorbar(med, ys, xerr=[np.subtract(med, lo), np.subtract(hi, med)], fmt="o", ms=4, color=colour,
                        capsize=2, lw=1, label=f"{design} (median, 5–95 %)")
        ax.axvspan(30, 35, color="tab:green", alpha=0.25, label="paper 30–35 %")
        ax.axvline(0, color="k", lw=0.6)
        ax.set_yticks(range(len(names)))
        ax.set_yticklabels(names, fontsize=8)
        ax.invert_yaxis()
        ax.set_xlim(-120, 45)
        ax.set_xlabel("p-p reduction of left x over 0–0.1 s [%]")
        ax.set_title(f"start: rotor {start}" + (" (ensembles with most members inside the clearance)"
                                                 if start == "lifted" else ""), fontsize=10)
        ax.grid(True, axis="x", alpha=0.3)
    axes[0, 1].legend(fontsize=8, loc="lower left")  # the lifted panel has room on the left
    fig.subplots_adjust(left=0.14, wspace=0.35)
    fig.suptitle("Converged reduction per reading of the paper (12 000 r/min, default tolerance)")
    return fig


def plot_speed_map(speed_rows, critical, readings):
    """Reduction over speed per reading: pinned blocks and random placements (median, 5–95 % over the
    members inside the touchdown clearance), critical speeds dashed, the paper's 30–35 % shaded."""
    from amb_validate.study.readings import reading

    n = len(readings)
    ncols = 3
    nrows = int(np.ceil(n / ncols))
    fig, axes = new_figure(nrows, ncols, figsize=(15, 4.2 * nrows))
    for ax, rd in zip(axes.ravel(), readings):
        for design, colour in (("nominal", "k"), ("placements", "tab:orange")):
            rs = sorted((r for r in speed_rows if r["reading"] == rd and r["design"] == design), key=lambda r: r["rpm"])
            if not rs:
                continue
            rpm = np.array([r["rpm"] for r in rs])
            stats = []
            for r in rs:
                v = np.array(r["paper"])[~np.array(r["touchdown_flags"], dtype=bool)]
                stats.append((np.median(v), np.percentile(v, 5), np.percentile(v, 95)) if v.size else (np.nan,) * 3)
            med, lo, hi = (np.array(s) for s in zip(*stats))
            label = "pinned blocks" if design == "nominal" else "random placements (median, 5–95 %)"
            ax.plot(rpm, 100 * med, "-o", ms=3, color=colour, label=label)
            if design == "placements":
                ax.fill_between(rpm, 100 * lo, 100 * hi, color=colour, alpha=0.2)
            bad = [r["rpm"] for r in rs if r["touchdown"] == r["members"]]
            if bad and design == "nominal":
                ax.plot(bad, [0] * len(bad), "x", color="tab:red", ms=7, label="beyond touchdown clearance")
        for c in critical.get(rd, []):
            ax.axvline(c["rpm"], color="tab:blue", ls="--", lw=0.8)
        ax.axhspan(30, 35, color="tab:green", alpha=0.25)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylim(-100, 40)
        words = reading(rd).describe().replace(", block", ",\nblock")
        ax.set_title(f"{rd}\n{words}", fontsize=8)
        ax.set_xlabel("speed [r/min]")
        ax.set_ylabel("reduction 0–0.1 s [%]")
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    for ax in axes.ravel()[1:n]:  # the red crosses may appear in another panel only
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8)
    fig.suptitle("Reduction over speed (dashed: rigid-body critical speeds of the linear model; green: paper)")
    fig.subplots_adjust(hspace=0.6, top=0.86, bottom=0.1)
    return fig
