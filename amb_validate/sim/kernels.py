"""Numba kernels of the simulator: right-hand side, DOPRI5 stepper with contact events, the hybrid block
model's mode switching, batch drivers.

Everything here works on SI floats and float/int arrays only (no model objects): the Python wrapper
(:mod:`amb_validate.sim.simulate`) packs parameters with :func:`amb_validate.sim.simulate.pack_params`
and turns status codes into :class:`amb_validate.errors.SolverError`.  With ``NUMBA_DISABLE_JIT=1``
the same code runs as plain Python (slow, for tests).

The equations are those of ``docs/model_equations.md``; the state layout is the one documented there::

    y = [x_o, y_o, θx, θy,  ẋ_o, ẏ_o, θ̇x, θ̇y,
         block positions x_0, y_0, x_1, y_1, …  (2·n_blocks)
         block velocities                        (2·n_blocks)
         PID integrals I (4), PID filter states w (4)       — pid laws only]

Why Dormand–Prince 5(4)
-----------------------
The paper used a variable-step 4th-order Runge–Kutta method.  DOPRI5 is the standard embedded pair of
that family: 5th-order solution with local extrapolation, a 4th-order error estimate for step control,
FSAL (6 right-hand sides per step) and a free 4th-order continuous extension (Hairer's dense output),
which lets us sample exactly at the requested times and locate contact onsets on the interpolant.
With the blocks pinned by the centrifugal load the Hertz contact is a ~70 kHz oscillator, so with
``block_model = "hertz"`` the step size is bounded by explicit stability (a few µs) more than by
accuracy (the hybrid default removes that oscillator: see "Hybrid block model"); a higher-order pair (DOP853) would
spend 12 evaluations per step for a step barely longer, so DOPRI5 is the cheaper choice here.  The
right-hand side is a scalar loop without allocation (work arrays are allocated once per trajectory).

Contact events
--------------
After each step that passes the error test, every block that was out of contact at the step start is
checked for an onset (δ crossing 0 upwards) at the step end and at dense sub-points θ = 1/4, 1/2, 3/4;
blocks in contact at the start are checked for a separation at the step end.  The earliest crossing is
located on the dense interpolant (Illinois regula falsi) and the step is redone ending just past it
(unless it lies within 1e-3 of the step's ends), so the kinks of the contact law sit at step
boundaries and an impact lasting a few µs is resolved by the error control without a globally tiny
step.  The first step inside a new contact is limited to a tenth of the Hertz contact time for the
approach speed, and a step rejected by the error test whose end lies in contact is retried up to the
onset estimated on its interpolant, instead of shrinking blindly from a long free-flight step.

Stepping over a whole impact: a block that moves straight (free flight) relative to a hole that does
not turn cannot leave and re-enter the disc of allowed positions within a step (the disc is convex),
so the end check suffices; with turning holes the relative path is curved, hence the sub-points, and
if an RK stage state of a free block penetrates (δ > the event tolerance) while the step end and the
sub-points do not, the step is rejected and halved.  Each onset opens an impact record (time, block,
peak normal force until separation; the peak is taken over step ends and the dense sub-points).

Packed parameter vector (``p``, float64) — the one place the layout is defined
-----------------------------------------------------------------------------
=====  ===========  =====================================================================
index  name         meaning [unit]
=====  ===========  =====================================================================
0      P_OMEGA      shaft speed ω [rad/s] (unbalance, gyroscopics, hole rotation)
1      P_MR         rotor mass m_r [kg]
2      P_J          transverse moment J [kg m²]
3      P_JZ         polar moment J_z [kg m²]
4      P_ER         unbalance eccentricity e_r [m]
5, 6   P_GX, P_GY   gravity vector (signed) [m/s²]
7      P_LA         bearing half span L_a [m]
8      P_LC         sensor half span L_c [m]
9      P_LS         block-plane half span L_s [m]
10     P_K          AMB stiffness K(ω) of eq. 5 (< 0) [N/m]
11     P_C          AMB damping C(ω) of eq. 5 (< 0) [N s/m]
12     P_KDYN       dynamic stiffness K_d(ω) of eq. 6 [N/m]
13     P_KXX        displacement stiffness K_xx [N/m]
14     P_KIX        current stiffness K_ix [N/A]
15     P_GAGS       G_A·G_S [A/m]
16-18  P_KP..P_KDG  PID gains kp [-], ki [1/s], kd [s]
19     P_TAUD       derivative filter τd [s]
20     P_X0         air gap x0 [m]
21     P_ILIM       current limit [A]
22     P_MAG        μ0 A N² / 4 (magnet force constant) [N m²/A²]
23     P_I0         bias current I0 [A]
24     P_MS         block mass m_s [kg]
25     P_KS         contact stiffness K_s [N/m^(10/9)]
26     P_CS         contact damping c_s [s/m]
27     P_CL         radial clearance R_h − R_s [m]
28     P_RP         hole pitch radius r_p [m]
29     P_UPHASE     unbalance angle β from the keyphasor mark [rad]: force along φ + β
30     P_BACKUP     radial clearance c of the touchdown (backup) bearings at the bearing planes [m];
                    ≤ 0 switches the touchdown check off (see "Touchdown" below)
31...  P_ALPHA      hole angles α_k at t = 0, n_blocks entries, left plane first [rad]
31+nb  P_ALPHA+nb   speed profile (optional): n_knots, then t_i (n) [s], ω_i (n) [rad/s], φ_i (n) [rad]
=====  ===========  =====================================================================

Speed profile (variable speed).  The vector may end after the hole angles (length ``n_params(nb)``,
as before): then the speed is the constant P_OMEGA, φ = ω t, and nothing else changes.  A vector of
length ``n_params(nb, n_knots)`` carries, from index ``P_ALPHA + nb`` (:func:`profile_index`), the
count ``n_knots`` (0 also means constant speed), the knot times t_i (strictly increasing), the
speeds ω_i and the shaft angles φ_i = φ(t_i) (precomputed, φ(0) = 0:
:meth:`amb_validate.model.speed_profile.SpeedProfile.packed`).  Between knots ω is linear and φ
quadratic, ω(t) = ω_i + a_i (t − t_i), φ(t) = φ_i + (t − t_i)(ω_i + ½ a_i (t − t_i)); before the first
and after the last knot ω is constant (a = 0).  With a profile P_OMEGA is ω(0) (the initial state's
speed) and the kernels use ω(t), ω̇(t), φ(t) for the unbalance force (with its tangential m e ω̇
part), the gyroscopic terms, the hole angles and their rate, and for ``stiffness_damping`` and
``dynamic_stiffness`` K(ω), C(ω), K_d(ω) at the instantaneous speed, from the packed PID gains
(:func:`bearing_coefficients`; P_K, P_C, P_KDYN are then unused: the quasi-static reading).

Hybrid block model (``opts[O_BLOCK_MODEL] == BLOCK_HYBRID``; docs/model_equations.md)
--------------------------------------------------------------------------------------
A block pressed on its wall is *pinned*: ``rhs`` gives it the constrained dynamics (normal force
F_n = m_s (c_k − w_kᵀ q̈), solved with the rotor's equation (M + react m_s Σ w_k w_kᵀ) q̈ = Q + react m_s Σ
c_k w_k by :func:`_solve_sym4` on scalars, so no array call in the right-hand side), the block sliding
freely along the wall.  Its mode lives in the work array (slot ``mode_index(nb) + k``: 0 free, ≠ 0
pinned).  After each accepted step :func:`_switch_modes` releases pinned blocks whose F_n reached zero (the
zero located on the dense output by :func:`_locate_release`, like an onset), projects drifted pinned blocks
back onto r = cl + δ_s(F_n), ṙ = 0 (:func:`_project_block`: a momentum-conserving block–rotor impulse), and
captures free blocks that meet the capture criterion (:func:`capture_amplitude` ≤ CAPTURE_KAPPA·δ_s).
The error test weighs a pinned block along its wall's tangent only, with the rotor's relative
tolerance.  Modes are carried across calls in ``open_imp[n_blocks:]`` (2·n_blocks entries) or derived
from the state (:func:`_derive_modes`).  With BLOCK_HERTZ none of this runs and the numbers are those of
the Hertz model before the option existed (golden test).  ``integrate_rk4`` and ``integrate_rkf45`` do
not switch modes (all free: Hertz).

Touchdown and penetration stops
-------------------------------
After every accepted step (and for the initial state) the rotor axis is checked at both bearing planes
z = ∓L_a: a radius beyond the touchdown-bearing clearance c·(1 + TOUCHDOWN_MARGIN) ends the run with
status TOUCHDOWN (stats[S_TFAIL] = the step end, stats[S_WHERE] = 0 left / 1 right).  The model has no
touchdown-bearing contact, so a trajectory past c is not the machine's; a rotor resting exactly on the
clearance circle (the "lifted" start state) is not a touchdown — its computed radius is c within a few
ulp, far inside the margin.  A block whose penetration δ exceeds the whole radial clearance of its hole
R_h − R_s has passed through the hole wall (the Hertz law is used far outside its validity): status
BLOCK_PENETRATION (S_WHERE = the block).  Both checks read the accepted state only (a few flops per
step; ``rhs`` is untouched).

Option codes (``opts``, int64): see the ``O_*`` indices below; ``O_ROTOR_FIXED = 1`` holds the rotor
at its initial state (its derivatives are zero): a fixed wall for the blocks, a verification
configuration only (one block dropped on a fixed wall), not a model option.  ``O_EVENTS`` and
``O_ERROR_NORM`` switch the DOPRI5 stepper to what a plain variable-step code does (no contact-event
location; MATLAB ode45's max-norm error test); zero keeps the default stepper described above.

Fixed-step classic Runge–Kutta
------------------------------
:func:`integrate_rk4` is the textbook 4th-order Runge–Kutta method with a constant step h (4 right-hand
sides per step, no error control, no event location): the reference for "a fourth-order Runge–Kutta"
run at a step chosen by hand.  Samples between step ends come from the cubic Hermite interpolant of the
step (values and derivatives at both ends; exact at the ends, O(h⁴) inside, the order of the method);
impacts are logged when δ changes sign between step ends.  With the blocks pinned the linearised contact
is a ~70 kHz oscillator and explicit RK4 is stable only for h·ω_c < 2√2 (≈ 6 µs): above it the
contact oscillation grows until the block leaves the wall (a numerical rattle).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# ---- packed parameters ----------------------------------------------------------------------------
P_OMEGA, P_MR, P_J, P_JZ, P_ER, P_GX, P_GY, P_LA, P_LC, P_LS = range(10)
P_K, P_C, P_KDYN, P_KXX, P_KIX, P_GAGS, P_KP, P_KI, P_KDG, P_TAUD = range(10, 20)
P_X0, P_ILIM, P_MAG, P_I0, P_MS, P_KS, P_CS, P_CL, P_RP, P_UPHASE = range(20, 30)
P_BACKUP = 30
P_ALPHA = 31


def n_params(n_blocks: int, n_knots: int | None = None) -> int:
    """Length of the packed parameter vector for ``n_blocks`` blocks; with ``n_knots`` (a speed profile,
    0 = constant speed) the profile block is included."""
    if n_knots is None:
        return P_ALPHA + n_blocks
    return P_ALPHA + n_blocks + 1 + 3 * n_knots


def profile_index(n_blocks: int) -> int:
    """Index of the speed profile's knot count in the packed vector (after the hole angles)."""
    return P_ALPHA + n_blocks


# ---- option codes ---------------------------------------------------------------------------------
O_LAW, O_SENSING, O_HOLES_ROTATE, O_BLOCK_GRAVITY, O_REACTION, O_NBLOCKS, O_ROTOR_FIXED = range(7)
# solver switches of integrate_core (zero = today's behaviour, so np.zeros(N_OPTS) keeps it):
# O_EVENTS: EVENTS_ON locates contact onsets/separations and limits the first contact step;
#   EVENTS_OFF steps over the contact kinks as a plain DOPRI5 code does (impacts logged at step ends).
# O_ERROR_NORM: NORM_RMS, scale atol_i + rtol_i·max(|y_i|, |y_new,i|), RMS over components (Hairer,
#   scipy); NORM_MAX, scale max(atol_i, rtol_i·max(|y_i|, |y_new,i|)), max over components (MATLAB ode45).
O_EVENTS, O_ERROR_NORM = 7, 8
# O_BLOCK_MODEL: BLOCK_HERTZ (0, eqs. 21-23 at all times) or BLOCK_HYBRID (pinned blocks as constrained
#   bodies, released / captured by events; DOPRI5 integrate_core only, see "Hybrid block model" above)
O_BLOCK_MODEL = 9
N_OPTS = 10
BLOCK_HERTZ, BLOCK_HYBRID = 0, 1
BLOCK_MODEL_CODES = {"hertz": BLOCK_HERTZ, "hybrid": BLOCK_HYBRID}
EVENTS_ON, EVENTS_OFF = 0, 1
NORM_RMS, NORM_MAX = 0, 1
LAW_STIFFNESS_DAMPING, LAW_DYNAMIC_STIFFNESS, LAW_PID, LAW_PID_NONLINEAR = 0, 1, 2, 3
LAW_CODES = {"stiffness_damping": 0, "dynamic_stiffness": 1, "pid": 2, "pid_nonlinear": 3}
SENSING_CODES = {"sensor": 0, "bearing": 1}
REACTION_CODES = {"physical": 0, "as_printed": 1}

# ---- status codes and statistics ------------------------------------------------------------------
OK, STEP_UNDERFLOW, TOO_MANY_STEPS, NONFINITE, MAGNET_CONTACT, TOUCHDOWN, BLOCK_PENETRATION = 0, 1, 2, 3, 4, 5, 6
S_H, S_STEPS, S_REJECTED, S_NFEV, S_NIMPACTS, S_TFAIL, S_WHERE, S_DROPPED, S_EVENT_CUTS, S_GUARD = range(10)
S_CAPTURES, S_RELEASES = 10, 11  # hybrid block model: blocks captured onto / released from their wall
N_STATS = 12

HERTZ_EXPONENT = 10.0 / 9.0
#: relative margin of the touchdown check: radius > c·(1 + margin) is a touchdown.  A start state on the
#: clearance circle computes to c within ~1e-16 relative (a few ulp); 1e-9·c (0.1 pm at 0.125 mm) is 10^7
#: times that and 1000 times below the solver's position tolerance (atol 1e-10 m), so no resolvable
#: excursion past the clearance goes unreported.
TOUCHDOWN_MARGIN = 1e-9
#: capture criterion of the hybrid block model: a free block in contact is pinned when the amplitude of its
#: linearised contact oscillation about the quasi-static penetration δ_s is at most CAPTURE_KAPPA·δ_s (< 1:
#: it cannot separate in the linear approximation; docs/model_equations.md, "Hybrid block model")
CAPTURE_KAPPA = 0.5
#: δ_s = (F_n/K_s)^(1/HERTZ_EXPONENT), the quasi-static Hertz penetration of a pinned block
QUASI_STATIC_EXPONENT = 9.0 / 10.0
#: a pinned block is projected back onto its constraint (r = cl + δ_s(F_n), ṙ = 0) after a step when its
#: drift sqrt((δ − δ_s)² + (ṙ/Ω_c)²) exceeds this fraction of δ_s or a tenth of the block position
#: tolerance (the drift of a step is the local error; projecting at every step would cost a right-hand
#: side and the projections for nothing)
PROJECTION_TOL = 1e-3


def n_state(n_blocks: int, law: int) -> int:
    """Length of the state vector."""
    return 8 + 4 * n_blocks + (8 if law >= LAW_PID else 0)


# ---- work array (per trajectory): [δ (nb), F_n (nb), F_a (4), magnet flag, cos α (nb), sin α (nb),
#      block mode (nb: 0 free, 1 pinned; hybrid model only), pinned n_x (nb), n_y (nb), c_k (nb), ṙ (nb)]
@njit(cache=True, error_model="numpy")
def work_size(nb):
    return 9 * nb + 5


@njit(cache=True, error_model="numpy")
def mode_index(nb):
    """Index of block 0's mode (0 free, 1 pinned) in the work array."""
    return 4 * nb + 5


@njit(cache=True, error_model="numpy")
def prepare_work(p, opts):
    """Allocate a trajectory's work array and store cos α_k, sin α_k."""
    nb = opts[O_NBLOCKS]
    work = np.zeros(work_size(nb))
    for k in range(nb):
        work[2 * nb + 5 + k] = math.cos(p[P_ALPHA + k])
        work[3 * nb + 5 + k] = math.sin(p[P_ALPHA + k])
    return work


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
    tau = p[P_TAUD]
    kd = p[P_KDG]
    den = 1.0 + tau * tau * om * om
    re = p[P_KP] + kd * tau * om * om / den
    im = -p[P_KI] / om + kd * om / den
    gain = p[P_GAGS] * p[P_KIX]
    k = p[P_KXX] - gain * re
    c = -gain * im / om
    return k, c, math.sqrt(k * k + (c * om) * (c * om))


# ---------------------------------------------------------------------------------------------------
# Right-hand side
# ---------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _amb_forces(t, y, p, opts, dydt, work, kk, cc, kdyn):
    """Bearing forces F_a (left x, left y, right x, right y) into work; PID state derivatives into dydt.

    ``kk, cc, kdyn``: K, C, K_d of eqs. 5–6 at the current speed (the packed constants at constant speed).
    """
    nb = opts[O_NBLOCKS]
    law = opts[O_LAW]
    lsen = p[P_LC] if opts[O_SENSING] == 0 else p[P_LA]
    xo, yo, tx, ty = y[0], y[1], y[2], y[3]
    vx, vy, vtx, vty = y[4], y[5], y[6], y[7]
    ia = 2 * nb  # F_a offset in work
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
            dydt[ip + j] = s
            dydt[ip + 4 + j] = (s - filt) / p[P_TAUD]
            cur = -p[P_GAGS] * (p[P_KP] * s + p[P_KI] * integ + p[P_KDG] * (s - filt) / p[P_TAUD])
            if law == LAW_PID:
                f = p[P_KXX] * b + p[P_KIX] * cur
            else:
                lim = p[P_ILIM]
                if cur > lim:
                    cur = lim
                elif cur < -lim:
                    cur = -lim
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
                work[imode + 4 * nb + k] = ux * nx + uy * ny  # ṙ: zero on the constraint (projection test)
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


# ---------------------------------------------------------------------------------------------------
# Dormand–Prince 5(4) coefficients and dense output (Hairer, Nørsett & Wanner, DOPRI5)
# ---------------------------------------------------------------------------------------------------
C2, C3, C4, C5 = 0.2, 0.3, 0.8, 8.0 / 9.0
A21 = 0.2
A31, A32 = 3.0 / 40.0, 9.0 / 40.0
A41, A42, A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
A51, A52, A53, A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
A61, A62, A63, A64, A65 = 9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0
A71, A73, A74, A75, A76 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
E1, E3, E4, E5, E6, E7 = 71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0, 22.0 / 525.0, -1.0 / 40.0
D1, D3, D4 = -12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0, -10690763975.0 / 1880347072.0
D5, D6, D7 = 701980252875.0 / 199316789632.0, -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0

SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 10.0
EVENT_EDGE = 1e-3  # onsets closer than this fraction of the step to its ends are not cut out
MAX_EVENT_CUTS = 4  # cuts of one step before it is accepted as it is
SUB_POINTS = (0.25, 0.5, 0.75)


@njit(cache=True, error_model="numpy")
def _dense(rc, n, theta, out):
    """Dense output at θ ∈ [0, 1] of the last step: rc[0..4] are Hairer's coefficients."""
    t1 = 1.0 - theta
    for i in range(n):
        out[i] = rc[0, i] + theta * (rc[1, i] + t1 * (rc[2, i] + theta * (rc[3, i] + t1 * rc[4, i])))


@njit(cache=True, error_model="numpy")
def _dense_coefficients(rc, n, h, y, ynew, k1, k3, k4, k5, k6, k7):
    """Hairer's dense-output coefficients of the step y → ynew of size h."""
    for i in range(n):
        dif = ynew[i] - y[i]
        bsp = h * k1[i] - dif
        rc[0, i] = y[i]
        rc[1, i] = dif
        rc[2, i] = bsp
        rc[3, i] = dif - h * k7[i] - bsp
        rc[4, i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i])


@njit(cache=True, error_model="numpy")
def _locate_onset(rc, n, t, h, p, opts, work, k, ta, fa, tb, fb, ytmp, sgn=1.0, profile=False):
    """Root of f = sgn·δ_k on the dense interpolant in [ta, tb] (θ units), fa ≤ 0 < fb; Illinois regula falsi.

    sgn = 1 finds an onset (δ rising through 0), sgn = −1 a separation.
    Returns (θ_root, θ_right) with f(θ_right) > 0 and θ_right − θ_root ≤ 1e-12 (or 60 iterations).
    """
    side = 0
    for _ in range(60):
        if tb - ta <= 1e-12:
            break
        tm = (ta * fb - tb * fa) / (fb - fa)
        if not (ta < tm < tb):
            tm = 0.5 * (ta + tb)
        _dense(rc, n, tm, ytmp)
        if profile:  # the branch here, not in a shared dispatcher: see _block_gap_constant
            fm, _f = _penetration_profile(t + tm * h, ytmp, p, opts, work, k)
        else:
            fm, _f = _penetration_constant(t + tm * h, ytmp, p, opts, work, k)
        fm *= sgn
        if fm > 0.0:
            tb, fb = tm, fm
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            ta, fa = tm, fm
            if side == -1:
                fb *= 0.5
            side = -1
    return ta + (tb - ta) * 0.5, tb


@njit(cache=True, error_model="numpy")
def _touchdown_plane(y, la, limit2):
    """0 (left) or 1 (right) if the rotor axis lies beyond sqrt(limit2) at that bearing plane, else -1."""
    for side in range(2):
        z = -la if side == 0 else la
        bx = y[0] + z * y[3]
        by = y[1] - z * y[2]
        if bx * bx + by * by > limit2:
            return side
    return -1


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
    om2 = HERTZ_EXPONENT * p[P_KS] * math.exp(math.log(ds) / 9.0) / p[P_MS]
    return math.sqrt((delta - ds) ** 2 + rdot * rdot / om2), ds, fc


@njit(cache=True, error_model="numpy")
def _project_block(t, y, p, opts, work, k, radius):
    """Put block k at ``radius`` [m] from its hole centre along its present direction, with no radial
    velocity relative to the hole (the pinned constraint r = cl + δ_s, ṙ = 0).

    The radial relative velocity u_r is removed by an impulse J n between block and rotor (a perfectly
    plastic micro-impact at the block plane, J = u_r / (1/m_s + 1/m_r + z²/J_t)): the linear and angular
    momentum of rotor + blocks are unchanged (the position is moved for the block alone, by the drift)."""
    nb = opts[O_NBLOCKS]
    rate, ch, sh, _psidd = _hole_motion(t, p, opts)
    z = -p[P_LS] if k < nb // 2 else p[P_LS]
    rp = p[P_RP]
    ca = work[2 * nb + 5 + k] * ch - work[3 * nb + 5 + k] * sh
    sa = work[3 * nb + 5 + k] * ch + work[2 * nb + 5 + k] * sh
    hx = y[0] + z * y[3] + rp * ca
    hy = y[1] - z * y[2] + rp * sa
    hvx = y[4] + z * y[7] - rp * rate * sa
    hvy = y[5] - z * y[6] + rp * rate * ca
    ib = 8 + 2 * k
    iv = 8 + 2 * nb + 2 * k
    dx = y[ib] - hx
    dy = y[ib + 1] - hy
    r = math.sqrt(dx * dx + dy * dy)
    nx = dx / r
    ny = dy / r
    y[ib] = hx + radius * nx
    y[ib + 1] = hy + radius * ny
    ur = (y[iv] - hvx) * nx + (y[iv + 1] - hvy) * ny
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
def _project_samples(t, y, p, opts, work, pinned, radius):
    """Output sample y at t: the blocks with ``pinned[k]`` moved onto r = radius[k] with ṙ = 0 (the block
    alone, as :func:`_project_block` with ``impulse=False``, the hole angle computed once for all)."""
    nb = opts[O_NBLOCKS]
    rate, ch, sh, _psidd = _hole_motion(t, p, opts)
    rp = p[P_RP]
    for k in range(nb):
        if not pinned[k]:
            continue
        z = -p[P_LS] if k < nb // 2 else p[P_LS]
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
        y[ib] = hx + radius[k] * nx
        y[ib + 1] = hy + radius[k] * ny
        ur = (y[iv] - (y[4] + z * y[7] - rp * rate * sa)) * nx + (y[iv + 1] - (y[5] - z * y[6] + rp * rate * ca)) * ny
        y[iv] -= ur * nx
        y[iv + 1] -= ur * ny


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
                _project_block(t, y, p, opts, work, k, p[P_CL] + ds)
    if npin == 0:
        return 0
    rhs(t, y, p, opts, f, work)
    freed = 0
    for k in range(nb):
        if work[imode + k] != 0.0 and not work[nb + k] > 0.0:
            work[imode + k] = 0.0
            for i in range(2):
                y[8 + 2 * k + i] = ybak[8 + 2 * k + i]
                y[8 + 2 * nb + 2 * k + i] = ybak[8 + 2 * nb + 2 * k + i]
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
    side = 0
    for _ in range(60):
        if tb - ta <= 1e-12:
            break
        tm = (ta * fb - tb * fa) / (fb - fa)
        if not (ta < tm < tb):
            tm = 0.5 * (ta + tb)
        _dense(rc, n, tm, ytmp)
        rhs(t + tm * h, ytmp, p, opts, ftmp, work)
        stats[S_NFEV] += 1
        fm = -work[nb + k]
        if fm > 0.0:
            tb, fb = tm, fm
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            ta, fa = tm, fm
            if side == -1:
                fb *= 0.5
            side = -1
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
def _switch_modes(t, y, p, opts, f, work, f_new, d_new, open_imp, stats, ybak, drift_max):
    """After an accepted step of the hybrid model (y, f = rhs(t, y), F_n in f_new, δ in d_new): release the
    pinned blocks whose constraint force has reached zero (they leave the wall with δ = 0, ṙ = 0; their
    impact record closes), project the other pinned blocks onto r = cl + δ_s(F_n), ṙ = 0, and capture the
    free blocks that meet the capture criterion (projected; freed again if their constraint force is not
    positive).  Recomputes f (FSAL), f_new and d_new for the new state."""
    nb = opts[O_NBLOCKS]
    imode = mode_index(nb)
    for i in range(y.shape[0]):
        ybak[i] = y[i]
    captured = 0
    pinned = 0
    for k in range(nb):
        if work[imode + k] != 0.0:
            if f_new[k] <= 0.0:
                pinned += 1
                work[imode + k] = 0.0
                stats[S_RELEASES] += 1
                _project_block(t, y, p, opts, work, k, p[P_CL])
                if open_imp[k] >= 0:
                    open_imp[k] = -1
            else:
                ds = quasi_static_penetration(p, f_new[k])
                om2 = HERTZ_EXPONENT * p[P_KS] * math.exp(math.log(ds) / 9.0) / p[P_MS]
                rdot = work[imode + 4 * nb + k]
                if (d_new[k] - ds) ** 2 + rdot * rdot / om2 > min(PROJECTION_TOL * ds, drift_max) ** 2:
                    pinned += 1
                    _project_block(t, y, p, opts, work, k, p[P_CL] + ds)
        elif d_new[k] > 0.0:
            amp, ds, _fc = capture_amplitude(t, ybak, p, opts, work, k, f[4], f[5], f[6], f[7])
            if amp <= CAPTURE_KAPPA * ds:
                work[imode + k] = 2.0  # captured in this step (1 once confirmed below)
                captured += 1
                _project_block(t, y, p, opts, work, k, p[P_CL] + ds)
    if pinned + captured == 0:
        return  # no block released, projected or captured: nothing changed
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
                    for i in range(2):
                        y[8 + 2 * k + i] = ybak[8 + 2 * k + i]
                        y[8 + 2 * nb + 2 * k + i] = ybak[8 + 2 * nb + 2 * k + i]
                    freed += 1
        if freed > 0:
            rhs(t, y, p, opts, f, work)
            stats[S_NFEV] += 1
    for k in range(nb):
        d_new[k] = work[k]
        f_new[k] = work[nb + k]


@njit(cache=True, error_model="numpy")
def integrate_core(y0, p, opts, t0, t1, chunk, t_out, rtol_vec, atol_vec, h0, h_max, max_steps, store_idx,
                   y_store, imp_time, imp_block, imp_peak, open_imp, stats, y_end):
    """Integrate one trajectory from t0 to t1, storing y[store_idx] at every t_out.

    Parameters
    ----------
    y0 : (n,) initial state at t0;  p : packed parameters;  opts : option codes
    t1 : end time [s];  chunk : if > 0, steps also end exactly at t0 + k·chunk [s] — so one call over
        [t0, t1] takes the same steps as successive calls over [t0 + k·chunk, t0 + (k+1)·chunk]
        (used for progress reporting between calls; results do not depend on it)
    t_out : (m,) increasing sample times in [t0, t1] [s] (samples equal to t0 get the initial state)
    rtol_vec, atol_vec : (n,) per-component tolerances: scale_i = atol_i + rtol_i·max(|y_i|, |y_new,i|)
    h0 : initial step (≤ 0: automatic) [s];  h_max : largest step [s];  max_steps : step budget
    store_idx : (r,) int indices of the stored components;  y_store : (m, r) output
    imp_time, imp_block, imp_peak : impact log buffers (capacity = their length)
    open_imp : (n_blocks,) int, index of the open impact record per block or −1 (carried across calls);
        (2·n_blocks,) also carries the hybrid model's block modes in open_imp[n_blocks + k] (−1 unknown:
        derived from the state by the capture criterion, 0 free, 1 pinned), so that a run in several calls
        equals one call.  A length-n_blocks array derives the modes from the state at every call (what
        the Kalman filter's sigma points need)
    stats : (N_STATS,) accumulated statistics; stats[S_H] carries the step size across calls
    y_end : (n,) the state at t_out[-1] on return

    Returns
    -------
    int  status code (OK, STEP_UNDERFLOW, TOO_MANY_STEPS, NONFINITE, MAGNET_CONTACT, TOUCHDOWN,
         BLOCK_PENETRATION); on failure stats[S_TFAIL] holds the time and stats[S_WHERE] the state index /
         axis / bearing plane (0 left, 1 right) / block.
    """
    n = y0.shape[0]
    nb = opts[O_NBLOCKS]
    m_out = t_out.shape[0]
    cap = imp_time.shape[0]
    work = prepare_work(p, opts)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    k5 = np.empty(n)
    k6 = np.empty(n)
    k7 = np.empty(n)
    y = y0.copy()
    yt = np.empty(n)
    ynew = np.empty(n)
    ytmp = np.empty(n)
    rc = np.empty((5, n))
    d_old = np.empty(nb)
    d_new = np.empty(nb)
    stage_max = np.empty(nb)
    free = np.empty(nb, np.bool_)
    f_new = np.empty(nb)
    # hybrid block model (module docstring): modes in work, F_n of pinned blocks at the step start, the
    # smallest stage F_n (a release hidden inside a step), a right-hand side buffer for the release search
    hybrid = opts[O_BLOCK_MODEL] == BLOCK_HYBRID and nb > 0
    imode = mode_index(nb)
    carry = open_imp.shape[0] >= 2 * nb
    f_old = np.zeros(nb)
    pinned_step = np.zeros(nb, np.bool_)
    radius_step = np.zeros(nb)
    stage_fmin = np.empty(nb)
    ftmp = np.empty(n)
    # error-test scales: a pinned block's penetration is slaved, not integrated, so its positions and
    # velocities get the relative part rtol of the rotor's positions (free blocks: none, their contact is
    # resolved); equal to rtol_vec for the Hertz model
    rtol_eff = rtol_vec.copy()
    tangent_only = np.zeros(n, np.bool_)  # components of pinned blocks: tangential error only
    # largest drift of a pinned block off its constraint left unprojected [m]: PROJECTION_TOL·δ_s, and
    # never more than a tenth of the block position tolerance (so that the model converges with it)
    drift_max = np.inf
    for kb in range(nb):
        drift_max = min(drift_max, 0.1 * atol_vec[8 + 2 * kb])
    t = t0
    t_end = t1
    kstop = 1
    prof = has_profile(p, nb)  # a speed profile: the contact checks take its hole angles (see _penetration)
    nb_ev = nb if opts[O_EVENTS] == EVENTS_ON else 0  # blocks watched by the event logic
    max_norm = opts[O_ERROR_NORM] == NORM_MAX
    # touchdown check (module docstring): squared radius limit at the bearing planes; off for c <= 0
    backup = p[P_BACKUP]
    td_on = backup > 0.0
    td_limit2 = (backup * (1.0 + TOUCHDOWN_MARGIN)) ** 2
    la = p[P_LA]
    wall = p[P_CL]

    for i in range(n):
        if not math.isfinite(y[i]):
            stats[S_TFAIL] = t
            stats[S_WHERE] = i
            return NONFINITE
    side = _touchdown_plane(y, la, td_limit2) if td_on else -1
    if side >= 0:
        stats[S_TFAIL] = t
        stats[S_WHERE] = side
        return TOUCHDOWN
    known = hybrid and carry
    for kb in range(nb):
        if not (known and open_imp[nb + kb] >= 0):
            known = False
    if hybrid and not known:
        _derive_modes(t, y, p, opts, k1, work, True)
        stats[S_NFEV] += 2
    else:
        if hybrid:
            for kb in range(nb):
                work[imode + kb] = float(open_imp[nb + kb])
        rhs(t, y, p, opts, k1, work)
        stats[S_NFEV] += 1
    for kb in range(nb):
        d_old[kb] = work[kb]
        f_old[kb] = work[nb + kb]
    if hybrid:
        _pinned_tolerances(rtol_eff, tangent_only, rtol_vec, work, nb)
    iout = 0
    while iout < m_out and t_out[iout] <= t0:
        for j in range(store_idx.shape[0]):
            y_store[iout, j] = y[store_idx[j]]
        iout += 1
    ev_tol = 0.0
    for kb in range(nb):
        ev_tol = max(ev_tol, atol_vec[8 + 2 * kb])

    h = stats[S_H] if h0 <= 0.0 else h0
    if h <= 0.0:
        # initial guess from the scaled sizes of y and f (Hairer's first estimate)
        dn0 = 0.0
        dn1 = 0.0
        for i in range(n):
            sc = atol_vec[i] + rtol_vec[i] * abs(y[i])
            dn0 += (y[i] / sc) ** 2
            dn1 += (k1[i] / sc) ** 2
        dn0 = math.sqrt(dn0 / n)
        dn1 = math.sqrt(dn1 / n)
        h = 1e-6 if (dn0 < 1e-5 or dn1 < 1e-5) else 0.01 * dn0 / dn1
    h = min(h, h_max)
    last_rejected = False
    cuts = 0
    h_keep = 0.0

    while t < t_end:
        if stats[S_STEPS] >= max_steps:
            stats[S_TFAIL] = t
            stats[S_WHERE] = -1
            return TOO_MANY_STEPS
        stop = t_end
        if chunk > 0.0:
            while t0 + kstop * chunk <= t:
                kstop += 1
            stop = min(t_end, t0 + kstop * chunk)
            # a chunk boundary a rounding error short of t_end (k·chunk in floats vs t_end = n·dt) would
            # leave a last step below h_min (a spurious underflow): end the chunk at t_end, as the
            # wrapper's chunking does (it drops a last chunk shorter than 1e-9 chunk)
            if t_end - stop < 1e-9 * chunk:
                stop = t_end
        clipped = False
        if t + h >= stop or stop - (t + h) < 1e-9 * h:
            h = stop - t
            clipped = True
        t_new = stop if clipped else t + h
        h_min = 4.0 * 2.22e-16 * max(abs(t), abs(t_end)) + 1e-300
        if h < h_min:
            stats[S_TFAIL] = t
            stats[S_WHERE] = -1
            return STEP_UNDERFLOW

        # ---- the Runge–Kutta stages (δ of every stage state is watched for skipped impacts)
        for kb in range(nb):
            stage_max[kb] = -1.0
            stage_fmin[kb] = np.inf
        magnet = 0.0
        for i in range(n):
            yt[i] = y[i] + h * A21 * k1[i]
        rhs(t + C2 * h, yt, p, opts, k2, work)
        magnet = max(magnet, work[2 * nb + 4])
        for kb in range(nb):
            stage_max[kb] = max(stage_max[kb], work[kb])
        if hybrid:
            for kb in range(nb):
                if work[imode + kb] != 0.0:
                    stage_fmin[kb] = min(stage_fmin[kb], work[nb + kb])
        for i in range(n):
            yt[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i])
        rhs(t + C3 * h, yt, p, opts, k3, work)
        magnet = max(magnet, work[2 * nb + 4])
        for kb in range(nb):
            stage_max[kb] = max(stage_max[kb], work[kb])
        if hybrid:
            for kb in range(nb):
                if work[imode + kb] != 0.0:
                    stage_fmin[kb] = min(stage_fmin[kb], work[nb + kb])
        for i in range(n):
            yt[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i])
        rhs(t + C4 * h, yt, p, opts, k4, work)
        magnet = max(magnet, work[2 * nb + 4])
        for kb in range(nb):
            stage_max[kb] = max(stage_max[kb], work[kb])
        if hybrid:
            for kb in range(nb):
                if work[imode + kb] != 0.0:
                    stage_fmin[kb] = min(stage_fmin[kb], work[nb + kb])
        for i in range(n):
            yt[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i])
        rhs(t + C5 * h, yt, p, opts, k5, work)
        magnet = max(magnet, work[2 * nb + 4])
        for kb in range(nb):
            stage_max[kb] = max(stage_max[kb], work[kb])
        if hybrid:
            for kb in range(nb):
                if work[imode + kb] != 0.0:
                    stage_fmin[kb] = min(stage_fmin[kb], work[nb + kb])
        for i in range(n):
            yt[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i])
        rhs(t_new, yt, p, opts, k6, work)
        magnet = max(magnet, work[2 * nb + 4])
        for kb in range(nb):
            stage_max[kb] = max(stage_max[kb], work[kb])
        if hybrid:
            for kb in range(nb):
                if work[imode + kb] != 0.0:
                    stage_fmin[kb] = min(stage_fmin[kb], work[nb + kb])
        for i in range(n):
            ynew[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i])
        rhs(t_new, ynew, p, opts, k7, work)
        magnet = max(magnet, work[2 * nb + 4])
        stats[S_NFEV] += 6

        # ---- error estimate
        err = 0.0
        bad = -1
        for i in range(n):
            if not math.isfinite(ynew[i]) or not math.isfinite(k7[i]):
                bad = i
                break
            if hybrid and tangent_only[i]:
                continue  # a pinned block's position / velocity: its tangential error only, below
            if max_norm:
                sc = max(atol_vec[i], rtol_eff[i] * max(abs(y[i]), abs(ynew[i])))
                e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]) / sc
                err = max(err, e * e)
                continue
            sc = atol_vec[i] + rtol_eff[i] * max(abs(y[i]), abs(ynew[i]))
            e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]) / sc
            err += e * e
        if hybrid and bad < 0:
            # pinned blocks: the error along the wall's tangent t = (−n_y, n_x) (n of the step end); the
            # normal error of the position and of the velocity is what the projection onto the
            # constraint removes after the step
            for kb in range(nb):
                if work[imode + kb] == 0.0:
                    continue
                nx = work[imode + nb + kb]
                ny = work[imode + 2 * nb + kb]
                for i in (8 + 2 * kb, 8 + 2 * nb + 2 * kb):
                    ex = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i])
                    j = i + 1
                    ey = h * (E1 * k1[j] + E3 * k3[j] + E4 * k4[j] + E5 * k5[j] + E6 * k6[j] + E7 * k7[j])
                    size = max(math.sqrt(y[i] * y[i] + y[j] * y[j]), math.sqrt(ynew[i] * ynew[i] + ynew[j] * ynew[j]))
                    if max_norm:
                        sc = max(atol_vec[i], rtol_eff[i] * size)
                        err = max(err, ((ey * nx - ex * ny) / sc) ** 2)
                    else:
                        sc = atol_vec[i] + rtol_eff[i] * size
                        err += ((ey * nx - ex * ny) / sc) ** 2
        if bad >= 0 or magnet > 0.0:
            # a trial state left the model's domain: shrink; fail only when the step underflows
            stats[S_REJECTED] += 1
            h *= 0.25
            if h < h_min * 4.0:
                stats[S_TFAIL] = t
                if magnet > 0.0:
                    stats[S_WHERE] = magnet - 1.0
                    return MAGNET_CONTACT
                stats[S_WHERE] = bad
                return NONFINITE
            last_rejected = True
            continue
        err = math.sqrt(err) if max_norm else math.sqrt(err / n)
        if err > 1.0:
            stats[S_REJECTED] += 1
            last_rejected = True
            fac = max(FAC_MIN, SAFETY * err ** -0.2)
            # if a free block ends the trial step in contact, the error is the contact's: retry up to the
            # onset estimated on this step's interpolant instead of shrinking blindly
            theta_on = 2.0
            t_contact = np.inf
            for kb in range(nb_ev):
                if d_old[kb] <= 0.0 and work[kb] > 0.0:
                    if theta_on > 1.0:
                        _dense_coefficients(rc, n, h, y, ynew, k1, k3, k4, k5, k6, k7)
                    _tr, tcut = _locate_onset(rc, n, t, h, p, opts, work, kb, 0.0, d_old[kb], 1.0, work[kb], ytmp, 1.0, prof)
                    theta_on = min(theta_on, tcut)
                    if tcut <= EVENT_EDGE:  # the contact begins right at the step start
                        t_contact = min(t_contact, contact_time_estimate(t, y, p, opts, work, kb))
            if EVENT_EDGE < theta_on < 1.0:
                fac = theta_on
            h *= fac
            h = min(h, 0.1 * t_contact)
            continue
        fac = min(FAC_MAX, max(FAC_MIN, SAFETY * err ** -0.2)) if err > 0.0 else FAC_MAX
        if last_rejected:
            fac = min(fac, 1.0)
        h_next = h * fac

        # ---- dense output coefficients
        _dense_coefficients(rc, n, h, y, ynew, k1, k3, k4, k5, k6, k7)
        for kb in range(nb):
            d_new[kb] = work[kb]
            f_new[kb] = work[nb + kb]

        # ---- contact onsets: at the step end or at a dense sub-point, for blocks free at the start;
        #      separations (step end only) of blocks in contact at the start
        theta_first = 2.0
        theta_ev = 2.0
        theta_cut = 2.0
        block_first = -1
        tr = 0.0
        tcut = 0.0
        guard = False
        any_free = False
        for kb in range(nb):
            free[kb] = d_old[kb] <= 0.0 and not (hybrid and work[imode + kb] != 0.0)
            if free[kb]:
                any_free = True
        if any_free and nb_ev == 0:
            # no event location: an onset is only seen as a sign change of δ between the step ends
            # (its time, for the impact log only, is the root on the interpolant)
            for kb in range(nb):
                if free[kb] and d_new[kb] > 0.0:
                    tr, _tc = _locate_onset(rc, n, t, h, p, opts, work, kb, 0.0, d_old[kb], 1.0, d_new[kb], ytmp, 1.0, prof)
                    if tr < theta_first:
                        theta_first = tr
                        block_first = kb
        elif any_free:
            for kb in range(nb):
                if not free[kb]:
                    continue
                ta, fa = 0.0, d_old[kb]
                found = False
                for sp in SUB_POINTS:
                    _dense(rc, n, sp, ytmp)
                    if prof:
                        fs, _f = _penetration_profile(t + sp * h, ytmp, p, opts, work, kb)
                    else:
                        fs, _f = _penetration_constant(t + sp * h, ytmp, p, opts, work, kb)
                    if fs > 0.0:
                        tr, tcut = _locate_onset(rc, n, t, h, p, opts, work, kb, ta, fa, sp, fs, ytmp, 1.0, prof)
                        found = True
                        break
                    ta, fa = sp, fs
                if not found and d_new[kb] > 0.0:
                    tr, tcut = _locate_onset(rc, n, t, h, p, opts, work, kb, ta, fa, 1.0, d_new[kb], ytmp, 1.0, prof)
                    found = True
                if found:
                    if tr < theta_first:
                        theta_first = tr
                        block_first = kb
                    if tr < theta_ev:
                        theta_ev = tr
                        theta_cut = tcut
                elif stage_max[kb] > ev_tol:
                    guard = True
        for kb in range(nb_ev):
            if hybrid and work[imode + kb] != 0.0:
                # pinned: released when its constraint force reaches zero (located like a separation)
                if f_new[kb] <= 0.0:
                    tr, tcut = _locate_release(rc, n, t, h, p, opts, work, kb, -f_old[kb], -f_new[kb], ytmp, ftmp,
                                               stats)
                    if tr < theta_ev:
                        theta_ev = tr
                        theta_cut = tcut
                elif stage_fmin[kb] < 0.0:
                    guard = True  # a stage state would have released it: a release may hide inside
                continue
            if not free[kb] and d_new[kb] <= 0.0:
                tr, tcut = _locate_onset(rc, n, t, h, p, opts, work, kb, 0.0, -d_old[kb], 1.0, -d_new[kb], ytmp, -1.0, prof)
                if tr < theta_ev:
                    theta_ev = tr
                    theta_cut = tcut
        if block_first < 0 and guard and h > 64.0 * h_min:
            # a stage state penetrated but neither the end nor the sub-points: an impact may hide inside
            stats[S_REJECTED] += 1
            stats[S_GUARD] += 1
            h *= 0.5
            last_rejected = True
            continue
        if (EVENT_EDGE < theta_ev < 1.0 - EVENT_EDGE and cuts < MAX_EVENT_CUTS
                and theta_cut * h > 16.0 * h_min):
            # redo the step so that it ends just past the onset or separation
            if cuts == 0:
                h_keep = h_next
            cuts += 1
            stats[S_EVENT_CUTS] += 1
            h = theta_cut * h
            continue

        # ---- accept the step, unless the rotor left the touchdown-bearing clearance or a block went
        #      through its hole wall (the model does not hold there: stop, module docstring)
        side = _touchdown_plane(ynew, la, td_limit2) if td_on else -1
        if side >= 0:
            stats[S_TFAIL] = t_new
            stats[S_WHERE] = side
            return TOUCHDOWN
        for kb in range(nb):
            if d_new[kb] > wall:
                stats[S_TFAIL] = t_new
                stats[S_WHERE] = kb
                return BLOCK_PENETRATION
        if hybrid:
            # releases, projections, captures at the step end (before a sample there is stored, so that a
            # run continued from a stored end state is the same run); the interpolant keeps the step's
            for kb in range(nb):
                pinned_step[kb] = work[imode + kb] != 0.0
                radius_step[kb] = wall + quasi_static_penetration(p, f_old[kb])
            _switch_modes(t_new, ynew, p, opts, k7, work, f_new, d_new, open_imp, stats, ytmp, drift_max)
            _pinned_tolerances(rtol_eff, tangent_only, rtol_vec, work, nb)
        while iout < m_out and t_out[iout] <= t_new:
            if t_out[iout] >= t_new:
                for j in range(store_idx.shape[0]):
                    y_store[iout, j] = ynew[store_idx[j]]
            else:
                _dense(rc, n, (t_out[iout] - t) / h, ytmp)
                if hybrid and store_idx.shape[0] > 8:
                    # a pinned block's sample on its constraint (its normal error is not step-controlled:
                    # the projection removes it at the step end; the interpolant does not know that)
                    _project_samples(t_out[iout], ytmp, p, opts, work, pinned_step, radius_step)
                for j in range(store_idx.shape[0]):
                    y_store[iout, j] = ytmp[store_idx[j]]
            iout += 1
        for kb in range(nb):
            # close or update open impact records (peak over the step end and the sub-points)
            if open_imp[kb] >= 0:
                rec = open_imp[kb]
                pk = imp_peak[rec]
                for sp in SUB_POINTS:
                    _dense(rc, n, sp, ytmp)
                    if prof:
                        _d, fs = _penetration_profile(t + sp * h, ytmp, p, opts, work, kb)
                    else:
                        _d, fs = _penetration_constant(t + sp * h, ytmp, p, opts, work, kb)
                    pk = max(pk, fs)
                pk = max(pk, f_new[kb])
                imp_peak[rec] = pk
                if d_new[kb] <= 0.0:
                    open_imp[kb] = -1
        t_contact = np.inf
        if block_first >= 0:
            # open records for every block entering contact in this step (roots on the interpolant)
            for kb in range(nb):
                if not free[kb]:
                    continue
                if kb == block_first:
                    tr = theta_first
                else:
                    if d_new[kb] <= 0.0:
                        continue
                    tr, _tc = _locate_onset(rc, n, t, h, p, opts, work, kb, 0.0, d_old[kb], 1.0, d_new[kb], ytmp, 1.0, prof)
                if d_new[kb] > 0.0 and nb_ev > 0:
                    t_contact = min(t_contact, contact_time_estimate(t_new, ynew, p, opts, work, kb))
                nimp = int(stats[S_NIMPACTS])
                if nimp < cap:
                    imp_time[nimp] = t + tr * h
                    imp_block[nimp] = kb
                    imp_peak[nimp] = f_new[kb]
                    stats[S_NIMPACTS] += 1
                    open_imp[kb] = nimp if d_new[kb] > 0.0 else -1
                else:
                    stats[S_DROPPED] += 1
        for i in range(n):
            y[i] = ynew[i]
            k1[i] = k7[i]
        for kb in range(nb):
            d_old[kb] = d_new[kb]
            f_old[kb] = f_new[kb]
        t = t_new
        stats[S_STEPS] += 1
        last_rejected = False
        if cuts > 0:
            h_next = max(h_next, h_keep)
        # a contact just began: its first step a fraction of the expected contact duration
        h_next = min(h_next, 0.1 * t_contact)
        cuts = 0
        h = min(h_next, h_max)
        stats[S_H] = h

    for i in range(n):
        y_end[i] = y[i]
    if hybrid and carry:
        for kb in range(nb):
            open_imp[nb + kb] = int(work[imode + kb])
    return OK


# ---------------------------------------------------------------------------------------------------
# Drivers
# ---------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def integrate_one(y0, p, opts, t0, t_out, rtol_vec, atol_vec, h0, h_max, max_steps, store_idx, max_impacts):
    """One trajectory with fresh buffers; returns (status, y_store, stats, imp_time, imp_block, imp_peak, y_end)."""
    n = y0.shape[0]
    nb = opts[O_NBLOCKS]
    y_store = np.zeros((t_out.shape[0], store_idx.shape[0]))
    imp_time = np.zeros(max_impacts)
    imp_block = np.zeros(max_impacts, np.int64)
    imp_peak = np.zeros(max_impacts)
    open_imp = -np.ones(nb, np.int64)
    stats = np.zeros(N_STATS)
    y_end = np.zeros(n)
    status = integrate_core(y0, p, opts, t0, t_out[t_out.shape[0] - 1], 0.0, t_out, rtol_vec, atol_vec, h0, h_max,
                            max_steps, store_idx, y_store, imp_time, imp_block, imp_peak, open_imp, stats, y_end)
    return status, y_store, stats, imp_time, imp_block, imp_peak, y_end


@njit(cache=True, parallel=True, error_model="numpy")
def integrate_batch(y0, p, opts, t0, chunk, t_out, rtol_vec, atol_vec, h0, h_max, max_steps, store_idx, max_impacts):
    """Many trajectories in parallel (``prange``): y0[n_batch, n_state], p[n_batch, n_par], from t0 to t_out[-1].

    ``chunk`` as in :func:`integrate_core` (pass the wrapper's chunk length to reproduce ``simulate``).

    Returns (status[n_batch], y_store[n_batch, n_t, n_store], stats[n_batch, N_STATS],
    imp_time[n_batch, max_impacts], imp_block, imp_peak, n_impacts is stats[:, S_NIMPACTS]).
    """
    nbatch = y0.shape[0]
    n = y0.shape[1]
    nb = opts[O_NBLOCKS]
    m = t_out.shape[0]
    y_store = np.zeros((nbatch, m, store_idx.shape[0]))
    stats = np.zeros((nbatch, N_STATS))
    status = np.zeros(nbatch, np.int64)
    imp_time = np.zeros((nbatch, max_impacts))
    imp_block = np.zeros((nbatch, max_impacts), np.int64)
    imp_peak = np.zeros((nbatch, max_impacts))
    for b in prange(nbatch):
        open_imp = -np.ones(nb, np.int64)
        y_end = np.zeros(n)
        st = np.zeros(N_STATS)  # private: the rows of ``stats`` share cache lines between threads
        status[b] = integrate_core(y0[b], p[b], opts, t0, t_out[m - 1], chunk, t_out, rtol_vec, atol_vec, h0,
                                   h_max, max_steps, store_idx, y_store[b], imp_time[b], imp_block[b],
                                   imp_peak[b], open_imp, st, y_end)
        for i in range(N_STATS):
            stats[b, i] = st[i]
    return status, y_store, stats, imp_time, imp_block, imp_peak


@njit(cache=True, parallel=True, error_model="numpy")
def advance_batch(y, p, opts, t0, t1, rtol_vec, atol_vec, h0, h_max, max_steps):
    """Advance a batch of states y[n_batch, n_state] from t0 to t1 in place (Kalman predict step).

    No dense output is stored.  Returns (status[n_batch], stats[n_batch, N_STATS]).
    """
    nbatch = y.shape[0]
    n = y.shape[1]
    nb = opts[O_NBLOCKS]
    stats = np.zeros((nbatch, N_STATS))
    status = np.zeros(nbatch, np.int64)
    t_out = np.array([t1])
    store_idx = np.zeros(0, np.int64)
    for b in prange(nbatch):
        y_store = np.zeros((1, 0))
        imp_time = np.zeros(0)
        imp_block = np.zeros(0, np.int64)
        imp_peak = np.zeros(0)
        open_imp = -np.ones(nb, np.int64)
        y_end = np.zeros(n)
        st = np.zeros(N_STATS)
        status[b] = integrate_core(y[b].copy(), p[b], opts, t0, t1, 0.0, t_out, rtol_vec, atol_vec, h0, h_max,
                                   max_steps, store_idx, y_store, imp_time, imp_block, imp_peak, open_imp, st,
                                   y_end)
        for i in range(N_STATS):
            stats[b, i] = st[i]
        for i in range(n):
            y[b, i] = y_end[i]
    return status, stats


@njit(cache=True, error_model="numpy")
def outputs_from_states(t, y_full, p, opts):
    """Penetrations δ (m, nb), normal forces F_n (m, nb) and bearing forces F_a (m, 4) at stored states.

    Hybrid block model: the mode of each block at a sample is the capture criterion's (a pinned block's
    force is its constraint force; the stored states are not projected)."""
    m = t.shape[0]
    n = y_full.shape[1]
    nb = opts[O_NBLOCKS]
    work = prepare_work(p, opts)
    dydt = np.empty(n)
    delta = np.zeros((m, nb))
    fn = np.zeros((m, nb))
    fa = np.zeros((m, 4))
    hybrid = opts[O_BLOCK_MODEL] == BLOCK_HYBRID and nb > 0
    ys = np.empty(n)
    for i in range(m):
        if hybrid:
            for j in range(n):
                ys[j] = y_full[i, j]
            _derive_modes(t[i], ys, p, opts, dydt, work, False)
            for k in range(nb):
                if work[nb + k] < 0.0:
                    work[nb + k] = 0.0
        else:
            rhs(t[i], y_full[i], p, opts, dydt, work)
        for k in range(nb):
            delta[i, k] = work[k]
            fn[i, k] = work[nb + k]
        for j in range(4):
            fa[i, j] = work[2 * nb + j]
    return delta, fn, fa


@njit(cache=True, error_model="numpy")
def rhs_once(t, y, p, opts):
    """dy/dt at one state (allocating; for tests and the Python reference comparison)."""
    dydt = np.zeros(y.shape[0])
    work = prepare_work(p, opts)
    rhs(t, y, p, opts, dydt, work)
    return dydt


# ---------------------------------------------------------------------------------------------------
# Classic fixed-step Runge–Kutta (RK4): the study's "fourth order Runge–Kutta" at a hand-chosen step
# ---------------------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _hermite(n, theta, h, y, f, ynew, fnew, out):
    """Cubic Hermite interpolant at θ ∈ [0, 1] of a step of size h from (y, f) to (ynew, fnew)."""
    t2 = theta * theta
    t3 = t2 * theta
    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
    h10 = t3 - 2.0 * t2 + theta
    h01 = -2.0 * t3 + 3.0 * t2
    h11 = t3 - t2
    for i in range(n):
        out[i] = h00 * y[i] + h10 * h * f[i] + h01 * ynew[i] + h11 * h * fnew[i]


@njit(cache=True, error_model="numpy")
def _store_step_samples(t_out, iout, t, h, t_new, y, f, ynew, fnew, store_idx, y_store, ytmp):
    """Store every sample t_out[iout…] ≤ t_new of the step (t, y, f) → (t_new, ynew, fnew): the step end's
    value on it, the cubic Hermite interpolant inside.  Returns the next sample index."""
    n = y.shape[0]
    while iout < t_out.shape[0] and t_out[iout] <= t_new:
        if t_out[iout] >= t_new - 1e-9 * h:
            for j in range(store_idx.shape[0]):
                y_store[iout, j] = ynew[store_idx[j]]
        else:
            _hermite(n, (t_out[iout] - t) / h, h, y, f, ynew, fnew, ytmp)
            for j in range(store_idx.shape[0]):
                y_store[iout, j] = ytmp[store_idx[j]]
        iout += 1
    return iout


@njit(cache=True, error_model="numpy")
def _log_step_end_impacts(t, h, nb, work, d_old, open_imp, imp_time, imp_block, imp_peak, stats):
    """Impact log from δ at the step ends (work holds δ, F_n at the new end): a record opens when δ turns
    positive (onset time linear in δ), takes the peak F_n of the step ends, closes when δ ≤ 0."""
    cap = imp_time.shape[0]
    for kb in range(nb):
        d_new = work[kb]
        if open_imp[kb] >= 0:
            rec = open_imp[kb]
            imp_peak[rec] = max(imp_peak[rec], work[nb + kb])
            if d_new <= 0.0:
                open_imp[kb] = -1
        elif d_old[kb] <= 0.0 and d_new > 0.0:
            nimp = int(stats[S_NIMPACTS])
            if nimp < cap:
                imp_time[nimp] = t + h * d_old[kb] / (d_old[kb] - d_new)
                imp_block[nimp] = kb
                imp_peak[nimp] = work[nb + kb]
                stats[S_NIMPACTS] += 1
                open_imp[kb] = nimp
            else:
                stats[S_DROPPED] += 1
        d_old[kb] = d_new


@njit(cache=True, error_model="numpy")
def _start_fixed_output_run(t_start, y, p, opts, f, work, d_old, t_out, store_idx, y_store, stats):
    """Common start of the RK4/RKF45 drivers: check y, f = rhs(t_start, y), δ into d_old, samples at
    t ≤ t_start get y.  Returns (status, index of the next sample)."""
    n = y.shape[0]
    for i in range(n):
        if not math.isfinite(y[i]):
            stats[S_TFAIL] = t_start
            stats[S_WHERE] = i
            return NONFINITE, 0
    rhs(t_start, y, p, opts, f, work)
    stats[S_NFEV] += 1
    for kb in range(opts[O_NBLOCKS]):
        d_old[kb] = work[kb]
    iout = 0
    while iout < t_out.shape[0] and t_out[iout] <= t_start:
        for j in range(store_idx.shape[0]):
            y_store[iout, j] = y[store_idx[j]]
        iout += 1
    return OK, iout


@njit(cache=True, error_model="numpy")
def rk4_step_count(t0, t1, h):
    """Number of RK4 steps from t0 to t1 at step h (the last may be shorter than h)."""
    return max(1, int(math.ceil((t1 - t0) / h - 1e-9)))


@njit(cache=True, error_model="numpy")
def integrate_rk4(y0, p, opts, t0, t1, h, i0, i1, t_out, store_idx, y_store, imp_time, imp_block, imp_peak,
                  open_imp, stats, y_end):
    """Steps i0 … i1 − 1 of the classic RK4 method on the grid t_i = t0 + i·h, t_N = t1.

    The grid has N = rk4_step_count(t0, t1, h) steps; step i goes from t_i to t_{i+1} (computed as
    t0 + i·h, no drift); the last one (i = N − 1) ends at t1, shortened when (t1 − t0)/h is not a whole
    number (within 1e-9).  Running [0, N) at once or in pieces [i0, i1) gives bit-identical results.
    No error control and no event location.

    Parameters
    ----------
    y0 : (n,) state at t_{i0};  p : packed parameters;  opts : option codes (O_EVENTS and O_ERROR_NORM
        are ignored)
    t0, t1 : start and end of the whole run [s];  h : step [s] (> 0);  i0, i1 : the steps to take
    t_out : (m,) increasing sample times in [t_{i0}, t_{i1}] [s]: t_{i0} gets y0, others the cubic
        Hermite interpolant of the step containing them (the step-end value when they fall on one)
    store_idx, y_store, imp_time, imp_block, imp_peak, open_imp, stats, y_end : as in
        :func:`integrate_core`.  Impacts: a record opens when δ_k turns positive between two step ends
        (onset time interpolated linearly in δ), its peak is F_n at the step ends, it closes when δ_k ≤ 0.

    Returns
    -------
    int  status code: OK, NONFINITE (stats[S_TFAIL] = time, stats[S_WHERE] = state index) or
         MAGNET_CONTACT (stats[S_WHERE] = axis), as :func:`integrate_core`.
    """
    n = y0.shape[0]
    nb = opts[O_NBLOCKS]
    work = prepare_work(p, opts)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    fnew = np.empty(n)
    y = y0.copy()
    yt = np.empty(n)
    ynew = np.empty(n)
    ytmp = np.empty(n)
    d_old = np.empty(nb)
    stats[S_H] = h
    n_steps = rk4_step_count(t0, t1, h)
    ta = t1 if i0 >= n_steps else t0 + i0 * h
    status, iout = _start_fixed_output_run(ta, y, p, opts, k1, work, d_old, t_out, store_idx, y_store, stats)
    if status != OK:
        return status
    for istep in range(i0, min(i1, n_steps)):
        t = t0 + istep * h
        t_new = t1 if istep == n_steps - 1 else t0 + (istep + 1) * h
        hs = t_new - t
        magnet = 0.0
        for i in range(n):
            yt[i] = y[i] + 0.5 * hs * k1[i]
        rhs(t + 0.5 * hs, yt, p, opts, k2, work)
        magnet = max(magnet, work[2 * nb + 4])
        for i in range(n):
            yt[i] = y[i] + 0.5 * hs * k2[i]
        rhs(t + 0.5 * hs, yt, p, opts, k3, work)
        magnet = max(magnet, work[2 * nb + 4])
        for i in range(n):
            yt[i] = y[i] + hs * k3[i]
        rhs(t_new, yt, p, opts, k4, work)
        magnet = max(magnet, work[2 * nb + 4])
        for i in range(n):
            ynew[i] = y[i] + hs / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        rhs(t_new, ynew, p, opts, fnew, work)  # the next step's first stage
        magnet = max(magnet, work[2 * nb + 4])
        stats[S_NFEV] += 4
        bad = -1
        for i in range(n):
            if not (math.isfinite(ynew[i]) and math.isfinite(fnew[i])):
                bad = i
                break
        if bad >= 0 or magnet > 0.0:
            stats[S_TFAIL] = t
            if magnet > 0.0:
                stats[S_WHERE] = magnet - 1.0
                return MAGNET_CONTACT
            stats[S_WHERE] = bad
            return NONFINITE
        iout = _store_step_samples(t_out, iout, t, hs, t_new, y, k1, ynew, fnew, store_idx, y_store, ytmp)
        _log_step_end_impacts(t, hs, nb, work, d_old, open_imp, imp_time, imp_block, imp_peak, stats)
        for i in range(n):
            y[i] = ynew[i]
            k1[i] = fnew[i]
        stats[S_STEPS] += 1
    for i in range(n):
        y_end[i] = y[i]
    return OK


@njit(cache=True, parallel=True, error_model="numpy")
def integrate_rk4_batch(y0, p, opts, t0, h, t_out, store_idx, max_impacts):
    """Many RK4 trajectories in parallel (``prange``): y0[n_batch, n_state], p[n_batch, n_par], from t0 to
    t_out[-1] at the constant step h [s].

    Returns (status[n_batch], y_store[n_batch, n_t, n_store], stats[n_batch, N_STATS],
    imp_time[n_batch, max_impacts], imp_block, imp_peak), as :func:`integrate_batch`.
    """
    nbatch = y0.shape[0]
    n = y0.shape[1]
    nb = opts[O_NBLOCKS]
    m = t_out.shape[0]
    y_store = np.zeros((nbatch, m, store_idx.shape[0]))
    stats = np.zeros((nbatch, N_STATS))
    status = np.zeros(nbatch, np.int64)
    imp_time = np.zeros((nbatch, max_impacts))
    imp_block = np.zeros((nbatch, max_impacts), np.int64)
    imp_peak = np.zeros((nbatch, max_impacts))
    for b in prange(nbatch):
        open_imp = -np.ones(nb, np.int64)
        y_end = np.zeros(n)
        st = np.zeros(N_STATS)
        status[b] = integrate_rk4(y0[b], p[b], opts, t0, t_out[m - 1], h, 0, rk4_step_count(t0, t_out[m - 1], h),
                                  t_out, store_idx, y_store[b], imp_time[b], imp_block[b], imp_peak[b],
                                  open_imp, st, y_end)
        for i in range(N_STATS):
            stats[b, i] = st[i]
    return status, y_store, stats, imp_time, imp_block, imp_peak


# ---------------------------------------------------------------------------------------------------
# Runge–Kutta–Fehlberg 4(5) advancing the 4th-order solution: "a variable time-step fourth order RK"
# ---------------------------------------------------------------------------------------------------
# Fehlberg's pair (Hairer, Nørsett & Wanner I, Table II.5.1).  The step is taken with the 4th-order
# weights B4 and controlled by the difference to the 5th-order ones (no local extrapolation), as in
# codes that advertise a "variable-step fourth-order Runge–Kutta".  Its stability function on the
# imaginary axis exceeds 1 for 0 < h·ω < 2.4 (R(w) = Σ_{k≤4} w^k/k! + w⁵/104), unlike RK4's.
F_C = (0.0, 0.25, 0.375, 12.0 / 13.0, 1.0, 0.5)
F_A2 = (0.25,)
F_A3 = (3.0 / 32.0, 9.0 / 32.0)
F_A4 = (1932.0 / 2197.0, -7200.0 / 2197.0, 7296.0 / 2197.0)
F_A5 = (439.0 / 216.0, -8.0, 3680.0 / 513.0, -845.0 / 4104.0)
F_A6 = (-8.0 / 27.0, 2.0, -3544.0 / 2565.0, 1859.0 / 4104.0, -11.0 / 40.0)
F_B4 = (25.0 / 216.0, 0.0, 1408.0 / 2565.0, 2197.0 / 4104.0, -0.2, 0.0)
F_B5 = (16.0 / 135.0, 0.0, 6656.0 / 12825.0, 28561.0 / 56430.0, -9.0 / 50.0, 2.0 / 55.0)


@njit(cache=True, error_model="numpy")
def integrate_rkf45(y0, p, opts, t0, t1, chunk, t_out, rtol_vec, atol_vec, h0, h_max, max_steps, store_idx,
                    y_store, imp_time, imp_block, imp_peak, open_imp, stats, y_end):
    """Integrate one trajectory from t0 to t1 with Fehlberg 4(5), advancing the 4th-order solution.

    Arguments, outputs and status codes as :func:`integrate_core` (``chunk``, stats[S_H] carried across
    calls, O_ERROR_NORM chooses the RMS or the max norm; O_EVENTS is ignored: there is no event
    location).  Step control: h_new = h·min(5, max(0.2, 0.9·err^(−1/5))).  Samples: cubic Hermite of
    the step; impacts: sign changes of δ between step ends (onset time linear in δ), as
    :func:`integrate_rk4`.
    """
    n = y0.shape[0]
    nb = opts[O_NBLOCKS]
    work = prepare_work(p, opts)
    kk = np.empty((6, n))
    fnew = np.empty(n)
    y = y0.copy()
    yt = np.empty(n)
    ynew = np.empty(n)
    ytmp = np.empty(n)
    d_old = np.empty(nb)
    max_norm = opts[O_ERROR_NORM] == NORM_MAX
    status, iout = _start_fixed_output_run(t0, y, p, opts, kk[0], work, d_old, t_out, store_idx, y_store, stats)
    if status != OK:
        return status
    t = t0
    kstop = 1
    h = stats[S_H] if h0 <= 0.0 else h0
    if h <= 0.0:
        h = 1e-6
    h = min(h, h_max)
    while t < t1:
        if stats[S_STEPS] >= max_steps:
            stats[S_TFAIL] = t
            stats[S_WHERE] = -1
            return TOO_MANY_STEPS
        stop = t1
        if chunk > 0.0:
            while t0 + kstop * chunk <= t:
                kstop += 1
            stop = min(t1, t0 + kstop * chunk)
            if t1 - stop < 1e-9 * chunk:
                stop = t1
        clipped = False
        if t + h >= stop or stop - (t + h) < 1e-9 * h:
            h = stop - t
            clipped = True
        t_new = stop if clipped else t + h
        h_min = 4.0 * 2.22e-16 * max(abs(t), abs(t1)) + 1e-300
        if h < h_min:
            stats[S_TFAIL] = t
            stats[S_WHERE] = -1
            return STEP_UNDERFLOW
        magnet = 0.0
        for s in range(1, 6):
            for i in range(n):
                acc = 0.0
                if s == 1:
                    acc = F_A2[0] * kk[0, i]
                elif s == 2:
                    acc = F_A3[0] * kk[0, i] + F_A3[1] * kk[1, i]
                elif s == 3:
                    acc = F_A4[0] * kk[0, i] + F_A4[1] * kk[1, i] + F_A4[2] * kk[2, i]
                elif s == 4:
                    acc = F_A5[0] * kk[0, i] + F_A5[1] * kk[1, i] + F_A5[2] * kk[2, i] + F_A5[3] * kk[3, i]
                else:
                    acc = (F_A6[0] * kk[0, i] + F_A6[1] * kk[1, i] + F_A6[2] * kk[2, i] + F_A6[3] * kk[3, i]
                           + F_A6[4] * kk[4, i])
                yt[i] = y[i] + h * acc
            rhs(t + F_C[s] * h, yt, p, opts, kk[s], work)
            magnet = max(magnet, work[2 * nb + 4])
        err = 0.0
        bad = -1
        for i in range(n):
            s4 = 0.0
            s5 = 0.0
            for s in range(6):
                s4 += F_B4[s] * kk[s, i]
                s5 += F_B5[s] * kk[s, i]
            ynew[i] = y[i] + h * s4
            if not math.isfinite(ynew[i]):
                bad = i
                break
            e = h * (s5 - s4)
            if max_norm:
                sc = max(atol_vec[i], rtol_vec[i] * max(abs(y[i]), abs(ynew[i])))
                err = max(err, (e / sc) ** 2)
            else:
                sc = atol_vec[i] + rtol_vec[i] * max(abs(y[i]), abs(ynew[i]))
                err += (e / sc) ** 2
        stats[S_NFEV] += 5
        if bad >= 0 or magnet > 0.0:
            stats[S_REJECTED] += 1
            h *= 0.25
            if h < h_min * 4.0:
                stats[S_TFAIL] = t
                if magnet > 0.0:
                    stats[S_WHERE] = magnet - 1.0
                    return MAGNET_CONTACT
                stats[S_WHERE] = bad
                return NONFINITE
            continue
        err = math.sqrt(err) if max_norm else math.sqrt(err / n)
        fac = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 * err ** -0.2))
        if err > 1.0:
            stats[S_REJECTED] += 1
            h *= fac
            continue
        rhs(t_new, ynew, p, opts, fnew, work)  # the next step's first stage
        stats[S_NFEV] += 1
        bad = -1
        for i in range(n):
            if not math.isfinite(fnew[i]):
                bad = i
                break
        if bad >= 0 or work[2 * nb + 4] > 0.0:
            stats[S_REJECTED] += 1
            h *= 0.25
            if h < h_min * 4.0:
                stats[S_TFAIL] = t
                if work[2 * nb + 4] > 0.0:
                    stats[S_WHERE] = work[2 * nb + 4] - 1.0
                    return MAGNET_CONTACT
                stats[S_WHERE] = bad
                return NONFINITE
            continue
        iout = _store_step_samples(t_out, iout, t, h, t_new, y, kk[0], ynew, fnew, store_idx, y_store, ytmp)
        _log_step_end_impacts(t, h, nb, work, d_old, open_imp, imp_time, imp_block, imp_peak, stats)
        for i in range(n):
            y[i] = ynew[i]
            kk[0, i] = fnew[i]
        t = t_new
        stats[S_STEPS] += 1
        h = min(h * fac, h_max)
        stats[S_H] = h
    for i in range(n):
        y_end[i] = y[i]
    return OK


@njit(cache=True, parallel=True, error_model="numpy")
def integrate_rkf45_batch(y0, p, opts, t0, chunk, t_out, rtol_vec, atol_vec, h0, h_max, max_steps, store_idx,
                          max_impacts):
    """Many Fehlberg 4(5) trajectories in parallel (``prange``); arguments and returns as :func:`integrate_batch`."""
    nbatch = y0.shape[0]
    n = y0.shape[1]
    nb = opts[O_NBLOCKS]
    m = t_out.shape[0]
    y_store = np.zeros((nbatch, m, store_idx.shape[0]))
    stats = np.zeros((nbatch, N_STATS))
    status = np.zeros(nbatch, np.int64)
    imp_time = np.zeros((nbatch, max_impacts))
    imp_block = np.zeros((nbatch, max_impacts), np.int64)
    imp_peak = np.zeros((nbatch, max_impacts))
    for b in prange(nbatch):
        open_imp = -np.ones(nb, np.int64)
        y_end = np.zeros(n)
        st = np.zeros(N_STATS)
        status[b] = integrate_rkf45(y0[b], p[b], opts, t0, t_out[m - 1], chunk, t_out, rtol_vec, atol_vec, h0,
                                    h_max, max_steps, store_idx, y_store[b], imp_time[b], imp_block[b],
                                    imp_peak[b], open_imp, st, y_end)
        for i in range(N_STATS):
            stats[b, i] = st[i]
    return status, y_store, stats, imp_time, imp_block, imp_peak
