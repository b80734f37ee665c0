"""model layer (see DESIGN.md): the paper's equations in plain numpy, and closed-form references.

- ``params``: parameters (the bundled ``paper.toml`` beside it, or any TOML file) and the named readings of the paper (``ModelOptions``)
- ``amb``: eqs. 1–6 (magnet stiffnesses, PID transfer, K(ω), C(ω), K_d(ω), forces)
- ``rotor``: eqs. 7–20 (M, G, A/S, D and T = D⁻¹, external force)
- ``contact``: eqs. 21–24 (holes, penetration, Hertz force, F_s), the state layout and initial state,
  a one-DOF impact reference
- ``frequency_response``: closed-form linear solutions without blocks (unbalance response, sag, eigenvalues)
- ``reference``: the whole model as one numpy right-hand side, and a DOP853 solve — the simulator's referee
"""

from amb_validate.model.params import ModelOptions, Params, load_params

__all__ = ["load_params", "Params", "ModelOptions", "initial_state", "state_layout"]


def __getattr__(name):
    """``initial_state`` and ``state_layout`` on first use: ``contact`` imports scipy (~1 s), which loading
    or refusing a parameter file does not need (bad input is refused in well under a second)."""
    if name in ("initial_state", "state_layout"):
        from amb_validate.model import contact

        return getattr(contact, name)
    raise AttributeError(f"module 'amb_validate.model' has no attribute {name!r}")
