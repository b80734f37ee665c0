"""Header-less CSV / spreadsheet exports: the user gives the sample rate and the channel names."""

from __future__ import annotations

import math

import numpy as np

from amb_validate.errors import DataQualityWarning, FormatError, InputError
from amb_validate.io import _common
from amb_validate.io._files import checked_file, head, reject_non_recordings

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


def read_csv(path, *, sample_rate, channels, delimiter=None, decimal=".", skip_rows=0, units="V"):
    """Read a header-less CSV/text export: one column per channel, one row per sample.

    Parameters
    ----------
    path : str or os.PathLike
        The text file.
    sample_rate : float
        Sample rate [Hz] (the file has no time column we trust).
    channels : sequence of str
        One name per column.
    delimiter : str, optional
        Column separator; guessed from the first data row when omitted (``,`` ``;`` tab space).
    decimal : str
        Decimal separator, ``"."`` or ``","``.
    skip_rows : int
        Lines to skip at the top (e.g. a header written by a spreadsheet).
    units : str or sequence of str
        Unit of every channel, or one per channel (stored in ``units``).

    Raises
    ------
    InputError
        Bad sample rate, channel names or units; FormatError for a column count that differs from
        ``len(channels)`` or a non-numeric cell (the message names the line and column).
    """
    path = checked_file(path)
    reject_non_recordings(path, head(path))
    channels = _check_channels(path, channels)
    rate = _check_rate(path, sample_rate)
    unit_list = _check_units(path, units, len(channels))
    if decimal not in (".", ","):
        raise InputError(f"{path}: decimal must be '.' or ',', not {decimal!r}")
    if not isinstance(skip_rows, int) or skip_rows < 0:
        raise InputError(f"{path}: skip_rows must be a non-negative integer, not {skip_rows!r}")
    if delimiter is not None and delimiter == decimal:
        raise InputError(f"{path}: delimiter and decimal separator are both {decimal!r}")

    lines = _decode(path.read_bytes()).splitlines()[skip_rows:]
    rows = [(skip_rows + i + 1, line) for i, line in enumerate(lines) if line.strip()]
    if not rows:
        raise FormatError(f"{path}: no data rows (after skipping {skip_rows} lines)")
    sep = delimiter if delimiter is not None else _guess_delimiter(path, rows[0][1], decimal)
    values = _parse(path, rows, sep, decimal, len(channels))
    n_nan = int(np.isnan(values).sum())
    if n_nan:
        _common.warn(f"{path}: {n_nan} empty or NaN cells read as NaN", DataQualityWarning)
    return _to_dataset(path, values, channels, unit_list, rate, sep, decimal)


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


def _to_dataset(path, values, channels, units, rate, sep, decimal):
    import xarray as xr

    n = values.shape[0]
    time = _common.time_axis(n, 1.0 / rate)
    data_vars = {
        name: xr.Variable(("time",), values[:, j].copy(), attrs={"units": units[j], "sample_rate": rate})
        for j, name in enumerate(channels)
    }
    attrs = {
        "source_file": str(path),
        "format": "csv",
        "start_time": "",
        "file_status": "complete",
        "sample_rate": rate,
        "delimiter": sep,
        "decimal_separator": decimal,
    }
    coords = _common.time_coordinates({"time": time})
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


__all__ = ["read_csv"]
