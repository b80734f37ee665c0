"""Titles and legend labels that say a recording is synthetic (issue 26: every output made from a
synthetic recording says so), shared by the comparison figures (plot/compare.py, plot/views.py)."""

from __future__ import annotations

#: the legend label of each role of a comparison (plot/compare.py's STYLE uses them)
ROLE_LABELS = {"measured": "measured", "simulated": "simulated", "baseline_measured": "measured, no blocks",
               "baseline_simulated": "simulated, no blocks"}


def synthetic_roles(cmp) -> list:
    """The roles of a comparison whose recording is synthetic (``options["synthetic"]``), in display order."""
    said = (getattr(cmp, "options", None) or {}).get("synthetic") or {}
    return [r for r in ("measured", "baseline_measured", "simulated", "baseline_simulated") if r in said]


def role_label(cmp, role) -> str:
    """The legend label of a role: ``measured``, or ``synthetic measured`` for a synthetic recording."""
    label = ROLE_LABELS[role]
    return f"synthetic {label}" if role in synthetic_roles(cmp) else label


def suptitle(fig, cmp, text: str, **kwargs):
    """The figure's title, with a second line saying when its recordings are synthetic (issue 26: every
    output made from a synthetic recording says so)."""
    roles = synthetic_roles(cmp)
    if roles:
        names = "; ".join(ROLE_LABELS[r] for r in roles)
        text += (f"\nSYNTHETIC: {'the recordings' if len(roles) > 1 else 'the recording'} ({names}) made by the "
                 "rig emulator, not measured")
        make_room_for_title_line(fig, kwargs.get("fontsize"))
    return fig.suptitle(text, **kwargs)


def make_room_for_title_line(fig, fontsize=None) -> None:
    """Lower the axes' top by one line of the figure title (a second title line would run into them)."""
    from matplotlib import rcParams
    from matplotlib.font_manager import FontProperties

    size = FontProperties(size=fontsize or rcParams["figure.titlesize"]).get_size_in_points()
    fig.subplots_adjust(top=fig.subplotpars.top - 1.3 * size / 72.0 / fig.get_figheight())


__all__ = ["ROLE_LABELS", "synthetic_roles", "role_label", "suptitle", "make_room_for_title_line"]
