"""The linear loop and the stability analysis (amb_validate.stability) against independent references:
the closed-loop state matrix of model.frequency_response (a separate implementation), hand-derived
limits of S, closed-form margins of a textbook loop, the critical speeds of model.critical_speeds and
finite differences of the magnet force law."""

import math

import numpy as np
import pytest

from amb_validate.errors import ParameterError
from amb_validate.model import amb as amb_eq
from amb_validate.model.critical_speeds import mode_crossings
from amb_validate.model.frequency_response import eigenvalues, state_matrix
from amb_validate.model.params import load_params
from amb_validate.stability import linear_loop, loop_margins, stability
from amb_validate.stability.loop import check_linearisable, operating_point
from amb_validate.stability.modes import OSCILLATION_FLOOR, campbell, order_crossings
from amb_validate.study.mechanism import pinned_equivalent

W12K = 12000 * 2 * math.pi / 60


def _params(law, **options):
    return load_params(options={"amb_force_law": law, **options})


def _match(a, b):
    """Largest distance between two eigenvalue sets paired greedily (each b used once), relative."""
    b = list(b)
    worst = 0.0
    for x in a:
        i = int(np.argmin([abs(x - y) for y in b]))
        worst = max(worst, abs(x - b.pop(i)) / max(abs(x), 1.0))
    return worst


@pytest.mark.parametrize("law", ["pid", "stiffness_damping", "dynamic_stiffness"])
@pytest.mark.parametrize("sensing", ["sensor", "bearing"])
def test_closed_loop_poles_equal_the_state_matrix_eigenvalues(law, sensing):
    p = _params(law, amb_sensing=sensing)
    assert _match(linear_loop(p, W12K).poles(), eigenvalues(p, W12K)) < 1e-9


def test_pinned_blocks_are_the_added_mass_rotor():
    p = _params("pid")
    assert _match(linear_loop(p, W12K, blocks="pinned").poles(), eigenvalues(pinned_equivalent(p), W12K)) < 1e-9
    # and the mass matters: without it the poles differ
    assert _match(linear_loop(p, W12K).poles(), eigenvalues(pinned_equivalent(p), W12K)) > 1e-3


@pytest.mark.parametrize("law", ["pid", "stiffness_damping"])
def test_sensitivity_has_its_poles_at_the_eigenvalues(law):
    """det(I + L(λ)) = 0 at every closed-loop eigenvalue (from the transfer matrices, not the realisation)."""
    p = _params(law)
    loop = linear_loop(p, W12K)
    for lam in eigenvalues(p, W12K):
        sv = np.linalg.svd(np.eye(4) + loop.loop_gain(lam), compute_uv=False)
        assert sv[-1] < 1e-7 * sv[0], (lam, sv)
    # away from the poles I + L is regular (the test could not pass by I + L being singular everywhere)
    sv = np.linalg.svd(np.eye(4) + loop.loop_gain(2j * np.pi * 300.0), compute_uv=False)
    assert sv[-1] > 1e-2 * sv[0]


def test_realisation_equals_the_transfer_matrices():
    for law in ("pid", "stiffness_damping", "dynamic_stiffness", "pid_nonlinear"):
        loop = linear_loop(_params(law), W12K)
        a, b, c, d = loop.state_space()
        for f in (3.0, 150.0, 2000.0):
            s = 2j * np.pi * f
            lr = c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b) + d
            np.testing.assert_allclose(lr, loop.loop_gain(s), rtol=1e-9, atol=1e-12 * np.abs(lr).max())


def test_pid_sensitivity_dc_limit_hand_derived():
    """ω → 0: S ≈ L⁻¹ = −jω K_xx/(K_ix G_A G_S ki) · T_a T_s⁻¹, whose diagonal is (1 + L_a/L_c)/2."""
    p = _params("pid")
    amb, rotor = p.amb, p.rotor
    w = 1e-4
    s = linear_loop(p, W12K).sensitivity(1j * w)
    expected = (-1j * w * amb_eq.displacement_stiffness(amb)
                / (amb_eq.current_stiffness(amb) * amb_eq.control_gain(amb) * amb.ki)
                * (1 + rotor.bearing_half_span / rotor.sensor_half_span) / 2)
    np.testing.assert_allclose(np.diagonal(s), expected, rtol=1e-3)


def test_pid_sensitivity_high_frequency_limit_hand_derived():
    """ω → ∞: S − I ≈ −L = K_ix G_A G_S (kp + kd/τd) T_s M⁻¹ A / ω²; diagonal (1/m + L_c L_a/J)."""
    p = _params("pid")
    amb, rotor = p.amb, p.rotor
    w = 1e7
    s = linear_loop(p, W12K).sensitivity(1j * w)
    coeff = amb_eq.current_stiffness(amb) * amb_eq.control_gain(amb) * (amb.kp + amb.kd / amb.tau_d)
    expected = coeff * (1 / rotor.mass + rotor.sensor_half_span * rotor.bearing_half_span / rotor.transverse_moment) / w**2
    np.testing.assert_allclose(np.diagonal(s).real - 1, expected, rtol=5e-3)


def test_eq5_sensitivity_high_frequency_limit_hand_derived():
    """stiffness_damping: S − I ≈ C(ω_shaft) (1/m + L_c L_a/J)/(jω) (the damper dominates)."""
    p = _params("stiffness_damping")
    rotor = p.rotor
    w = 1e6
    s = linear_loop(p, W12K).sensitivity(1j * w)
    c = amb_eq.damping(p.amb, W12K)
    expected = c * (1 / rotor.mass + rotor.sensor_half_span * rotor.bearing_half_span / rotor.transverse_moment) / (1j * w)
    np.testing.assert_allclose(np.diagonal(s) - 1, expected, rtol=1e-2)


def test_pid_nonlinear_operating_point_against_finite_differences():
    """∂F/∂b and ∂F/∂i of the magnet force law at the gravity operating point (central differences)."""
    p = _params("pid_nonlinear")
    op = operating_point(p)
    amb = p.amb
    np.testing.assert_allclose(amb_eq.magnet_force(amb, 0.0, op["current"]), op["force"], rtol=1e-12)
    h, hi = 1e-9, 1e-6
    dfdx = (amb_eq.magnet_force(amb, h, op["current"]) - amb_eq.magnet_force(amb, -h, op["current"])) / (2 * h)
    dfdi = (amb_eq.magnet_force(amb, 0.0, op["current"] + hi) - amb_eq.magnet_force(amb, 0.0, op["current"] - hi)) / (2 * hi)
    np.testing.assert_allclose(op["displacement_stiffness"], dfdx, rtol=1e-6)
    np.testing.assert_allclose(op["current_stiffness"], dfdi, rtol=1e-6)
    # the weight raises K_xx (the linear law does not): the pid_nonlinear poles differ from pid's
    assert np.all(op["displacement_stiffness"] > amb_eq.displacement_stiffness(amb))


def test_law_without_linearisation_names_those_with_one():
    class Fake:
        class options:
            amb_force_law = "magic"
    with pytest.raises(ParameterError, match="stiffness_damping, dynamic_stiffness, pid, pid_nonlinear"):
        check_linearisable(Fake)


def test_campbell_frequencies_are_the_eigenvalues():
    p = _params("pid")
    rpm = np.array([3000.0, 12000.0, 20000.0])
    tab = campbell(p, rpm)
    for i, r in enumerate(rpm):
        lam = eigenvalues(p, r * 2 * math.pi / 60)
        lam = lam[lam.imag > OSCILLATION_FLOOR * np.abs(lam)]
        row = tab["damped_hz"][i]
        assert np.all(np.isnan(row[lam.size:]))  # a speed with fewer modes: NaN padding
        np.testing.assert_allclose(row[:lam.size], np.sort(lam.imag) / (2 * math.pi), rtol=1e-9)
        zeta = -lam.real / np.abs(lam)
        np.testing.assert_allclose(np.sort(tab["damping_ratio"][i][:lam.size]), np.sort(zeta), rtol=1e-9)


def test_forward_conical_mode_stiffens_with_speed_backward_softens():
    """Gyroscopic stiffening (J_z ω): the forward conical frequency rises with speed, the backward falls."""
    tab = campbell(_params("pid"), [2000.0, 20000.0])

    def conical(i, whirl):  # the nutation-side conical mode (above 50 Hz; a slow precession pair appears
        # at high speed from the integrator poles, itself backward conical)
        sel = (tab["kind"][i] == "conical") & (tab["whirl"][i] == whirl) & (tab["damped_hz"][i] > 50)
        assert np.count_nonzero(sel) == 1, (i, whirl, tab["whirl"][i], tab["kind"][i])
        return tab["damped_hz"][i][sel][0]

    assert conical(1, "forward") - conical(0, "forward") > 0.5
    assert conical(1, "backward") - conical(0, "backward") < -0.5


def test_1x_crossings_equal_the_critical_speeds():
    p = _params("pid")
    ours = [c["rpm"] for c in order_crossings(p, campbell(p, np.linspace(500, 15000, 80)), orders=(1,))]
    ref = [c.speed_rpm for c in mode_crossings(p, 500, 15000, reading="damped")]
    np.testing.assert_allclose(sorted(ours), sorted(ref), rtol=1e-6)


def test_margins_of_a_textbook_loop():
    """L = 4/(s+1)³: phase crossover at ω = √3 with |L| = 1/2 (GM 6.02 dB); gain crossover at
    ω = √(4^(2/3) − 1), PM = 180° − 3 atan(ω)."""
    w = np.logspace(-2, 2, 20001)
    lg = 4.0 / (1j * w + 1) ** 3
    m = loop_margins(w / (2 * np.pi), lg)
    assert m["gain_margin_db"] == pytest.approx(20 * math.log10(2), abs=1e-3)
    assert m["gain_margins"][0]["frequency_hz"] == pytest.approx(math.sqrt(3) / (2 * math.pi), rel=1e-4)
    wc = math.sqrt(4 ** (2 / 3) - 1)
    assert m["phase_margin_deg"] == pytest.approx(180 - 3 * math.degrees(math.atan(wc)), abs=1e-3)


def test_stability_result_views(tmp_path):
    r = stability(_params("pid_nonlinear"), rpm_range=(1000, 15000, 30))
    assert {r.peaks[k]["zone"] for k in ("left_x", "left_y", "right_x", "right_y")} == {"A"}
    # the peak is refined: not below any grid value and at most a little above
    grid = np.abs(r.responses["sensitivity"].values).max(axis=0)
    assert np.all([r.peaks[k]["peak"] >= g - 1e-12 for k, g in zip(r.peaks, grid)])
    import json
    import xarray as xr
    doc = json.loads(r.to_json())
    assert doc["stable"] and doc["iso14839_3"]["limits"]["boundaries"] == [3.0, 4.0, 5.0]
    written = r.save(tmp_path / "out")
    assert {p.name for p in written.values()} >= {"stability.json", "campbell.png", "sensitivity.png"}
    ds = xr.open_dataset(tmp_path / "out" / "stability.nc")
    np.testing.assert_allclose(ds["sigma_max"].values, r.responses["sigma_max"].values)
    ds.close()
    assert "zone A" in repr(r)


def test_laws_without_a_controller_get_no_iso_zone():
    """Issue 22: eq. 5 and eq. 6 are bearing stiffnesses, not controllers; ISO 14839-3 grades a controller's
    sensitivity, so no zone is given and the table says why (reference: the laws' definitions, eqs. 5-6)."""
    for law, eq in (("dynamic_stiffness", "eq. 6"), ("stiffness_damping", "eq. 5")):
        r = stability(_params(law), rpm_range=(1000, 15000, 10))
        assert {r.peaks[k]["zone"] for k in r.peaks} == {None}
        text = r.table()
        assert f"ISO 14839-3 does not apply ({eq} has no controller)" in text
        assert " zone A" not in text and "zones A/B/C/D" not in text
        assert r.to_dict()["iso14839_3"]["applies"] is False
    assert stability(_params("pid"), rpm_range=(1000, 15000, 10)).to_dict()["iso14839_3"]["applies"] is True


def test_cli_stability(tmp_path):
    from click.testing import CliRunner

    from amb_validate.cli import cli

    res = CliRunner().invoke(cli, ["stability", "--model-option", "amb_force_law=pid", "--rpm", "1000:15000:20",
                                   "--json"])
    assert res.exit_code == 0, res.output
    import json
    assert json.loads(res.output)["law"] == "pid"
    bad = CliRunner().invoke(cli, ["stability", "--rpm", "1000:15000"])
    assert bad.exit_code == 2 and "START:STOP:N" in bad.output


# --- issue 22: what the analysis judges ----------------------------------------------------------------

def test_the_gain_reduction_margin_of_an_open_loop_unstable_amb_is_rouths():
    """One AMB axis, m x'' = k_x x + k_i i with i = -G (kp + ki/s + kd s) x (no derivative filter):
    L = G k_i (kd s^2 + kp s + ki) / (s (m s^2 - k_x)) is open-loop unstable.  With the gain scaled by a,
    m s^3 + a G k_i kd s^2 + (a G k_i kp - k_x) s + a G k_i ki = 0 is stable (Routh) above
    a_min = max(k_x/(G k_i kp), (m ki + k_x kd)/(G k_i kd kp)): the loop may lose 20 log10(1/a_min) dB."""
    m, kx, ki_amb, g, kp, ki, kd = 1.07, 1.066e6, 133.2, 8000.0, 2.3, 10.0, 1.4e-3
    a_min = max(kx / (g * ki_amb * kp), (m * ki + kx * kd) / (g * ki_amb * kd * kp))
    w = np.logspace(0, 5, 200001)
    s = 1j * w
    lg = g * ki_amb * (kd * s**2 + kp * s + ki) / (s * (m * s**2 - kx))
    margins = loop_margins(w / (2 * np.pi), lg)
    assert margins["gain_reduction_margin_db"] == pytest.approx(-20 * math.log10(a_min), abs=2e-3)
    assert math.isnan(margins["gain_increase_margin_db"])  # a third-order loop without a filter: no upper limit


def test_the_table_names_gain_reduction_margins_for_the_pid_laws():
    r = stability(_params("pid"), rpm_range=(1000, 15000, 10))
    assert r.open_loop_unstable and "GRM dB" in r.table() and "gain-reduction margin" in r.table()
    assert r.margins["left_x"]["gain_reduction_margin_db"] > 0
    assert not stability(_params("stiffness_damping"), rpm_range=(1000, 15000, 10)).open_loop_unstable


def test_campbell_unstable_speeds_are_eq5s_anti_damping_range():
    """Eq. 5's C(w) = -G k_i Im G_PID(jw)/w is positive (anti-damping) below w0 with
    Im G_PID(j w0) = 0: ki/w0 = kd w0 / (1 + (w0 tau_d)^2), w0^2 = ki/(kd - ki tau_d^2) (807 r/min with the
    paper's gains).  The table's one line names the unstable speeds, its end within the 1 r/min grid."""
    p = _params("stiffness_damping")
    a = p.amb
    w0 = math.sqrt(a.ki / (a.kd - a.ki * a.tau_d**2))
    rpm0 = w0 * 30 / math.pi
    r = stability(p, rpm_range=(500, 1200, 701))
    (first, last), = r.unstable_speeds
    assert first == 500 and rpm0 - 1.0 <= last <= rpm0
    assert f"Campbell: UNSTABLE at 500-{last:.6g} r/min" in r.table()
    stable = stability(_params("pid"), rpm_range=(1000, 15000, 10))
    assert stable.unstable_speeds == [] and "Campbell: UNSTABLE" not in stable.table()


def test_stability_with_its_defaults_prints_no_zone_for_eq5():
    """The Done-when line of issue 22: `amb-validate stability` (eq. 5, the bundled file's law)."""
    from click.testing import CliRunner

    from amb_validate.cli import cli

    res = CliRunner().invoke(cli, ["stability", "--rpm", "1000:15000:10"])
    assert res.exit_code == 0, res.output
    assert "ISO 14839-3 does not apply (eq. 5 has no controller)" in res.output
    assert "zone A" not in res.output and "zones A/B/C/D" not in res.output
    assert "note: stability: parameters from the bundled paper.toml (package default" in res.output
