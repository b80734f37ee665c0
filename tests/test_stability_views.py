"""Issue 18's views: the full spectrum of synthetic forward/backward circular orbits (all energy on the
right side: the definition of whirl direction), the full-spectrum cascade, the filtered orbits, the
figures of compare drawing a circular orbit's closed form (the lines' data), ISO 14839-2 in runup."""

import numpy as np
import pytest
import xarray as xr

from amb_validate.metrics.spectra import full_spectrum


def _orbit(direction, radius=10e-6, rpm=6000.0, fs=10000.0, seconds=0.5):
    t = np.arange(int(seconds * fs)) / fs
    phi = rpm / 60 * 2 * np.pi * t
    d = np.zeros((t.size, 2, 2))
    d[:, :, 0] = radius * np.cos(phi)[:, None]
    d[:, :, 1] = direction * radius * np.sin(phi)[:, None]
    return xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"}), "rotor_angle": ("time", phi)},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"sample_rate": fs, "speed_rpm": rpm, "kind": "measured"})


@pytest.mark.parametrize("direction, side", [(1, 1), (-1, -1)])
def test_full_spectrum_puts_a_circular_orbit_on_its_side(direction, side):
    """x = r cos φ, y = ±r sin φ: z = r e^{±jφ}, a single line at ±1X; the other side holds nothing."""
    spec = full_spectrum(_orbit(direction)).sel(plane="left")
    f = spec["frequency"].values
    amp = spec.values
    energy_right = np.sum(amp[f > 0] ** 2)
    energy_left = np.sum(amp[f < 0] ** 2)
    own, other = (energy_right, energy_left) if side > 0 else (energy_left, energy_right)
    assert other < 1e-20 * own
    assert f[np.argmax(amp)] == pytest.approx(side * 100.0, abs=f[1] - f[0])


def test_full_cascade_of_a_runup_is_forward():
    from amb_validate.runup import full_spectrum_cascade

    fc = full_spectrum_cascade(_orbit(1, seconds=1.0), n_lines=5)
    f = fc["frequency"].values
    amp = fc.sel(plane="left").values
    # segments are not whole periods: at -1X the reverse side holds only the Hann window's far sidelobes
    at = [int(np.argmin(np.abs(f - s * 100.0))) for s in (1, -1)]
    assert np.all(amp[:, at[1]] < 1e-3 * amp[:, at[0]])
    assert np.all(np.abs(f[np.argmax(amp, axis=1)] - 100.0) <= 2 * (f[1] - f[0]))
    assert fc.sizes["line"] == 5


def test_views_are_made(tmp_path):
    """compare's figures draw the closed form of a forward circular orbit of 10 µm at 6 000 r/min (100 Hz):
    traces between −10 and +10 µm, p-p 20 µm every revolution, amplitude spectra peaking at 100 Hz with
    10 µm 0-pk, the full spectrum of x + jy at order +1 with 10 µm, the 1X orbit and the 1X filtered orbit
    circles of radius 10 µm (the data of the lines labelled "measured", in the axes' µm)."""
    from amb_validate.compare import compare
    from amb_validate.plot.compare import comparison_figures

    cmp = compare(_orbit(1), c_min=125e-6, c_min_source="test")
    figs = comparison_figures(cmp)
    assert {"full_spectrum", "filtered_orbits", "orbits"} <= set(figs)

    def measured(name, label="measured"):
        found = [ln for ax in figs[name].axes for ln in ax.get_lines() if ln.get_label() == label]
        assert found, (name, label)
        return [(np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float)) for ln in found]

    for _x, y in measured("traces"):
        assert y.min() == pytest.approx(-10.0, rel=1e-9) and y.max() == pytest.approx(10.0, rel=1e-9)
    for _x, y in measured("ptp_per_revolution"):
        np.testing.assert_allclose(y, 20.0, rtol=1e-9)
    for x, y in measured("spectra"):
        assert x[np.argmax(y)] == pytest.approx(100.0) and y.max() == pytest.approx(10.0, rel=1e-6)
    for x, y in measured("full_spectrum"):
        assert x[np.argmax(y)] == pytest.approx(1.0) and y.max() == pytest.approx(10.0, rel=1e-6)
    for x, y in measured("orbits", "measured (1X)") + measured("filtered_orbits")[:2]:
        np.testing.assert_allclose(np.hypot(x, y), 10.0, rtol=1e-9)


def test_runup_reports_iso14839_2_and_every_probe():
    from amb_validate.runup import runup

    t = np.arange(20000) / 10000.0
    rpm = 3000 + 3000 * t  # 3000 -> 9000 r/min in 2 s
    phi = np.cumsum(rpm / 60 * 2 * np.pi) / 10000.0
    d = np.zeros((t.size, 2, 2))
    d[:, :, 0] = (5e-6 * np.cos(phi))[:, None]
    d[:, :, 1] = (5e-6 * np.sin(phi))[:, None]
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"}), "rotor_angle": ("time", phi)},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                    attrs={"sample_rate": 10000.0, "kind": "measured"})
    r = runup(ds, waterfall_lines=8, backup_clearance=12e-6, backup_clearance_source="test")
    iso = r.info["iso14839_2"]["planes"]["left"]
    assert iso["d_max_fraction"] == pytest.approx(5 / 12, rel=1e-3) and iso["zone"] == "C"
    assert "ISO 14839-2" in r.table()
    names = set(r.figures())
    assert {"waterfall", "waterfall_left_y", "waterfall_right_x", "waterfall_right_y", "full_cascade_left",
            "trends"} <= names
