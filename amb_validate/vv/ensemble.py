"""u_input: the uncertain model inputs propagated by a seeded Latin-hypercube ensemble on the sweep's
engines, and first-order sensitivity indices naming the input that dominates.

Sampling.  ``scipy.stats.qmc.LatinHypercube(d, seed=seed, optimization="random-cd")`` draws N points in
[0, 1)^d, one per stratum of every input, permuted to a low centred discrepancy (which also removes most
of the spurious correlation a random pairing of strata leaves between inputs: 32 points in 16
dimensions, largest |ρ| 0.48 → 0.19); each coordinate u is mapped through its distribution's inverse CDF (normal:
x₀ + σ Φ⁻¹(u); uniform: x₀ + a (2u − 1)).  The draws are made in the client before anything runs, so they
do not depend on the engine or the number of workers, and every member is one deterministic
simulation: serial and dask give the same numbers.  u_input of a quantity is the standard deviation of
the members' values (ddof = 1).

Indices.  The first-order index of input i is estimated by linear regression of the members' values on
the standardised inputs z = Φ⁻¹(u) (normal) or √3 (2u − 1) (uniform): S_i = β_i² / Var(y), β the
least-squares slopes (the standardised regression coefficients squared, exact for a model linear in its
independent inputs and a fair first-order estimate for the small spreads of a validation budget;
Saltelli et al., Global Sensitivity Analysis, 2008, sec. 1.2.5).  The inputs are independent but a
finite sample of them is not quite: the indices are taken as shares of the linear part,
S_i = R² β_i² / Σ_j β_j², so that they sum to R², the fraction of the variance the linear model explains.  With N
members and d inputs the slopes carry sampling noise of order 1/√(N − d − 1): the *dominant* input is
robust, small indices are not.  (SALib's estimators need their own sampling designs or hundreds of
points; a budget of 32 members uses the regression.)
"""

from __future__ import annotations

import math

import numpy as np

from amb_validate.errors import InputError

DEFAULT_MEMBERS = 32
DEFAULT_SEED = 0
#: fewest members of an ensemble: a standard deviation of fewer means little
MIN_MEMBERS = 4


def check_members(members) -> int:
    """``--members N`` as an int within :data:`MIN_MEMBERS` and the ``members`` limit."""
    from amb_validate.limits import check_size

    n = check_size("members", members, f"--members {members}")
    if n < MIN_MEMBERS or n != float(members):
        raise InputError(f"--members {members}: the ensemble needs a whole number of at least {MIN_MEMBERS} members")
    return n


def latin_hypercube(n_inputs: int, members: int, seed: int = DEFAULT_SEED) -> np.ndarray:
    """(members, n_inputs) points in (0, 1), one per stratum of each input (scipy.stats.qmc)."""
    from scipy.stats import qmc

    if n_inputs == 0:
        return np.zeros((members, 0))
    u = qmc.LatinHypercube(d=n_inputs, seed=np.random.default_rng(seed), optimization="random-cd").random(members)
    return np.clip(u, 1e-12, 1.0 - 1e-12)


def standardised(inputs, u: np.ndarray) -> np.ndarray:
    """The draws as unit-variance coordinates z (module docstring), for the regression."""
    from scipy.stats import norm

    z = np.empty_like(u)
    for j, inp in enumerate(inputs):
        z[:, j] = norm.ppf(u[:, j]) if inp.distribution == "normal" else math.sqrt(3.0) * (2.0 * u[:, j] - 1.0)
    return z


def member_values(inputs, nominal: dict, u: np.ndarray) -> list:
    """``[{name: value [SI]}]``: each member's values of the model inputs."""
    return [{inp.name: inp.value_at(u[i, j], nominal[inp.name]) for j, inp in enumerate(inputs)}
            for i in range(u.shape[0])]


def first_order_indices(z: np.ndarray, y: np.ndarray) -> dict:
    """S_i = R² β_i² / Σ_j β_j² from the regression of ``y`` on the standardised inputs ``z`` (module docstring).

    Returns ``{"indices": (d,) array or None, "r2": float or None}``: None when y does not vary or there
    are too few finite members for the slopes."""
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    z, y = np.asarray(z, dtype=float)[ok], y[ok]
    n, d = z.shape
    if d == 0 or n < d + 2:
        return {"indices": None, "r2": None}
    var = float(np.var(y, ddof=1))
    if not var > 0:
        return {"indices": None, "r2": None}
    a = np.column_stack([np.ones(n), z - z.mean(axis=0)])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    beta = coef[1:]
    fitted = a @ coef
    r2 = max(0.0, 1.0 - float(np.sum((y - fitted) ** 2)) / float(np.sum((y - y.mean()) ** 2)))
    total = float(np.sum(beta ** 2))
    if not total > 0:
        return {"indices": None, "r2": r2}
    return {"indices": r2 * beta ** 2 / total, "r2": r2}


def _member_task(params, settings, task) -> list:
    """A task of the engines (:func:`amb_validate.sweep.run_tasks`): ``task`` = [(member, Params.replace
    changes), ...] -> [(member, {"values": {(quantity, channel): value}} or {"error": text})].  A member
    the model refuses (unstable, touchdown, out of range) is recorded, never raised."""
    out, built = [], []
    for index, changes in task:
        try:
            built.append((index, params.replace(**changes) if changes else params))
        except Exception as exc:  # noqa: BLE001  one failed member must not lose the ensemble
            out.append((index, {"error": f"{type(exc).__name__}: {exc}"}))
    if built and getattr(settings, "batch", None) and hasattr(settings, "evaluate_many"):
        try:
            records = settings.evaluate_many(params, [p for _i, p in built])
            return sorted(out + [(i, r) for (i, _p), r in zip(built, records)], key=lambda r: r[0])
        except Exception:  # noqa: BLE001  e.g. one unstable member refuses the whole call: one by one
            pass
    for index, p in built:
        try:
            out.append((index, {"values": settings.evaluate(p)}))
        except Exception as exc:  # noqa: BLE001
            out.append((index, {"error": f"{type(exc).__name__}: {exc}"}))
    return sorted(out, key=lambda r: r[0])


def run_members(settings, params, changes: list, *, engine: str = "serial", scheduler: str | None = None,
                workers: int | None = None, client=None, per_task: int | None = None) -> list:
    """Every member's ``settings.evaluate(params.replace(**changes[i]))`` on the sweep's engines, in member
    order: a list of ``{"values": ...}`` or ``{"error": ...}``."""
    from amb_validate.sweep import run_tasks

    n = len(changes)
    if per_task is None:
        per_task = 4 if engine == "dask" else max(1, n)
    tasks = [[(i, changes[i]) for i in range(a, min(n, a + per_task))] for a in range(0, n, per_task)]
    results: list = [None] * n
    for task, result, error in run_tasks(_member_task, params, settings, tasks, engine=engine, scheduler=scheduler,
                                         workers=workers, client=client):
        if error is not None:
            for i, _c in task:
                results[i] = {"error": error}
            continue
        for i, record in result:
            results[i] = record
    return results


__all__ = ["latin_hypercube", "standardised", "member_values", "first_order_indices", "run_members",
           "check_members", "DEFAULT_MEMBERS", "DEFAULT_SEED", "MIN_MEMBERS"]
