"""What a synthetic recording says about itself, in the one wording every output uses.

A recording made by the rig emulator (``amb-validate synth``) carries the file property ``synthetic =
"yes: made by amb_validate rig emulator ..."``; readers copy it to ``attrs["synthetic"]``.  Every output
made from such a recording says so (issue 26): the text tables (``SYNTHETIC, not a measurement: ...``),
the JSON documents (key ``synthetic``), the figures' titles and the HTML reports' banner."""

from __future__ import annotations

#: the first words of the line a text output gives a synthetic recording
LINE_PREFIX = "SYNTHETIC, not a measurement"


def synthetic_text(value) -> str | None:
    """How a synthetic recording was made (its ``synthetic`` property after ``yes:``), or None when the
    value (a property, or a Dataset's / dict's ``attrs``) does not say ``yes``."""
    if hasattr(value, "attrs"):
        value = value.attrs.get("synthetic")
    elif isinstance(value, dict):
        value = value.get("synthetic")
    text = "" if value is None else str(value)
    if not text.lower().startswith("yes"):
        return None
    return text[3:].lstrip(": ").strip() or "made by the rig emulator"


def synthetic_line(value) -> str | None:
    """``SYNTHETIC, not a measurement: <how it was made>`` for a synthetic recording, else None."""
    text = synthetic_text(value)
    return None if text is None else f"{LINE_PREFIX}: {text}"


__all__ = ["synthetic_text", "synthetic_line", "LINE_PREFIX"]
