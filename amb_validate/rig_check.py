"""``check_rig``: is the machine a rig file describes one the model can stand for?  (``amb-validate rig check``)

The rig file's probes and its ``[model]`` section (docs/rigs.md) give the machine; the model it runs is the
one every command builds (:func:`amb_validate.records.model_setup`).  One finding per check, each with a
level: ``ok``, ``note`` (worth knowing), ``warning`` (probably wrong, the model still runs) or
``impossible`` (no command can run it: the CLI exits 2).

1. **ranges**: every parameter inside its physical limits (else impossible), assumptions outside the
   paper's plausible ranges named (notes);
2. **closed loop**: the linearised rotor-bearing loop at the running speed has every pole in the left half
   plane (:func:`amb_validate.stability.loop.linear_loop`), else impossible: ``simulate`` refuses it too;
3. **sensor planes on the rotor**: the rig's probe planes exist in the model, and the sensor planes ±L_c
   lie within the rotor.  What m, J and J_z prove: the mass has ``∫z² dm = J − J_z/2``, so the rotor reaches
   at least ``z_min = sqrt((J − J_z/2)/m)`` from its centre, and a uniform rotor ``sqrt(3) z_min``.  Planes
   within z_min are on the rotor; beyond twice the uniform half length the rotor would need nearly all its
   mass near the centre (a warning to check L_c against the drawing);
4. **clearance larger than the sag**: the static sag at the bearing planes (eq. 5/6: under the law's
   stiffness at the running speed; PID laws: under the proportional action, before the integral centres the
   rotor) must be smaller than the touchdown clearance, else the rotor cannot lift off (impossible); the
   sag plus the 1X amplitude at the running speed beyond it is a warning (the orbit reaches the touchdown
   bearing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from amb_validate.errors import AmbValidateError

LEVELS = ("ok", "note", "warning", "impossible")


@dataclass
class RigCheck:
    """The findings of :func:`check_rig`: ``findings`` is a list of (level, check, text)."""

    rig: str
    findings: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)

    def add(self, level: str, check: str, text: str) -> None:
        if level not in LEVELS:
            raise ValueError(level)
        self.findings.append((level, check, text))

    @property
    def impossible(self) -> bool:
        """A finding makes the rig impossible to model (the CLI's exit 2)."""
        return any(level == "impossible" for level, _, _ in self.findings)

    def lines(self) -> list[str]:
        """One line per finding: ``LEVEL check: text``."""
        return [f"{level}: {check}: {text}" for level, check, text in self.findings]

    def to_dict(self) -> dict:
        return {"rig": self.rig, "impossible": self.impossible, "settings": self.settings,
                "findings": [{"level": lv, "check": c, "text": t} for lv, c, t in self.findings]}

    def __repr__(self) -> str:
        counts = {lv: sum(f[0] == lv for f in self.findings) for lv in LEVELS}
        return f"<RigCheck {self.rig}: " + ", ".join(f"{n} {lv}" for lv, n in counts.items() if n) + ">"


def check_rig(rig, *, params=None, model_options=None, blocks=None, rpm=None,
              allow_outside_ranges: bool = False) -> RigCheck:
    """Check the machine of a rig file (module docstring).

    Parameters
    ----------
    rig : rig file or Rig
    params, model_options, blocks, rpm, allow_outside_ranges : flags over the rig file's ``[model]``
        (:func:`amb_validate.records.model_setup`)

    Returns
    -------
    RigCheck
    """
    from amb_validate.calibration import Rig, load_rig
    from amb_validate.model.params import outside_ranges
    from amb_validate.records import model_setup

    r = rig if isinstance(rig, Rig) else load_rig(rig)
    out = RigCheck(rig=r.path or r.label)
    try:
        setup = model_setup(None, rig=r, params=params, model_options=model_options, blocks=blocks, rpm=rpm,
                            allow_outside_ranges=allow_outside_ranges, default_blocks=False, with_speed=True,
                            purpose="model")
    except AmbValidateError as exc:  # a parameter outside its physical limits, a broken parameter file
        out.add("impossible", "ranges", " ".join(str(exc).split()))
        return out
    p = setup.params
    out.settings = setup.sources
    for note in setup.notes:
        out.add("note", "model", note.split(": ", 1)[1] if note.startswith("model: ") else note)
    beyond = outside_ranges(p) if p.allow_outside_ranges else []
    if beyond:
        for line in beyond:
            out.add("warning", "ranges", f"{line} (allowed by --allow-outside-ranges)")
    else:
        out.add("ok", "ranges", "every parameter inside its physical limits")
    _check_loop(out, p, setup.blocks)
    _check_planes(out, p, r)
    _check_clearance(out, p)
    return out


def _check_loop(out: RigCheck, p, blocks: bool) -> None:
    from amb_validate.stability.loop import linear_loop

    rpm = p.speed * 30.0 / math.pi
    law = p.options.amb_force_law
    try:
        loop = linear_loop(p, p.speed, blocks="pinned" if blocks else "none")
    except AmbValidateError as exc:  # pid_nonlinear: the weight needs more than the current limit
        out.add("impossible", "closed loop", " ".join(str(exc).split()))
        return
    poles = loop.poles()
    worst = poles[int(np.argmax(poles.real))]
    zeta = -worst.real / max(abs(worst), 1e-300)
    what = f"law {law}, blocks {'pinned (added mass)' if blocks else 'none'}, {rpm:.6g} r/min"
    if worst.real < 0:
        out.add("ok", "closed loop", f"stable at the running speed ({what}; least damped pole "
                f"{abs(worst.imag) / (2 * math.pi):.4g} Hz, damping ratio {zeta:.3g})")
    else:
        out.add("impossible", "closed loop", f"UNSTABLE at the running speed ({what}): pole {worst.real:.4g} "
                f"{worst.imag:+.4g}j 1/s; simulate refuses such a model (check the gains, the law, the mass)")


def _check_planes(out: RigCheck, p, rig) -> None:
    rotor = p.rotor
    planes = rig.planes
    if len(planes) < 2:
        out.add("note", "sensor planes", f"the rig has probes in the {', '.join(planes)} plane only: the model's "
                "other sensor plane is not measured")
    spread = rotor.transverse_moment - 0.5 * rotor.polar_moment  # = ∫ z² dm
    z_min = math.sqrt(max(spread, 0.0) / rotor.mass)
    uniform = math.sqrt(3.0) * z_min
    lc = rotor.sensor_half_span
    where = (f"sensor planes at ±{lc * 1e3:.4g} mm; a rotor of {rotor.mass:g} kg with J = {rotor.transverse_moment:.4g} "
             f"kg m² reaches at least ±{z_min * 1e3:.4g} mm (a uniform one ±{uniform * 1e3:.4g} mm)")
    if lc <= uniform:
        out.add("ok", "sensor planes", f"on the rotor: {where}")
    elif lc <= 2.0 * uniform:
        out.add("note", "sensor planes", f"beyond the uniform rotor's ends: {where}; on the rotor if its ends "
                "are lighter than its middle")
    else:
        out.add("warning", "sensor planes", f"far beyond the uniform rotor's ends: {where}; such a rotor would "
                "need nearly all its mass at the centre: check assumed.sensor_half_span against the drawing")


def bearing_sag(p) -> np.ndarray:
    """Static sag at the bearing planes [left x, left y, right x, right y] [m] under the law's static
    stiffness at ``p.speed``; PID laws: under the proportional action alone (the rotor lifting off, before
    the integral action centres it)."""
    from amb_validate.model import amb as amb_eq
    from amb_validate.model import frequency_response as fr
    from amb_validate.model.rotor import force_matrix, gravity_force, planes_from_centre, sensing_half_span

    rotor, amb = p.rotor, p.amb
    if p.options.amb_force_law in ("pid", "pid_nonlinear"):
        a = force_matrix(rotor.bearing_half_span)
        t_a = planes_from_centre(rotor.bearing_half_span)
        t_s = planes_from_centre(sensing_half_span(p))
        gain = amb_eq.control_gain(amb) * amb_eq.current_stiffness(amb) * amb.kp
        h0 = a @ (amb_eq.displacement_stiffness(amb) * t_a - gain * t_s)
    else:
        h0 = fr.bearing_transfer(p, p.speed, 0.0).real
    q = np.linalg.solve(-h0, gravity_force(rotor))
    return planes_from_centre(rotor.bearing_half_span) @ q


def _check_clearance(out: RigCheck, p) -> None:
    from amb_validate.model import frequency_response as fr

    clearance = p.rotor.backup_clearance
    if clearance <= 0:
        out.add("note", "clearance", "no touchdown clearance (backup_clearance 0: the touchdown check is off)")
        return
    sag = bearing_sag(p)
    radial = np.hypot(sag[0::2], sag[1::2])
    worst = float(np.max(radial))
    how = ("under the proportional action, before the integral centres the rotor"
           if p.options.amb_force_law in ("pid", "pid_nonlinear") else f"under the {p.options.amb_force_law} stiffness")
    text = f"static sag {worst * 1e6:.4g} µm at the bearings ({how}), touchdown clearance {clearance * 1e6:.4g} µm"
    if worst >= clearance:
        out.add("impossible", "clearance", f"{text}: the rotor cannot lift off its touchdown bearings")
        return
    try:
        orbit = float(np.max(np.abs(fr.unbalance_response(p))))
    except (AmbValidateError, np.linalg.LinAlgError):
        orbit = math.nan
    if math.isfinite(orbit) and worst + orbit >= clearance:
        out.add("warning", "clearance", f"{text}; with the 1X amplitude {orbit * 1e6:.4g} µm at the running speed "
                "the orbit reaches the touchdown bearing")
    else:
        extra = f" (1X amplitude {orbit * 1e6:.4g} µm at the running speed)" if math.isfinite(orbit) else ""
        out.add("ok", "clearance", f"{text}: larger than the sag{extra}")


__all__ = ["check_rig", "RigCheck", "bearing_sag", "LEVELS"]
