"""The sampled controller's instants (see :mod:`amb_validate.sim.kernels`, "Sampled controller"): the PID
sampled and advanced at t_k = k T_s (:func:`controller_sample`), the command taken off the delay line at
t_k + δ (:func:`controller_hold`), and the next instants after a time (:func:`controller_instants`).
"""

from __future__ import annotations

import math

from amb_validate.sim._jit_cache import njit

from amb_validate.sim._layout import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._rhs import *  # noqa: F403 (the kernels share their constants and callees)


@njit(cache=True, error_model="numpy")
def controller_offsets(opts):
    """(ip, iaa, iamp, iheld, iline): where the PID states, the filter, the amplifier, the held command and
    the delay line start in the state vector."""
    ip = 8 + 4 * opts[O_NBLOCKS]
    iaa = ip + 8
    iamp = iaa + 4 * opts[O_ANTIALIAS]
    iheld = iamp + 4 * opts[O_AMPLIFIER]
    return ip, iaa, iamp, iheld, iheld + 4


@njit(cache=True, error_model="numpy")
def controller_sample(t, y, p, opts):
    """The sample at t = t_k, in place in ``y``: e_k = s_f(t_k) + d(t_k) per axis, the command
    u_k = −G_A G_S (kp e_k + ki I_k + kd (e_k − w_k)/τd) into the delay line's newest slot (m), then the
    exact zero-order-hold step of the PID's states: I += T_s e_k, w = a w + (1 − a) e_k, a = e^{−T_s/τd}."""
    nb = opts[O_NBLOCKS]
    ip, iaa, _iamp, _iheld, iline = controller_offsets(opts)
    lsen = p[P_LC] if opts[O_SENSING] == 0 else p[P_LA]
    ts = p[P_CTRL_PERIOD]
    tau = p[P_TAUD]
    a = math.exp(-ts / tau)
    ij = -1
    ik = P_ALPHA + nb
    if p.shape[0] > ik and p.shape[0] > ik + 1 + 3 * int(p[ik]):
        ij = ik + 1 + 3 * int(p[ik])
    m = opts[O_DELAY_PERIODS]
    for j in range(4):
        if opts[O_ANTIALIAS] != 0:
            e = y[iaa + j]
        else:
            sgn = -1.0 if j < 2 else 1.0
            if j % 2 == 0:
                e = y[0] + sgn * lsen * y[3]
            else:
                e = y[1] - sgn * lsen * y[2]
        if ij >= 0:
            e = e + injection_value(t, p, ij, j)
        integ = y[ip + j]
        filt = y[ip + 4 + j]
        y[iline + 4 * m + j] = -p[P_GAGS] * (p[P_KP] * e + p[P_KI] * integ + p[P_KDG] * (e - filt) / tau)
        y[ip + j] = integ + ts * e
        y[ip + 4 + j] = a * filt + (1.0 - a) * e


@njit(cache=True, error_model="numpy")
def controller_hold(y, opts):
    """The hold at t_k + δ, in place: the oldest command of the delay line becomes the held (applied) one
    and the line moves up by one slot."""
    _ip, _iaa, _iamp, iheld, iline = controller_offsets(opts)
    m = opts[O_DELAY_PERIODS]
    for j in range(4):
        y[iheld + j] = y[iline + j]
        for r in range(m):
            y[iline + 4 * r + j] = y[iline + 4 * (r + 1) + j]


@njit(cache=True, error_model="numpy")
def controller_phase(p, opts):
    """δ ∈ [0, T_s): the hold's offset after each sample [s] (the delay less its whole periods, m T_s;
    a remainder within CONTROLLER_TIME_RTOL of 0 is 0: hold and sample coincide)."""
    ts = p[P_CTRL_PERIOD]
    frac = p[P_CTRL_DELAY] - opts[O_DELAY_PERIODS] * ts
    if frac < CONTROLLER_TIME_RTOL * ts:
        frac = 0.0
    return frac


@njit(cache=True, error_model="numpy")
def first_instants(t0, p, opts):
    """(k_s, k_h): indices of the first sample (k_s T_s) and hold (k_h T_s + δ) at or after t0 − tol."""
    ts = p[P_CTRL_PERIOD]
    tol = CONTROLLER_TIME_RTOL * ts
    frac = controller_phase(p, opts)
    return int(math.ceil((t0 - tol) / ts)), int(math.ceil((t0 - frac - tol) / ts))


__all__ = ["controller_offsets", "controller_sample", "controller_hold", "controller_phase", "first_instants"]
