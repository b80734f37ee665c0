"""Vibration metrics of the common data model (DESIGN.md), measured and simulated alike.

Every function takes a Dataset with ``displacement(time, plane, axis)`` [m] (or that DataArray, with
``rotor_angle=`` / ``speed_rpm=`` keywords), an optional time ``window=(t0, t1)`` [s], and returns
xarray objects that keep the ``plane`` / ``axis`` dims; :func:`nested_dict` turns any of them into
plain nested dicts for JSON.  Numbers are SI: m, rad, Hz, s (m^2/Hz for PSDs).

Conventions (details in each module's docstring):

* rotation is +x -> +y; ``rotor_angle`` increases with it and is 0 mod 2 pi at the keyphasor mark;
  forward whirl = same sense as rotation = positive full-spectrum frequencies;
* order phases: ``x = mean + A cos(k phi - phase)``, phase > 0 is a lag [rad], in [0, 2 pi) (metrics/phase.py);
* amplitudes are zero-to-peak except where named peak-to-peak (``peak_to_peak*``, ``s_pp_max``);
* ISO 7919-1 / ISO 20816-1: ``S(p-p)`` per probe, ``S_max`` = max distance from the mean position,
  ``S(p-p)max = 2 S_max`` (see :mod:`amb_validate.metrics.ptp`);
* ``window`` is always the time window; the spectral window function is ``taper``.

Public API
----------
Peak-to-peak (:mod:`.ptp`)
    ``revolutions(ds, window=None) -> Dataset(start_index, stop_index, start_time, duration)(revolution)``
    (the whole revolutions all per-revolution metrics use; indices into the whole record)
    ``peak_to_peak(ds, window=None) -> DataArray(plane, axis)``
    ``peak_to_peak_robust(ds, window=None, outlier_fraction=0.001) -> DataArray(plane, axis)``
    ``peak_to_peak_per_revolution(ds, window=None) -> Dataset(ptp(revolution, plane, axis), mean, max, min, std, spread)``
    ``peak_to_peak_per_revolution_robust(ds, window=None, outlier_fraction=0.01) -> Dataset`` (same)
    ``smax(ds, window=None, diameter=True) -> Dataset(smax, s_pp_max, s_pp_max_diameter)(plane)``
    ``smax_robust(ds, window=None, outlier_fraction=0.001) -> DataArray(plane)``
Orbit (:mod:`.orbit`)
    ``mean_position(ds, window=None) -> DataArray(plane, axis)``
    ``orbit_bounds(ds, window=None) -> Dataset(min, max, mean)(plane, axis)``
    ``ellipse_1x(ds, window=None) -> Dataset`` (1X amplitude/phase per probe; semi_major, semi_minor,
    tilt, whirl, forward_radius, backward_radius per plane)
    ``orbit_1x(ds, window=None) -> DataArray(time, plane, axis)`` (the 1X-filtered displacement)
    ``orbit_per_revolution(ds, window=None) -> Dataset`` (the same along ``revolution``, plus min, max,
    ptp, smax)
Spectra (:mod:`.spectra`)
    ``amplitude_spectrum(ds, window=None, taper="hann") -> DataArray(frequency, plane, axis)`` [m peak]
    ``psd(ds, window=None, taper="hann", nperseg=None) -> DataArray(frequency, plane, axis)`` [m^2/Hz]
    ``order_amplitudes(ds, window=None, orders=(1, 2, 3)) -> Dataset(amplitude, phase)(order, plane, axis)``
    ``full_spectrum(ds, window=None, taper="hann") -> DataArray(frequency, plane)`` [m]
    ``band_energy(ds, bands, window=None, exclude_orders=True) -> DataArray(band, plane, axis)`` [m RMS]
    ``subsynchronous_rms(ds, window=None, margin=None) -> DataArray(plane, axis)`` [m RMS]
    ``broadband_rms(ds, window=None, f_max=None) -> DataArray(plane, axis)`` [m RMS]
    ``taper_properties(taper, n, sample_rate) -> dict`` (coherent gain, ENBW)
Summary (:mod:`.summary`)
    ``summary(ds, window=None) -> dict`` (JSON-serialisable headline numbers; keys documented there)
    ``nested_dict(da) -> dict`` (any plane/axis DataArray as plain nested dicts)
"""

from amb_validate.metrics import orbit as _orbit
from amb_validate.metrics import ptp as _ptp
from amb_validate.metrics import spectra as _spectra
from amb_validate.metrics import summary as _summary
from amb_validate.metrics._common import nested_dict
from amb_validate.metrics.orbit import *  # noqa: F401,F403  (each module's __all__ is the public list)
from amb_validate.metrics.ptp import *  # noqa: F401,F403
from amb_validate.metrics.spectra import *  # noqa: F401,F403
from amb_validate.metrics.summary import SUMMARY_SCHEMA, summary  # noqa: F401

__all__ = [*_ptp.__all__, *_orbit.__all__, *_spectra.__all__, *_summary.__all__, "nested_dict"]
