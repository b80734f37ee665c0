"""Atomic output files: written to a temporary file in the target folder, then ``os.replace``d, so a
reader never sees half a file and an interrupted run leaves no partial output (nor a temp file)."""

from __future__ import annotations

from amb_validate._atomic import output_dir, write_atomic, write_netcdf_atomic  # noqa: F401  (the one implementation)


__all__ = ["output_dir", "write_atomic", "write_netcdf_atomic"]
