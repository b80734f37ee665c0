"""Regenerate ``hertz_golden.npz``: the full Hertz block model's outputs as made on main at e22e403,
BEFORE the hybrid block model was added (issue 13).

Golden output, labelled: it is the reference of ``tests/test_sim_hybrid.py::test_hertz_option_is_bit_identical_to_main``
(block_model="hertz" must reproduce these numbers bit for bit).  Do not regenerate it from a branch with the
hybrid model unless the Hertz model itself was changed on purpose (then say so in the commit).

    python tests/data/make_hertz_golden.py        # writes tests/data/hertz_golden.npz
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from amb_validate.model.params import load_params
from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.sim import simulate, simulate_batch
from amb_validate.sim.simulate import advance_states, pack_params

#: the cases: name -> (simulate keyword arguments)
CASES = {
    "physical": dict(t_end=0.01),
    "fixed_holes": dict(t_end=0.01, options={"holes_rotate": False}),
    "centred": dict(t_end=0.005, options={"initial_blocks": "centred"}),
    "pid": dict(t_end=0.004, options={"amb_force_law": "pid"}),
    "ramp": dict(t_end=0.004, speed_profile=SpeedProfile.ramp(11000.0, 12000.0, 0.0, 0.004)),
    "rkf45": dict(t_end=0.002, solver="rkf45"),
    "rk4": dict(t_end=0.001, solver="rk4", step=1e-6),
}


def hertz_options(extra: dict | None = None) -> dict:
    """The options of a case, with block_model="hertz" once that option exists (the golden file itself was
    made before it did)."""
    opts = dict(extra or {})
    from amb_validate.model.params import ModelOptions

    if "block_model" in ModelOptions.__dataclass_fields__:
        opts["block_model"] = "hertz"
    return opts


def run_cases() -> dict:
    params = load_params()
    out = {}
    for name, kw in CASES.items():
        kw = dict(kw)
        kw["options"] = hertz_options(kw.get("options"))
        res = simulate(params, outputs=("displacement", "block_position", "contact_force", "impacts"), progress=False,
                       **kw)
        out[f"{name}/displacement"] = res.displacement
        out[f"{name}/states"] = res.states[::5]
        out[f"{name}/impact_time"] = res.impact_time
        out[f"{name}/impact_block"] = res.impact_block
        out[f"{name}/steps"] = np.array([res.stats["steps"], res.stats["rejected_steps"]])
    # batch kernel (two identical members) and the Kalman filter's advance kernel
    p_hertz = params.replace(options=params.options.replace(**hertz_options()))
    batch = simulate_batch([p_hertz, p_hertz], rpm=12000.0, t_end=0.003, keep_states=True)
    out["batch/states"] = batch.states[:, ::5]
    res0 = simulate(p_hertz, t_end=0.001, progress=False)
    y = np.stack([res0.states[-1], res0.states[-1] * (1.0 + 1e-9)])
    y_adv = advance_states(y, pack_params(p_hertz, omega=p_hertz.speed), p_hertz, 0.001, 0.002)
    out["advance/states"] = y_adv
    return out


if __name__ == "__main__":
    target = Path(__file__).with_name("hertz_golden.npz")
    np.savez_compressed(target, **run_cases())
    print(f"wrote {target}", file=sys.stderr)
