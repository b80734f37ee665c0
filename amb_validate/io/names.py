"""Channel names: netCDF-safe variable names for the file's channel names, and lookup by either.

A recording's channels keep the names the file gives them (TDMS ``"<group>/<channel>"``, the LVM header's
names, a CSV header's names) in the variable attribute ``original_name``; the Dataset variables are named
with :func:`variable_name`, which netCDF accepts, so that ``read(path).to_netcdf(...)`` works::

    "Displacement/left_x"   ->  "Displacement.left_x"
    "Layer Data/First  Channel"  ->  "Layer Data.First  Channel"
    "Dev1/ai0"              ->  "Dev1.ai0"
    "#1 probe"              ->  "_#1 probe"

The rule, applied in this order:

1. Unicode NFC normalisation (netCDF stores names in NFC);
2. every ``/`` becomes ``.`` (netCDF forbids ``/``, the HDF5 group separator);
3. every non-printable character (control characters, tab, line breaks) becomes ``_``;
4. leading and trailing white space is removed (netCDF forbids it);
5. an empty name becomes ``channel``; a name starting with an ASCII character other than a letter, digit
   or ``_`` gets a leading ``_`` (netCDF's rule for the first character);
6. a name equal to a dimension name the readers use (``time``, ``time_1``, ..., ``index``, ``index_1``, ...)
   gets the suffix ``_channel``;
7. repeats within one file get ``_1``, ``_2``, ... in file order (:func:`variable_names`).

Rig files and user code may keep naming channels as the file does: :func:`find_channel` accepts the
original name, the variable name, or the original name's safe form, and :func:`with_original_names`
gives a view of the Dataset under the file's (or a rig file's) names (in memory only: names with ``/``
cannot be saved).
"""

from __future__ import annotations

import re
import unicodedata
from collections import Counter
from collections.abc import Iterable, Sequence

from amb_validate.errors import ChannelError
from amb_validate.io._common import make_unique

#: the variable attribute holding the channel's name in the file
ORIGINAL_NAME = "original_name"

_DIMENSION_NAMES = re.compile(r"^(time|index)(_\d+)?$")


def variable_name(original: str) -> str:
    """The netCDF-safe variable name of a channel called ``original`` in its file (module docstring)."""
    text = unicodedata.normalize("NFC", str(original)).replace("/", ".")
    text = "".join(ch if ch.isprintable() else "_" for ch in text).strip()
    if not text:
        return "channel"
    first = text[0]
    if first.isascii() and not (first.isalnum() or first == "_"):
        text = "_" + text
    if _DIMENSION_NAMES.match(text):
        text += "_channel"
    return text


def variable_names(originals: Sequence[str]) -> list[str]:
    """:func:`variable_name` of every name, repeats made unique with ``_1``, ``_2``, ... (file order)."""
    return make_unique([variable_name(original) for original in originals])


def original_names(ds) -> dict[str, str]:
    """``{variable name: name in the file}`` of the Dataset's data variables (the variable's own name when
    it has no ``original_name``)."""
    return {str(v): str(ds[v].attrs.get(ORIGINAL_NAME, v)) for v in ds.data_vars}


def find_channel(ds, name: str) -> str:
    """The variable name of channel ``name``, given as the file names it (``"Displacement/left_x"``), as the
    variable name (``"Displacement.left_x"``) or as the original name's safe form (tried in this order).

    Raises
    ------
    ChannelError  naming the file and the channels it has (by their names in the file)
    """
    found = _lookup(ds, name)
    if found is None:
        source = ds.attrs.get("source_file", "<dataset>")
        present = ", ".join(repr(n) for n in original_names(ds).values()) or "none"
        raise ChannelError(f"{source}: no channel {name!r}; channels: {present}")
    return found


def _lookup(ds, name: str) -> str | None:
    """The file's name first (a rig file names channels as the file does), then the variable name."""
    by_original = [v for v, o in original_names(ds).items() if o == name]
    if len(by_original) == 1:
        return by_original[0]
    if name in ds.data_vars:
        return name
    safe = variable_name(name)
    return safe if safe in ds.data_vars else None


def with_original_names(ds, preferred: Iterable[str] = ()):
    """A view of ``ds`` (no data copied; lazy variables stay lazy) whose data variables carry the names
    their file gives them (``original_name``); a channel named in ``preferred`` (in any form
    :func:`find_channel` accepts) carries that name instead.

    For code that names channels as the file or a rig file does (``"Displacement/left_x"``): with
    ``preferred = rig.channels`` every rig channel is found under the rig's own name.  Names with ``/``
    cannot be written to netCDF: save ``ds`` itself, not the view.
    """
    target = original_names(ds)
    for name in preferred:
        var = _lookup(ds, name)
        if var is not None:
            target[var] = name
    counts = Counter(target.values())
    mapping = {v: n for v, n in target.items() if n != v and counts[n] == 1 and n not in ds.coords}
    while True:  # never two variables under one name: a rename onto a name that stays is dropped
        unchanged = set(target) - set(mapping)
        clashing = [v for v, n in mapping.items() if n in unchanged]
        if not clashing:
            break
        for v in clashing:
            del mapping[v]
    return ds.rename_vars(mapping) if mapping else ds


__all__ = ["ORIGINAL_NAME", "variable_name", "variable_names", "original_names", "find_channel",
           "with_original_names"]
