"""model/injection.py's test signals against their designs, written out here independently of the
component tables: the multisine's RMS over a period (Parseval: lines on distinct frequencies add in
power), its lines (one axis per line, none near an excluded frequency) and Schroeder's low crest factor;
scipy.signal.chirp for the linear sweep; a stepped sine written out tone by tone with its phase carried
on in radians (a continuous signal); a delayed signal equal to the original at t − dt."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from amb_validate.errors import ParameterError
from amb_validate.model.injection import AXIS_KEYS, Injection, _axes


def stepped_sine_by_hand(t, amplitude, f_min, f_max, n, dwell, n_axes=1, start=0.0):
    """d(t) of a phase-continuous stepped sine, per axis slot (axis k: tones from start + k n dwell):
    tone i has f_i = f_min (f_max/f_min)^(i/(n−1)) and starts with the phase the previous tones
    accumulated, Σ_{l<i} 2π f_l dwell [rad].  Shape t.shape + (n_axes,)."""
    t = np.asarray(t, dtype=float)
    f = f_min * (f_max / f_min) ** (np.arange(n) / max(n - 1, 1))
    out = np.zeros(t.shape + (n_axes,))
    for k in range(n_axes):
        phase = 0.0
        for i in range(n):
            t0 = start + (k * n + i) * dwell
            on = (t >= t0) & (t < t0 + dwell)
            out[..., k] += np.where(on, amplitude * np.sin(phase + 2 * np.pi * f[i] * (t - t0)), 0.0)
            phase += 2 * np.pi * f[i] * dwell
    return out


def chirp_by_scipy(t, amplitude, f0, f1, duration, start=0.0):
    """One linear sweep f0 → f1 over ``duration`` from ``start``: a sin(2π(f0 τ + (f1 − f0) τ²/(2T)))
    (scipy.signal.chirp with phi = −90°), zero outside."""
    tau = np.asarray(t, dtype=float) - start
    on = (tau >= 0) & (tau < duration)
    return np.where(on, amplitude * signal.chirp(tau, f0, duration, f1, method="linear", phi=-90.0), 0.0)


def _period_spectrum(inj, period, fs):
    t = np.arange(int(round(period * fs))) / fs
    d = inj.signal(t)
    return t, d, np.abs(np.fft.rfft(d, axis=0)) / t.size


@pytest.mark.parametrize("axes", ["left_x", "all"])
def test_multisine_has_its_designed_rms_and_lines(axes):
    """Over one period each excited axis has RMS = the designed amplitude (sines on distinct lines add in
    power: Σ a_k²/2), its lines on k/T in the band, dealt out so that one axis alone has each line, none
    within half a line of an excluded frequency, and Schroeder's phases keep the crest factor below a third
    of the √(2 n) of n lines in phase (≈ 10 for one axis' 50 lines).  Fails with the RMS off by √2."""
    period, fs, rms = 0.1, 20000.0, 2e-6
    inj = Injection.multisine(rms, 20.0, 2000.0, period, axes=axes, exclude_hz=[200.0, 400.0])
    t, d, spec = _period_spectrum(inj, period, fs)
    f = np.fft.rfftfreq(t.size, 1 / fs)
    excited = [AXIS_KEYS.index(a) for a in ([axes] if axes != "all" else AXIS_KEYS)]
    lines = []
    for j in range(4):
        if j not in excited:
            assert np.all(d[:, j] == 0)
            continue
        assert math.sqrt(np.mean(d[:, j] ** 2)) == pytest.approx(rms, rel=1e-9)
        on = spec[:, j] > 1e-6 * spec[:, j].max()
        lines.append(set(np.flatnonzero(on)))
        assert np.all((f[on] >= 20.0 - 1e-9) & (f[on] <= 2000.0 + 1e-9))
        assert np.max(np.abs(d[:, j])) / rms < math.sqrt(2 * on.sum()) / 3
    union = set().union(*lines)
    assert sum(len(s) for s in lines) == len(union)  # disjoint: one loop per line
    expected = {k for k in range(2, 201) if abs(k - 20) >= 0.5 and abs(k - 40) >= 0.5}  # k/T, 200 and 400 Hz out
    assert union == expected


def test_chirp_is_the_linear_sweep_one_axis_after_the_other():
    """A chirp of 2 repeats on left_y then right_x from 0.05 s: each axis' slot holds two linear sweeps
    f0 → f1 (scipy.signal.chirp, an independent implementation of the sweep), the other axes nothing.
    Fails with the sweep rate or the ½ of the phase's τ² term wrong, or the axes excited at once."""
    a, f0, f1, T, start = 1e-6, 10.0, 500.0, 0.2, 0.05
    inj = Injection.chirp(a, f0, f1, T, repeats=2, axes=["left_y", "right_x"], start=start)
    t = np.arange(int(round((start + 4 * T + 0.05) * 20000.0))) / 20000.0
    d = inj.signal(t)
    ref_ly = chirp_by_scipy(t, a, f0, f1, T, start) + chirp_by_scipy(t, a, f0, f1, T, start + T)
    ref_rx = chirp_by_scipy(t, a, f0, f1, T, start + 2 * T) + chirp_by_scipy(t, a, f0, f1, T, start + 3 * T)
    np.testing.assert_allclose(d[:, 1], ref_ly, atol=1e-9 * a)
    np.testing.assert_allclose(d[:, 2], ref_rx, atol=1e-9 * a)
    assert np.all(d[:, 0] == 0) and np.all(d[:, 3] == 0)
    assert inj.active_span(1) == pytest.approx((start, start + 2 * T))
    assert inj.active_span(2) == pytest.approx((start + 2 * T, start + 4 * T))


def test_stepped_sine_is_the_tone_sequence_written_out():
    """Stepped sine, 6 log-spaced tones of 50 ms on two axes: equal to the sequence written out tone by
    tone (phase carried on in radians), and continuous at every tone change (a jump would excite the loop
    with a broadband step).  Fails with the carried phase in cycles or linearly spaced tones."""
    a, f_min, f_max, n, dwell = 1e-6, 30.0, 900.0, 6, 0.05
    inj = Injection.swept_sine(a, f_min, f_max, n, dwell, axes=["left_x", "right_y"], start=0.01)
    t = np.linspace(0.0, 0.01 + 2 * n * dwell, 40001)
    d = inj.signal(t)
    ref = stepped_sine_by_hand(t, a, f_min, f_max, n, dwell, n_axes=2, start=0.01)
    np.testing.assert_allclose(d[:, 0], ref[:, 0], atol=1e-9 * a)
    np.testing.assert_allclose(d[:, 3], ref[:, 1], atol=1e-9 * a)
    eps = 1e-9
    for k in range(1, 2 * n):
        tk = 0.01 + k * dwell
        if k == n:  # the change of axis: left_x stops, right_y starts at phase 0
            continue
        j = 0 if k < n else 3
        jump = inj.signal(np.array([tk + eps]))[0, j] - inj.signal(np.array([tk - eps]))[0, j]
        assert abs(jump) < 2 * np.pi * f_max * a * 4 * eps, (k, jump)


def test_shifted_signal_is_the_original_delayed():
    """shifted(dt) is d(t − dt) everywhere, the end of the last tone included."""
    inj = Injection.swept_sine(1e-6, 30.0, 300.0, 3, 0.02, axes="right_x")
    dt = 0.013
    t = np.linspace(0.0, 0.1, 10001)
    np.testing.assert_allclose(inj.shifted(dt).signal(t), inj.signal(t - dt), atol=1e-15)
    assert inj.shifted(dt).end == pytest.approx(inj.end + dt)


def test_the_loops_may_be_named_in_either_spelling():
    """Reference: the README's ``--inject-axis left_x`` and the package's ``left.x`` name one loop (AXIS_KEYS
    order left x, left y, right x, right y)."""
    assert _axes(["left_x", "right.y", "Left Y"]) == (0, 3, 1)
    assert _axes("all") == (0, 1, 2, 3)
    with pytest.raises(ParameterError, match="front_x"):
        _axes(["front_x"])
    with pytest.raises(ParameterError, match="repeat"):
        _axes(["left_x", "left.x"])
