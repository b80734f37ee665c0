"""Start-up: what a call compiles (issue 13: "compile only what a call uses; no duplicate specialisations").

Reference: the contract in docs/performance.md ("What a call compiles"): every way of calling
``simulate``, ``simulate_batch`` and ``advance_states`` below reaches the kernels with one set of dtypes
and array layouts, so each kernel holds exactly one specialisation; ``simulate_batch`` runs on the same
compiled single-run kernel as ``simulate`` (no parallel driver compiled for it), and kernels of solvers
not asked for (RKF45, RK4) are not compiled.  Counted in a fresh process (numba's dispatchers keep what
this test session compiled), from numba's own ``Dispatcher.signatures``.  The mutants it catches: a caller
passing an int where the kernels get floats, a non-contiguous or read-only array, a simulate_batch back on
the prange driver, an eager compile of every solver, a callee typed once with a literal argument and once
without (``side = 0`` in a root finder: Literal[int](0) and int64, two compiles).  The process starts
with an empty numba cache, so that callees are counted too (about 25 s of compiling).

No timing here: the start-up time itself is measured in benchmarks/bench_sim.py (section 3).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

#: one process: the call sequence whose specialisations are counted; prints the counts as JSON
SEQUENCE = """
import json
import numpy as np
from amb_validate.model.contact import initial_state
from amb_validate.model.params import load_params
from amb_validate.model.speed_profile import SpeedProfile
from amb_validate.sim import advance_states, pack_params, simulate, simulate_batch
from amb_validate.sim._jit_cache import compiled_signatures

p = load_params()
r = simulate(p, t_end=0.002, progress=False)                                   # the CLI's plain run
simulate(p, t_out=[0.0, 0.001, 0.002], y0=list(r.states[0]), progress=False)   # lists from a user
simulate(p, rpm=11000, t_end=0.002, blocks=False, events=False, progress=False)
simulate(p, speed_profile=SpeedProfile.ramp(11000, 12000, 0.0, 0.002), t_end=0.002, progress=False)
simulate_batch([p, p.replace(rotor__unbalance_eccentricity=4e-6)], t_end=0.002)
packed = np.stack([pack_params(p, omega=p.speed)] * 3)
y0 = np.asfortranarray(np.stack([initial_state(p, omega=p.speed)] * 3))       # not C-contiguous
t_ro = np.arange(5) * 5e-4
t_ro.flags.writeable = False                                                   # read-only inputs
simulate_batch(np.broadcast_to(packed[0], (2, packed.shape[1])), base=p, y0=y0[:2], t_out=t_ro, keep_states=True)
simulate(p, t_out=t_ro, progress=False)
advance_states(r.states[-2:], pack_params(p, omega=p.speed), p, 0.002, 0.0025)
advance_states(r.states[0], packed[0], p, 0, 1e-3)                             # int t0, one state
print(json.dumps(compiled_signatures()))
"""

#: kernels the sequence must not compile: other solvers, and the prange drivers simulate_batch replaced
NOT_USED = ("integrate_batch", "integrate_one", "integrate_rkf45", "integrate_rkf45_batch", "integrate_rk4",
            "integrate_rk4_batch", "outputs_from_states", "rhs_once")


def _compiled_by_sequence(cache_dir) -> dict:
    env = dict(os.environ)
    env.pop("NUMBA_DISABLE_JIT", None)  # the JIT itself is under test
    # an empty cache: loaded from a filled one, only the kernels called from Python are counted (their
    # callees come inside their cached code), so a callee compiled twice would go unseen
    env["NUMBA_CACHE_DIR"] = str(cache_dir)
    out = subprocess.run([sys.executable, "-c", SEQUENCE], capture_output=True, text=True, env=env, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_one_specialisation_per_kernel_and_nothing_unused_compiled(tmp_path):
    counts = _compiled_by_sequence(tmp_path)
    assert counts.get("integrate_core") == 1, counts  # the one integrator every run above uses
    assert counts.get("advance_batch") == 1, counts  # the Kalman predict's driver
    duplicated = {name: n for name, n in counts.items() if n > 1}
    assert not duplicated, f"kernels with more than one specialisation: {duplicated}"
    compiled_unused = sorted(set(NOT_USED) & set(counts))
    assert not compiled_unused, f"compiled without being used: {compiled_unused}"
