"""The validation quantities (amb_validate/vv/quantities.py) on records and curves of known answer.

References: closed forms of synthetic signals (a circular forward orbit has b/a = +1, a backward one −1,
a line 0; the one-degree-of-freedom unbalance response X(r) = r²/(1 − r² + 2jζr) has its lag at 90° at
r = 1 and its amplitude peak at r = 1/√(1 − 2ζ²)), the *property* the quantities are chosen for (scaling
and rotating every 1X vector by an unbalance e·e^{jβ} leaves them unchanged), and, for the run-up's mean
position, the leak A α sin θ / ω² of a keyphasor angle that is linear between events on an accelerating
shaft (derived by hand in the docstring of ``run_mean``; checked here against the numbers).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import xarray as xr

from amb_validate.vv.quantities import (
    QUANTITIES,
    CompareSide,
    RunupSide,
    SensitivitySide,
    evaluate,
    quantities_of,
    run_mean,
    runup_plan,
)


def steady(fs=20000.0, rpm=12000.0, revs=20, shape="forward", amp=5e-6, lag=0.3, mean=(1e-6, -2e-6)):
    """A steady record: 1X orbit of the given shape, a mean position, rotor_angle at the mark every turn."""
    f = rpm / 60.0
    t = np.arange(int(round(revs * fs / f)) + 1) / fs
    phi = 2 * math.pi * f * t
    x = amp * np.cos(phi - lag)
    y = {"forward": amp * np.sin(phi - lag), "backward": -amp * np.sin(phi - lag), "line": amp * np.cos(phi - lag)}[shape]
    d = np.zeros((t.size, 2, 2))
    d[:, :, 0] = (x + mean[0])[:, None]
    d[:, :, 1] = (y + mean[1])[:, None]
    return xr.Dataset({"displacement": (("time", "plane", "axis"), d, {"units": "m"}),
                       "rotor_angle": ("time", phi, {"units": "rad"})},
                      coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]},
                      attrs={"speed_rpm": rpm, "sample_rate": fs})


def side_of(ds):
    return CompareSide(ds.isel(time=slice(0, ds.sizes["time"] - 1)), ds)


@pytest.mark.parametrize("shape, ratio", [("forward", 1.0), ("backward", -1.0), ("line", 0.0)])
def test_the_signed_ellipse_ratio_of_known_orbits(shape, ratio):
    q = evaluate("compare", side_of(steady(shape=shape)), None)
    assert q[("ellipse_ratio", "left")] == pytest.approx(ratio, abs=1e-9)
    assert q[("mean_position", "left.x")] == pytest.approx(1e-6, abs=1e-12)
    assert q[("mean_position", "right.y")] == pytest.approx(-2e-6, abs=1e-12)
    assert q[("amplitude_1x", "left.x")] == pytest.approx(5e-6, rel=1e-9)
    assert q[("phase_1x", "left.x")] == pytest.approx(0.3, abs=1e-9)
    assert q[("ptp", "left.x")] == pytest.approx(10e-6, rel=1e-3)


def test_the_unbalance_free_quantities_do_not_move_with_the_unbalance():
    """The property behind the choice: another size and angle of the unbalance (the orbit scaled by 1.7 and
    rotated by 100°) leaves the orbit shape and the sag alone, and moves the 1X and p-p."""
    a = evaluate("compare", side_of(steady(amp=5e-6, lag=0.3)), None)
    b = evaluate("compare", side_of(steady(amp=8.5e-6, lag=0.3 + math.radians(100))), None)
    free = [q.name for q in quantities_of("compare", set())]
    assert set(free) == {"mean_position", "ellipse_ratio"}
    for key in a:
        if key[0] in free:
            assert b[key] == pytest.approx(a[key], abs=1e-9)
        else:
            assert b[key] != pytest.approx(a[key], abs=1e-9)


def test_the_unbalance_dependent_quantities_say_what_they_need():
    needs = {q.name: set(q.needs) for q in QUANTITIES["compare"].values()}
    assert needs["amplitude_1x"] == {"unbalance_eccentricity"}
    assert needs["phase_1x"] == {"unbalance_eccentricity", "unbalance_phase"}
    assert {q.name for q in quantities_of("compare", {"unbalance_eccentricity"})} == {
        "mean_position", "ellipse_ratio", "amplitude_1x", "ptp"}


# ---- run-ups -----------------------------------------------------------------------------------------------


def sdof_side(zeta=0.1, n_rpm=10000.0, lo=2000.0, hi=20000.0, n=1800, scale=1.0 + 0j, seed=None):
    speed = np.linspace(lo, hi, n)
    r = speed / n_rpm
    vec = 4e-6 * scale * r ** 2 / (1 - r ** 2 + 2j * zeta * r)  # X = A e^{-jθ}: lag = -angle
    if seed is not None:
        rng = np.random.default_rng(seed)
        vec = vec + 2e-9 * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    vectors = {f"{p}.{a}": vec for p in ("left", "right") for a in ("x", "y")}
    return RunupSide(speed, vectors, {k: -3e-6 for k in vectors})


def test_a_single_mode_reads_its_closed_form_critical_speeds():
    zeta, n_rpm = 0.1, 10000.0
    side = sdof_side(zeta, n_rpm)
    plan = runup_plan(side)
    q = evaluate("runup", side, plan)
    rpm = 30.0 / math.pi
    assert q[("critical_speed_peak", "left.x")] * rpm == pytest.approx(n_rpm / math.sqrt(1 - 2 * zeta ** 2), rel=2e-3)
    af = q[("amplification_factor", "left.x")]
    assert af == pytest.approx(1 / (2 * zeta), rel=0.08)  # half-power AF of a light-damped mode ≈ 1/(2ζ)
    # where the lag has grown 90° from the reference band's: the closed form's lag is 90° + lag_ref there
    lag_ref = -np.angle(np.mean((lambda r: r ** 2 / (1 - r ** 2 + 2j * zeta * r))(
        np.linspace(plan.reference[0], plan.reference[1], 200) / n_rpm)))
    grid = np.linspace(0.8, 1.2, 400001)
    lag = -np.angle(grid ** 2 / (1 - grid ** 2 + 2j * zeta * grid))
    expected = grid[np.argmin(np.abs(lag - lag_ref - math.pi / 2))] * n_rpm
    assert q[("critical_speed_phase", "left.x")] * rpm == pytest.approx(expected, rel=2e-3)
    assert q[("mean_position", "left.x")] == pytest.approx(-3e-6)
    # the lag change across the half-power band N1-N2 (|X| = peak/√2 on either side), in radians: the closed
    # form's on a fine grid (≈ π/2 for a light-damped mode)
    amp = np.abs(grid ** 2 / (1 - grid ** 2 + 2j * zeta * grid))
    top = int(np.argmax(amp))
    n1 = int(np.argmin(np.abs(amp[:top] - amp[top] / math.sqrt(2))))
    n2 = top + int(np.argmin(np.abs(amp[top:] - amp[top] / math.sqrt(2))))
    assert q[("phase_change_half_power", "left.x")] == pytest.approx(lag[n2] - lag[n1], rel=1e-3)

    def x(rpm_value):  # the closed form
        r = rpm_value / n_rpm
        return r ** 2 / (1 - r ** 2 + 2j * zeta * r)

    mid_ref, mid_top = 0.5 * sum(plan.reference), 0.5 * sum(plan.top)
    assert q[("amplitude_ratio_top", "left.x")] == pytest.approx(abs(x(mid_top)) / abs(x(mid_ref)), rel=0.02)
    lag_change = -np.angle(x(mid_top)) + np.angle(x(mid_ref))
    assert q[("phase_change_top", "left.x")] == pytest.approx(lag_change, abs=math.radians(1.0))


def test_run_up_quantities_do_not_move_with_the_unbalance():
    a = evaluate("runup", sdof_side(seed=1), runup_plan(sdof_side(seed=1)))
    scaled = sdof_side(scale=1.9 * np.exp(1j * 2.0), seed=1)
    # the noise is the same draws, scaled alike: what is left is the definition's invariance
    scaled.vectors = {k: v * 1.9 * np.exp(1j * 2.0) for k, v in sdof_side(seed=1).vectors.items()}
    b = evaluate("runup", scaled, runup_plan(sdof_side(seed=1)))
    free = {q.name for q in quantities_of("runup", set())}
    assert {"critical_speed_peak", "critical_speed_phase", "amplitude_ratio_critical", "phase_change_top"} <= free
    assert "amplitude_1x_critical" not in free and "phase_1x_critical" not in free
    for key, value in a.items():
        if key[0] in free and math.isfinite(value):
            assert b[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        elif key[0] not in free:
            assert b[key] != pytest.approx(value, rel=1e-3), key  # the 1X at a speed does move


def test_a_quantity_a_side_lacks_is_nan():
    side = sdof_side(zeta=0.8)  # critically damped: no amplitude peak
    q = evaluate("runup", side, runup_plan(side))
    assert math.isnan(q[("critical_speed_peak", "left.x")]) and math.isnan(q[("amplification_factor", "left.x")])
    assert math.isfinite(q[("amplitude_ratio_top", "left.x")])


def test_the_mean_over_a_run_up_follows_the_acceleration():
    """x = m + A cos(φ − θ) on a shaft accelerating at α: the mean over a straight-line angle between the
    keyphasor events leaks A α sin θ / ω² (averaged over the run); over the record's angle through the events
    (speed.rotor_angle_from_events, what calibration.to_displacement makes) it does not."""
    from amb_validate.speed import rotor_angle_from_events

    fs, w0, alpha, amp, theta, m = 20000.0, 2 * math.pi * 100.0, 2 * math.pi * 40.0, 10e-6, 1.0, 2e-7
    t = np.arange(int(2.0 * fs)) / fs
    phi = w0 * t + 0.5 * alpha * t ** 2
    x = m + amp * np.cos(phi - theta)
    k = np.arange(1, int(phi[-1] / (2 * math.pi)))
    events = (-w0 + np.sqrt(w0 ** 2 + 2 * alpha * 2 * math.pi * k)) / alpha
    linear = np.interp(t, events, 2 * math.pi * k)
    d = np.repeat(x[:, None, None], 2, axis=1).repeat(2, axis=2)
    ds = xr.Dataset({"displacement": (("time", "plane", "axis"), d), "rotor_angle": ("time", linear),
                     "keyphasor_event_time": ("keyphasor_event", events)},
                    coords={"time": t, "plane": ["left", "right"], "axis": ["x", "y"]})
    inside = (t > events[0]) & (t < events[-1])
    omega = w0 + alpha * t[inside]
    weights = omega / omega.sum()  # the mean over the angle
    expected_leak = amp * alpha * math.sin(theta) * float(np.sum(weights / omega ** 2))
    leaky = run_mean(ds)["left.x"] - m
    assert leaky == pytest.approx(expected_leak, rel=0.1)
    record = ds.assign(rotor_angle=("time", rotor_angle_from_events(events, t) + 2 * math.pi))
    assert abs(run_mean(record)["left.x"] - m) < 0.05 * abs(expected_leak)


# ---- sensitivity --------------------------------------------------------------------------------------------


def test_the_sensitivity_peak_is_read_on_the_valid_lines():
    f = np.arange(0.0, 1000.0, 10.0)
    s = 1.0 + 0.4 * np.exp(-((f - 300.0) / 80.0) ** 2) + 0j
    valid = f >= 320.0  # the true peak is not a valid line: the reading takes the best valid one
    side = SensitivitySide(f, {"left_x": s}, {"left_x": valid})
    q = evaluate("sensitivity", side, None)
    assert q[("sensitivity_peak_frequency", "left_x")] == 320.0
    assert q[("sensitivity_peak", "left_x")] == pytest.approx(abs(s[32]))


def test_a_band_of_few_revolutions_is_read_through_its_nearest_points():
    """A short run-up (40 points over 2 000-20 000 r/min): a 4 % band holds one or two points; the quadratic
    through the 5 nearest still reads the closed form's ratio."""
    zeta, n_rpm = 0.1, 10000.0
    side = sdof_side(zeta, n_rpm, n=40)
    plan = runup_plan(side)
    q = evaluate("runup", side, plan)

    def x(rpm_value):
        r = rpm_value / n_rpm
        return r ** 2 / (1 - r ** 2 + 2j * zeta * r)

    speed = lambda t: 2000.0 + 18000.0 * t / 39  # noqa: E731  the points' true speed at time t (index)
    assert side.speed_at(17.3) == pytest.approx(speed(17.3), rel=1e-9)  # the smoothing keeps a ramp, ends too
    assert side.speed_at(38.6) == pytest.approx(speed(38.6), rel=1e-9)
    expected = abs(x(speed(0.5 * sum(plan.top_window)))) / abs(x(speed(0.5 * sum(plan.reference_window))))
    assert q[("amplitude_ratio_top", "left.x")] == pytest.approx(expected, rel=0.02)
