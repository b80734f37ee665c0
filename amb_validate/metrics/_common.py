"""Shared plumbing of the metrics: input checks, time windows, revolution boundaries, chunked sums.

Every public metric starts with :func:`prepare`, which turns a common-data-model Dataset (or a bare
``displacement`` DataArray plus speed / angle) into a :class:`Record`: plain numpy views of the samples
in the requested time window, the shaft speed and, when known, the shaft angle.  Metrics then work on
numpy arrays only and wrap their results back into xarray objects with the ``plane``/``axis`` dims.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import xarray as xr

from amb_validate.errors import ChannelError, InputError

TWO_PI = 2.0 * math.pi

# Samples per chunk in chunked reductions: big enough for numpy to run at full speed, small enough
# that the temporaries of a 1e7-sample record do not multiply its memory footprint.
CHUNK_SAMPLES = 1 << 20

# Relative tolerance on the sampling interval: a record is "uniform" when every step is within this
# fraction of the median step (float64 time stamps of a 1e7-sample record are good to ~1e-12 relative).
_UNIFORM_RTOL = 1e-6


@dataclass(frozen=True)
class Record:
    """The samples of one time window, as numpy arrays.

    Attributes
    ----------
    time : ndarray (n,)
        Time stamps [s].
    cols : ndarray (n_channel, n)
        Displacement [m], one C-contiguous row per probe, probes in (plane, axis) order: row
        ``p * n_axis + a`` is plane ``p``, axis ``a``.  Channel-major rows make every reduction over
        time a contiguous (SIMD) pass -- 10-50 x faster than reducing axis 0 of (time, plane, axis).
    sample_rate : float
        [Hz].
    speed_hz : float or None
        Mean shaft rotation frequency over the window [Hz] (from ``rotor_angle`` if present, else from
        ``speed_rpm``); None when neither is known.
    angle : ndarray (n,) or None
        Unwrapped shaft angle [rad], 0 (mod 2 pi) at the keyphasor mark; None when the Dataset has no
        ``rotor_angle``.
    planes, axes : tuple of str
        Labels of the ``plane`` and ``axis`` dims.
    source : str
        Name of the source file (or "<dataset>") for error messages.
    """

    time: np.ndarray
    cols: np.ndarray
    sample_rate: float
    speed_hz: float | None
    angle: np.ndarray | None
    planes: tuple
    axes: tuple
    source: str
    start_index: int = 0  # index of the window's first sample in the whole record

    @property
    def n(self) -> int:
        return self.time.shape[0]

    @property
    def probe_shape(self) -> tuple[int, int]:
        return (len(self.planes), len(self.axes))

    def row(self, plane: int, axis: int) -> np.ndarray:
        """Samples of one probe (plane index, axis index)."""
        return self.cols[plane * len(self.axes) + axis]

    def as_probes(self, values: np.ndarray) -> np.ndarray:
        """(..., n_channel) -> (..., n_plane, n_axis)."""
        values = np.asarray(values)
        return values.reshape(values.shape[:-1] + self.probe_shape)

    @property
    def phase_reference(self) -> str:
        return "keyphasor" if self.angle is not None else "window start (no rotor_angle)"

    def require_speed(self, what: str) -> float:
        if self.speed_hz is None:
            raise InputError(
                f"{self.source}: {what} needs the shaft speed: the Dataset has neither a "
                "'rotor_angle' variable nor a 'speed_rpm' attribute"
            )
        return self.speed_hz

    @functools.cached_property
    def unit_phasor(self) -> np.ndarray:
        """``exp(j phi)`` on every sample (n,), computed once per Record: trigonometric functions are
        the dominant cost of the order fits on long records."""
        return np.exp(1j * self.shaft_angle())

    def shaft_angle(self) -> np.ndarray:
        """Shaft angle [rad]: ``rotor_angle`` if present, else 2 pi f (t - t_start) (window start = 0)."""
        if self.angle is not None:
            return self.angle
        f = self.require_speed("a shaft-angle-referenced metric")
        return TWO_PI * f * (self.time - self.time[0])

    def dims_like(self, data: np.ndarray, leading: tuple = ()) -> xr.DataArray:
        """Wrap ``data`` of shape (*leading_sizes, n_plane, n_axis) as a DataArray with plane/axis dims."""
        dims = tuple(d for d, _ in leading) + ("plane", "axis")
        coords = {d: c for d, c in leading if c is not None}
        coords.update(plane=list(self.planes), axis=list(self.axes))
        return xr.DataArray(data, dims=dims, coords=coords)

    def probes_like(self, values: np.ndarray, leading: tuple = ()) -> xr.DataArray:
        """:meth:`dims_like` of per-channel ``values`` (..., n_channel)."""
        return self.dims_like(self.as_probes(values), leading)


def source_name(data) -> str:
    attrs = getattr(data, "attrs", {}) or {}
    return str(attrs.get("source_file") or "<dataset>")


def _displacement(data, source: str) -> xr.DataArray:
    if isinstance(data, xr.Dataset):
        if "displacement" not in data.variables:
            raise ChannelError(f"{source}: the Dataset has no 'displacement' variable")
        da = data["displacement"]
    elif isinstance(data, xr.DataArray):
        da = data
    else:
        raise InputError(f"{source}: expected an xarray Dataset or DataArray, got {type(data).__name__}")
    missing = {"time", "plane", "axis"} - set(da.dims)
    if missing or da.ndim != 3:
        raise InputError(
            f"{source}: displacement must have dims (time, plane, axis), has {tuple(da.dims)}"
        )
    return da.transpose("time", "plane", "axis")


def _sample_rate(data, time: np.ndarray, source: str) -> float:
    if time.shape[0] < 2:
        raise InputError(f"{source}: fewer than 2 samples")
    steps = np.diff(time)
    dt = float(np.median(steps))
    if not dt > 0:
        raise InputError(f"{source}: time is not strictly increasing")
    if float(np.max(np.abs(steps - dt))) > _UNIFORM_RTOL * dt:
        raise InputError(non_uniform_message(source, steps))
    attrs = getattr(data, "attrs", {}) or {}
    fs = attrs.get("sample_rate")
    try:
        fs = None if fs is None else float(fs)
    except (TypeError, ValueError):
        raise InputError(f"{source}: attribute sample_rate = {fs!r} is not a number [Hz]") from None
    if fs is None or not math.isfinite(fs):  # NaN: the reader found no rate; the steps are uniform
        return 1.0 / dt
    if not math.isclose(fs * dt, 1.0, rel_tol=1e-6):
        raise InputError(
            f"{source}: attribute sample_rate = {fs:g} Hz disagrees with the time step ({1.0 / dt:g} Hz)"
        )
    return fs


def non_uniform_message(source: str, steps: np.ndarray) -> str:
    """The one-line refusal of a record whose sample times are not uniformly spaced."""
    return (f"{source}: time is not uniformly sampled (steps from {float(np.min(steps)):.6g} to "
            f"{float(np.max(steps)):.6g} s, e.g. the measured times of an irregular LVM X column); the metrics "
            "need a uniform time base: interpolate the record onto one first (xarray: ds.interp(time=...))")


def _window_slice(time: np.ndarray, window, source: str) -> slice:
    if window is None:
        return slice(0, time.shape[0])
    try:
        t0, t1 = (float(v) for v in window)
    except (TypeError, ValueError):
        raise InputError(f"{source}: window must be a pair (t0, t1) [s], got {window!r}") from None
    if not t1 > t0:
        raise InputError(f"{source}: window ({t0:g}, {t1:g}) s is empty (t1 must exceed t0)")
    i0 = int(np.searchsorted(time, t0, side="left"))
    i1 = int(np.searchsorted(time, t1, side="right"))
    if i1 - i0 < 2:
        raise InputError(
            f"{source}: window ({t0:g}, {t1:g}) s holds fewer than 2 samples "
            f"(record spans {time[0]:g} to {time[-1]:g} s)"
        )
    return slice(i0, i1)


#: no shaft on magnetic bearings moves this far [m]: their air gaps are below 3 mm (paper.toml's range of x0);
#: a sample beyond it is clipped, corrupt (one value of 1e308 V) or from a wrong probe sensitivity
MAX_DISPLACEMENT = 0.01


def _refuse_impossible_displacement(cols: np.ndarray, time: np.ndarray, source: str) -> None:
    """InputError naming the file and where, for samples beyond :data:`MAX_DISPLACEMENT` (they made every
    metric and the Kalman filter overflow, with numpy warnings and an error naming no file)."""
    huge = np.abs(cols) > MAX_DISPLACEMENT
    if not huge.any():
        return
    rows = np.flatnonzero(huge.any(axis=0))
    raise InputError(
        f"{source}: displacement has {int(huge.sum())} samples beyond {1e3 * MAX_DISPLACEMENT:g} mm in the window "
        f"(up to {float(np.max(np.abs(cols[:, rows]))):.3g} m, between t = {time[rows[0]]:.6g} s and "
        f"{time[rows[-1]]:.6g} s), which no rotor on magnetic bearings reaches: clipped or corrupt samples, or a "
        "wrong probe sensitivity; choose a window without them (--window T0:T1) or check the rig file")


#: the four displacement channels the model measures, in the model's order (left x, left y, right x, right y)
MODEL_CHANNELS = (("left", "x"), ("left", "y"), ("right", "x"), ("right", "y"))


def model_channels(rec) -> tuple[list, list]:
    """(index into MODEL_CHANNELS, row of ``rec.cols``) of each model channel a prepared record holds, in the
    model's order; both empty when it holds none."""
    names = [(str(p), str(a)) for p in rec.planes for a in rec.axes]
    index, rows = [], []
    for k, ch in enumerate(MODEL_CHANNELS):
        if ch in names:
            index.append(k)
            rows.append(names.index(ch))
    return index, rows


def prepare(data, window=None, *, rotor_angle=None, speed_rpm=None) -> Record:
    """Check the input and cut the time window.

    Parameters
    ----------
    data : xarray.Dataset or xarray.DataArray
        Common-data-model Dataset, or its ``displacement(time, plane, axis)`` DataArray [m].
    window : (float, float), optional
        Time window ``(t0, t1)`` [s], both ends included; default the whole record.
    rotor_angle : xarray.DataArray or ndarray, optional
        Shaft angle [rad] on the same time base; overrides the Dataset's ``rotor_angle``.
    speed_rpm : float, optional
        Shaft speed [r/min]; overrides the ``speed_rpm`` attribute (used only without rotor_angle).
    """
    if isinstance(data, Record):
        # Internal fast path: several metrics of one window share one checked Record.
        if window is not None or rotor_angle is not None or speed_rpm is not None:
            raise InputError(f"{data.source}: a prepared Record takes no window / angle / speed overrides")
        return data
    source = source_name(data)
    da = _displacement(data, source)
    time = np.asarray(da["time"].values, dtype=float)
    fs = _sample_rate(data if isinstance(data, xr.Dataset) else da, time, source)
    sl = _window_slice(time, window, source)
    values = np.asarray(da.values, dtype=float)[sl]
    cols = np.ascontiguousarray(values.reshape(values.shape[0], -1).T)
    if not np.isfinite(cols).all():
        bad_rows = np.flatnonzero(~np.isfinite(cols).all(axis=0))
        bad = int(np.count_nonzero(~np.isfinite(cols)))
        t_bad = time[sl][bad_rows]
        raise InputError(
            f"{source}: displacement has {bad} non-finite samples in the window, between t = {t_bad[0]:.6g} s "
            f"and {t_bad[-1]:.6g} s; choose a window without them (--window T0:T1) or drop/interpolate them"
        )
    _refuse_impossible_displacement(cols, time[sl], source)
    angle = _angle(data, rotor_angle, time.shape[0], source)
    if angle is not None:
        angle = angle[sl]
    speed_hz = _speed_hz(data, angle, time[sl], speed_rpm, source)
    return Record(
        time=time[sl],
        cols=cols,
        sample_rate=fs,
        speed_hz=speed_hz,
        angle=angle,
        planes=tuple(str(p) for p in da["plane"].values) if "plane" in da.coords else tuple(range(da.shape[1])),
        axes=tuple(str(a) for a in da["axis"].values) if "axis" in da.coords else tuple(range(da.shape[2])),
        source=source,
        start_index=int(sl.start),
    )


def _angle(data, rotor_angle, n: int, source: str):
    if rotor_angle is None and isinstance(data, xr.Dataset) and "rotor_angle" in data.variables:
        rotor_angle = data["rotor_angle"]
    if rotor_angle is None:
        return None
    angle = np.asarray(getattr(rotor_angle, "values", rotor_angle), dtype=float).reshape(-1)
    if angle.shape[0] != n:
        raise InputError(f"{source}: rotor_angle has {angle.shape[0]} samples, displacement {n}")
    if not np.isfinite(angle).all():
        raise InputError(f"{source}: rotor_angle has non-finite samples")
    return angle


def _speed_hz(data, angle, time, speed_rpm, source: str):
    if angle is not None:
        f = (angle[-1] - angle[0]) / (TWO_PI * (time[-1] - time[0]))
        if not f > 0:
            raise InputError(
                f"{source}: rotor_angle does not increase over the window (metrics assume the "
                "angle increases in the direction of rotation)"
            )
        return float(f)
    if speed_rpm is None:
        speed_rpm = (getattr(data, "attrs", {}) or {}).get("speed_rpm")
    if speed_rpm is None:
        return None
    f = float(speed_rpm) / 60.0
    if not (math.isfinite(f) and f > 0):
        raise InputError(f"{source}: speed_rpm must be a positive number, got {speed_rpm!r}")
    return f


def revolution_bounds(rec: Record) -> np.ndarray:
    """Sample indices (into the window) of the starts of whole revolutions, plus the end of the last.

    Returns ``b`` with ``len(b) = n_rev + 1``: revolution ``i`` is ``samples b[i] : b[i+1]``.

    * With ``rotor_angle``: a revolution starts at the first sample on or after each crossing of
      0 (mod 2 pi), i.e. at the keyphasor mark; partial revolutions at both ends are dropped (a window
      starting on the mark, or ending on the last sample before one, keeps its end revolution).
    * Without: revolutions of ``fs / f`` samples from the window start (``b[k] = round(k fs / f)``),
      since there is no keyphasor to align with.
    """
    if rec.angle is not None:
        # 1e-9 turn of slack: a sample meant to sit exactly on the mark (2 pi m, up to rounding) opens
        # revolution m rather than closing m - 1.
        turn = np.floor(rec.angle / TWO_PI + 1e-9)
        b = np.flatnonzero(np.diff(turn)) + 1
        # A window that starts on the mark starts a whole revolution; one whose next sample would
        # cross the mark ends one.
        if abs(rec.angle[0] / TWO_PI - np.rint(rec.angle[0] / TWO_PI)) < 1e-9:
            b = np.r_[0, b]
        if rec.n >= 2:
            next_angle = 2.0 * rec.angle[-1] - rec.angle[-2]
            if np.floor(next_angle / TWO_PI + 1e-9) > turn[-1]:
                b = np.r_[b, rec.n]
    else:
        f = rec.require_speed("per-revolution metrics")
        per_rev = rec.sample_rate / f
        n_rev = int(math.floor(rec.n / per_rev + 1e-9))
        b = np.rint(np.arange(n_rev + 1) * per_rev).astype(np.int64)
        b = b[b <= rec.n]
    if b.shape[0] < 2:
        raise InputError(f"{rec.source}: the window holds no whole revolution")
    return b.astype(np.int64)


def uniform_length(b: np.ndarray) -> int | None:
    """The common number of samples per revolution, or None when revolutions differ in length."""
    lengths = np.diff(b)
    return int(lengths[0]) if np.all(lengths == lengths[0]) else None


def revolution_reduce(ufunc: np.ufunc, cols: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``ufunc`` reduced over each revolution ``b[i]:b[i+1]`` of every row -> (n_rev, n_row).

    Reshapes into (n_row, n_rev, samples_per_rev) when the revolutions are equally long (fastest),
    else uses ``ufunc.reduceat`` on the revolution starts.
    """
    seg = cols[:, b[0] : b[-1]]
    m = uniform_length(b)
    if m is not None:
        return ufunc.reduce(seg.reshape(seg.shape[0], b.shape[0] - 1, m), axis=2).T
    return ufunc.reduceat(seg, b[:-1] - b[0], axis=1).T


def sample_chunks(start: int, stop: int, size: int = CHUNK_SAMPLES):
    """Consecutive slices covering ``start:stop`` in pieces of at most ``size`` samples."""
    for i in range(start, stop, size):
        yield slice(i, min(i + size, stop))


def revolution_chunks(b: np.ndarray, size: int = CHUNK_SAMPLES):
    """Groups of whole revolutions, about ``size`` samples each: yields (first_rev, stop_rev)."""
    n_rev = b.shape[0] - 1
    r = 0
    while r < n_rev:
        stop = int(np.searchsorted(b, b[r] + size, side="right")) - 1
        stop = min(max(stop, r + 1), n_rev)
        yield r, stop
        r = stop


def per_revolution_sums(b: np.ndarray, terms, chunk: int = CHUNK_SAMPLES) -> list:
    """Sums over each revolution of arrays computed chunk by chunk.

    ``terms(sl)`` returns a list of arrays whose *last* axis runs over the samples of ``sl``; the
    result is the list of their per-revolution sums with the revolution axis first, (n_rev, ...).
    Chunks (about ``chunk`` samples) are aligned on revolution boundaries so that the temporaries stay
    small for long records.
    """
    out = None
    for r0, r1 in revolution_chunks(b, chunk):
        sl = slice(int(b[r0]), int(b[r1]))
        starts = b[r0:r1] - b[r0]
        sums = [np.moveaxis(np.add.reduceat(t, starts, axis=-1), -1, 0) for t in terms(sl)]
        out = [[s] for s in sums] if out is None else [o + [s] for o, s in zip(out, sums)]
    return [np.concatenate(o, axis=0) for o in out]


def nested_dict(da: xr.DataArray):
    """A DataArray with plane/axis (and possibly other) dims as nested plain dicts of Python floats.

    The outermost key is the first dim's label, e.g. ``{"left": {"x": 1e-5, "y": 2e-5}, ...}``.
    0-d arrays give a float; numpy strings and bools become str / bool.
    """
    if da.ndim == 0:
        return _plain(da.values.item())
    dim = da.dims[0]
    labels = da[dim].values if dim in da.coords else range(da.shape[0])
    return {str(_plain(lab)): nested_dict(da.isel({dim: i})) for i, lab in enumerate(labels)}


def _plain(v):
    if isinstance(v, (np.generic,)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else v
    return v
