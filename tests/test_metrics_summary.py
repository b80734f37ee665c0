"""summary(): JSON-serialisable, SI, and equal to the individual metrics it collects."""

from __future__ import annotations

import json

import numpy as np
import pytest

import amb_validate.metrics as m

try:
    from test_metrics_common import channels, make_dataset
except ImportError:  # tests/ made a package
    from tests.test_metrics_common import channels, make_dataset

FS = 10_000.0
KEYS = {
    "schema", "window_s", "n_samples", "sample_rate_hz", "speed_hz", "phase_reference", "n_revolutions",
    "peak_to_peak_m", "peak_to_peak_per_revolution_m", "smax_m", "s_pp_max_m", "mean_position_m",
    "order_1x", "ellipse_1x", "subsynchronous_rms_m", "notes",
}


def _rig_like_dataset(with_angle=True):
    """Forward 1X ellipse (a = 30 um, b = 10 um) about a sag of -40 um in x, 200 samples per
    revolution, 50 revolutions, plus 0.1 um white noise."""
    rng = np.random.default_rng(42)
    n = 10_000
    phi = 2 * np.pi * np.arange(n) / 200.0
    z = -4e-5 + 3e-5 * np.cos(phi) + 1j * 1e-5 * np.sin(phi)
    disp = channels(n, left_x=z.real, left_y=z.imag, right_x=0.5 * z.real, right_y=0.5 * z.imag)
    disp += 1e-7 * rng.standard_normal(disp.shape)
    return make_dataset(disp, FS, speed_hz=50.0, rotor_angle=phi if with_angle else None)


def test_summary_is_strict_json_with_documented_keys():
    s = m.summary(_rig_like_dataset())
    assert set(s) == KEYS
    assert json.loads(json.dumps(s, allow_nan=False)) == s
    assert s["schema"] == m.SUMMARY_SCHEMA and s["notes"] == []
    assert s["n_revolutions"] == 50 and s["speed_hz"] == pytest.approx(50.0, rel=1e-12)


def test_summary_equals_the_individual_metrics():
    """Two paths agreeing: every headline number equals the public function it comes from."""
    ds = _rig_like_dataset()
    s = m.summary(ds, window=(0.1, 0.9))
    kw = {"window": (0.1, 0.9)}
    assert s["peak_to_peak_m"] == m.nested_dict(m.peak_to_peak(ds, **kw))
    assert s["smax_m"] == m.nested_dict(m.smax(ds, diameter=False, **kw)["smax"])
    assert s["peak_to_peak_per_revolution_m"]["max"] == m.nested_dict(m.peak_to_peak_per_revolution(ds, **kw)["max"])
    e = m.ellipse_1x(ds, **kw)
    assert s["order_1x"]["phase_rad"] == m.nested_dict(e["phase_1x"])
    assert s["ellipse_1x"]["left"]["semi_major_m"] == float(e["semi_major"].sel(plane="left"))
    assert s["subsynchronous_rms_m"] == m.nested_dict(m.subsynchronous_rms(ds, **kw))
    # and the closed-form values, to the noise (0.1 um over 8000 samples: < 1e-8 m on fitted quantities)
    assert s["ellipse_1x"]["left"]["semi_major_m"] == pytest.approx(3e-5, abs=1e-8)
    assert s["ellipse_1x"]["right"]["semi_minor_m"] == pytest.approx(0.5e-5, abs=1e-8)
    assert s["ellipse_1x"]["left"]["whirl"] == "forward"
    assert s["mean_position_m"]["left"]["x"] == pytest.approx(-4e-5, abs=1e-8)


def test_summary_without_speed_keeps_what_it_can():
    ds = _rig_like_dataset(with_angle=False)
    del ds.attrs["speed_rpm"]
    s = m.summary(ds)
    assert set(s) == KEYS
    assert s["speed_hz"] is None and s["order_1x"] is None and s["ellipse_1x"] is None
    assert s["peak_to_peak_m"]["left"]["x"] > 0 and s["smax_m"]["left"] > 0
    assert any("speed" in note for note in s["notes"])
    json.dumps(s, allow_nan=False)
