"""The numerical study's steppers: classic RK4 at a fixed step and Fehlberg 4(5) advancing the 4th-order
solution (Hertz block model only; see :mod:`amb_validate.sim.kernels`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from amb_validate.sim._jit_cache import njit
from amb_validate.sim._layout import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._rhs import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._tableaux import *  # noqa: F403 (the kernels share their constants and callees)

# ---------------------------------------------------------------------------------------------------
# Classic fixed-step Runge–Kutta (RK4): the study's "fourth order Runge–Kutta" at a hand-chosen step
# ---------------------------------------------------------------------------------------------------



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


@njit(cache=True, nogil=True, error_model="numpy")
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



@njit(cache=True, nogil=True, error_model="numpy")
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

__all__ = ['_store_step_samples', '_log_step_end_impacts', '_start_fixed_output_run', 'rk4_step_count', 'integrate_rk4', 'integrate_rk4_batch', 'integrate_rkf45', 'integrate_rkf45_batch']
