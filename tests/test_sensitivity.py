"""The measured sensitivity (amb_validate.stability.measured), the injection in the kernels and the three
routes to S: the frequency-domain model, the time-domain simulator with injection, and the H1
estimate from an emulated recording.  References: scipy.signal.freqz of a known digital filter, the
identity H1 = γ²·H2, Bendat & Piersol's random error written out, the injection signals written out
independently (tests/test_model_injection.py), bit-identity of a run without injection, and the linear model of amb_validate.stability (an independent frequency-domain route)."""

import math
import warnings

import numpy as np
import pytest
import xarray as xr
from scipy import signal

from amb_validate.errors import DataQualityWarning, InputError, ParameterError
from amb_validate.model.injection import Injection
from amb_validate.model.params import load_params
from amb_validate.stability.measured import estimate_sensitivity, frf, random_error


def test_h1_of_a_known_filter_and_h1_equals_coherence_times_h2():
    rng = np.random.default_rng(7)
    fs, n = 1000.0, 2**16
    d = rng.normal(size=n)
    b, a = signal.butter(2, 100, fs=fs)
    e = signal.lfilter(b, a, d) + 0.05 * rng.normal(size=n)
    r = frf(d, e, fs, nperseg=1024)
    _, h = signal.freqz(b, a, worN=r["frequency"], fs=fs)
    band = r["frequency"] < 80
    # the random error of |H1| written out (Bendat & Piersol eq. 9.90), n_avg the Welch count at 50 % overlap
    assert r["n_avg"] == 1 + (n - 1024) // 512
    err = np.sqrt(1 - r["coherence"]) / (np.sqrt(r["coherence"]) * np.sqrt(2 * r["n_avg"]))
    np.testing.assert_allclose(random_error(r["coherence"], r["n_avg"]), err, rtol=1e-12)
    # within 4 standard errors of the truth where the output noise matters little
    assert np.all(np.abs(np.abs(r["h1"][band]) / np.abs(h[band]) - 1) < 4 * err[band] + 1e-3)
    np.testing.assert_allclose(r["h1"], r["coherence"] * r["h2"], rtol=1e-9)
    # output noise biases H2 upwards where the coherence drops, not H1
    hi = (r["frequency"] > 300) & (r["frequency"] < 450)
    assert np.median(np.abs(r["h2"][hi]) / np.abs(h[hi])) > 1.5 * np.median(np.abs(r["h1"][hi]) / np.abs(h[hi]))


def test_injection_signal_numpy_equals_the_kernel():
    """The kernel's injection value (sim.kernels.injection_value on the packed components) against the
    signals written out independently of the component table (tests/test_model_injection.py): the stepped
    sine tone by tone with its phase carried on in radians, the linear chirp by scipy.signal.chirp; and the
    numpy evaluation Injection.signal equal to both."""
    from amb_validate.sim import kernels as K
    from amb_validate.sim.simulate import pack_params
    from test_model_injection import chirp_by_scipy, stepped_sine_by_hand

    p = load_params(options={"amb_force_law": "pid"})
    t = np.random.default_rng(1).uniform(0, 0.12, 50)
    stepped = Injection.swept_sine(1e-6, 30, 900, 5, 0.01, axes=["left_y", "right_x"]).shifted(0.003)
    by_hand = np.zeros((t.size, 4))
    by_hand[:, [1, 2]] = stepped_sine_by_hand(t, 1e-6, 30, 900, 5, 0.01, n_axes=2, start=0.003)
    chirp = Injection.chirp(2e-6, 20, 700, 0.03, repeats=2, axes="right_y", start=0.01)
    chirp_hand = np.zeros((t.size, 4))
    chirp_hand[:, 3] = chirp_by_scipy(t, 2e-6, 20, 700, 0.03, 0.01) + chirp_by_scipy(t, 2e-6, 20, 700, 0.03, 0.04)
    for inj, ref in ((stepped, by_hand), (chirp, chirp_hand)):
        packed = pack_params(p, omega=1000.0, blocks=False, injection=inj)
        ij = K.profile_index(0) + 1 + 3 * int(packed[K.profile_index(0)])
        got = np.array([[K.injection_value(tt, packed, ij, j) for j in range(4)] for tt in t])
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        np.testing.assert_allclose(inj.signal(t), ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        assert np.any(ref != 0)
    assert np.all(by_hand[:, 0] == 0) and np.any(by_hand[:, 1] != 0)


def test_run_without_injection_is_unchanged_bit_for_bit():
    """A zero-amplitude injection goes through the new code path (e = s + 0.0): the same bits as none."""
    from amb_validate.sim.simulate import simulate

    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    zero = Injection("multisine", np.array([[0, 0.0, 100.0, 0.0, 0.0, 0.0, np.inf]]), {"kind": "multisine"})
    a = simulate(p, rpm=12000, t_end=0.01, blocks=False).states
    b = simulate(p, rpm=12000, t_end=0.01, blocks=False, injection=zero).states
    assert np.array_equal(a, b)
    c = simulate(p, rpm=12000, t_end=0.01, blocks=False,
                 injection=Injection.multisine(1e-6, 100, 1000, 0.01)).states
    assert not np.array_equal(a, c)


def test_injection_refused_for_frequency_domain_laws():
    from amb_validate.sim.simulate import simulate

    with pytest.raises(ParameterError, match="time-domain controller"):
        simulate(load_params(), rpm=12000, t_end=0.01, blocks=False, injection=Injection.multisine(1e-6, 100, 1000, 0.01))


def test_record_without_injection_or_with_low_coherence():
    t = np.arange(4000) / 2000.0
    disp = xr.DataArray(np.zeros((t.size, 2, 2)), dims=("time", "plane", "axis"),
                        coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]})
    ds = xr.Dataset({"displacement": disp}, attrs={"source_file": "rec.tdms"})
    with pytest.raises(InputError, match="rec.tdms: no injection channel"):
        estimate_sensitivity(ds)
    rng = np.random.default_rng(3)
    inj = Injection.chirp(1e-6, 10, 500, 0.2, repeats=10, axes="left_x")
    d = inj.signal(t).reshape(-1, 2, 2)
    # response: the injection plus much noise above 200 Hz (a noise band low coherence must be found in)
    noise = signal.lfilter(*signal.butter(4, 200, "high", fs=2000.0), rng.normal(size=t.size)) * 2e-6
    ds2 = ds.assign(injection=disp.copy(data=d), displacement=disp.copy(data=np.zeros_like(d)))
    ds2["displacement"].values[:, 0, 0] = noise
    with pytest.warns(DataQualityWarning, match=r"left_x: coherence below 0.9 at .*Hz"):
        est = estimate_sensitivity(ds2.assign_attrs(injection=inj.to_json()))
    assert est.peaks["left_x"]["frequency_hz"] < 250
    ds3 = ds2.copy()
    ds3["displacement"].values[:, 0, 0] = rng.normal(size=t.size) * 1e-3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataQualityWarning)
        with pytest.raises(InputError, match="coherence below 0.9 at every excited frequency"):
            estimate_sensitivity(ds3.assign_attrs(injection=inj.to_json()))


@pytest.mark.slow
def test_three_routes_to_the_sensitivity_agree(tmp_path):
    """Model S(jω) = [(I + L)⁻¹]_ii (frequency domain), the simulator with a periodic multisine injected
    (time domain, noise-free: the lines of one period after the run-in) and the H1 estimate from the
    emulated recording (probes, noise, 16-bit board, calibration through the rig file) agree to a few
    per cent where the coherence is high."""
    from amb_validate import emulator, export
    from amb_validate.stability.measured import sensitivity_files
    from amb_validate.sim.simulate import simulate
    from amb_validate.stability import linear_loop

    rpm, fs, period, settle, n_per = 12000.0, 20000.0, 0.1, 1.0, 8
    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    orders = [k * rpm / 60 for k in range(1, 11)]
    inj = Injection.multisine(2e-6, 20, 2000, period, exclude_hz=orders)
    model = linear_loop(p, rpm * 2 * math.pi / 60)

    # route 2: the time-domain simulator with the injection (the record after the run-in, whole periods).
    # With the linear law of eq. 2 it is exact to the solver's accuracy; with the nonlinear magnet the
    # cross term ∂²F/∂b∂i = 2 K_ix/x0 mixes the loops' lines: 2 (b/x0) ≈ 1.6 % at 2 µm
    for law, tol in (("pid", 0.005), ("pid_nonlinear", 0.03)):
        pl = load_params(options={"amb_force_law": law})
        run = simulate(pl, rpm=rpm, t_end=settle + (n_per + 1) * period, sample_rate=fs, blocks=False,
                       injection=inj.shifted(settle)).to_dataset()
        k0, n = int(settle * fs) + int(period * fs), int(period * fs)
        d = run["injection"].values[k0:k0 + n_per * n].reshape(n_per, n, 4)
        e = d + run["displacement"].values[k0:k0 + n_per * n].reshape(n_per, n, 4)
        f = np.fft.rfftfreq(n, 1 / fs)
        dd, ee = np.fft.rfft(d, axis=1).mean(0), np.fft.rfft(e, axis=1).mean(0)
        s_model = linear_loop(pl, rpm * 2 * math.pi / 60).sensitivity(2j * np.pi * np.where(f > 0, f, 1.0))
        for j in range(4):
            lines = np.abs(dd[:, j]) > 1e-3 * np.abs(dd[:, j]).max()
            assert lines.sum() > 40
            ratio = (ee[lines, j] / dd[lines, j]) / s_model[lines, j, j]
            assert np.max(np.abs(ratio - 1)) < tol, (law, j, np.max(np.abs(ratio - 1)))

    # route 3: the emulated recording, estimated from the file as a user would
    raw = emulator.emulate(p, rpm=rpm, t_end=(n_per + 1) * period, sample_rate=fs, blocks=False, settle=settle, seed=5,
                      options={"amb_force_law": "pid_nonlinear"}, injection=inj)
    path = export.write_recording(raw, tmp_path / "inj.tdms")
    rig_path = emulator.write_rig_file(tmp_path / "inj.rig.toml")
    est = sensitivity_files(path, rig=rig_path)
    assert est.settings["window"] == "boxcar" and est.settings["n_avg"] == n_per, {k: v for k, v in est.settings.items() if k != "injection"}
    freq = est.data["frequency"].values
    s_model = model.sensitivity(2j * np.pi * np.where(freq > 0, freq, 1.0))
    for j, key in enumerate(("left_x", "left_y", "right_x", "right_y")):
        ok = est.data["valid"].sel(loop=key).values & (est.data["coherence"].sel(loop=key).values > 0.99)
        assert ok.sum() > 30
        h1 = est.data["h1"].sel(loop=key).values[ok]
        rel = np.abs(h1 / s_model[ok, j, j] - 1)
        # per line within the estimate's own random error (3 sigma, from the coherence) plus the 3 % the
        # nonlinear magnet allows (route 2); typically far better
        coh = est.data["coherence"].sel(loop=key).values[ok]
        sigma = np.sqrt(1 - coh) / (np.sqrt(coh) * np.sqrt(2 * n_per))  # Bendat & Piersol eq. 9.90, n_d = 8 periods
        assert np.all(rel < 3 * sigma + 0.03), (key, rel.max())
        assert np.median(rel) < 0.02, (key, np.median(rel))
        # the peaks and zones agree too
        peak_model = np.abs(s_model[ok, j, j]).max()
        assert est.peaks[key]["peak"] == pytest.approx(peak_model, rel=0.03)
        assert est.peaks[key]["zone"] == "A"


RECORDINGS = __import__("pathlib").Path(__file__).parents[1] / "data" / "recordings"


def test_bundled_injection_recordings_against_the_model():
    """The bundled synthetic injection recordings (data/recordings/README.md) read back through the file
    path agree with the linear model they were simulated from (pid_nonlinear; blocks pinned as added mass)."""
    from amb_validate.stability.measured import sensitivity_files
    from amb_validate.stability import linear_loop

    p = load_params(options={"amb_force_law": "pid_nonlinear"})
    for name, blocks, keys in (("inject_multisine_12k_noblocks.tdms", "none", ("left_x", "left_y", "right_x", "right_y")),
                               ("inject_chirp_12k_blocks_leftx.tdms", "pinned", ("left_x",))):
        est = sensitivity_files(RECORDINGS / name)
        assert sorted(est.peaks) == sorted(keys)
        assert est.settings["recorded_settings"]["blocks"] is (blocks == "pinned")
        model = linear_loop(p, 12000 * 2 * math.pi / 60, blocks=blocks)
        freq = est.data["frequency"].values
        for j, key in enumerate(("left_x", "left_y", "right_x", "right_y")):
            if key not in keys:
                assert not est.data["valid"].sel(loop=key).values.any()
                continue
            ok = est.data["valid"].sel(loop=key).values
            rel = np.abs(est.data["h1"].sel(loop=key).values[ok] / model.sensitivity(2j * np.pi * freq[ok])[:, j, j] - 1)
            assert np.median(rel) < 0.03, (name, key, np.median(rel))
            assert est.peaks[key]["zone"] == "A"


def test_cli_sensitivity(tmp_path):
    from click.testing import CliRunner

    from amb_validate.cli import cli

    res = CliRunner().invoke(cli, ["sensitivity", str(RECORDINGS / "inject_multisine_12k_noblocks.tdms"), "--json",
                                   "--out", str(tmp_path / "s")])
    assert res.exit_code == 0, res.output
    import json
    doc = json.loads(res.output)
    assert set(doc["iso14839_3"]["loops"]) == {"left_x", "left_y", "right_x", "right_y"}
    assert (tmp_path / "s" / "sensitivity.png").stat().st_size > 1000
    bad = CliRunner().invoke(cli, ["sensitivity", str(RECORDINGS / "rig12k_blocks.tdms")])
    assert bad.exit_code == 2 and "no injection channel" in bad.output
    # an output folder holding the input is refused before any work
    refused = CliRunner().invoke(cli, ["sensitivity", str(RECORDINGS / "inject_multisine_12k_noblocks.tdms"),
                                       "--out", str(RECORDINGS)])
    assert refused.exit_code == 2


def test_cli_synth_inject_options_are_checked(tmp_path):
    from click.testing import CliRunner

    from amb_validate.cli import cli

    res = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "x.tdms"), "--inject", "multisine",
                                   "--inject-band", "2000:20"])
    assert res.exit_code == 2 and "--inject-band" in res.output
    res = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "x.tdms"), "--inject", "chirp", "--t-end", "0.1"])
    assert res.exit_code == 2 and "fewer than 2 sweeps" in res.output
    res = CliRunner().invoke(cli, ["synth", "--out", str(tmp_path / "x.tdms"), "--inject", "multisine",
                                   "--model-option", "amb_force_law=stiffness_damping", "--t-end", "0.1", "--settle", "0"])
    assert res.exit_code == 2 and "time-domain controller" in res.output
    assert not list(tmp_path.iterdir())
