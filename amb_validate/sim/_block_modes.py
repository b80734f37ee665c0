"""The hybrid block model's mode switching: capture criterion, projection onto the wall (momentum-conserving),
release location, modes of a state without known modes (see "Hybrid block model" in
:mod:`amb_validate.sim.kernels` and docs/model_equations.md).
"""

from __future__ import annotations

import math

import numpy as np
from amb_validate.sim._jit_cache import njit

from amb_validate.sim._layout import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._rhs import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._tableaux import *  # noqa: F403 (the kernels share their constants and callees)

# ---------------------------------------------------------------------------------------------------
# Hybrid block model: capture test, projection onto the wall, release location, modes of a start state
# ---------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _hole_motion(t, p, opts):
    """(rate, cos φ_h, sin φ_h, rate') of the holes at t: the shaft's with ``holes_rotate``, else at rest."""
    if opts[O_HOLES_ROTATE] == 0:
        return 0.0, 1.0, 0.0, 0.0
    om, omdot, phi = shaft_motion(t, p, opts[O_NBLOCKS])
    return om, math.cos(phi), math.sin(phi), omdot


@njit(cache=True, error_model="numpy")
def quasi_static_penetration(p, fn):
    """δ_s = (F_n/K_s)^(9/10) [m] of a normal force F_n [N] (0 for F_n ≤ 0)."""
    if not fn > 0.0:
        return 0.0
    return math.exp(QUASI_STATIC_EXPONENT * math.log(fn / p[P_KS]))


@njit(cache=True, error_model="numpy")
def capture_amplitude(t, y, p, opts, work, k, acc0, acc1, acc2, acc3):
    """(A, δ_s, F_c) of block k: the amplitude A = sqrt((δ − δ_s)² + (ṙ/Ω_c)²) [m] of its linearised
    contact oscillation about the quasi-static penetration δ_s [m] of its constraint force F_c [N] (with the
    rotor accelerations acc [SI] given), Ω_c² = (10/9) K_s δ_s^(1/9)/m_s.  A = ∞ when it is not in contact
    or F_c ≤ 0 (nothing presses it on the wall)."""
    nb = opts[O_NBLOCKS]
    rate, ch, sh, psidd = _hole_motion(t, p, opts)
    dx, dy, r, rdot = _gap_geometry(y, p, opts, work, k, rate, ch, sh)
    delta = r - p[P_CL]
    if not delta > 0.0:
        return np.inf, 0.0, 0.0
    z = -p[P_LS] if k < nb // 2 else p[P_LS]
    rp = p[P_RP]
    ca = work[2 * nb + 5 + k] * ch - work[3 * nb + 5 + k] * sh
    sa = work[3 * nb + 5 + k] * ch + work[2 * nb + 5 + k] * sh
    nx = dx / r
    ny = dy / r
    iv = 8 + 2 * nb + 2 * k
    vt = (y[iv + 1] - (y[5] - z * y[6] + rp * rate * ca)) * nx - (y[iv] - (y[4] + z * y[7] - rp * rate * sa)) * ny
    ck = vt * vt / r + rp * (rate * rate * (ca * nx + sa * ny) + psidd * (sa * nx - ca * ny))
    if opts[O_BLOCK_GRAVITY] != 0:
        ck += p[P_GX] * nx + p[P_GY] * ny
    fc = p[P_MS] * (ck - (nx * (acc0 + z * acc3) + ny * (acc1 - z * acc2)))
    if not fc > 0.0:
        return np.inf, 0.0, fc
    ds = quasi_static_penetration(p, fc)
    om2 = HERTZ_EXPONENT * fc / (p[P_MS] * ds)  # (10/9) K_s δ_s^(1/9) / m_s, as K_s δ_s^(10/9) = F_c
    return math.sqrt((delta - ds) ** 2 + rdot * rdot / om2), ds, fc


@njit(cache=True, error_model="numpy")
def _onto_wall(y, p, opts, work, k, rate, ch, sh, radius, r_ref):
    """Move block k to ``radius`` [m] from its hole centre along its present direction n (holes turned
    by (ch, sh) at ``rate``), keeping its angular momentum about the hole centre for a move from ``r_ref``
    (> 0; 0.0: from its present radius r; no default, so that every call site compiles one specialisation): its velocity along the wall relative to the hole, v_t, is
    scaled by r_ref/radius (the normal force is central: a radial move of a block on a frictionless wall
    leaves m r v_t unchanged; keeping v_t instead drops the Coriolis term 2 ṙ ψ̇ of the moving
    penetration, docs/model_equations.md).  A pinned block's r_ref is where the integrated equations
    carried its constraint (r + ṙ h from the step start): the rest of the move, the step's uncontrolled
    normal error, is not a motion of the block and leaves v_t alone.  Returns (n_x, n_y, u_r, z): u_r its
    radial velocity relative to the hole."""
    nb = opts[O_NBLOCKS]
    z = -p[P_LS] if k < nb // 2 else p[P_LS]
    rp = p[P_RP]
    ca = work[2 * nb + 5 + k] * ch - work[3 * nb + 5 + k] * sh
    sa = work[3 * nb + 5 + k] * ch + work[2 * nb + 5 + k] * sh
    hx = y[0] + z * y[3] + rp * ca
    hy = y[1] - z * y[2] + rp * sa
    ib = 8 + 2 * k
    iv = 8 + 2 * nb + 2 * k
    dx = y[ib] - hx
    dy = y[ib + 1] - hy
    r = math.sqrt(dx * dx + dy * dy)
    nx = dx / r
    ny = dy / r
    y[ib] = hx + radius * nx
    y[ib + 1] = hy + radius * ny
    ux = y[iv] - (y[4] + z * y[7] - rp * rate * sa)
    uy = y[iv + 1] - (y[5] - z * y[6] + rp * rate * ca)
    dvt = (uy * nx - ux * ny) * ((r_ref if r_ref > 0.0 else r) / radius - 1.0)
    y[iv] -= dvt * ny
    y[iv + 1] += dvt * nx
    return nx, ny, ux * nx + uy * ny, z


@njit(cache=True, error_model="numpy")
def _project_block(t, y, p, opts, work, k, radius, rdot, r_ref):
    """Put block k at ``radius`` [m] from its hole centre along its present direction, with the radial
    velocity ``rdot`` [m/s] relative to the hole (the pinned constraint r = cl + δ_s, ṙ = dδ_s/dt; 0 for a
    capture or a release), its angular momentum about the hole centre kept for the move from ``r_ref``
    (:func:`_onto_wall`).

    The radial relative velocity u_r − ṙ is removed by an impulse J n between block and rotor (a perfectly
    plastic micro-impact at the block plane, J = (u_r − ṙ) / (1/m_s + 1/m_r + z²/J_t)): the normal
    impulse conserves the linear and angular momentum of rotor + blocks (the position is moved for the
    block alone, by the drift; the tangential rescaling changes the block's momentum by m_s v_t Δr/r, of
    order δ_s/cl of it, and does not accumulate: it is undone when the penetration returns)."""
    rate, ch, sh, _psidd = _hole_motion(t, p, opts)
    nx, ny, ur, z = _onto_wall(y, p, opts, work, k, rate, ch, sh, radius, r_ref)
    ur -= rdot
    iv = 8 + 2 * opts[O_NBLOCKS] + 2 * k
    ms = p[P_MS]
    if opts[O_ROTOR_FIXED] != 0:
        jn = ur * ms  # a fixed wall takes any impulse
    else:
        jn = ur / (1.0 / ms + 1.0 / p[P_MR] + z * z / p[P_J])
    y[iv] -= jn / ms * nx
    y[iv + 1] -= jn / ms * ny
    if opts[O_ROTOR_FIXED] == 0:
        # the wall (rotor) takes +J n at z: generalised impulse (n_x, n_y, −z n_y, z n_x) J, times react
        react = 1.0 if opts[O_REACTION] == 0 else -1.0
        y[4] += react * jn * nx / p[P_MR]
        y[5] += react * jn * ny / p[P_MR]
        y[6] += react * jn * (-z * ny) / p[P_J]
        y[7] += react * jn * (z * nx) / p[P_J]


@njit(cache=True, error_model="numpy")
def _project_samples(t, y, p, opts, work, pinned, radius, rdot, dt):
    """Output sample y at t, ``dt`` [s] after its step's start: the blocks with ``pinned[k]`` moved onto
    r = radius[k] + rdot[k]·dt with ṙ = rdot[k] (their constraint at the step start, carried on at its
    rate as the integrated equations do; the block alone: a sample, not the integrated state, whose
    momentum the interpolant conserves up to the drift; the hole angle computed once for all)."""
    nb = opts[O_NBLOCKS]
    rate, ch, sh, _psidd = _hole_motion(t, p, opts)
    for k in range(nb):
        if not pinned[k]:
            continue
        nx, ny, ur, _z = _onto_wall(y, p, opts, work, k, rate, ch, sh, radius[k] + rdot[k] * dt, 0.0)
        iv = 8 + 2 * nb + 2 * k
        y[iv] -= (ur - rdot[k]) * nx
        y[iv + 1] -= (ur - rdot[k]) * ny


@njit(cache=True, error_model="numpy")
def _step_start_radii(t, y, p, opts, work, pinned, h, r_exp, rates):
    """Of the blocks with ``pinned[k]`` in the step-start state y at t (0 for the others): r + ṙ·h [m] into
    ``r_exp``, where the integrated equations (r̈ = 0) carry a pinned block's radius over a step h [s] (the
    projection's reference), and ṙ [m/s] relative to the hole centre into ``rates`` (the radial rate of
    the step's output samples)."""
    rate, ch, sh, _psidd = _hole_motion(t, p, opts)
    for k in range(opts[O_NBLOCKS]):
        r_exp[k] = 0.0
        rates[k] = 0.0
        if pinned[k]:
            _dx, _dy, r, rdot = _gap_geometry(y, p, opts, work, k, rate, ch, sh)
            r_exp[k] = r + rdot * h
            rates[k] = rdot



@njit(cache=True, error_model="numpy")
def _restore_block(y, ybak, nb, k):
    """Block k's position and velocity back from ``ybak`` (a capture undone: it stays free where it was)."""
    for i in range(2):
        y[8 + 2 * k + i] = ybak[8 + 2 * k + i]
        y[8 + 2 * nb + 2 * k + i] = ybak[8 + 2 * nb + 2 * k + i]


@njit(cache=True, error_model="numpy")
def _derive_modes(t, y, p, opts, f, work, project):
    """Block modes of a state whose modes are not known (a run's start, a Kalman sigma point, a stored
    sample): every block free, then pinned where the capture criterion holds (A ≤ CAPTURE_KAPPA·δ_s with
    F_c > 0, rotor accelerations of the all-free right-hand side); pinned blocks are projected onto their
    wall when ``project``; a newly pinned block whose constraint force is not positive is freed again.
    Leaves f = rhs(t, y) with the final modes (work filled).  Returns the number of pinned blocks."""
    nb = opts[O_NBLOCKS]
    imode = mode_index(nb)
    for k in range(nb):
        work[imode + k] = 0.0
    rhs(t, y, p, opts, f, work)
    ybak = y.copy()
    npin = 0
    for k in range(nb):
        amp, ds, _fc = capture_amplitude(t, ybak, p, opts, work, k, f[4], f[5], f[6], f[7])
        if amp <= CAPTURE_KAPPA * ds:
            work[imode + k] = 1.0
            npin += 1
            if project:
                _project_block(t, y, p, opts, work, k, p[P_CL] + ds, 0.0, 0.0)
    if npin == 0:
        return 0
    rhs(t, y, p, opts, f, work)
    freed = 0
    for k in range(nb):
        if work[imode + k] != 0.0 and not work[nb + k] > 0.0:
            work[imode + k] = 0.0
            _restore_block(y, ybak, nb, k)
            freed += 1
    if freed > 0:
        rhs(t, y, p, opts, f, work)
    return npin - freed


@njit(cache=True, error_model="numpy")
def _locate_release(rc, n, t, h, p, opts, work, k, fa, fb, ytmp, ftmp, stats):
    """Zero of the constraint force F_n of pinned block k on the dense interpolant in [0, 1] (θ units),
    F_n(0) > 0 ≥ F_n(1) (fa = −F_n(0) < 0 ≤ fb = −F_n(1)); Illinois regula falsi on −F_n, each value a
    right-hand side at the interpolated state.  Returns (θ_root, θ_right) as :func:`_locate_onset`."""
    nb = opts[O_NBLOCKS]
    ta = 0.0
    tb = 1.0
    side = 0.0  # a float: an int 0 is typed Literal[int](0) on the first call, compiling the update twice
    for _ in range(60):
        if tb - ta <= 1e-12:
            break
        tm = _illinois_trial(ta, fa, tb, fb)
        _dense(rc, n, tm, ytmp)
        rhs(t + tm * h, ytmp, p, opts, ftmp, work)
        stats[S_NFEV] += 1
        fm = -work[nb + k]
        ta, fa, tb, fb, side = _illinois_update(ta, fa, tb, fb, tm, fm, side)
    return ta + (tb - ta) * 0.5, tb


@njit(cache=True, error_model="numpy")
def _pinned_tolerances(rtol_eff, tangent_only, rtol_vec, work, nb):
    """Relative tolerances of the error test: rtol_vec, with rtol_vec[0] (the rotor's) for the positions and
    velocities of pinned blocks, which are tested along their wall's tangent only (``tangent_only``)."""
    imode = mode_index(nb)
    for k in range(nb):
        pinned = work[imode + k] != 0.0
        for i in (8 + 2 * k, 9 + 2 * k, 8 + 2 * nb + 2 * k, 9 + 2 * nb + 2 * k):
            rtol_eff[i] = rtol_vec[0] if pinned else rtol_vec[i]
            tangent_only[i] = pinned


@njit(cache=True, error_model="numpy")
def _penetration_rates(t, y, p, opts, f, work, f_new, h, ybak, ftmp, wbak, rates):
    """dδ_s/dt = (9/10) δ_s (dF_n/dt)/F_n [m/s] of every pinned block with F_n > 0 into ``rates`` (0 for the
    others), dF_n/dt from F_n at the step end (f_new) and at y − ε f, t − ε (ε = RATE_FRACTION·h within
    [RATE_DT_MIN, RATE_DT_MAX]; the trajectory's tangent); one right-hand side, work restored."""
    nb = opts[O_NBLOCKS]
    imode = mode_index(nb)
    eps = min(max(RATE_FRACTION * h, RATE_DT_MIN), RATE_DT_MAX)
    for i in range(work.shape[0]):
        wbak[i] = work[i]
    for i in range(y.shape[0]):
        ybak[i] = y[i] - eps * f[i]
    rhs(t - eps, ybak, p, opts, ftmp, work)
    for k in range(nb):
        rates[k] = 0.0
        if wbak[imode + k] != 0.0 and f_new[k] > 0.0:
            fdot = (f_new[k] - work[nb + k]) / eps
            rates[k] = QUASI_STATIC_EXPONENT * quasi_static_penetration(p, f_new[k]) * fdot / f_new[k]
    for i in range(work.shape[0]):
        work[i] = wbak[i]


@njit(cache=True, error_model="numpy")
def _switch_modes(t, y, p, opts, f, work, f_new, d_new, open_imp, stats, ybak, drift_max, h, ftmp, wbak, rates,
                  r_exp):
    """After an accepted step of the hybrid model (y, f = rhs(t, y), F_n in f_new, δ in d_new, h the step,
    r_exp the pinned blocks' radii r + ṙ h carried on from the step start, :func:`_step_start_radii`):
    release the pinned blocks whose constraint force has reached zero (they leave the wall with δ = 0,
    ṙ = 0; their impact record closes), project the other pinned blocks onto r = cl + δ_s(F_n),
    ṙ = dδ_s/dt (:func:`_penetration_rates`), and capture the free blocks that meet the capture criterion
    (projected; freed again if their constraint force is not positive).  Recomputes f (FSAL), f_new and
    d_new for the new state.  Returns True when a mode changed."""
    nb = opts[O_NBLOCKS]
    imode = mode_index(nb)
    busy = False  # anything to do: a pinned block, or a free one in contact
    anypinned = False
    for k in range(nb):
        if work[imode + k] != 0.0 or d_new[k] > 0.0:
            busy = True
        if work[imode + k] != 0.0 and f_new[k] > 0.0:
            anypinned = True
    if not busy:
        return False
    if anypinned:
        _penetration_rates(t, y, p, opts, f, work, f_new, h, ybak, ftmp, wbak, rates)
        stats[S_NFEV] += 1
    for i in range(y.shape[0]):
        ybak[i] = y[i]
    captured = 0
    released = 0
    pinned = 0
    for k in range(nb):
        if work[imode + k] != 0.0:
            if f_new[k] <= 0.0:
                pinned += 1
                released += 1
                work[imode + k] = 0.0
                stats[S_RELEASES] += 1
                _project_block(t, y, p, opts, work, k, p[P_CL], 0.0, 0.0)
                if open_imp[k] >= 0:
                    open_imp[k] = -1
            else:
                ds = quasi_static_penetration(p, f_new[k])
                om2 = HERTZ_EXPONENT * f_new[k] / (p[P_MS] * ds)  # Ω_c²: K_s δ_s^(10/9) = F_n
                rdot = work[imode + 4 * nb + k] - rates[k]
                if (d_new[k] - ds) ** 2 + rdot * rdot / om2 > min(PROJECTION_TOL * ds, drift_max) ** 2:
                    pinned += 1
                    _project_block(t, y, p, opts, work, k, p[P_CL] + ds, rates[k], r_exp[k])
        elif d_new[k] > 0.0:
            amp, ds, _fc = capture_amplitude(t, ybak, p, opts, work, k, f[4], f[5], f[6], f[7])
            if amp <= CAPTURE_KAPPA * ds:
                work[imode + k] = 2.0  # captured in this step (1 once confirmed below)
                captured += 1
                _project_block(t, y, p, opts, work, k, p[P_CL] + ds, 0.0, 0.0)
    if pinned + captured == 0:
        return False  # no block released, projected or captured: nothing changed
    rhs(t, y, p, opts, f, work)
    stats[S_NFEV] += 1
    if captured > 0:
        freed = 0
        for k in range(nb):
            if work[imode + k] == 2.0:
                if work[nb + k] > 0.0:
                    work[imode + k] = 1.0
                    stats[S_CAPTURES] += 1
                else:
                    work[imode + k] = 0.0
                    _restore_block(y, ybak, nb, k)
                    freed += 1
        if freed > 0:
            rhs(t, y, p, opts, f, work)
            stats[S_NFEV] += 1
    for k in range(nb):
        d_new[k] = work[k]
        f_new[k] = work[nb + k]
    return released + captured > 0

__all__ = ['_step_start_radii', '_restore_block', '_onto_wall', '_hole_motion', 'quasi_static_penetration', 'capture_amplitude', '_project_block', '_project_samples', '_derive_modes', '_locate_release', '_pinned_tolerances', '_penetration_rates', '_switch_modes']
