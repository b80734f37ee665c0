"""Rotordynamic views engineers expect at commissioning (issue 18): full spectrum per plane (forward and
reverse whirl), full-spectrum cascade over a run-up, 1X/2X-filtered orbits with keyphasor dots, and the
touchdown clearance and ISO 14839-2 zone circles drawn on orbit plots.  µm for display only.

Full spectrum: the spectrum of z = x + j y (:func:`amb_validate.metrics.full_spectrum`): positive
frequencies are forward whirl (with the shaft's rotation, +x towards +y), negative ones reverse whirl.
"""

from __future__ import annotations

import numpy as np

from amb_validate.plot import new_figure

UM = 1e6
#: colours of the ISO 14839-2 zone boundaries A/B, B/C, C/D on orbit plots
ZONE_CIRCLE_COLOURS = ("#2a9d8f", "#e9c46a", "#e76f51")
ROLE_COLOURS = {"measured": "#1f3b73", "simulated": "#d1495b", "baseline_measured": "#6c8ebf",
                "baseline_simulated": "#f4a6a6"}


def clearance_circles(ax, c_min, boundaries=(0.3, 0.4, 0.5), unit="µm"):
    """The touchdown clearance circle (radius ``c_min``, black) and the ISO 14839-2 zone boundaries
    (fractions ``boundaries`` of it, dashed) about the bearing centre, in the axes' units (``unit``, named
    in the legend)."""
    th = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.plot(c_min * np.cos(th), c_min * np.sin(th), color="k", lw=1.2, label=f"C_min (touchdown) {c_min:.4g} {unit}")
    for b, colour, name in zip(boundaries, ZONE_CIRCLE_COLOURS, ("A/B", "B/C", "C/D")):
        ax.plot(b * c_min * np.cos(th), b * c_min * np.sin(th), color=colour, lw=0.9, ls="--",
                label=f"ISO 14839-2 {name} ({b:g} C_min)")


def _iso(cmp):
    return next(iter(cmp.iso14839_2.values())) if getattr(cmp, "iso14839_2", None) else None


def plot_full_spectrum(cmp, *, max_order: float = 5.0):
    """Full spectrum per plane of every record of a comparison [µm]: forward whirl right, reverse left."""
    from amb_validate.metrics.spectra import full_spectrum
    from amb_validate.plot.titles import role_label, suptitle

    roles = [r for r in ("measured", "simulated") if r in cmp.aligned]
    planes = [str(p) for p in cmp.aligned[roles[0]]["plane"].values]
    fig, axes = new_figure(len(planes), 1, figsize=(9, 3.2 * len(planes) + 0.8))
    fig.subplots_adjust(hspace=0.45)
    for role in roles:
        ds = cmp.aligned[role]
        spec = full_spectrum(ds)
        speed_hz = float(cmp.options["speed_rpm"][role]) / 60.0
        keep = np.abs(spec["frequency"].values) <= max_order * speed_hz
        for i, plane in enumerate(planes):
            f = spec["frequency"].values[keep] / speed_hz
            axes[i, 0].plot(f, spec.sel(plane=plane).values[keep] * UM, color=ROLE_COLOURS[role], lw=1.0,
                            label=role_label(cmp, role))
    for i, plane in enumerate(planes):
        ax = axes[i, 0]
        ax.axvline(0, color="k", lw=0.6)
        ax.set_xlim(-max_order, max_order)
        ax.set_title(f"{plane} plane: full spectrum of x + jy", fontsize=9)
        ax.set_ylabel("amplitude [µm]")
        ax.text(0.01, 0.92, "reverse whirl", transform=ax.transAxes, fontsize=8)
        ax.text(0.99, 0.92, "forward whirl", transform=ax.transAxes, fontsize=8, ha="right")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("frequency / shaft speed (order; negative = reverse)")
    axes[0, 0].legend(fontsize=8, loc="upper center")
    suptitle(fig, cmp, "Full spectrum (Hann): forward (+) and reverse (-) whirl per plane", fontsize=10)
    return fig


def _order_floor(cmp, plane) -> float | None:
    """The measured record's order-amplitude floor of a plane [m] (the larger of its two probes;
    :mod:`amb_validate.compare.noise`), or None when the comparison does not give it."""
    floor = ((getattr(cmp, "options", None) or {}).get("noise_floor") or {}).get("amplitude_floor_m") or {}
    values = [v for v in (floor.get(plane) or {}).values() if v is not None and np.isfinite(v)]
    return float(max(values)) if values else None


def plot_filtered_orbits(cmp, *, orders=(1, 2)):
    """1X- and 2X-filtered orbits per plane (least-squares order fit over whole revolutions), the
    keyphasor dot at the mark (φ ≡ 0), the touchdown clearance and ISO 14839-2 circles when known.

    A measured order whose amplitudes are both below the record's order-amplitude floor
    (:mod:`amb_validate.compare.noise`) is noise, not an orbit: it is not drawn, the panel says so, and
    the floor is drawn as a grey circle (what a measured orbit must exceed to be one).  The noise-free
    simulation is drawn whatever its size."""
    from amb_validate.metrics.spectra import order_amplitudes
    from amb_validate.plot.titles import role_label, suptitle

    roles = [r for r in ("measured", "simulated") if r in cmp.aligned]
    planes = [str(p) for p in cmp.aligned[roles[0]]["plane"].values]
    iso = _iso(cmp)
    fig, axes = new_figure(len(orders), len(planes), figsize=(5.0 * len(planes), 4.6 * len(orders)))
    fig.subplots_adjust(hspace=0.4, wspace=0.3, bottom=0.12, top=0.88)
    phi = np.linspace(0.0, 2.0 * np.pi, 361)
    extent = np.zeros((len(orders), len(planes)))
    hidden = {}
    for role in roles:
        oa = order_amplitudes(cmp.aligned[role], orders=orders)
        for r, k in enumerate(orders):
            for c, plane in enumerate(planes):
                ax_, ay_ = (float(oa["amplitude"].sel(order=k, plane=plane, axis=a)) for a in ("x", "y"))
                tx, ty = (float(oa["phase"].sel(order=k, plane=plane, axis=a)) for a in ("x", "y"))
                floor = _order_floor(cmp, plane)
                if role == "measured" and floor is not None and max(ax_, ay_) < floor:
                    hidden[r, c] = floor  # noise: no orbit to draw
                    continue
                x = ax_ * np.cos(k * phi - tx) * UM
                y = ay_ * np.cos(k * phi - ty) * UM
                axes[r, c].plot(x, y, color=ROLE_COLOURS[role], lw=1.6, label=role_label(cmp, role))
                extent[r, c] = max(extent[r, c], float(np.max(np.hypot(x, y))))
                axes[r, c].plot([x[0]], [y[0]], "o", color=ROLE_COLOURS[role], ms=6)  # keyphasor mark
    for r, k in enumerate(orders):
        for c, plane in enumerate(planes):
            ax = axes[r, c]
            title = f"{plane} plane, {k:g}X filtered (dot: keyphasor mark)"
            if (r, c) in hidden:
                f_um = hidden[r, c] * UM
                th = np.linspace(0.0, 2.0 * np.pi, 361)
                ax.plot(f_um * np.cos(th), f_um * np.sin(th), color="0.55", lw=1.0, ls=":",
                        label="measured noise floor (order amplitude)")
                ax.text(0.5, 0.04, f"measured {k:g}X below the noise floor\n({f_um:.2g} µm): not drawn",
                        transform=ax.transAxes, ha="center", va="bottom", fontsize=8, color="#1f3b73",
                        bbox={"facecolor": "white", "edgecolor": "0.8", "alpha": 0.9})
            drawn = max(extent[r, c], hidden.get((r, c), 0.0) * UM)  # the orbits and the floor circle
            if iso is not None:
                c_um = iso["c_min_m"] * UM
                lim = 1.4 * max(drawn, 1e-3)
                clearance_circles(ax, c_um, iso["limits"]["boundaries"])
                if lim < iso["limits"]["boundaries"][0] * c_um:  # zoom on the orbit; say where C_min is
                    ax.set_xlim(-lim, lim)
                    ax.set_ylim(-lim, lim)
                    title += f"\nC_min = {c_um:.4g} µm off scale (orbit radius ≤ {extent[r, c] / c_um:.2g} C_min)"
            ax.set_aspect("equal", adjustable="box" if iso is not None else "datalim")
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("x [µm]")
            ax.set_ylabel("y [µm]")
            ax.grid(alpha=0.3)
    entries = {}
    for a in axes.ravel():  # every label once, from whichever panel has it
        for h, lab in zip(*a.get_legend_handles_labels()):
            entries.setdefault(lab, h)
    fig.legend(list(entries.values()), list(entries), loc="lower center", ncol=min(len(entries), 4), fontsize=7,
               frameon=False)
    suptitle(fig, cmp, "Order-filtered orbits about the mean position" + (", with the touchdown clearance (about "
             "the bearing centre)" if iso is not None else ""), fontsize=10)
    return fig


def plot_full_cascade(result, *, plane: str = "left", max_lines: int = 60, orders=(-1, 1, 2, 3)):
    """Full-spectrum cascade of a run-up [µm]: full spectra of segments stacked by speed, forward right,
    reverse left, order lines dashed (:func:`amb_validate.runup.full_spectrum_cascade`)."""
    from amb_validate.errors import InputError

    fc = getattr(result, "full_cascade", None)
    if fc is None:
        raise InputError("this run-up result has no full-spectrum cascade (waterfall_lines = 0)")
    spec = fc.sel(plane=plane)
    f = spec["frequency"].values
    speed = spec["speed_rpm"].values
    keep = np.unique(np.linspace(0, speed.size - 1, min(max_lines, speed.size)).round().astype(int))
    amp = spec.values[keep] * UM
    speed = speed[keep]
    from amb_validate.plot.runup import _title, order_lines, stacked_spectra

    fig, ax = new_figure(figsize=(9.0, 7.0))
    fig.subplots_adjust(left=0.11, right=0.94, top=0.86)  # room for the speed ticks, the y label, the title
    ax = ax[0, 0]
    ax.set_xlim(f[0], f[-1])
    scale, step, peak = stacked_spectra(ax, f, speed, amp)
    order_lines(ax, orders, f[0], f[-1], peak, ax.get_ylim()[1])
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("frequency [Hz]  (negative: reverse whirl, positive: forward whirl)")
    ax.set_ylabel("speed [r/min]  (line height: amplitude)")
    ax.set_title(f"{plane} plane; {4 * step / scale:.3g} µm = 4 line spacings; orders "
                 f"{', '.join(f'{o:g}X' for o in orders)} dashed", fontsize=9)
    _title(fig, result, "Full-spectrum cascade")
    return fig


PROBE_COLOURS = {("left", "x"): "#1f3b73", ("left", "y"): "#d1495b", ("right", "x"): "#2a9d8f",
                 ("right", "y"): "#e9c46a"}


def plot_trends(result, *, orders=(1.0, 2.0), phase_convention: str = "math"):
    """Amplitude and phase of the tracked orders against time, every probe (a run-up's
    :class:`~amb_validate.runup.RunupResult`); the phase convention is stated on the axis."""
    from amb_validate.plot.stability import phase_deg, phase_label

    orders = [o for o in orders if o in result.track["order"].values]
    fig, axes = new_figure(2, len(orders), figsize=(5.5 * len(orders), 7))
    fig.subplots_adjust(hspace=0.3, wspace=0.3)
    t = result.track["time"].values
    for c, k in enumerate(orders):
        vec = result.vectors(k)
        for p in vec["plane"].values:
            for a in vec["axis"].values:
                v = vec.sel(plane=p, axis=a).values
                colour = PROBE_COLOURS.get((str(p), str(a)), "k")
                axes[0, c].plot(t, np.abs(v) * UM, color=colour, lw=1.0, label=f"{p} {a}")
                # X = A e^{-jθ}: the fitted phasor; its phase in the chosen convention
                axes[1, c].plot(t, phase_deg(v, phase_convention), ".", color=colour, ms=2)
        axes[0, c].set_title(f"{k:g}X amplitude and phase against time", fontsize=9)
        axes[0, c].set_ylabel("amplitude, zero-to-peak [µm]")
        axes[1, c].set_ylabel(phase_label(phase_convention))
        axes[1, c].set_xlabel("time [s]")
        for r in range(2):
            axes[r, c].grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Order trends, {result.info.get('direction', '')} {result.info.get('speed_start_rpm', 0):.0f} -> "
                 f"{result.info.get('speed_end_rpm', 0):.0f} r/min (phase of x = A cos(k phi - theta))", fontsize=10)
    return fig


__all__ = ["clearance_circles", "plot_full_spectrum", "plot_filtered_orbits", "plot_full_cascade", "plot_trends",
           "ZONE_CIRCLE_COLOURS"]
