"""CSV / spreadsheet exports, with or without a header row.

With a header row (its first line has a cell that is not a number) the header gives the channel names,
and a unit written as ``name [unit]`` or ``name (unit)``; a first column called ``time``, ``t``,
``X_Value`` or ``timestamp`` (unit s, ms or us, or none: seconds) is the time base, so no sample rate is
needed.  Without a header the user gives the sample rate and the channel names.
"""

from __future__ import annotations

import math
import re

import numpy as np

from amb_validate.errors import DataQualityWarning, FormatError, InputError
from amb_validate.io import _common
from amb_validate.io._files import checked_file, head, reject_non_recordings
from amb_validate.io.names import ORIGINAL_NAME, variable_names

_CANDIDATE_DELIMITERS = (",", ";", "\t", " ")


def _decode(data: bytes) -> str:
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("cp1252", errors="replace")


def _guess_delimiter(path, line: str, decimal: str) -> str:
    """The first of ``,`` ``;`` tab space that splits the line (``,`` is skipped under decimal comma)."""
    for candidate in _CANDIDATE_DELIMITERS:
        if candidate == decimal:
            continue
        if candidate in line:
            return candidate
    return ","  # a single column: any delimiter works


def _split(line: str, delimiter: str) -> list[str]:
    if delimiter == " ":
        return line.split()
    return [cell.strip() for cell in line.split(delimiter)]


def read_csv(path, *, sample_rate=None, channels=None, delimiter=None, decimal=".", skip_rows=0, units=None,
             header=None):
    """Read a CSV/text export: one column per channel, one row per sample, optionally a header row.

    Parameters
    ----------
    path : str or os.PathLike
        The text file.
    sample_rate : float, optional
        Sample rate [Hz].  Needed unless the header names a time column (then, if given, it must agree
        with the time column).
    channels : sequence of str, optional
        One name per channel column; default the header's names (needed without a header).
    delimiter : str, optional
        Column separator; guessed from the first row when omitted (``,`` ``;`` tab space).
    decimal : str
        Decimal separator, ``"."`` or ``","``.
    skip_rows : int
        Lines to skip at the top (e.g. a title line written by a spreadsheet).
    units : str or sequence of str, optional
        Unit of every channel, or one per channel (stored in ``units``); default the header's
        ``name [unit]`` / ``name (unit)``, else ``"V"``.
    header : bool, optional
        Whether the first row (after ``skip_rows``) names the columns; default: detected (a row with a
        cell that is not a number is a header).

    Returns
    -------
    xarray.Dataset
        One variable per channel, named netCDF-safe after the channel name (:mod:`amb_validate.io.names`;
        the name itself is ``attrs["original_name"]``), on ``time`` [s] from the first sample.  A time
        column whose steps are not uniform gives a non-uniform ``time`` (``sample_rate`` NaN,
        ``attrs["time_base"]`` says so).

    Raises
    ------
    InputError
        Bad sample rate, channel names or units, no sample rate and no time column; FormatError for a row
        whose column count differs, a non-numeric cell (the message names the line and column), a time
        column that does not increase.
    """
    path = checked_file(path)
    reject_non_recordings(path, head(path))
    if decimal not in (".", ","):
        raise InputError(f"{path}: decimal must be '.' or ',', not {decimal!r}")
    if not isinstance(skip_rows, int) or isinstance(skip_rows, bool) or skip_rows < 0:
        raise InputError(f"{path}: skip_rows must be a non-negative integer, not {skip_rows!r}")
    if delimiter is not None and delimiter == decimal:
        raise InputError(f"{path}: delimiter and decimal separator are both {decimal!r}")

    lines = _decode(path.read_bytes()).splitlines()[skip_rows:]
    rows = [(skip_rows + i + 1, line) for i, line in enumerate(lines) if line.strip()]
    if not rows:
        raise FormatError(f"{path}: no data rows (after skipping {skip_rows} lines)")
    sep = delimiter if delimiter is not None else _guess_delimiter(path, rows[0][1], decimal)
    heading = None
    if header or (header is None and _is_header(rows[0][1], sep, decimal)):
        heading = _header(path, rows[0], sep)
        rows = rows[1:]
        if not rows:
            raise FormatError(f"{path}: a header row but no data rows")
    time_column = heading is not None and _is_time_column(*heading[0])
    columns = [n for n, _u in heading] if heading else None
    n_columns = len(columns) if columns else None
    if channels is None:
        if heading is None:
            raise InputError(f"{path}: the CSV file has no header row; give the channel names (channels=[...], "
                             "on the command line --csv-channels NAME,NAME,...) and the sample rate "
                             "(sample_rate=, --csv-rate HZ)")
        channels = columns[1:] if time_column else columns
    channels = _check_channels(path, channels)
    n_values = len(channels) + (1 if time_column else 0)
    if n_columns is not None and n_columns != n_values:
        raise InputError(f"{path}: {len(channels)} channel names given for a header of {n_columns} columns"
                         f"{' (one of them the time column)' if time_column else ''}")
    if units is None:
        header_units = [u for _n, u in heading][1 if time_column else 0:] if heading else []
        units = [u if u else "V" for u in header_units] if heading else "V"
    unit_list = _check_units(path, units, len(channels))
    values = _parse(path, rows, sep, decimal, n_values)
    n_nan = int(np.isnan(values).sum())
    if n_nan:
        _common.warn(f"{path}: {n_nan} empty or NaN cells read as NaN", DataQualityWarning)
    if time_column:
        time, rate = _time_from_column(path, values[:, 0], heading[0], sample_rate)
        values = values[:, 1:]
    else:
        if sample_rate is None:
            raise InputError(f"{path}: give the sample rate (sample_rate=, on the command line --csv-rate HZ): "
                             "the file has no time column")
        rate = _check_rate(path, sample_rate)
        time = _common.time_axis(values.shape[0], 1.0 / rate)
    headers = [f"{n} [{u}]" if u else n for n, u in heading][1 if time_column else 0:] if heading else None
    return _to_dataset(path, values, channels, unit_list, rate, sep, decimal, time, headers)


_TIME_NAMES = {"time", "t", "x_value", "timestamp", "time_s", "seconds"}
_TIME_UNITS = {"": 1.0, "s": 1.0, "ms": 1e-3, "us": 1e-6}
_UNIT_SUFFIX = re.compile(r"^(?P<name>.*?)\s*(\[(?P<a>[^\[\]]*)\]|\((?P<b>[^()]*)\))$")


def _cells(line: str, sep: str) -> list[str]:
    cells = _split(line, sep)
    return cells[:-1] if len(cells) > 1 and cells[-1] == "" else cells  # a trailing delimiter


def _is_header(line: str, sep: str, decimal: str) -> bool:
    """A first row with a non-empty cell that is not a number names the columns."""
    for cell in _cells(line, sep):
        text = cell.strip().strip('"').replace(",", ".") if decimal == "," else cell.strip().strip('"')
        if not text:
            continue
        try:
            float(text)
        except ValueError:
            return True
    return False


def _header(path, row, sep: str) -> list[tuple[str, str]]:
    """``[(name, unit), ...]`` of the header row; units from ``name [unit]`` or ``name (unit)``."""
    line_no, line = row
    out = []
    for j, cell in enumerate(_cells(line, sep)):
        text = cell.strip().strip('"').strip()
        match = _UNIT_SUFFIX.match(text)
        name, unit = (match.group("name").strip(), (match.group("a") or match.group("b") or "").strip()) if match else (text, "")
        if not name:
            raise FormatError(f"{path}: line {line_no}: header column {j + 1} has no name")
        out.append((name, _common.normalise_unit(unit) if unit else ""))
    return out


def _is_time_column(name: str, unit: str) -> bool:
    return name.strip().lower() in _TIME_NAMES and unit in _TIME_UNITS


def _time_from_column(path, column: np.ndarray, heading: tuple[str, str], sample_rate) -> tuple[np.ndarray, float]:
    """(time [s] from the first sample, sample rate [Hz] or NaN when the steps are not uniform)."""
    name, unit = heading
    t = column * _TIME_UNITS[unit]
    if t.size < 1 or not np.all(np.isfinite(t)):
        raise FormatError(f"{path}: time column {name!r} has empty or non-numeric cells")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.argmax(np.diff(t) <= 0))
        raise FormatError(f"{path}: time column {name!r} does not increase (data row {bad + 2})")
    t = t - t[0]
    rate = uniform_rate(t)
    if sample_rate is not None:
        given = _check_rate(path, sample_rate)
        if not (math.isfinite(rate) and math.isclose(given, rate, rel_tol=1e-6)):
            raise InputError(f"{path}: sample_rate {given:g} Hz disagrees with the time column "
                             f"({'non-uniform' if not math.isfinite(rate) else f'{rate:.9g} Hz'})")
    if t.size > 1 and not math.isfinite(rate):
        _common.warn(f"{path}: the time column {name!r} is not uniformly sampled: its times are kept "
                     "(sample_rate NaN); metrics need a uniform time base", DataQualityWarning)
    return t, rate


def uniform_rate(t: np.ndarray, rtol: float = 1e-6) -> float:
    """1/Δt [Hz] when every step of ``t`` [s] is within ``rtol`` of the mean step (a time column written
    with 6+ significant digits passes), else NaN."""
    if t.size < 2:
        return math.nan
    dt = (t[-1] - t[0]) / (t.size - 1)
    steps = np.diff(t)
    # written times are rounded: allow half a unit of the last printed digit on top of rtol
    if dt > 0 and np.max(np.abs(steps - dt)) <= rtol * dt + 1e-9 * max(abs(t[-1]), 1.0):
        return 1.0 / dt
    return math.nan


def _check_channels(path, channels) -> list[str]:
    if isinstance(channels, str) or channels is None:
        raise InputError(f"{path}: channels must be a list of column names, got {channels!r}")
    names = [str(c) for c in channels]
    if not names:
        raise InputError(f"{path}: channels is empty; give one name per column")
    if len(set(names)) != len(names):
        raise InputError(f"{path}: channel names repeat: {names}")
    return names


def _check_rate(path, sample_rate) -> float:
    try:
        rate = float(sample_rate)
    except (TypeError, ValueError):
        raise InputError(f"{path}: sample_rate must be a number [Hz], not {sample_rate!r}") from None
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"{path}: sample_rate must be positive and finite [Hz], not {sample_rate!r}")
    return rate


def _check_units(path, units, n: int) -> list[str]:
    if isinstance(units, str):
        return [_common.normalise_unit(units)] * n
    units = list(units)
    if len(units) != n:
        raise InputError(f"{path}: {len(units)} units given for {n} channels")
    return [_common.normalise_unit(u) for u in units]


def _parse(path, rows, sep: str, decimal: str, n_channels: int) -> np.ndarray:
    out = np.empty((len(rows), n_channels), dtype=np.float64)
    for i, (line_no, line) in enumerate(rows):
        cells = _split(line, sep)
        if cells and cells[-1] == "" and len(cells) == n_channels + 1:
            cells.pop()  # a trailing delimiter, as spreadsheets write
        if len(cells) != n_channels:
            raise FormatError(
                f"{path}: line {line_no}: {len(cells)} columns but {n_channels} channel names were given"
            )
        for j, cell in enumerate(cells):
            text = cell.replace(",", ".") if decimal == "," else cell
            try:
                out[i, j] = float(text) if text else math.nan
            except ValueError:
                raise FormatError(
                    f"{path}: line {line_no}, column {j + 1}: {cell!r} is not a number"
                ) from None
    return out


def _to_dataset(path, values, channels, units, rate, sep, decimal, time, headers=None):
    import xarray as xr

    data_vars = {}
    for j, (name, var) in enumerate(zip(channels, variable_names(channels))):
        attrs = {"units": units[j], "sample_rate": rate, ORIGINAL_NAME: name}
        if headers is not None:
            attrs["csv_header"] = headers[j]
        data_vars[var] = xr.Variable(("time",), values[:, j].copy(), attrs=attrs)
    attrs = {
        "source_file": str(path),
        "format": "csv",
        "start_time": "",
        "file_status": "complete",
        "sample_rate": rate,
        "delimiter": sep,
        "decimal_separator": decimal,
        "header": int(headers is not None),
    }
    if not math.isfinite(rate):
        attrs["time_base"] = "non-uniform: the times of the file's time column"
    coords = _common.time_coordinates({"time": time})
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


__all__ = ["read_csv"]
