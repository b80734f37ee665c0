"""LabVIEW Measurement (``.lvm``) reader: our own strict parser.

Format (NI "LabVIEW Measurement File Format"): a file header (``LabVIEW Measurement`` … key/value
lines … ``***End_of_Header***``), then one or more segments, each a channel header (``Channels``,
``Samples``, ``Y_Unit_Label``, ``X0``, ``Delta_X`` … ``***End_of_Header***``), an optional row of
column names (``X_Value`` …) and the data rows. Handled: Tab or Comma separators, ``.`` or ``,``
decimal separator (guessed from the data when the header has no ``Decimal_Separator`` line, as in
Writer_Version 0.92 files), ``X_Columns`` No/One/Multi, ``Multi_Headings`` Yes/No, empty cells,
``NaN``/``Inf`` text, UTF-8 or cp1252 text (µ), several segments (concatenated in time when they hold
the same channels).

Empty cells at the end of a column are padding (LabVIEW pads shorter channels) and shorten that
channel; empty cells inside a column are read as NaN with a DataQualityWarning. A ``Samples`` value
that disagrees with the rows warns (DataQualityWarning) and the rows are kept. A last data line
without a line end is a row cut off by truncation: it is dropped, with a TruncatedFileWarning and
``file_status = "truncated: ..."`` (every real LVM file we have ends with a line end).
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field

import numpy as np

from amb_validate.errors import ChannelError, DataQualityWarning, FormatError, TruncatedFileWarning
from amb_validate.io import _common
from amb_validate.io._files import checked_file, reject_non_recordings, sniff_format
from amb_validate.io.names import ORIGINAL_NAME, variable_names

END_OF_HEADER = "***End_of_Header***"
_SEPARATORS = {"tab": "\t", "comma": ","}
_X_COLUMNS = ("No", "One", "Multi")
#: Segment-header entries with one value for the whole segment (kept as Dataset attrs, not per channel).
_SEGMENT_KEYS = ("Channels", "Notes", "Test_Name", "Test_Numbers", "Test_Series", "UUT_Name", "UUT_M/N", "UUT_S/N")
_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$|^[+-]?(nan|inf|infinity)$", re.IGNORECASE)


@dataclass
class _Segment:
    """One LVM segment: its channel header and the data rows as cells."""

    first_line: int  #: 1-based line number of the segment header
    header: dict[str, list[str]] = field(default_factory=dict)
    names: list[str] | None = None
    rows: list[tuple[int, list[str]]] = field(default_factory=list)  #: (line number, cells)
    columns: list[tuple[str, ...]] | None = None  #: rows transposed, built on first use
    parsed: dict = field(default_factory=dict)  #: column index -> (values, interior empties)


@dataclass
class _ChannelData:
    name: str
    values: np.ndarray
    x0: float
    dx: float | None
    x_values: np.ndarray | None
    attrs: dict
    unusable_dx: str | None = None  #: the header's Delta_X text when it is 0, negative or NaN
    times: np.ndarray | None = None  #: the X column's measured times when they are not uniformly spaced


def _decode(data: bytes) -> str:
    """Text of the file: UTF-8 if valid, else cp1252 (what LabVIEW on Windows writes), else Latin-1."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    for encoding in ("utf-8", "cp1252"):
        try:
            return data.decode(encoding)
        except UnicodeDecodeError:
            continue
    return data.decode("latin-1")


def _split(line: str, sep: str) -> list[str]:
    return [cell.strip() for cell in line.rstrip("\r\n").split(sep)]


def _is_blank(cells: list[str]) -> bool:
    return all(c == "" for c in cells)


def _separator(path, lines: list[str]) -> str:
    """The column separator, from the ``Separator`` line of the file header (Tab when absent)."""
    for line in lines[:60]:
        match = re.match(r"^Separator[\t,]\s*(\w+)", line)
        if match:
            value = match.group(1).lower()
            if value not in _SEPARATORS:
                raise FormatError(f"{path}: broken LVM header: Separator {match.group(1)!r} is not Tab or Comma")
            return _SEPARATORS[value]
        if line.strip(" \t,").startswith(END_OF_HEADER):
            break
    return "\t"


def _read_file_header(path, lines: list[str], sep: str) -> tuple[dict[str, str], int]:
    """Key/value pairs of the file header and the index of the line after its End_of_Header."""
    header: dict[str, str] = {}
    for index in range(1, len(lines)):
        cells = _split(lines[index], sep)
        if cells[0] == END_OF_HEADER:
            return header, index + 1
        if _is_blank(cells):
            continue
        key, values = cells[0], [c for c in cells[1:]]
        header[key] = sep.join(values).strip(sep + " ") if len(values) > 1 else (values[0] if values else "")
    raise FormatError(f"{path}: broken LVM header: the file header has no {END_OF_HEADER} line")


def _read_segments(path, lines: list[str], start: int, sep: str) -> list[_Segment]:
    segments: list[_Segment] = []
    index = start
    n = len(lines)
    while index < n:
        cells = _split(lines[index], sep)
        if _is_blank(cells):
            index += 1
            continue
        if _looks_like_data(cells):
            raise FormatError(f"{path}: broken LVM header: line {index + 1}: data row without a segment header")
        segment = _Segment(first_line=index + 1)
        # channel header
        while True:
            if index >= n:
                raise FormatError(
                    f"{path}: broken LVM header: segment starting at line {segment.first_line} has no {END_OF_HEADER}"
                )
            cells = _split(lines[index], sep)
            index += 1
            if cells[0] == END_OF_HEADER:
                break
            if _is_blank(cells):
                continue
            if _looks_numeric_row(cells):
                raise FormatError(
                    f"{path}: broken LVM header: line {index}: data before the {END_OF_HEADER} of the "
                    f"segment header starting at line {segment.first_line}"
                )
            segment.header[cells[0]] = cells[1:]
        # optional column names, then data rows until the next segment header
        blank = sep + " \r\n"
        while index < n:
            line = lines[index]
            if not line.strip(blank):
                index += 1
                continue
            cells = line.split(sep)  # unstripped: done per column, in bulk
            first = cells[0].strip()
            if first == "X_Value" and segment.names is None and not segment.rows:
                segment.names = [c.strip() for c in cells]
                index += 1
                continue
            if not (first == "" or _NUMBER.match(first)):
                break  # next segment's header
            segment.rows.append((index + 1, cells))
            index += 1
        segments.append(segment)
    if not segments:
        raise FormatError(f"{path}: LVM file has a header but no segment")
    return segments


def _looks_numeric_row(cells: list[str]) -> bool:
    return bool(cells) and _NUMBER.match(cells[0]) is not None


def _looks_like_data(cells: list[str]) -> bool:
    """A data row: its first cell is a number or empty (X_Columns No leaves the X cell empty)."""
    return cells[0] == "" or _NUMBER.match(cells[0]) is not None


def _guess_decimal(segments: list[_Segment], sep: str) -> str:
    """Decimal separator for files without a Decimal_Separator line: ``,`` only if the data use it."""
    if sep == ",":
        return "."
    comma = dot = 0
    for segment in segments:
        for _line, cells in segment.rows[:50]:
            for cell in cells:
                comma += "," in cell
                dot += "." in cell
    return "," if comma and not dot else "."


def _number(path, text: str, decimal: str, line: int, what: str) -> float:
    """A float from a cell, with a one-line error naming the line when it is not a number."""
    if decimal == ",":
        text = text.replace(",", ".")
    try:
        return float(text)
    except ValueError:
        raise FormatError(f"{path}: line {line}: {what} {text!r} is not a number") from None


class _Layout:
    """Where channel k's header values and data column are, for the file's X_Columns / Multi_Headings."""

    def __init__(self, x_columns: str, multi_headings: bool, n_channels: int, x_offset: int):
        self.x_columns = x_columns
        self.n = n_channels
        self.header_stride = 2 if (x_columns == "Multi" and multi_headings) else 1
        self.x_offset = x_offset

    def header_cell(self, k: int) -> int:
        """Index into the header row's value cells (after the key)."""
        return k * self.header_stride

    def data_column(self, k: int) -> int:
        return 2 * k + 1 if self.x_columns == "Multi" else self.x_offset + k

    def x_column(self, k: int) -> int | None:
        if self.x_columns == "Multi":
            return 2 * k
        if self.x_columns == "One":
            return 0
        return None


def _header_value(segment: _Segment, key: str, layout: _Layout, k: int) -> str:
    values = segment.header.get(key)
    if not values:
        return ""
    index = layout.header_cell(k)
    if index < len(values) and values[index] != "":
        return values[index]
    # Some writers pack the values (stride 1) even with Multi_Headings; accept that too.
    return values[k] if layout.header_stride == 2 and k < len(values) else ""


def _channel_count(path, segment: _Segment, decimal: str) -> int:
    values = segment.header.get("Channels")
    if not values or values[0] == "":
        raise FormatError(
            f"{path}: broken LVM header: segment at line {segment.first_line} has no Channels entry"
        )
    count = _number(path, values[0], decimal, segment.first_line, "Channels")
    if not math.isfinite(count) or count != int(count) or count < 1:
        raise FormatError(f"{path}: broken LVM header: Channels {values[0]!r} is not a positive integer")
    # Every channel has a cell in the per-channel header rows, the names row and the data rows; a
    # count wider than all of them is a corrupt header (and must not make us build that many channels).
    widest = max(
        [len(v) for v in segment.header.values()]
        + [len(segment.names or ())]
        + [len(row) for _line, row in segment.rows[:100]]
    )
    if count > widest:
        raise FormatError(
            f"{path}: broken LVM header: Channels {int(count)} at line {segment.first_line}, "
            f"but no row of the segment has more than {widest} cells"
        )
    return int(count)


def _x_offset_for_no_x_column(segment: _Segment, n_channels: int) -> int:
    """With X_Columns No, LabVIEW still writes an (empty) X cell first; detect it."""
    if segment.names is not None:
        return 1 if segment.names[0] == "X_Value" else 0
    for _line, cells in segment.rows[:5]:
        if cells and cells[0].strip() == "" and len(cells) > n_channels:
            return 1
    return 0


def _column(path, segment: _Segment, col: int, decimal: str, what: str) -> tuple[np.ndarray, int]:
    """Values of one data column, trailing empty cells dropped; returns (values, interior empties).

    Parsed in bulk (``map(float, ...)``); only when that fails is the column walked cell by cell
    to name the offending line.
    """
    if col in segment.parsed:  # the shared X column of X_Columns One is asked for by every channel
        return segment.parsed[col]
    if segment.columns is None:
        segment.columns = list(itertools.zip_longest(*(row for _line, row in segment.rows), fillvalue=""))
    cells = list(map(str.strip, segment.columns[col])) if col < len(segment.columns) else [""] * len(segment.rows)
    n = len(cells)
    while n and cells[n - 1] == "":
        n -= 1
    del cells[n:]
    empties = cells.count("")
    if decimal == ",":
        cells = [c.replace(",", ".") for c in cells]
    if empties:
        cells = [c or "nan" for c in cells]
    try:
        values = np.fromiter(map(float, cells), dtype=np.float64, count=n)
        strict = "_" not in "".join(cells)  # float() also takes '1_000', which no LabVIEW writes
    except ValueError:
        strict = False
    if not strict:
        for (line, _row), text in zip(segment.rows, cells):
            if not _is_number(text):
                raise FormatError(f"{path}: line {line}: {what} {text!r} is not a number")
    segment.parsed[col] = (values, empties)
    return values, empties


def _is_number(text: str) -> bool:
    if "_" in text or "," in text:
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def _segment_channels(path, segment: _Segment, x_columns: str, multi_headings: bool, decimal: str, notes: dict):
    n = _channel_count(path, segment, decimal)
    x_offset = _x_offset_for_no_x_column(segment, n) if x_columns == "No" else 1
    layout = _Layout(x_columns, multi_headings, n, x_offset)
    names = []
    for k in range(n):
        col = layout.data_column(k)
        name = segment.names[col] if segment.names is not None and col < len(segment.names) else ""
        names.append(name or f"channel_{k}")
    names = _common.make_unique(names)
    out = []
    for k, name in enumerate(names):
        values, empties = _column(path, segment, layout.data_column(k), decimal, f"value of channel {name!r}")
        if empties:
            notes.setdefault("empty", []).append(f"{name!r}: {empties}")
        n_nan = int(np.isnan(values).sum()) - empties
        if n_nan:
            notes.setdefault("nan", []).append(f"{name!r}: {n_nan}")
        n_inf = int(np.isinf(values).sum())
        if n_inf:
            notes.setdefault("inf", []).append(f"{name!r}: {n_inf}")
        x0_text = _header_value(segment, "X0", layout, k)
        dx_text = _header_value(segment, "Delta_X", layout, k)
        x0 = _number(path, x0_text, decimal, segment.first_line, "X0") if x0_text else 0.0
        dx = _number(path, dx_text, decimal, segment.first_line, "Delta_X") if dx_text else None
        unusable_dx = None
        if dx is not None and not (math.isfinite(dx) and dx > 0):
            dx, unusable_dx = None, dx_text
        x_col = layout.x_column(k)
        x_values = None
        if x_col is not None:
            x_values, _ = _column(path, segment, x_col, decimal, "X value")
            x_values = x_values[: len(values)]
        samples_text = _header_value(segment, "Samples", layout, k)
        if samples_text:
            samples = _number(path, samples_text, decimal, segment.first_line, "Samples")
            if samples != len(values):  # the header's text: a NaN, inf or 1e400 count is no int()
                notes.setdefault("samples", []).append(f"{name!r}: header {samples_text}, rows {len(values)}")
        attrs = {}
        for key in segment.header:
            if key in _SEGMENT_KEYS:
                continue
            value = _header_value(segment, key, layout, k)
            if value != "":
                attrs[_common.safe_attr_name(key)] = value
        unit_label = _header_value(segment, "Y_Unit_Label", layout, k)
        attrs["units"] = _common.normalise_unit(unit_label)
        attrs["unit_label"] = unit_label
        out.append(_ChannelData(name, values, x0, dx, x_values, attrs, unusable_dx))
    _check_channel_count(segment, layout, out, notes)
    return out


def _last_filled_column(segment: _Segment) -> int:
    """Index of the last column with a number in any data row (-1 for none); needs ``segment.columns``."""
    for col in range(len(segment.columns or ()) - 1, -1, -1):
        if any(_NUMBER.match(cell.strip()) for cell in segment.columns[col] if cell.strip()):
            return col
    return -1


def _check_channel_count(segment: _Segment, layout: _Layout, chans: list[_ChannelData], notes: dict) -> None:
    """Note a ``Channels`` count that disagrees with the data columns (both ways), for a warning.

    Fewer channels than numeric columns: the extra columns are not read. More: the channels past the
    last filled column come out empty — unless their header says ``Samples 0`` (LabVIEW writes
    such empty channels on purpose).
    """
    if not segment.rows or segment.columns is None:
        return
    last = _last_filled_column(segment)
    in_data = sum(1 for k in range(layout.n) if layout.data_column(k) <= last)
    where = f"segment at line {segment.first_line}"
    if last > layout.data_column(layout.n - 1):
        extra = (last - layout.data_column(layout.n - 1) + (1 if layout.x_columns == "Multi" else 0)) // (
            2 if layout.x_columns == "Multi" else 1
        )
        notes.setdefault("channels", []).append(
            f"{where}: header Channels {layout.n}, but the rows hold {layout.n + extra} channel columns "
            f"({extra} extra column(s) not read)"
        )
        return
    missing = [
        ch.name
        for k, ch in enumerate(chans)
        if layout.data_column(k) > last and _header_value(segment, "Samples", layout, k) not in ("0", "0.0")
    ]
    if missing:
        notes.setdefault("channels", []).append(
            f"{where}: header Channels {layout.n}, but the rows hold only {in_data} channel columns "
            f"(empty channel(s) added: {', '.join(repr(n) for n in missing)})"
        )


def _x_column_usable(ch: _ChannelData) -> bool:
    x = ch.x_values
    return x is not None and len(x) >= 2 and bool(np.all(np.isfinite(x))) and bool(np.all(np.diff(x) > 0))


def _on_grid(x: np.ndarray, x0: float, dx: float) -> bool:
    """Every time within half a sample of x0 + i*dx (a rounded uniform X column is uniform)."""
    return bool(np.max(np.abs(x - (x0 + np.arange(len(x)) * dx))) <= 0.5 * dx)


def _check_x_column(path, ch: _ChannelData, notes: dict) -> None:
    """The X column, where present, must agree with X0 + i*Delta_X to within half a sample.  When it does
    not, the X column's measured times are kept (its own uniform grid, or the times themselves when
    they are not uniformly spaced: an irregular X column is never resampled onto X0 + i*Delta_X)."""
    if ch.x_values is None or ch.dx is None or len(ch.x_values) == 0:
        return
    expected = ch.x0 + np.arange(len(ch.x_values)) * ch.dx
    finite = np.isfinite(ch.x_values)
    if not (finite.any() and np.max(np.abs(ch.x_values[finite] - expected[finite])) > 0.5 * ch.dx):
        return
    if not _x_column_usable(ch):  # NaN or non-increasing X values: the header's grid is all there is
        notes.setdefault("x", []).append(repr(ch.name))
        return
    _times_from_x_column(ch, notes, f"header Delta_X {ch.dx:g} s")


def _times_from_x_column(ch: _ChannelData, notes: dict, instead_of: str) -> None:
    """Take the time base from a usable X column: its uniform grid, or its measured times (irregular)."""
    x = ch.x_values
    step = (x[-1] - x[0]) / (len(x) - 1)
    if _on_grid(x, x[0], step):
        ch.x0, ch.dx = float(x[0]), float(step)
        notes.setdefault("x_used", []).append(f"{ch.name!r}: X column step {step:g} s instead of {instead_of}")
        return
    ch.x0, ch.dx, ch.times = float(x[0]), math.nan, np.array(x, dtype=float)
    steps = np.diff(x)
    notes.setdefault("irregular", []).append(
        f"{ch.name!r}: steps {steps.min():g} to {steps.max():g} s")


def _dx_from_x_column(path, ch: _ChannelData) -> float:
    """Sample interval [s] from the X column when the header gives no Delta_X."""
    x = ch.x_values
    if x is None or len(x) < 2 or not np.all(np.isfinite(x)):
        raise FormatError(f"{path}: channel {ch.name!r} has neither Delta_X nor a usable X column: no time base")
    steps = np.diff(x)
    if np.any(steps <= 0):
        raise FormatError(f"{path}: channel {ch.name!r}: X column is not increasing")
    return float(np.median(steps))


def _dx_instead_of_unusable(path, ch: _ChannelData, notes: dict) -> float:
    """Sample interval [s] from the X column when the header's Delta_X is 0, negative or NaN."""
    if ch.x_values is None:
        raise FormatError(
            f"{path}: channel {ch.name!r}: header Delta_X {ch.unusable_dx!r} is not a positive number "
            "and the file has no X column: no time base"
        )
    dx = _dx_from_x_column(path, ch)
    if not _on_grid(ch.x_values, ch.x_values[0], dx):  # irregular X column: its times are the time base
        _times_from_x_column(ch, notes, f"header Delta_X {ch.unusable_dx!r}")
        return ch.dx
    notes.setdefault("delta_x", []).append(f"{ch.name!r}: Delta_X {ch.unusable_dx!r}, X column step {dx:g} s used")
    return dx


def _start_time(segment_header: dict, file_header: dict) -> str:
    """ISO-8601 local start time (no zone: LVM files do not state one) from Date/Time entries."""
    date = (segment_header.get("Date") or [""])[0] or file_header.get("Date", "")
    time = (segment_header.get("Time") or [""])[0] or file_header.get("Time", "")
    match_d = re.match(r"^(\d{4})/(\d{1,2})/(\d{1,2})$", date.strip())
    match_t = re.match(r"^(\d{1,2}):(\d{2}):(\d{2})(?:[.,](\d+))?$", time.strip())
    if not match_d or not match_t:
        return ""
    y, mo, d = (int(v) for v in match_d.groups())
    h, mi, s = (int(v) for v in match_t.groups()[:3])
    frac = (match_t.group(4) or "")[:6].ljust(6, "0")
    return f"{y:04d}-{mo:02d}-{d:02d}T{h:02d}:{mi:02d}:{s:02d}.{frac}"


def read_lvm(path, *, channels=None):
    """Read a LabVIEW Measurement file into an :class:`xarray.Dataset` (layout: DESIGN.md, "Raw data").

    Parameters
    ----------
    path : str or os.PathLike
        The ``.lvm`` file.
    channels : sequence of str, optional
        Channel names to keep (the header's names, made unique, or the variable names). Default: all.

    Returns
    -------
    xarray.Dataset
        One float64 variable per channel, named netCDF-safe after the header's name (:mod:`amb_validate.io.names`;
        the header's name is ``attrs["original_name"]``), with ``units`` (from ``Y_Unit_Label``), ``X0`` [s],
        ``Delta_X`` [s] and ``sample_rate`` [Hz]; time coordinate ``time`` [s] from the start of the
        record (``X0 + i * Delta_X`` relative to the earliest X0), ``time_<k>`` for other time bases.

    Raises
    ------
    FormatError
        Not an LVM file, a broken header (missing End_of_Header, Channels, unknown Separator or
        X_Columns), a non-numeric data cell (the message names the line).

    Warns
    -----
    DataQualityWarning
        ``Samples`` disagrees with the rows, empty cells inside a column (read as NaN), NaN or Inf
        values, an X column that disagrees with X0/Delta_X, segments whose X0 do not follow each
        other, ``Channels`` fewer or more than the data columns, a ``Delta_X`` of 0, negative or NaN
        (the X column's step is used; without an X column that is a FormatError).
    TruncatedFileWarning
        The file ends inside a data row (no line end): that row is dropped.
    """
    path = checked_file(path)
    text = _decode(_read_bounded(path))
    lines = text.splitlines()
    sep = _separator(path, lines)
    file_header, body_start = _read_file_header(path, lines, sep)
    x_columns = file_header.get("X_Columns", "One")
    if x_columns not in _X_COLUMNS:
        raise FormatError(f"{path}: broken LVM header: X_Columns {x_columns!r} is not No, One or Multi")
    multi_headings = file_header.get("Multi_Headings", "No").lower() == "yes"
    lines, header_cut = _drop_cut_header_lines(path, lines, text, sep, body_start)
    segments = _read_segments(path, lines, body_start, sep)
    file_status = header_cut or _drop_cut_last_row(path, segments, text, len(lines))
    decimal = file_header.get("Decimal_Separator") or _guess_decimal(segments, sep)
    if decimal not in (".", ","):
        raise FormatError(f"{path}: broken LVM header: Decimal_Separator {decimal!r} is not '.' or ','")
    if decimal == sep:
        raise FormatError(f"{path}: broken LVM header: decimal separator and column separator are both {sep!r}")

    notes: dict[str, list[str]] = {}
    per_segment = [_segment_channels(path, s, x_columns, multi_headings, decimal, notes) for s in segments]
    for chans in per_segment:
        for ch in chans:
            if ch.unusable_dx is not None:
                ch.dx = _dx_instead_of_unusable(path, ch, notes)
            elif ch.dx is None:
                ch.dx = _dx_from_x_column(path, ch) if len(ch.values) > 1 else 1.0
                if len(ch.values) > 1 and not _on_grid(ch.x_values, ch.x_values[0], ch.dx):
                    _times_from_x_column(ch, notes, "no header Delta_X")
            else:
                _check_x_column(path, ch, notes)
    merged = _merge_segments(path, per_segment, notes)
    if channels is not None:
        merged = _select(path, merged, [channels] if isinstance(channels, str) else list(channels))
    _warn_notes(path, notes)
    return _to_dataset(path, merged, file_header, segments, decimal, file_status)


def _read_bounded(path) -> bytes:
    """The file's bytes, read as a stream of lines within the limits (:mod:`amb_validate.limits`): the
    file size (``lvm_bytes``), the bytes of one line (``lvm_line_bytes``) and the cells of one row
    (``lvm_columns``).  A 20 GB sparse file, a 40 MB row of 10 million cells or a file that is not LVM
    at all is refused after its first bytes, with one line, instead of exhausting the memory."""
    import os

    from amb_validate.limits import env_name, limit

    with open(path, "rb") as f:
        head = f.read(64)
        reject_non_recordings(path, head)
        if sniff_format(head) != "lvm":
            raise FormatError(f"{path}: not an LVM file (does not start with 'LabVIEW Measurement')")
        size = os.fstat(f.fileno()).st_size
        if size > limit("lvm_bytes"):
            raise FormatError(f"{path}: {size / 1e9:.3g} GB is over the limit of {limit('lvm_bytes') / 1e9:.3g} GB "
                              f"for an LVM file (read into memory); set {env_name('lvm_bytes')} to raise it "
                              "(docs/limits.md)")
        f.seek(0)
        max_line, max_cells = limit("lvm_line_bytes"), limit("lvm_columns")
        lines = []
        for number, line in enumerate(iter(lambda: f.readline(max_line + 1), b""), start=1):
            if len(line) > max_line:
                raise FormatError(f"{path}: line {number} is longer than {max_line} bytes (a corrupt file?); set "
                                  f"{env_name('lvm_line_bytes')} to raise the limit (docs/limits.md)")
            if max(line.count(b"\t"), line.count(b",")) >= max_cells:
                raise FormatError(f"{path}: line {number} has more than {max_cells} cells (a corrupt file?); set "
                                  f"{env_name('lvm_columns')} to raise the limit (docs/limits.md)")
            lines.append(line)
    return b"".join(lines)


def _drop_cut_header_lines(path, lines: list[str], text: str, sep: str, body_start: int) -> tuple[list[str], str | None]:
    """A file that ends inside a header line or the column-names row (no line end) is truncated there:
    the incomplete segment header after the last data row is dropped.  Returns (lines, file_status or
    None when the file does not end that way).  Nothing before the first data row: FormatError.

    A cut names row would otherwise pass as complete, with channel names cut short (``'Displacement'``
    for ``'Displacement/left_x'``) and no rows.
    """
    if not lines or text.endswith(("\n", "\r")) or len(lines) <= body_start:
        return lines, None
    last = lines[-1]
    cells = _split(last, sep)
    if _looks_like_data(cells) and cells[0] != "":
        return lines, None  # a cut data row: _drop_cut_last_row
    what = "the column-names row" if last.strip().startswith("X_Va") else "a header line"
    keep = len(lines) - 1
    while keep > body_start and not _is_data_line(lines[keep - 1], sep):
        keep -= 1
    where = f"the file ends inside line {len(lines)} ({what}, no line end: {_common.one_line(last, 40)!r})"
    if keep <= body_start:
        raise FormatError(f"{path}: truncated: {where}, before the first data row; nothing to read")
    status = f"truncated: {where}; the incomplete segment header from line {keep + 1} dropped"
    _common.warn(f"{path}: {status}", TruncatedFileWarning)
    return lines[:keep], status


def _is_data_line(line: str, sep: str) -> bool:
    cells = _split(line, sep)
    return not _is_blank(cells) and _looks_like_data(cells)


def _drop_cut_last_row(path, segments: list[_Segment], text: str, n_lines: int) -> str:
    """Drop the last data row when the file ends inside it; return the ``file_status`` attribute.

    LabVIEW ends every row with a line end (all real files we have do), so a last data line without
    one is a row cut off by a truncated copy or an interrupted recording: its last cell may be a cut
    number ("0." of "0.000635") and later cells are missing, so keeping it would give a wrong value
    and channels of different lengths.
    """
    last = segments[-1]
    if text.endswith(("\n", "\r")) or not last.rows or last.rows[-1][0] != n_lines:
        return "complete"
    line, _cells = last.rows.pop()
    kept = sum(len(s.rows) for s in segments)
    status = f"truncated: the file ends inside the data row at line {line} (no line end); row dropped, {kept} data rows kept"
    _common.warn(f"{path}: {status}", TruncatedFileWarning)
    return status


def _merge_segments(path, per_segment: list[list[_ChannelData]], notes: dict):
    """One entry per channel: segments with the same channels are concatenated in time."""
    first = per_segment[0]
    same = all(
        [c.name for c in chans] == [c.name for c in first]
        and all(math.isclose(a.dx, b.dx, rel_tol=1e-9) for a, b in zip(chans, first))
        for chans in per_segment[1:]
    )
    merged = []
    if len(per_segment) == 1 or not same:
        for index, chans in enumerate(per_segment):
            for ch in chans:
                if index:
                    ch.name = f"{ch.name} [segment {index + 1}]"
                merged.append((ch, None))
        return merged
    for k, head in enumerate(first):
        parts = [chans[k] for chans in per_segment]
        values = np.concatenate([p.values for p in parts])
        offsets = [parts[0].x0]
        for prev, part in zip(parts, parts[1:]):
            expected = offsets[-1] + len(prev.values) * head.dx
            offsets.append(part.x0 if part.x0 > offsets[-1] + (len(prev.values) - 0.5) * head.dx else expected)
            if abs(part.x0 - expected) > 0.5 * head.dx:
                if part.x0 > expected:
                    notes.setdefault("gap", []).append(repr(head.name))
                else:
                    notes.setdefault("restart", []).append(repr(head.name))
        times = np.concatenate([o + np.arange(len(p.values)) * head.dx for o, p in zip(offsets, parts)])
        head.values = values
        head.attrs["segment_X0"] = [float(p.x0) for p in parts]
        merged.append((head, times))
    return merged


def _select(path, merged, wanted):
    by_name = {ch.name: (ch, t) for ch, t in merged}
    for var, (ch, t) in zip(variable_names([ch.name for ch, _t in merged]), merged):
        by_name.setdefault(var, (ch, t))  # the Dataset's variable name works as well
    missing = [w for w in wanted if w not in by_name]
    if missing:
        raise ChannelError(
            f"{path}: channel {missing[0]!r} is not in the file; channels: {', '.join(repr(n) for n in by_name)}"
        )
    return [by_name[w] for w in wanted]


_NOTE_TEXT = {
    "samples": "header Samples disagrees with the rows (rows kept)",
    "empty": "empty cells inside a column read as NaN",
    "nan": "NaN values",
    "inf": "infinite values",
    "channels": "header Channels disagrees with the data columns",
    "delta_x": "header Delta_X unusable (not a positive number), time base from the X column",
    "x": "X column disagrees with X0 + i*Delta_X and is not increasing (X0/Delta_X used)",
    "x_used": "X column disagrees with the header's X0 + i*Delta_X; its own uniform times used",
    "irregular": ("the X column's times are not uniformly spaced: kept as measured (non-uniform 'time', "
                  "sample_rate NaN; metrics need a uniform time base)"),
    "gap": "a segment starts later than the previous one ends (gap kept in the time axis)",
    "restart": "a segment's X0 does not continue the previous segment (concatenated without a gap)",
}


def _warn_notes(path, notes: dict) -> None:
    for key, text in _NOTE_TEXT.items():
        if key in notes:
            _common.warn(f"{path}: {text}: {'; '.join(notes[key])}", DataQualityWarning)


def _to_dataset(path, merged, file_header, segments, decimal, file_status="complete"):
    import xarray as xr

    record_x0 = min((ch.x0 for ch, _t in merged), default=0.0)
    bases = _common.TimeBases()
    data_vars = {}
    for (ch, times), var in zip(merged, variable_names([ch.name for ch, _t in merged])):
        n = len(ch.values)
        irregular = ch.times is not None
        if irregular:  # the X column's measured times (not uniformly spaced)
            times = ch.times - record_x0
        elif times is None:
            times = (ch.x0 - record_x0) + np.arange(n) * ch.dx
        else:
            times = times - record_x0
        step = "irregular" if irregular else ch.dx  # (NaN would make every key distinct)
        uniform_key = (step, float(times[0]) if n else 0.0, n, times.tobytes() if n < 2 else _digest(times))
        dim = bases.dim_for(uniform_key, lambda t=times: t)
        attrs = dict(ch.attrs)
        attrs["X0"] = float(ch.x0)
        attrs["Delta_X"] = float(ch.dx)
        attrs["sample_rate"] = _common.sample_rate_of(ch.dx)
        if irregular:
            attrs["time_base"] = "non-uniform: the file's X column (measured times), not X0 + i*Delta_X"
        attrs[ORIGINAL_NAME] = ch.name
        data_vars[var] = xr.Variable((dim,), ch.values, attrs=attrs)
    coords = _common.time_coordinates(bases.coords)
    attrs = {_common.safe_attr_name(k): v for k, v in file_header.items()}
    attrs.update(
        source_file=str(path),
        format="lvm",
        start_time=_start_time(segments[0].header, file_header),
        start_time_zone="local time of the recording computer (the file does not state the zone)",
        file_status=file_status,
        n_segments=len(segments),
        decimal_separator=decimal,
    )
    for key in _SEGMENT_KEYS[1:]:
        values = segments[0].header.get(key)
        if values and values[0]:
            attrs[_common.safe_attr_name(key)] = values[0]
    rates = {v.attrs["sample_rate"] for v in data_vars.values() if v.size}
    if len(rates) == 1 and math.isfinite(next(iter(rates))):
        attrs["sample_rate"] = rates.pop()
    if any("time_base" in v.attrs for v in data_vars.values()):
        attrs["time_base"] = "non-uniform (measured times of the X column); metrics need a uniform time base"
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def _digest(times: np.ndarray) -> tuple:
    """A cheap identity for a time axis (length, ends, sum) so equal axes share a dimension."""
    return (len(times), float(times[0]), float(times[-1]), float(times.sum()))


__all__ = ["read_lvm"]
