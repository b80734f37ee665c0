"""Packed parameter layout, option and status codes, statistics slots and the work array of the kernels.

The layout is documented once, in the docstring of :mod:`amb_validate.sim.kernels` (the import facade).
"""

from __future__ import annotations

import math

import numpy as np
from amb_validate.sim._jit_cache import njit

# ---- packed parameters ----------------------------------------------------------------------------
P_OMEGA, P_MR, P_J, P_JZ, P_ER, P_GX, P_GY, P_LA, P_LC, P_LS = range(10)
P_K, P_C, P_KDYN, P_KXX, P_KIX, P_GAGS, P_KP, P_KI, P_KDG, P_TAUD = range(10, 20)
P_X0, P_ILIM, P_MAG, P_I0, P_MS, P_KS, P_CS, P_CL, P_RP, P_UPHASE = range(20, 30)
P_BACKUP = 30
# the controller as the rig has it (model/controller.py; all 0: the continuous PID of eq. 4, bit for bit)
P_CTRL_PERIOD = 31  # sample period T_s of the sampled PID [s] (0: continuous)
P_CTRL_DELAY = 32  # loop delay T [s] (sampled controller: output applied T after its sample)
P_AMP_TAU = 33  # time constant of the first-order current amplifier [s] (0: ideal)
P_AA_TAU = 34  # time constant of the first-order sensor anti-alias filter [s] (0: none)
#: couple unbalance (c_x, c_y) = |C| (cos γ, sin γ) in the shaft frame [kg m²] (0, 0: none, the arithmetic skipped)
P_UCX, P_UCY = 35, 36
P_ALPHA = 37
#: numbers per injection component (axis, amplitude, f0, rate, phase, t_start, t_end)
INJ_FIELDS = 7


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
# the controller chain (PID laws; zeros: the continuous PID, so a zeroed options vector keeps it):
# O_CONTROLLER: CONTROLLER_CONTINUOUS or CONTROLLER_SAMPLED (the PID's states change at the sample
#   instants only, DOPRI5 integrate_core; see "Sampled controller" in the kernels' docstring);
# O_DELAY_PERIODS: m, the whole sample periods in the delay (the delay line holds m + 1 commands);
# O_AMPLIFIER, O_ANTIALIAS: 1 when the amplifier / the anti-alias filter has a state (4 each)
O_CONTROLLER, O_DELAY_PERIODS, O_AMPLIFIER, O_ANTIALIAS = 10, 11, 12, 13
N_OPTS = 14
CONTROLLER_CONTINUOUS, CONTROLLER_SAMPLED = 0, 1
#: controller instants closer than this fraction of T_s to a step end are taken at that step end (the
#: instants are k T_s and k T_s + δ in floats: a chunk boundary a rounding error away must not leave a
#: sub-ulp step)
CONTROLLER_TIME_RTOL = 1e-9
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
#: a pinned block is projected back onto its constraint (r = cl + δ_s(F_n), ṙ = dδ_s/dt) after a step when
#: its drift sqrt((δ − δ_s)² + ((ṙ − dδ_s/dt)/Ω_c)²) exceeds this fraction of δ_s or a tenth of the block position
#: tolerance (the drift of a step is the local error; projecting at every step would cost a right-hand
#: side and the projections for nothing)
PROJECTION_TOL = 1e-3
#: a pinned block's penetration rate dδ_s/dt = (9/10) δ_s (dF_n/dt)/F_n: dF_n/dt from F_n at the step end and
#: at RATE_FRACTION of the step before it on the trajectory's tangent (one right-hand side), the time
#: difference kept within [RATE_DT_MIN, RATE_DT_MAX] s, far inside the time scale of F_n's own variation
#: (a swinging block's, a few kHz).  Against a Richardson-extrapolated central difference on swinging
#: states (independent review, 2026-12-18) the backward difference's relative error was 9e-5 median and
#: 2e-3 at most at 1e-8 s, about 1e-6 at 1e-10 s; the rate is an O(δ_s/cl) correction, so either is far
#: below what it corrects.  Known limit: a step end on a discontinuity of the right-hand side in time (a
#: speed-profile knot or an injection edge exactly at the step end) gives the rate of the side before it
#: for one step, until the next projection
RATE_FRACTION = 1e-3
RATE_DT_MIN, RATE_DT_MAX = 1e-10, 1e-8


def n_state(n_blocks: int, law: int, antialias: int = 0, amplifier: int = 0, sampled: int = 0,
            delay_periods: int = 0) -> int:
    """Length of the state vector (the controller chain's states for the PID laws only)."""
    if law < LAW_PID:
        return 8 + 4 * n_blocks
    return 8 + 4 * n_blocks + 8 + controller_extra_states(antialias, amplifier, sampled, delay_periods)


def controller_extra_states(antialias: int, amplifier: int, sampled: int, delay_periods: int) -> int:
    """States of the controller chain after the PID's 8: filter s_f (4), amplifier current (4), the held
    command (4) and the delay line of m + 1 commands (4 each) of a sampled controller."""
    n = 4 * int(bool(antialias)) + 4 * int(bool(amplifier))
    if sampled:
        n += 4 + 4 * (int(delay_periods) + 1)
    return n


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

__all__ = ['P_OMEGA', 'P_MR', 'P_J', 'P_JZ', 'P_ER', 'P_GX', 'P_GY', 'P_LA', 'P_LC', 'P_LS', 'P_K', 'P_C', 'P_KDYN', 'P_KXX', 'P_KIX', 'P_GAGS', 'P_KP', 'P_KI', 'P_KDG', 'P_TAUD', 'P_X0', 'P_ILIM', 'P_MAG', 'P_I0', 'P_MS', 'P_KS', 'P_CS', 'P_CL', 'P_RP', 'P_UPHASE', 'P_BACKUP', 'P_CTRL_PERIOD', 'P_CTRL_DELAY', 'P_AMP_TAU', 'P_AA_TAU', 'P_UCX', 'P_UCY', 'P_ALPHA', 'INJ_FIELDS', 'n_params', 'profile_index', 'O_LAW', 'O_SENSING', 'O_HOLES_ROTATE', 'O_BLOCK_GRAVITY', 'O_REACTION', 'O_NBLOCKS', 'O_ROTOR_FIXED', 'O_EVENTS', 'O_ERROR_NORM', 'O_BLOCK_MODEL', 'O_CONTROLLER', 'O_DELAY_PERIODS', 'O_AMPLIFIER', 'O_ANTIALIAS', 'N_OPTS', 'CONTROLLER_CONTINUOUS', 'CONTROLLER_SAMPLED', 'CONTROLLER_TIME_RTOL', 'BLOCK_HERTZ', 'BLOCK_HYBRID', 'BLOCK_MODEL_CODES', 'EVENTS_ON', 'EVENTS_OFF', 'NORM_RMS', 'NORM_MAX', 'LAW_STIFFNESS_DAMPING', 'LAW_DYNAMIC_STIFFNESS', 'LAW_PID', 'LAW_PID_NONLINEAR', 'LAW_CODES', 'SENSING_CODES', 'REACTION_CODES', 'OK', 'STEP_UNDERFLOW', 'TOO_MANY_STEPS', 'NONFINITE', 'MAGNET_CONTACT', 'TOUCHDOWN', 'BLOCK_PENETRATION', 'S_H', 'S_STEPS', 'S_REJECTED', 'S_NFEV', 'S_NIMPACTS', 'S_TFAIL', 'S_WHERE', 'S_DROPPED', 'S_EVENT_CUTS', 'S_GUARD', 'S_CAPTURES', 'S_RELEASES', 'N_STATS', 'HERTZ_EXPONENT', 'TOUCHDOWN_MARGIN', 'CAPTURE_KAPPA', 'QUASI_STATIC_EXPONENT', 'PROJECTION_TOL', 'RATE_FRACTION', 'RATE_DT_MIN', 'RATE_DT_MAX', 'n_state', 'controller_extra_states', 'work_size', 'mode_index', 'prepare_work']
