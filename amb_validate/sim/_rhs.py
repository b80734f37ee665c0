"""Right-hand side and contact laws: shaft motion, bearing forces, the rotor–block equations (Hertz and
pinned blocks), gap geometry, Hertz penetration and contact duration (see :mod:`amb_validate.sim.kernels`).
"""

from __future__ import annotations

import math

import numpy as np
from amb_validate.sim._jit_cache import njit

from amb_validate.sim._layout import *  # noqa: F403 (the kernels share their constants and callees)

# ---------------------------------------------------------------------------------------------------
# Shaft speed (constant or a profile) and the speed-dependent bearing coefficients
# ---------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def has_profile(p, nb):
    """True when the packed vector carries a speed profile with knots (see the module docstring)."""
    ik = P_ALPHA + nb
    return p.shape[0] > ik and p[ik] > 0.0


@njit(cache=True, error_model="numpy")
def shaft_motion(t, p, nb):
    """(ω, ω̇, φ) at time t [rad/s, rad/s², rad]: the constant P_OMEGA (ω̇ = 0, φ = ω t) or the packed profile.

    Piecewise-linear ω, exact piecewise-quadratic φ; the interval is found by bisection.
    """
    if not has_profile(p, nb):
        om = p[P_OMEGA]
        return om, 0.0, om * t
    ik = P_ALPHA + nb
    n = int(p[ik])
    it = ik + 1
    iw = it + n
    ip = iw + n
    if t < p[it]:
        return p[iw], 0.0, p[ip] + p[iw] * (t - p[it])
    last = n - 1
    if t >= p[it + last]:
        return p[iw + last], 0.0, p[ip + last] + p[iw + last] * (t - p[it + last])
    lo = 0
    hi = last
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if p[it + mid] <= t:
            lo = mid
        else:
            hi = mid
    dt = t - p[it + lo]
    a = (p[iw + hi] - p[iw + lo]) / (p[it + hi] - p[it + lo])
    return p[iw + lo] + a * dt, a, p[ip + lo] + dt * (p[iw + lo] + 0.5 * a * dt)


@njit(cache=True, error_model="numpy")
def bearing_coefficients(om, p):
    """K(ω), C(ω), K_d(ω) of eqs. 5–6 from the packed gains [N/m, N s/m, N/m] (ω > 0).

    G_PID(jω) = kp + ki/(jω) + kd jω/(1 + jωτd):  Re = kp + kd τd ω²/(1 + τd²ω²),
    Im = −ki/ω + kd ω/(1 + τd²ω²);  K = K_xx − G_A G_S K_ix Re,  C = −G_A G_S K_ix Im/ω,
    K_d = sqrt(K² + (C ω)²).  The same closed form as :mod:`amb_validate.model.amb` (tests compare them).
    """
    if p[P_CTRL_PERIOD] != 0.0 or p[P_CTRL_DELAY] != 0.0 or p[P_AMP_TAU] != 0.0 or p[P_AA_TAU] != 0.0:
        g = controller_response(om, p)  # the controller chain at the shaft frequency
        re = g.real
        im = g.imag
    else:
        tau = p[P_TAUD]
        kd = p[P_KDG]
        den = 1.0 + tau * tau * om * om
        re = p[P_KP] + kd * tau * om * om / den
        im = -p[P_KI] / om + kd * om / den
    gain = p[P_GAGS] * p[P_KIX]
    k = p[P_KXX] - gain * re
    c = -gain * im / om
    return k, c, math.sqrt(k * k + (c * om) * (c * om))


@njit(cache=True, error_model="numpy")
def controller_response(om, p):
    """The controller chain's response at the shaft frequency ω [rad/s], without −G_A G_S [-] (complex):
    [G_PID(jω) or G_d(e^{jωT_s})·(1 − e^{−jωT_s})/(jωT_s)]·e^{−jωT}/((1 + jωτ_a)(1 + jωτ_f)) — the same
    closed form as :func:`amb_validate.model.controller.controller_transfer` (tests compare them)."""
    s = 1j * om
    ts = p[P_CTRL_PERIOD]
    tau = p[P_TAUD]
    if ts > 0.0:
        z = np.exp(s * ts)
        a = math.exp(-ts / tau)
        g = p[P_KP] + p[P_KDG] / tau + p[P_KI] * ts / (z - 1.0) - (p[P_KDG] / tau) * (1.0 - a) / (z - a)
        g = g * (1.0 - np.exp(-s * ts)) / (s * ts)
    else:
        g = p[P_KP] + p[P_KI] / s + p[P_KDG] * s / (1.0 + tau * s)
    if p[P_CTRL_DELAY] > 0.0:
        g = g * np.exp(-s * p[P_CTRL_DELAY])
    if p[P_AMP_TAU] > 0.0:
        g = g / (1.0 + s * p[P_AMP_TAU])
    if p[P_AA_TAU] > 0.0:
        g = g / (1.0 + s * p[P_AA_TAU])
    return g


# ---------------------------------------------------------------------------------------------------
# Right-hand side
# ---------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def injection_value(t, p, ij, axis):
    """Injected signal d(t) on control ``axis`` [m]: the packed components from index ``ij`` (the
    kernels' module docstring), a_k sin(φ_k + 2π (f_k τ + ½ r_k τ²)), τ = t − t_start, on t_start <= t < t_end."""
    n = int(p[ij])
    d = 0.0
    for k in range(n):
        i = ij + 1 + INJ_FIELDS * k
        if int(p[i]) != axis:
            continue
        tau = t - p[i + 5]
        if tau >= 0.0 and t < p[i + 6]:
            d += p[i + 1] * math.sin(p[i + 4] + 2.0 * math.pi * tau * (p[i + 2] + 0.5 * p[i + 3] * tau))
    return d


@njit(cache=True, error_model="numpy")
def _amb_forces(t, y, p, opts, dydt, work, kk, cc, kdyn):
    """Bearing forces F_a (left x, left y, right x, right y) into work; PID state derivatives into dydt.

    ``kk, cc, kdyn``: K, C, K_d of eqs. 5–6 at the current speed (the packed constants at constant speed).

    PID laws with the controller chain (kernels' docstring, "The controller chain"): the anti-alias state
    s_f follows the sensed s, the controller sees it; a sampled controller's PID states and delay line do
    not move between its instants (derivative 0) and the current command is its held value; the
    amplifier state follows the (clipped) command and is the coil current.
    """
    nb = opts[O_NBLOCKS]
    law = opts[O_LAW]
    lsen = p[P_LC] if opts[O_SENSING] == 0 else p[P_LA]
    xo, yo, tx, ty = y[0], y[1], y[2], y[3]
    vx, vy, vtx, vty = y[4], y[5], y[6], y[7]
    ia = 2 * nb  # F_a offset in work
    # injection at the controller's summing point (PID laws; read only when the packed vector has one)
    ij = -1
    if law >= LAW_PID:
        ik = P_ALPHA + nb
        if p.shape[0] > ik and p.shape[0] > ik + 1 + 3 * int(p[ik]):
            ij = ik + 1 + 3 * int(p[ik])
    for j in range(4):
        # axis j: 0 left x, 1 left y, 2 right x, 3 right y;  x(z) = x_o + z θy, y(z) = y_o − z θx
        sgn = -1.0 if j < 2 else 1.0
        if j % 2 == 0:
            s = xo + sgn * lsen * ty
            sd = vx + sgn * lsen * vty
            b = xo + sgn * p[P_LA] * ty
        else:
            s = yo - sgn * lsen * tx
            sd = vy - sgn * lsen * vtx
            b = yo - sgn * p[P_LA] * tx
        if law == LAW_STIFFNESS_DAMPING:
            f = kk * s + cc * sd
        elif law == LAW_DYNAMIC_STIFFNESS:
            f = -kdyn * s
        else:
            ip = 8 + 4 * nb
            integ = y[ip + j]
            filt = y[ip + 4 + j]
            iaa = ip + 8  # the controller chain's states (kernels' docstring)
            iamp = iaa + 4 * opts[O_ANTIALIAS]
            if opts[O_ANTIALIAS] != 0:
                sf = y[iaa + j]
                dydt[iaa + j] = (s - sf) / p[P_AA_TAU]
                s = sf  # the controller sees the filtered signal
            if opts[O_CONTROLLER] == CONTROLLER_SAMPLED:
                # the PID's states and the delay line change at the sample instants only; the command is
                # the held one (the injection enters at the samples: controller_sample)
                iheld = iamp + 4 * opts[O_AMPLIFIER]
                dydt[ip + j] = 0.0
                dydt[ip + 4 + j] = 0.0
                dydt[iheld + j] = 0.0
                for r in range(opts[O_DELAY_PERIODS] + 1):
                    dydt[iheld + 4 + 4 * r + j] = 0.0
                cur = y[iheld + j]
            else:
                if ij >= 0:
                    s = s + injection_value(t, p, ij, j)  # the controller sees e = s + d (b stays physical)
                dydt[ip + j] = s
                dydt[ip + 4 + j] = (s - filt) / p[P_TAUD]
                cur = -p[P_GAGS] * (p[P_KP] * s + p[P_KI] * integ + p[P_KDG] * (s - filt) / p[P_TAUD])
            if law == LAW_PID:
                if opts[O_AMPLIFIER] != 0:
                    coil = y[iamp + j]
                    dydt[iamp + j] = (cur - coil) / p[P_AMP_TAU]
                    cur = coil  # the coil current lags the command
                f = p[P_KXX] * b + p[P_KIX] * cur
            else:
                lim = p[P_ILIM]
                if cur > lim:
                    cur = lim
                elif cur < -lim:
                    cur = -lim
                if opts[O_AMPLIFIER] != 0:  # the amplifier follows the clipped command: |i| stays <= lim
                    coil = y[iamp + j]
                    dydt[iamp + j] = (cur - coil) / p[P_AMP_TAU]
                    cur = coil
                x0 = p[P_X0]
                if not abs(b) < x0:
                    if work[2 * nb + 4] == 0.0:
                        work[2 * nb + 4] = j + 1.0  # magnet contact flag: first touching axis + 1
                    f = 0.0
                else:
                    i0 = p[P_I0]
                    f = p[P_MAG] * ((i0 + cur) ** 2 / (x0 - b) ** 2 - (i0 - cur) ** 2 / (x0 + b) ** 2)
        work[ia + j] = f


@njit(cache=True, error_model="numpy")
def rhs(t, y, p, opts, dydt, work):
    """dy/dt of the full model into ``dydt``; δ_k, F_n,k, F_a and the magnet flag into ``work``."""
    nb = opts[O_NBLOCKS]
    mr = p[P_MR]
    # the profile test is written out (not has_profile()): every call that takes an array costs reference
    # counting, which made the constant-speed right-hand side 1.4x slower
    ik = P_ALPHA + nb
    if p.shape[0] > ik and p[ik] > 0.0:
        om, omdot, phi = shaft_motion(t, p, nb)
        law = opts[O_LAW]
        if law == LAW_STIFFNESS_DAMPING or law == LAW_DYNAMIC_STIFFNESS:
            kk, cc, kdyn = bearing_coefficients(om, p)  # quasi-static: eq. 5/6 at the instantaneous speed
        else:
            kk, cc, kdyn = 0.0, 0.0, 0.0
    else:
        om = p[P_OMEGA]
        omdot = 0.0
        phi = om * t
        kk, cc, kdyn = p[P_K], p[P_C], p[P_KDYN]
    work[2 * nb + 4] = 0.0
    _amb_forces(t, y, p, opts, dydt, work, kk, cc, kdyn)
    fa0, fa1, fa2, fa3 = work[2 * nb], work[2 * nb + 1], work[2 * nb + 2], work[2 * nb + 3]
    la = p[P_LA]
    q0 = fa0 + fa2
    q1 = fa1 + fa3
    q2 = la * (fa1 - fa3)
    q3 = la * (fa2 - fa0)
    cphi = math.cos(phi)
    sphi = math.sin(phi)
    ue = mr * p[P_ER] * om * om
    cb = math.cos(p[P_UPHASE])
    sb = math.sin(p[P_UPHASE])
    cu = cphi * cb - sphi * sb  # cos(φ + β)
    su = sphi * cb + cphi * sb  # sin(φ + β)
    q0 += ue * cu + mr * p[P_GX]
    q1 += ue * su + mr * p[P_GY]
    if omdot != 0.0:
        # tangential unbalance force of an accelerating shaft: −m e ω̇ (−sin(φ+β), cos(φ+β))
        ut = mr * p[P_ER] * omdot
        q0 += ut * su
        q1 -= ut * cu
    ucx = p[P_UCX]
    ucy = p[P_UCY]
    if ucx != 0.0 or ucy != 0.0:
        # couple unbalance C = Σ z_i U_i e^{jβ_i}: unbalances U_i in the planes z_i exert the moments
        # M_y = Σ z_i F_x,i = ω² Re(C e^{jφ}) + ω̇ Im(C e^{jφ}), M_x = −Σ z_i F_y,i = −ω² Im(C e^{jφ}) + ω̇ Re(C e^{jφ})
        cm_re = cphi * ucx - sphi * ucy
        cm_im = sphi * ucx + cphi * ucy
        q3 += om * om * cm_re + omdot * cm_im
        q2 += omdot * cm_re - om * om * cm_im

    # pinned blocks (hybrid model): their added mass along their normals (a, symmetric 4x4) and the known
    # part of their constraint force (b) in generalised coordinates, solved with the rotor's equation below
    npin = 0
    a00 = a01 = a02 = a03 = a11 = a12 = a13 = a22 = a23 = a33 = 0.0
    b0 = b1 = b2 = b3 = 0.0
    if nb > 0:
        if opts[O_HOLES_ROTATE] != 0:
            rate, ch, sh = om, cphi, sphi
            psidd = omdot
        else:
            rate, ch, sh = 0.0, 1.0, 0.0
            psidd = 0.0
        hybrid = opts[O_BLOCK_MODEL] == BLOCK_HYBRID
        imode = 4 * nb + 5
        react = 1.0 if opts[O_REACTION] == 0 else -1.0
        gravity = opts[O_BLOCK_GRAVITY] != 0
        ms = p[P_MS]
        ks = p[P_KS]
        cs = p[P_CS]
        cl = p[P_CL]
        rp = p[P_RP]
        ls = p[P_LS]
        half = nb // 2
        fs0 = 0.0
        fs1 = 0.0
        fs2 = 0.0
        fs3 = 0.0
        ib = 8
        iv = 8 + 2 * nb
        for k in range(nb):
            z = -ls if k < half else ls
            xr = y[0] + z * y[3]
            yr = y[1] - z * y[2]
            vxr = y[4] + z * y[7]
            vyr = y[5] - z * y[6]
            ca = work[2 * nb + 5 + k] * ch - work[3 * nb + 5 + k] * sh
            sa = work[3 * nb + 5 + k] * ch + work[2 * nb + 5 + k] * sh
            px = y[ib + 2 * k]
            py = y[ib + 2 * k + 1]
            bvx = y[iv + 2 * k]
            bvy = y[iv + 2 * k + 1]
            dx = px - (xr + rp * ca)
            dy = py - (yr + rp * sa)
            r = math.sqrt(dx * dx + dy * dy)
            delta = r - cl
            if hybrid and work[imode + k] != 0.0:
                # pinned: r = const, so F_n = m_s (v_t²/r + (g − ḧ)·n) with ḧ = B_k q̈ + the hole's own
                # centripetal/tangential acceleration; the q̈ part is solved with the rotor below
                nx = dx / r
                ny = dy / r
                ux = bvx - (vxr - rp * rate * sa)
                uy = bvy - (vyr + rp * rate * ca)
                vt = uy * nx - ux * ny
                work[imode + 4 * nb + k] = ux * nx + uy * ny  # ṙ: dδ_s/dt on the constraint (projection test)
                ck = vt * vt / r + rp * (rate * rate * (ca * nx + sa * ny) + psidd * (sa * nx - ca * ny))
                if gravity:
                    ck += p[P_GX] * nx + p[P_GY] * ny
                w2 = -z * ny
                w3 = z * nx
                mw = react * ms
                a00 += mw * nx * nx
                a01 += mw * nx * ny
                a02 += mw * nx * w2
                a03 += mw * nx * w3
                a11 += mw * ny * ny
                a12 += mw * ny * w2
                a13 += mw * ny * w3
                a22 += mw * w2 * w2
                a23 += mw * w2 * w3
                a33 += mw * w3 * w3
                b0 += mw * ck * nx
                b1 += mw * ck * ny
                b2 += mw * ck * w2
                b3 += mw * ck * w3
                work[imode + nb + k] = nx
                work[imode + 2 * nb + k] = ny
                work[imode + 3 * nb + k] = ck
                work[k] = delta
                dydt[ib + 2 * k] = bvx
                dydt[ib + 2 * k + 1] = bvy
                npin += 1
                continue
            fn = 0.0
            nx = 0.0
            ny = 0.0
            if delta > 0.0:
                nx = dx / r
                ny = dy / r
                ddot = nx * (bvx - (vxr - rp * rate * sa)) + ny * (bvy - (vyr + rp * rate * ca))
                fn = ks * math.exp(HERTZ_EXPONENT * math.log(delta)) * (1.0 + cs * ddot)
                if fn < 0.0:
                    fn = 0.0
            work[k] = delta
            work[nb + k] = fn
            ax = -fn * nx / ms
            ay = -fn * ny / ms
            if gravity:
                ax += p[P_GX]
                ay += p[P_GY]
            dydt[ib + 2 * k] = bvx
            dydt[ib + 2 * k + 1] = bvy
            dydt[iv + 2 * k] = ax
            dydt[iv + 2 * k + 1] = ay
            if k < half:
                fs0 += react * fn * nx
                fs1 += react * fn * ny
            else:
                fs2 += react * fn * nx
                fs3 += react * fn * ny
        q0 += fs0 + fs2
        q1 += fs1 + fs3
        q2 += ls * (fs1 - fs3)
        q3 += ls * (fs2 - fs0)

    for i in range(4):
        dydt[i] = y[4 + i]
    gyro = om * p[P_JZ]
    if omdot != 0.0:
        # d/dt of the spin angular momentum J_z ω (θy, −θx): the terms J_z ω̇ (θy, −θx)
        q2 -= omdot * p[P_JZ] * y[3]
        q3 += omdot * p[P_JZ] * y[2]
    if npin == 0:
        dydt[4] = q0 / mr
        dydt[5] = q1 / mr
        dydt[6] = (q2 - gyro * y[7]) / p[P_J]
        dydt[7] = (q3 + gyro * y[6]) / p[P_J]
        if opts[O_ROTOR_FIXED] != 0:
            for i in range(8):
                dydt[i] = 0.0
        return
    # (M + react m_s Σ B_kᵀ n_k n_kᵀ B_k) q̈ = Q + react m_s Σ c_k B_kᵀ n_k, then F_n,k = m_s (c_k − n_kᵀ B_k q̈)
    if opts[O_ROTOR_FIXED] != 0:
        for i in range(8):
            dydt[i] = 0.0
    else:
        acc0, acc1, acc2, acc3 = _solve_sym4(mr + a00, a01, a02, a03, mr + a11, a12, a13, p[P_J] + a22, a23,
                                             p[P_J] + a33, q0 + b0, q1 + b1, q2 - gyro * y[7] + b2,
                                             q3 + gyro * y[6] + b3)
        dydt[4] = acc0
        dydt[5] = acc1
        dydt[6] = acc2
        dydt[7] = acc3
    ls = p[P_LS]
    ms = p[P_MS]
    iv = 8 + 2 * nb
    imode = 4 * nb + 5
    for k in range(nb):
        if work[imode + k] == 0.0:
            continue
        z = -ls if k < nb // 2 else ls
        nx = work[imode + nb + k]
        ny = work[imode + 2 * nb + k]
        fn = ms * (work[imode + 3 * nb + k] - (nx * (dydt[4] + z * dydt[7]) + ny * (dydt[5] - z * dydt[6])))
        work[nb + k] = fn  # signed: the release event looks for its zero
        ax = -fn * nx / ms
        ay = -fn * ny / ms
        if opts[O_BLOCK_GRAVITY] != 0:
            ax += p[P_GX]
            ay += p[P_GY]
        dydt[iv + 2 * k] = ax
        dydt[iv + 2 * k + 1] = ay


@njit(cache=True, error_model="numpy")
def _solve_sym4(a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, b0, b1, b2, b3):
    """x of A x = b for a symmetric 4x4 A (upper triangle given), LDLᵀ without pivoting (A = M ± added mass:
    positive definite for the physical reaction; the wrapper refuses an as-printed one that is not).
    Scalars in and out: no array, so no reference counting in the right-hand side."""
    d0 = a00
    l10 = a01 / d0
    l20 = a02 / d0
    l30 = a03 / d0
    d1 = a11 - l10 * l10 * d0
    l21 = (a12 - l20 * l10 * d0) / d1
    l31 = (a13 - l30 * l10 * d0) / d1
    d2 = a22 - l20 * l20 * d0 - l21 * l21 * d1
    l32 = (a23 - l30 * l20 * d0 - l31 * l21 * d1) / d2
    d3 = a33 - l30 * l30 * d0 - l31 * l31 * d1 - l32 * l32 * d2
    z0 = b0
    z1 = b1 - l10 * z0
    z2 = b2 - l20 * z0 - l21 * z1
    z3 = b3 - l30 * z0 - l31 * z1 - l32 * z2
    x3 = z3 / d3
    x2 = z2 / d2 - l32 * x3
    x1 = z1 / d1 - l21 * x2 - l31 * x3
    x0 = z0 / d0 - l10 * x1 - l20 * x2 - l30 * x3
    return x0, x1, x2, x3


@njit(cache=True, error_model="numpy")
def _gap_geometry(y, p, opts, work, k, rate, ch, sh):
    """Offset (dx, dy) of block k from its hole centre [m], its length r [m] and dr/dt [m/s], for holes
    turned by (cos, sin) = (ch, sh) at the rate ``rate`` [rad/s]."""
    nb = opts[O_NBLOCKS]
    z = -p[P_LS] if k < nb // 2 else p[P_LS]
    rp = p[P_RP]
    ca = work[2 * nb + 5 + k] * ch - work[3 * nb + 5 + k] * sh
    sa = work[3 * nb + 5 + k] * ch + work[2 * nb + 5 + k] * sh
    dx = y[8 + 2 * k] - (y[0] + z * y[3] + rp * ca)
    dy = y[8 + 2 * k + 1] - (y[1] - z * y[2] + rp * sa)
    r = math.sqrt(dx * dx + dy * dy)
    iv = 8 + 2 * nb + 2 * k
    rdot = (dx * (y[iv] - (y[4] + z * y[7] - rp * rate * sa)) + dy * (y[iv + 1] - (y[5] - z * y[6] + rp * rate * ca))) / r
    return dx, dy, r, rdot


# The block gap and penetration exist twice, at constant speed and with a speed profile, and the callers
# in the integrator branch between the two at each call: a leaf function holding the profile's bisection
# (or any call, or a shared dispatcher) is not inlined by LLVM any more, and the array reference counting
# of the extra call level made the constant-speed contact checks 1.5-2x slower.


@njit(cache=True, error_model="numpy")
def _block_gap_constant(t, y, p, opts, work, k):
    """:func:`_gap_geometry` at the constant speed P_OMEGA (holes at φ = ω t)."""
    if opts[O_HOLES_ROTATE] != 0:
        rate = p[P_OMEGA]
        ch = math.cos(rate * t)
        sh = math.sin(rate * t)
    else:
        rate, ch, sh = 0.0, 1.0, 0.0
    return _gap_geometry(y, p, opts, work, k, rate, ch, sh)


@njit(cache=True, error_model="numpy")
def _block_gap_profile(t, y, p, opts, work, k):
    """:func:`_gap_geometry` with the packed speed profile (holes at φ(t), rate ω(t))."""
    if opts[O_HOLES_ROTATE] != 0:
        rate, _omdot, phi = shaft_motion(t, p, opts[O_NBLOCKS])
        ch = math.cos(phi)
        sh = math.sin(phi)
    else:
        rate, ch, sh = 0.0, 1.0, 0.0
    return _gap_geometry(y, p, opts, work, k, rate, ch, sh)


@njit(cache=True, error_model="numpy")
def _block_gap(t, y, p, opts, work, k):
    """Offset (dx, dy) of block k from its hole centre [m], its length r [m] and dr/dt [m/s]."""
    if has_profile(p, opts[O_NBLOCKS]):
        return _block_gap_profile(t, y, p, opts, work, k)
    return _block_gap_constant(t, y, p, opts, work, k)


@njit(cache=True, error_model="numpy")
def _hertz(p, r, ddot):
    delta = r - p[P_CL]
    if delta <= 0.0:
        return delta, 0.0
    fn = p[P_KS] * math.exp(HERTZ_EXPONENT * math.log(delta)) * (1.0 + p[P_CS] * ddot)
    return delta, max(fn, 0.0)


@njit(cache=True, error_model="numpy")
def _penetration_constant(t, y, p, opts, work, k):
    _dx, _dy, r, ddot = _block_gap_constant(t, y, p, opts, work, k)
    return _hertz(p, r, ddot)


@njit(cache=True, error_model="numpy")
def _penetration_profile(t, y, p, opts, work, k):
    _dx, _dy, r, ddot = _block_gap_profile(t, y, p, opts, work, k)
    return _hertz(p, r, ddot)


@njit(cache=True, error_model="numpy")
def _penetration(t, y, p, opts, work, k, profile):
    """block_penetration with the speed-profile test done once by the caller (``profile``)."""
    if profile:
        return _penetration_profile(t, y, p, opts, work, k)
    return _penetration_constant(t, y, p, opts, work, k)


@njit(cache=True, error_model="numpy")
def block_penetration(t, y, p, opts, work, k):
    """(δ_k, F_n,k) of block k for state y at time t (used on dense-output points)."""
    return _penetration(t, y, p, opts, work, k, has_profile(p, opts[O_NBLOCKS]))


# Undamped Hertz impact, F = K δ^n: t_c = (2/p)·B(1/p, 1/2)·δ_max/v with p = n + 1 (energy integral)
_HERTZ_P = HERTZ_EXPONENT + 1.0
HERTZ_DURATION_FACTOR = (2.0 / _HERTZ_P) * math.gamma(1.0 / _HERTZ_P) * math.gamma(0.5) / math.gamma(1.0 / _HERTZ_P + 0.5)


@njit(cache=True, error_model="numpy")
def contact_time_estimate(t, y, p, opts, work, k):
    """Hertz contact duration HERTZ_DURATION_FACTOR·δ_max/v (≈ 3.09) of block k for its current normal
    approach speed v [s].

    δ_max = (p m_s v² / 2K_s)^(1/p), p = 19/9 (undamped closed form); ∞ when the block is not approaching.
    Used to pick the first step inside a new contact, so that it is not tried with the free-flight step.
    """
    _dx, _dy, _r, v = _block_gap(t, y, p, opts, work, k)
    if not v > 0.0:
        return np.inf
    pe = HERTZ_EXPONENT + 1.0
    dmax = math.exp(math.log(pe * p[P_MS] * v * v / (2.0 * p[P_KS])) / pe)
    return HERTZ_DURATION_FACTOR * dmax / v

__all__ = ['has_profile', 'shaft_motion', 'bearing_coefficients', 'controller_response', 'injection_value', '_amb_forces', 'rhs', '_solve_sym4', '_gap_geometry', '_block_gap_constant', '_block_gap_profile', '_block_gap', '_hertz', '_penetration_constant', '_penetration_profile', '_penetration', 'block_penetration', '_HERTZ_P', 'HERTZ_DURATION_FACTOR', 'contact_time_estimate']
