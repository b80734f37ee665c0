"""TDMS reader (NI LabVIEW / DAQmx / cRIO) on top of npTDMS.

npTDMS parses the file and scales the values; this module adds what npTDMS leaves to its log:

* an unsupported scaling (npTDMS logs ``Unsupported scale type`` and hands back raw codes) becomes a
  :class:`~amb_validate.errors.ScalingError`, unless ``raw=True`` is asked for;
* a truncated file (npTDMS logs about an incomplete last segment, or says nothing at all when the
  file ends inside a segment lead-in) becomes a :class:`~amb_validate.errors.TruncatedFileWarning`
  that says how many samples were recovered and which channels got none (those are left out), and
  ``Dataset.attrs["file_status"]``;

Both are found by capturing the ``nptdms`` loggers during the read and by walking the 28-byte segment
lead-ins ourselves (:func:`scan_segments`).

Index files: given a path, npTDMS reads the metadata from ``X.tdms_index`` beside ``X.tdms`` whenever one
exists, silently, and an index of another file with the same layout (another emulator chain, another
scaling) gave ``compare`` a D_max of 16.25 µm instead of 8.12 µm.  The file is therefore always opened
through a file object, which npTDMS reads alone; an index that is not the file's own (:func:`check_index`:
the TDMS format's index is every segment's lead-in, tagged ``TDSh``, and metadata) is warned about.

Memory: files whose output would exceed ``memory_budget`` bytes are not loaded. Their variables are
xarray lazily-indexed backend arrays over npTDMS streaming reads (``TdmsFile.open`` +
``channel.read_data(offset, length)``): indexing a slice reads only that slice from disk, nothing is
written anywhere (no memmap files). Close such a Dataset (``ds.close()`` or ``with read(...) as ds``)
to release the file handle.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import struct
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amb_validate.errors import (
    ChannelError,
    DataQualityWarning,
    FormatError,
    ScalingError,
    TruncatedFileWarning,
)
from amb_validate.io import _common
from amb_validate.io._files import TDMS_MAGIC, checked_file, head, reject_non_recordings
from amb_validate.io.names import ORIGINAL_NAME, variable_names

#: Default limit [bytes] on the in-memory size of the returned data; larger files are read lazily.
DEFAULT_MEMORY_BUDGET = 1 << 30

_LEAD_IN_SIZE = 28
_TOC_META_DATA = 1 << 1
_TOC_BIG_ENDIAN = 1 << 6
_SIZE_NOT_WRITTEN = 0xFFFFFFFFFFFFFFFF
_LABVIEW_EPOCH = np.datetime64("1904-01-01T00:00:00", "us")

# npTDMS log messages (nptdms/reader.py, base_segment.py, tdms_segment.py, scaling.py) that we act on.
_LOG_UNSUPPORTED_SCALE = "Unsupported scale type"
_LOG_TRUNCATION = (
    "Last segment metadata is incomplete",
    "Last segment of file has less data than expected",
    "is not a multiple of the chunk size",
    "Cropping data from",
)


# --- segment lead-ins -------------------------------------------------------------------------


@dataclass
class SegmentScan:
    """What the chain of segment lead-ins says about a file's completeness."""

    n_segments: int  #: segments whose lead-in is complete
    problem: str | None  #: why the file is incomplete, ``None`` when every segment is whole
    fatal: bool  #: nothing can be recovered (the first segment is unusable)


def scan_segments(path: Path) -> SegmentScan:
    """Walk the segment lead-ins of a TDMS file (cheap: 28 bytes read per segment).

    Finds truncation that npTDMS does not report (a file cut inside a lead-in) and says where the file
    ends (inside the metadata or the raw data of the last segment).
    """
    size = path.stat().st_size
    position, index = 0, 0
    with open(path, "rb") as f:
        while position < size:
            f.seek(position)
            lead_in = f.read(_LEAD_IN_SIZE)
            where = "the first segment" if index == 0 else f"segment {index + 1}"
            if len(lead_in) < _LEAD_IN_SIZE:
                return SegmentScan(
                    index,
                    f"file ends inside the lead-in of {where} "
                    f"({len(lead_in)} of {_LEAD_IN_SIZE} bytes at byte {position})",
                    fatal=index == 0,
                )
            if lead_in[:4] != TDMS_MAGIC:
                # Left to npTDMS, which refuses such files; we only describe the position.
                return SegmentScan(index, f"no segment start (TDSm) at byte {position}", fatal=index == 0)
            (toc_mask,) = struct.unpack("<i", lead_in[4:8])
            endian = ">" if toc_mask & _TOC_BIG_ENDIAN else "<"
            _version, next_offset, raw_offset = struct.unpack(endian + "iQQ", lead_in[8:28])
            data_start = position + _LEAD_IN_SIZE + raw_offset
            if next_offset == _SIZE_NOT_WRITTEN:
                problem = f"the length of {where} was never written (the writer stopped)"
                if data_start > size:
                    return SegmentScan(index, problem + ", its metadata is incomplete", fatal=index == 0)
                return SegmentScan(index + 1, problem, fatal=False)
            end = position + _LEAD_IN_SIZE + next_offset
            if end > size:
                if data_start > size:
                    return SegmentScan(
                        index,
                        f"file ends inside the metadata of {where} (byte {size}, metadata to {data_start})",
                        fatal=index == 0,
                    )
                present, expected = size - data_start, end - data_start
                return SegmentScan(
                    index + 1,
                    f"file ends inside the raw data of {where} ({present} of {expected} data bytes present)",
                    fatal=False,
                )
            position, index = end, index + 1
    return SegmentScan(index, None, fatal=False)


# --- npTDMS log capture -----------------------------------------------------------------------


class _ListHandler(logging.Handler):
    def __init__(self):
        super().__init__(level=logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


class _DropAll(logging.Filter):
    def filter(self, record):
        return False


_capture_lock = threading.RLock()


@contextlib.contextmanager
def capture_nptdms_log():
    """Collect the warnings npTDMS logs (loggers ``nptdms.*``) and keep them off the console.

    Yields the list of messages. npTDMS's own console handler is muted meanwhile, because we turn
    each message into an exception or a warning of our own.
    """
    handler = _ListHandler()
    parent = logging.getLogger("nptdms")
    try:
        from nptdms.log import log_manager

        console = log_manager.console_handler
    except (ImportError, AttributeError):  # a future npTDMS without LogManager: nothing to mute
        console = None
    mute = _DropAll()
    with _capture_lock:
        parent.addHandler(handler)
        if console is not None:
            console.addFilter(mute)
        try:
            yield handler.messages
        finally:
            parent.removeHandler(handler)
            if console is not None:
                console.removeFilter(mute)


# --- channel description ----------------------------------------------------------------------


@dataclass
class _Channel:
    """One channel to read, with its time base and how its values come out."""

    name: str  #: variable name ``"<group>/<channel>"``
    group: object  #: npTDMS group
    channel: object  #: npTDMS channel
    length: int
    dtype: np.dtype  #: dtype of the returned values
    raw: bool  #: values are raw codes (scaling not applied)
    increment: float | None  #: wf_increment [s]
    start: np.datetime64 | None  #: wf_start_time, None when unset (LabVIEW epoch)
    start_offset: float  #: wf_start_offset [s]
    attrs: dict


def _start_time(properties) -> np.datetime64 | None:
    """wf_start_time as datetime64[us], or None when absent or at the LabVIEW epoch (= not set)."""
    value = properties.get("wf_start_time")
    if value is None:
        return None
    try:
        stamp = np.datetime64(value, "us")
    except (TypeError, ValueError):
        return None
    if np.isnat(stamp) or stamp == _LABVIEW_EPOCH:
        return None
    return stamp


def _finite_float(value, default=None):
    try:
        number = float(value)
    except (TypeError, ValueError):
        return default
    return number if math.isfinite(number) else default


def _scale_types(properties) -> list[str]:
    return [str(v) for k, v in properties.items() if str(k).startswith("NI_Scale[") and str(k).endswith("_Scale_Type")]


#: how to get at the codes of a channel whose scaling cannot be applied (the CLI reads scaled values only)
_RAW_HINT = ("only the raw codes can be read: amb_validate.io.read(path, raw=True) in Python (the command "
             "line reads scaled values only; export the channel scaled from NI software, or fix its NI_Scale "
             "properties)")


def _scaled_unit(channel) -> str:
    return str(channel.properties.get("unit_string") or "physical units")


def _probe_scaling(path, name, channel, group, tdms, raw: bool, log: list[str]):
    """Read one value to learn the output dtype and whether npTDMS can apply the scaling.

    ``log`` is the list of npTDMS messages captured since the channel was first touched (npTDMS
    caches a channel's scaling, so it logs an unsupported one only on first access). Returns
    ``(dtype, is_raw)``. Raises ScalingError when the scaling is unsupported and raw codes were not
    asked for.
    """
    try:
        channel.read_data(0, 1, scaled=True)
        unsupported = any(_LOG_UNSUPPORTED_SCALE in m for m in log)
        reason = None
    except Exception as exc:  # npTDMS raises ValueError/KeyError/... for scalings it cannot apply
        unsupported = True
        reason = _common.describe_exception(exc)
    if unsupported and not raw:
        types = sorted(
            set(_scale_types(channel.properties) + _scale_types(group.properties) + _scale_types(tdms.properties))
        )
        described = ", ".join(repr(t) for t in types) or "unknown"
        why = reason or "npTDMS does not implement it and would return raw codes"
        raise ScalingError(
            f"{path}: channel {name!r} has a scaling (type {described}) that cannot be applied ({why}), so its "
            f"values would be raw converter codes, not {_scaled_unit(channel)}; {_RAW_HINT}"
        )
    if raw:
        codes = channel.read_data(0, 1, scaled=False)
        if isinstance(codes, dict):  # DAQmx: one array per raw scaler
            if len(codes) != 1:
                raise ScalingError(
                    f"{path}: channel {name!r} has {len(codes)} DAQmx raw scalers; reading raw codes supports one"
                )
            codes = next(iter(codes.values()))
        return np.asarray(codes).dtype, True
    return np.dtype(np.float64), False


def _missing_scale_properties(channel, group, tdms) -> tuple[int, list[str]]:
    """``(NI_Number_Of_Scales, missing NI_Scale[i]_Scale_Type names)`` of the scaling that applies.

    Like npTDMS: the channel's scaling, else the group's, else the file's; a scaling whose status is
    "scaled" is not applied. npTDMS takes a scale without a type as a DAQmx raw scaler, so a plain
    channel with such a gap fails deep inside npTDMS (TypeError/KeyError) instead of naming it.
    """
    for properties in (channel.properties, group.properties, tdms.properties):
        try:
            count = int(properties.get("NI_Number_Of_Scales", 0))
        except (TypeError, ValueError, OverflowError):  # a NaN or infinite count is no count
            continue
        if count <= 0:
            continue
        if properties.get("NI_Scaling_Status", "unscaled") == "scaled":
            return count, []
        keys = [f"NI_Scale[{i}]_Scale_Type" for i in range(count)]
        return count, [k for k in keys if k not in properties]
    return 0, []


def _declared_dtype(path, name, channel, group, tdms, raw: bool):
    """npTDMS's dtype of the channel's values; a ScalingError naming missing scale properties."""
    try:
        return None if channel.dtype is None else np.dtype(channel.dtype)
    except (TypeError, KeyError, IndexError):
        count, missing = _missing_scale_properties(channel, group, tdms)
        if not missing:
            raise
        if raw:  # the scaling is not applied: the raw codes' type is all we need
            return np.dtype(channel.data_type.nptype)
        raise ScalingError(
            f"{path}: channel {name!r} has NI_Number_Of_Scales = {count} but no {', '.join(missing)} "
            f"propert{'y' if len(missing) == 1 else 'ies'} (and no DAQmx raw scaler to take their place): "
            "the scaling is incomplete; "
            f"{_RAW_HINT}"
        ) from None


def _describe_channels(path, tdms, raw: bool) -> tuple[list[_Channel], list[str], list[str]]:
    """All numeric channels with data, in file order; notes about skipped channels; names of empty ones.

    Channels without a single value are left out (a Dataset variable of length 0 helps nobody); their
    names are returned so a truncated file can say which channels it lost.
    """
    described, skipped, empty = [], [], []
    for group in tdms.groups():
        for channel in group.channels():
            name = f"{group.name}/{channel.name}"
            with capture_nptdms_log() as log:
                length = len(channel)
                if length == 0:
                    empty.append(name)
                    continue
                dtype = _declared_dtype(path, name, channel, group, tdms, raw)
                if dtype is None or dtype.kind not in "iuf":
                    skipped.append(f"{name!r} ({dtype if dtype is not None else 'unknown type'})")
                    continue
                dtype, is_raw = _probe_scaling(path, name, channel, group, tdms, raw, log)
            props = channel.properties
            attrs = _common.safe_attrs(props)
            described.append(
                _Channel(
                    name=name,
                    group=group,
                    channel=channel,
                    length=length,
                    dtype=dtype,
                    raw=is_raw,
                    increment=_finite_float(props.get("wf_increment")),
                    start=_start_time(props),
                    start_offset=_finite_float(props.get("wf_start_offset"), 0.0),
                    attrs=attrs,
                )
            )
    return described, skipped, empty


def _select(path, described: list[_Channel], wanted, lost=()) -> list[_Channel]:
    """Keep the channels the user named (``"group/channel"``, or a channel name unique in the file)."""
    if wanted is None:
        return described
    if isinstance(wanted, str):
        wanted = [wanted]
    by_name = {c.name: c for c in described}
    by_variable = dict(zip(variable_names([c.name for c in described]), described))
    by_short: dict[str, list[_Channel]] = {}
    for c in described:
        by_short.setdefault(c.channel.name, []).append(c)
    chosen = []
    for item in wanted:
        if item in by_name:
            chosen.append(by_name[item])
        elif item in by_variable:  # the Dataset's variable name ("group.channel")
            chosen.append(by_variable[item])
        elif len(by_short.get(item, [])) == 1:
            chosen.append(by_short[item][0])
        else:
            available = ", ".join(repr(n) for n in by_name) or "none"
            problem = "is ambiguous" if item in by_short else "is not in the file"
            if item in lost or any(n.rsplit("/", 1)[-1] == item for n in lost):
                problem = "has no samples in the file (lost by truncation)"
            raise ChannelError(f"{path}: channel {item!r} {problem}; channels: {available}")
    return chosen


# --- reading values ---------------------------------------------------------------------------


def _read_eager(path, tdms, chosen: list[_Channel]) -> tuple[dict[str, np.ndarray], list[str]]:
    """Read every chosen channel into memory, channel by channel, from the open file.

    npTDMS reads a channel's raw data from all segments into one array and scales it in one go,
    so the scaled float64 array is the only full-size allocation per channel (no extra copy); the
    raw codes of one channel are the only temporary. (Measured faster than ``TdmsFile.read`` +
    ``channel[:]`` and than gathering ``data_chunks()``: benchmarks/bench_ingest.py.)
    """
    out: dict[str, np.ndarray] = {}
    with capture_nptdms_log() as log:
        for c in chosen:
            try:
                values = c.channel.read_data(scaled=not c.raw)
            except Exception as exc:
                raise FormatError(
                    f"{path}: cannot read channel {c.name!r}: {explain_failure(exc)}"
                ) from exc
            if isinstance(values, dict):  # raw DAQmx data: one array per raw scaler (one, checked)
                values = next(iter(values.values()))
            values = np.asarray(values, dtype=c.dtype)  # no copy when npTDMS already gave float64
            if len(values) > c.length:
                raise FormatError(f"{path}: channel {c.name!r} holds more values than its metadata announces")
            out[c.name] = values
    return out, list(log)


class _LazyChannel:
    """xarray backend array reading a channel slice by slice from an open TDMS file."""

    def __init__(self, path, channel: _Channel, lock):
        self.shape = (channel.length,)
        self.dtype = channel.dtype
        self._path = path
        self._channel = channel
        self._lock = lock

    def __getitem__(self, key):
        from xarray.core import indexing

        return indexing.explicit_indexing_adapter(
            key, self.shape, indexing.IndexingSupport.BASIC, self._read_basic
        )

    def _read_basic(self, key):
        (index,) = key
        n = self.shape[0]
        if isinstance(index, slice):
            start, stop, step = index.indices(n)
            if step < 0:
                return self._read_basic((slice(stop + 1, start + 1),))[::step]
            values = self._read(start, max(stop - start, 0))
            return values[::step] if step != 1 else values
        position = int(index) + n if int(index) < 0 else int(index)
        return self._read(position, 1)[0]

    def _read(self, offset, length):
        if length == 0:
            return np.empty(0, dtype=self.dtype)
        with self._lock, capture_nptdms_log():
            try:
                values = self._channel.channel.read_data(offset, length, scaled=not self._channel.raw)
            except Exception as exc:
                raise FormatError(
                    f"{self._path}: cannot read channel {self._channel.name!r}: {explain_failure(exc)}"
                ) from exc
        if isinstance(values, dict):
            values = next(iter(values.values()))
        return np.asarray(values, dtype=self.dtype)


def _lazy_variables(path, chosen: list[_Channel]):
    from xarray.backends import BackendArray
    from xarray.core import indexing

    class LazyChannelArray(_LazyChannel, BackendArray):
        pass

    lock = threading.Lock()
    return {c.name: indexing.LazilyIndexedArray(LazyChannelArray(path, c, lock)) for c in chosen}


# --- file status ------------------------------------------------------------------------------


def _truncation_messages(messages: list[str]) -> list[str]:
    return [m for m in messages if any(t in m for t in _LOG_TRUNCATION)]


def _other_warnings(messages: list[str]) -> list[str]:
    return [m for m in messages if not any(t in m for t in _LOG_TRUNCATION) and _LOG_UNSUPPORTED_SCALE not in m]


def _crop_truncated(chosen: list[_Channel], lengths: dict[str, int]) -> dict[str, int]:
    """Crop channels that share a time base to their common length (a cut file ends them unevenly)."""
    shortest: dict = {}
    for c in chosen:
        key = (c.increment, c.start, c.start_offset)
        shortest[key] = min(shortest.get(key, lengths[c.name]), lengths[c.name])
    return {c.name: shortest[(c.increment, c.start, c.start_offset)] for c in chosen}


def _status_text(scan: SegmentScan, log_notes: list[str], lengths: dict[str, int], tdms) -> str:
    """``"complete"`` or ``"truncated: <where>; recovered <n> samples per channel ..."``."""
    if scan.problem is None and not log_notes:
        return "complete"
    where = scan.problem or "npTDMS: " + _common.one_line("; ".join(dict.fromkeys(log_notes)), 300)
    counts = sorted(set(lengths.values()))
    recovered = (
        f"recovered {counts[0]} samples per channel"
        if len(counts) == 1
        else f"recovered {counts[0]}..{counts[-1]} samples per channel"
    )
    try:
        statuses = tdms.file_status.channel_statuses or {}
    except Exception:  # file_status is a convenience; never fail a read on it
        statuses = {}
    short = [s for s in statuses.values() if s.read_length < s.expected_length]
    if short:
        recovered += (
            f" (last segment: {min(s.read_length for s in short)} of "
            f"{max(s.expected_length for s in short)} values present)"
        )
    return f"truncated: {where}; {recovered}"


# --- the reader -------------------------------------------------------------------------------


def read_tdms(path, *, raw: bool = False, channels=None, memory_budget: int | None = DEFAULT_MEMORY_BUDGET):
    """Read a TDMS file into an :class:`xarray.Dataset` (layout: DESIGN.md, "Raw data").

    Parameters
    ----------
    path : str or os.PathLike
        The ``.tdms`` file (a ``.tdms_index`` beside it is used by npTDMS if present).
    raw : bool
        Return the raw integer codes instead of scaled values (scalings are not applied; every
        variable then has ``attrs["scaling"] == "not applied (raw codes)"``).
    channels : sequence of str, optional
        Channels to read, as ``"group/channel"``, as the variable name ``"group.channel"``, or as a channel
        name that is unique in the file.
        Default: every numeric channel with data.
    memory_budget : int or None
        Largest in-memory size [bytes] of the returned values; bigger files are read lazily (see the
        module docstring). ``None`` always loads, ``0`` always reads lazily.

    Returns
    -------
    xarray.Dataset
        One variable per channel (float64, or raw codes), named netCDF-safe after ``"<group>/<channel>"``
        (``"<group>.<channel>"``, :mod:`amb_validate.io.names`; the TDMS name is ``attrs["original_name"]``),
        on ``time`` [s] or ``time_<k>`` for other time bases.

    Raises
    ------
    FormatError
        Not a TDMS file, corrupt lead-in or metadata, nothing recoverable.
    ScalingError
        A channel's scaling cannot be applied and ``raw`` is False.
    ChannelError
        A channel named in ``channels`` is not in the file.

    Warns
    -----
    TruncatedFileWarning
        The file ends early; the recovered samples are returned (``attrs["file_status"]`` says how many).
    DataQualityWarning
        npTDMS reported something odd (e.g. an unknown version number), or non-numeric channels were skipped.
    """
    path = checked_file(path)
    start = head(path)
    reject_non_recordings(path, start)
    if not start.startswith(TDMS_MAGIC):
        raise FormatError(f"{path}: not a TDMS file (starts with {start[:8]!r} instead of b'TDSm')")
    scan = scan_segments(path)
    if scan.fatal:
        raise FormatError(f"{path}: corrupt or truncated TDMS file, no data recoverable ({scan.problem})")
    check_index(path)
    tdms, open_log = _open(path)
    try:
        _refuse_chunk_mismatch(path, scan, open_log)
        dataset = _build(path, tdms, scan, open_log, raw, channels, memory_budget)
    except BaseException:
        tdms.close()
        raise
    return dataset


_CHUNK_MESSAGE = re.compile(r"Data size (\d+) is not a multiple of the chunk size (\d+)")


def _refuse_chunk_mismatch(path, scan: SegmentScan, log: list[str]) -> None:
    """A segment whose raw data is not a whole number of chunks, in a file whose segments are all
    complete, has a corrupt raw-data index (value count or data type of a channel): npTDMS would split
    the bytes among the channels by the wrong counts, moving samples from one channel to another.
    In a truncated file the same message describes the cut last segment (handled as truncation)."""
    if scan.problem is not None:
        return
    for message in log:
        match = _CHUNK_MESSAGE.search(message)
        if match:
            total, chunk = (int(v) for v in match.groups())
            raise FormatError(
                f"{path}: corrupt TDMS raw-data index: a segment holds {total} bytes of raw data, but its "
                f"channels' declared value counts and data types make chunks of {chunk} bytes, and the file is "
                "not truncated; the values cannot be assigned to their channels")


def _time_base_key(group, channel) -> tuple:
    """(group, wf_increment, wf_start_time, wf_start_offset) of a channel: channels sharing it were acquired together."""
    props = channel.properties
    return (group.name, _finite_float(props.get("wf_increment")), _start_time(props),
            _finite_float(props.get("wf_start_offset"), 0.0))


def _check_index_consistency(tdms, chosen: list[_Channel]) -> str | None:
    """Channels of one group on one time base (same wf_increment, start time and offset) were acquired
    together and hold the same number of values; in a complete file a difference (or one of them empty)
    is what a corrupt raw-data index that still makes whole chunks produces (samples moved from one
    channel to another).  Returns the problem for ``file_status`` (None if consistent)."""
    lengths: dict = {}
    for c in chosen:
        if c.increment is not None:
            lengths.setdefault(_time_base_key(c.group, c.channel), []).append((c.name, c.length))
    for group in tdms.groups():  # channels without values (left out of the Dataset) count as 0
        for channel in group.channels():
            key = _time_base_key(group, channel)
            if key in lengths and len(channel) == 0:
                lengths[key].append((f"{group.name}/{channel.name}", 0))
    for (group, *_rest), members in lengths.items():
        counts = {n for _name, n in members}
        if len(counts) > 1:
            listing = ", ".join(f"{name!r} {n}" for name, n in members)
            return (f"channels of group {group!r} on one time base hold different numbers of values ({listing}); "
                    "a corrupt raw-data index moves samples between channels like this")
    return None


def explain_failure(exc: BaseException) -> str:
    """What an exception from inside npTDMS means for the file, in words a user can act on (the
    exception itself is kept in parentheses for a bug report): ``KeyError: 255`` is an unknown data type
    code, ``struct.error`` a length or count that points past the data, a MemoryError a corrupt size."""
    detail = _common.describe_exception(exc, 120)
    if isinstance(exc, MemoryError):
        return ("a length or count in its metadata declares more data than fits in memory (a corrupt size "
                "field, e.g. a string of gigabytes)")
    if isinstance(exc, KeyError):
        return f"its metadata holds an unknown data type code {exc.args[0] if exc.args else '?'!r} ({detail})"
    if isinstance(exc, struct.error):
        return f"a length or count in its metadata points past the end of the data ({detail})"
    if isinstance(exc, (UnicodeDecodeError,)):
        return f"a name or text property is not valid text ({detail})"
    if isinstance(exc, NotImplementedError):
        return f"it uses a data type npTDMS cannot read ({detail})"
    return f"npTDMS cannot parse it ({detail})"


def _open(path):
    """npTDMS's streaming reader of ``path`` from a file object, so that it never reads an index file
    beside it (module docstring); closing the reader closes the file."""
    import nptdms

    file = open(path, "rb")
    with capture_nptdms_log() as log:
        try:
            tdms = nptdms.TdmsFile.open(file)
        except Exception as exc:  # npTDMS raises ValueError, struct.error, UnicodeDecodeError, ... on corrupt files
            file.close()
            raise FormatError(f"{path}: corrupt TDMS file: {explain_failure(exc)}") from exc
        except BaseException:
            file.close()
            raise
    close_reader = tdms.close

    def close():
        try:
            close_reader()
        finally:
            file.close()

    tdms.close = close
    return tdms, list(log)


#: the tag of an index file's segments (a data file's are TDMS_MAGIC, ``TDSm``)
INDEX_MAGIC = b"TDSh"


def index_path(path) -> Path:
    """``X.tdms_index``, the index file npTDMS would read with ``X.tdms``."""
    return Path(str(path) + "_index")


def expected_index(path: Path, limit: int | None = None) -> bytes | None:
    """The index file of TDMS file ``path`` as the format defines it: for every segment its lead-in with
    the tag ``TDSh`` and its metadata (the ``raw_data_offset`` bytes after the lead-in), in order.  None
    when it would exceed ``limit`` bytes (a stored index of that size cannot be this file's)."""
    out = bytearray()
    size = path.stat().st_size
    position = 0
    with open(path, "rb") as f:
        while position < size:
            f.seek(position)
            lead_in = f.read(_LEAD_IN_SIZE)
            if len(lead_in) < _LEAD_IN_SIZE or lead_in[:4] != TDMS_MAGIC:
                break
            (toc_mask,) = struct.unpack("<i", lead_in[4:8])
            endian = ">" if toc_mask & _TOC_BIG_ENDIAN else "<"
            _version, next_offset, raw_offset = struct.unpack(endian + "iQQ", lead_in[8:28])
            if limit is not None and len(out) + _LEAD_IN_SIZE + raw_offset > limit:
                return None
            out += INDEX_MAGIC + lead_in[4:] + f.read(raw_offset)
            if next_offset == _SIZE_NOT_WRITTEN:
                break
            position += _LEAD_IN_SIZE + next_offset
    return bytes(out)


def check_index(path) -> bool | None:
    """Whether ``X.tdms_index`` beside ``path`` is this file's own index (None: there is none).  A stale
    index, or one of another file, is warned about (DataQualityWarning) and never read."""
    index = index_path(path)
    if not index.is_file():
        return None
    try:
        size = index.stat().st_size
        expected = expected_index(Path(path), limit=size)
        ok = expected is not None and len(expected) == size and index.read_bytes() == expected
    except OSError:
        ok = False
    if not ok:
        _common.warn(f"{path}: the index file {index.name} beside it is not this file's index (stale, or of "
                     "another file); it is ignored: the metadata is read from the file itself", DataQualityWarning)
    return ok


def _build(path, tdms, scan, open_log, raw, channels, memory_budget):
    import xarray as xr

    try:
        described, skipped, empty = _describe_channels(path, tdms, raw)
    except (ScalingError, ChannelError, FormatError):
        raise
    except Exception as exc:
        raise FormatError(f"{path}: corrupt TDMS metadata: {explain_failure(exc)}") from exc
    if not described:
        status = f" ({scan.problem})" if scan.problem else ""
        raise FormatError(f"{path}: TDMS file holds no numeric channel data{status}")
    # In a cut file, channels stored after the cut have no values at all: name them, never drop silently.
    lost = empty if (scan.problem is not None or _truncation_messages(open_log)) else []
    chosen = _select(path, described, channels, lost)
    _check_sizes_plausible(path, chosen)

    needed = sum(c.length * c.dtype.itemsize for c in chosen)
    lazy = memory_budget is not None and needed > memory_budget
    if lazy:
        lengths = {c.name: c.length for c in chosen}
        read_log: list[str] = []
    else:
        values, read_log = _read_eager(path, tdms, chosen)
        lengths = {name: len(v) for name, v in values.items()}
    log = open_log + read_log
    truncation_notes = _truncation_messages(log)
    truncated = scan.problem is not None or bool(truncation_notes)
    if truncated:
        cropped = _crop_truncated(chosen, lengths)
        if cropped != lengths and not lazy:
            values = {name: v[: cropped[name]] for name, v in values.items()}
        lengths = cropped
    if lazy:
        for c in chosen:
            c.length = lengths[c.name]
        values = _lazy_variables(path, chosen)
    status = _status_text(scan, truncation_notes, lengths, tdms)
    inconsistent = None if truncated else _check_index_consistency(tdms, described)
    if inconsistent:
        status = f"inconsistent: {inconsistent}"
    lost = empty if truncated else []
    if lost:
        status += f"; no samples recovered for {len(lost)} channel(s), left out: {', '.join(repr(n) for n in lost)}"

    record_start = min((c.start for c in chosen if c.start is not None), default=None)
    bases = _common.TimeBases()
    data_vars = {}
    index_dims: dict[int, str] = {}
    untimed: list[str] = []
    # variable names over every channel of the file, so that a selection names a channel as a full read does
    var_of = dict(zip([c.name for c in described], variable_names([c.name for c in described])))
    for c in chosen:
        var = var_of[c.name]
        n = lengths[c.name]
        offset = c.start_offset
        if c.start is not None and record_start is not None:
            offset += (c.start - record_start) / np.timedelta64(1, "s")
        attrs = dict(c.attrs)
        unit = _common.normalise_unit(c.channel.properties.get("unit_string"))
        if c.raw:  # the file's unit describes the scaled values, not the codes
            attrs["units"], attrs["scaled_units"] = "counts", unit
        else:
            attrs["units"] = unit
        attrs["start_time"] = _common.iso_utc(c.start) if c.start is not None else ""
        attrs["tdms_group"] = str(c.group.name)
        attrs["tdms_channel"] = str(c.channel.name)
        attrs[ORIGINAL_NAME] = c.name
        attrs["scaling"] = _scaling_note(c, tdms)
        if c.increment is None or c.increment <= 0:
            # no time base: a sample-number dimension without coordinate (never a made-up time)
            dim = index_dims.setdefault(n, "index" if not index_dims else f"index_{len(index_dims)}")
            attrs["sample_rate"] = float("nan")
            untimed.append(c.name)
        else:
            key = (c.increment, offset, n)
            dim = bases.dim_for(key, lambda: _common.time_axis(n, c.increment, offset))
            attrs["sample_rate"] = _common.sample_rate_of(c.increment)
        data_vars[var] = xr.Variable((dim,), values[c.name], attrs=attrs)

    coords = _common.time_coordinates(bases.coords)
    ds = xr.Dataset(data_vars, coords=coords, attrs=_dataset_attrs(path, tdms, record_start, status, raw))
    rates = {v.attrs["sample_rate"] for v in data_vars.values() if math.isfinite(v.attrs["sample_rate"])}
    if len(rates) == 1:
        ds.attrs["sample_rate"] = rates.pop()

    if truncated:
        _common.warn(f"{path}: {status}", TruncatedFileWarning)
    if inconsistent:
        _common.warn(f"{path}: {inconsistent}", DataQualityWarning)
    for message in dict.fromkeys(_other_warnings(log)):
        _common.warn(f"{path}: npTDMS reports: {_common.one_line(message)}", DataQualityWarning)
    if untimed:
        _common.warn(
            f"{path}: no wf_increment (no time base) for {', '.join(repr(n) for n in untimed)}; "
            "indexed by sample number (dimension 'index')",
            DataQualityWarning,
        )
    if skipped:
        _common.warn(f"{path}: skipped non-numeric channels: {', '.join(skipped)}", DataQualityWarning)
    if lazy:
        ds.set_close(tdms.close)
        ds.attrs["loading"] = "lazy (streamed from the file on access)"
    else:
        tdms.close()
    return ds


def _scaling_note(c: _Channel, tdms) -> str:
    """What the values are: raw codes, scaled by npTDMS, or as stored (the file has no scaling)."""
    if c.raw:
        return "not applied (raw codes)"
    has_scaling = any(
        _scale_types(props) or "NI_Number_Of_Scales" in props
        for props in (c.channel.properties, c.group.properties, tdms.properties)
    )
    return "applied by npTDMS" if has_scaling else "none in file (values as stored)"


def _check_sizes_plausible(path, chosen: list[_Channel]) -> None:
    """Reject metadata that announces more raw data than the file can hold (corrupt counts)."""
    size = path.stat().st_size
    for c in chosen:
        data_type = getattr(c.channel, "data_type", None)
        item = getattr(data_type, "size", None) or 1
        if c.length * item > size:
            raise FormatError(
                f"{path}: corrupt TDMS metadata: channel {c.name!r} announces {c.length} values, "
                f"more than the file's {size} bytes can hold"
            )


def _dataset_attrs(path, tdms, record_start, status, raw) -> dict:
    attrs = _common.safe_attrs(tdms.properties)
    for group in tdms.groups():
        attrs.update(_common.safe_attrs(group.properties, prefix=f"group.{group.name}."))
    # our own keys win over same-named file properties
    attrs.update(
        source_file=str(path),
        format="tdms",
        start_time=_common.iso_utc(record_start) if record_start is not None else "",
        file_status=status,
        scaling="not applied (raw codes)" if raw else "applied",
    )
    return attrs


__all__ = ["read_tdms", "scan_segments", "capture_nptdms_log", "DEFAULT_MEMORY_BUDGET", "SegmentScan"]
