"""Make the figures and tables of the numerical hypothesis (issue 7, part 3; amb_validate.study.numerics).

Run from the repository root:

    nice -n 10 python docs/make_numerics_figure.py            # the full study (measured: 283 s CPU, 930 s wall on the shared 2-core machine)
    python docs/make_numerics_figure.py --quick --out /tmp/n  # 3 members, 2 readings: a smoke run

Writes into --out (default docs/reproduction/): numerics_tolerance_<start>.png, numerics_rk4_<start>.png,
numerics_restitution.png, numerics_mechanism.png and numerics_tables.md; the study's Dataset is cached
as netCDF in --cache (default build/numerics_study.nc, build/numerics_restitution.nc) and reused when
its settings match (--fresh recomputes).
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _cached(path: Path, compute, key: dict, fresh: bool):
    """compute() unless ``path`` holds a Dataset whose attrs match ``key``; saved atomically."""
    import xarray as xr

    from amb_validate._atomic import write_netcdf_atomic

    if path.exists() and not fresh:
        ds = xr.load_dataset(path)
        if all(str(ds.attrs.get(k)) == str(v) for k, v in key.items()):
            print(f"using cached {path}", file=sys.stderr)
            return ds
    start = time.perf_counter()
    cpu = time.process_time()
    ds = compute()
    ds.attrs.update({k: str(v) for k, v in key.items()})
    ds.attrs["wall_seconds"] = time.perf_counter() - start
    ds.attrs["cpu_seconds"] = time.process_time() - cpu
    path.parent.mkdir(parents=True, exist_ok=True)
    write_netcdf_atomic(ds, path)
    print(f"computed {path} in {ds.attrs['wall_seconds']:.0f} s wall, {ds.attrs['cpu_seconds']:.0f} s CPU",
          file=sys.stderr)
    return ds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "reproduction", help="folder for the PNGs and numerics_tables.md")
    ap.add_argument("--cache", type=Path, default=ROOT / "build", help="folder of the cached study Datasets")
    ap.add_argument("--quick", action="store_true", help="3 members, 2 readings, few settings (a smoke run)")
    ap.add_argument("--fresh", action="store_true", help="recompute even if a matching cache exists")
    ap.add_argument("--placements", type=int, default=8, help="random block placements per ensemble")
    ap.add_argument("--draws", type=int, default=4, help="Latin-hypercube draws of the assumptions per ensemble")
    args = ap.parse_args(argv)

    from amb_validate.model.params import load_params
    from amb_validate.plot.numerics import (plot_mechanism, plot_reduction_vs_rk4_step,
                                            plot_reduction_vs_tolerance, plot_restitution)
    from amb_validate.study import numerics as N

    params = load_params()
    if args.quick:
        readings = ("paper_literal", "eq6-fix-g-phys")
        settings = (N.ode45_settings((1e-2, 1e-3, 1e-5)) + N.rkf45_settings((1e-3,))
                    + N.scaled_settings(((1e-3, 1e-6), (1e-7, 1e-11))) + N.rk4_settings((7e-6, 5e-6, 1e-6)))
        placements, draws = 2, 0
        rest_settings = N.rk4_settings((0.25e-6, 2e-6, 5e-6)) + N.ode45_settings((1e-3,), events=False)
    else:
        readings = N.NUMERICS_READINGS
        settings = N.default_settings()
        placements, draws = args.placements, args.draws
        rest_settings = (N.rk4_settings((0.1e-6, 0.25e-6, 0.5e-6, 1e-6, 2e-6, 3e-6, 4e-6, 5e-6, 5.5e-6, 6e-6, 6.5e-6,
                                         7e-6, 8e-6))
                         + N.ode45_settings((1e-2, 1e-3, 1e-4, 1e-5, 1e-6))
                         + N.ode45_settings((1e-2, 1e-3, 1e-4, 1e-5, 1e-6), events=False)
                         + N.rkf45_settings((1e-2, 1e-3, 1e-4, 1e-5, 1e-6)))
    key = {"readings": list(readings), "settings": [s.label for s in settings], "placements": placements,
           "draws": draws, "params_sha256": params.source_sha256}
    tag = "quick" if args.quick else "study"
    ds = _cached(args.cache / f"numerics_{tag}.nc",
                 lambda: N.run_study(params, readings=readings, settings=settings, placements=placements,
                                     draws=draws, progress=None), key, args.fresh)
    rkey = {"settings": [s.label for s in rest_settings], "params_sha256": params.source_sha256}
    rest = _cached(args.cache / f"numerics_restitution_{tag}.nc",
                   lambda: N.impact_restitution(params, rest_settings), rkey, args.fresh)

    args.out.mkdir(parents=True, exist_ok=True)
    limit = N.rk4_stability_limit(params)
    written = []
    for start in ds["start"].values:
        for name, fig in ((f"numerics_tolerance_{start}.png", plot_reduction_vs_tolerance(ds, start=str(start))),
                          (f"numerics_rk4_{start}.png", plot_reduction_vs_rk4_step(ds, start=str(start),
                                                                                   stability_limit=limit))):
            fig.savefig(args.out / name, dpi=80)
            written.append(name)
    plot_restitution(rest, stability_limit=limit).savefig(args.out / "numerics_restitution.png", dpi=90)
    # the eq. 6 spring's translational mode sqrt(2 K_d / m_r): what the centred start's sag excites
    from amb_validate.sim import kernels as K
    from amb_validate.sim.simulate import pack_params

    kd = pack_params(params, omega=params.speed, blocks=False)[K.P_KDYN]
    mode = (2.0 * kd / params.rotor.mass) ** 0.5
    plot_mechanism(ds, mode_omega=mode).savefig(args.out / "numerics_mechanism.png", dpi=90)
    written += ["numerics_restitution.png", "numerics_mechanism.png"]

    command = "python docs/make_numerics_figure.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    lines = [f"# Numerical hypothesis: tables (generated by `{command.strip()}`)", "",
             f"Ensemble per cell: {ds.sizes['member']} members ({', '.join(map(str, ds['member'].values[:3]))}, ...): "
             "the file's start (blocks pinned or on the wall), seeded random block placements and Latin-hypercube "
             "draws of the unprinted assumptions.  Left journal x at the sensor, 12 000 r/min.  Study run: "
             f"{float(ds.attrs.get('wall_seconds', 'nan')):.0f} s wall, {float(ds.attrs.get('cpu_seconds', 'nan')):.0f} s CPU.",
             f"RK4 linear stability limit of the pinned contact 2√2/ω_c = {limit * 1e6:.2f} µs "
             f"(ω_c/2π = {N.pinned_contact_frequency(params) / 6.283185307179586 / 1e3:.1f} kHz)."]
    for w in ds["window"].values:
        lines.append(N.summary_table(ds, window=str(w)))
    lines.append("\n## Restitution of one impact (median [min, max] over the onset phase)\n")
    lines.append("| setting | " + " | ".join(f"v_in = {v:g} m/s" for v in rest["speed"].values) + " |")
    lines.append("|---|" + "---|" * rest.sizes["speed"])
    lines.append("| one-DOF reference | " + " | ".join(f"{x:.4f}" for x in rest["reference"].values) + " |")
    for s in rest["setting"].values:
        e = rest["restitution"].sel(setting=s)
        cells = [f"{float(e.isel(speed=i).median()):.3f} [{float(e.isel(speed=i).min()):.3f}, "
                 f"{float(e.isel(speed=i).max()):.3f}]" for i in range(rest.sizes["speed"])]
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    (args.out / "numerics_tables.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    written.append("numerics_tables.md")
    print("wrote " + ", ".join(str(args.out / w) for w in written))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
