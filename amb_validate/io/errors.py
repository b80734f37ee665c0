"""Input errors specific to reading recordings (all :class:`~amb_validate.errors.InputError` subclasses).

They live here rather than in :mod:`amb_validate.errors` because only the readers raise them; the
general types (``FormatError``, ``ScalingError``, ``ChannelError``) come from there.
"""

from __future__ import annotations

from amb_validate.errors import FormatError, InputError


class MissingFileError(InputError, FileNotFoundError):
    """The path does not exist."""


class NotAFileError(InputError, IsADirectoryError):
    """The path is a directory (or another non-regular file)."""


class EmptyFileError(FormatError):
    """The file has zero bytes."""


class LfsPointerError(FormatError):
    """The file is a Git-LFS pointer, not the recording itself (run ``git lfs pull``)."""


class TdmsIndexFileError(FormatError):
    """A ``.tdms_index`` file was given instead of the ``.tdms`` data file."""


class UnknownFormatError(FormatError):
    """The content matches none of the formats we read."""


__all__ = [
    "MissingFileError",
    "NotAFileError",
    "EmptyFileError",
    "LfsPointerError",
    "TdmsIndexFileError",
    "UnknownFormatError",
]
