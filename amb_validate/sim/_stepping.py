"""The DOPRI5 stepping loop with chunked output, contact-event location and the hybrid model's mode
switching (:func:`integrate_core`), its drivers (one trajectory, batches, the Kalman filter's advance) and
the outputs at stored states (see :mod:`amb_validate.sim.kernels`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from amb_validate.sim._jit_cache import njit
from amb_validate.sim._layout import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._rhs import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._tableaux import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._block_modes import *  # noqa: F403 (the kernels share their constants and callees)
from amb_validate.sim._controller import *  # noqa: F403 (the kernels share their constants and callees)

SAFETY, FAC_MIN, FAC_MAX = 0.9, 0.2, 10.0
EVENT_EDGE = 1e-3  # onsets closer than this fraction of the step to its ends are not cut out
MAX_EVENT_CUTS = 4  # cuts of one step before it is accepted as it is
SUB_POINTS = (0.25, 0.5, 0.75)


@njit(cache=True, error_model="numpy")
def _locate_onset(rc, n, t, h, p, opts, work, k, ta, fa, tb, fb, ytmp, sgn=1.0, profile=False):
    """Root of f = sgn·δ_k on the dense interpolant in [ta, tb] (θ units), fa ≤ 0 < fb; Illinois regula falsi.

    sgn = 1 finds an onset (δ rising through 0), sgn = −1 a separation.
    Returns (θ_root, θ_right) with f(θ_right) > 0 and θ_right − θ_root ≤ 1e-12 (or 60 iterations).
    """
    side = 0.0  # a float: an int 0 is typed Literal[int](0) on the first call, compiling the update twice
    for _ in range(60):
        if tb - ta <= 1e-12:
            break
        tm = _illinois_trial(ta, fa, tb, fb)
        _dense(rc, n, tm, ytmp)
        if profile:  # the branch here, not in a shared dispatcher: see _block_gap_constant
            fm, _f = _penetration_profile(t + tm * h, ytmp, p, opts, work, k)
        else:
            fm, _f = _penetration_constant(t + tm * h, ytmp, p, opts, work, k)
        fm *= sgn
        ta, fa, tb, fb, side = _illinois_update(ta, fa, tb, fb, tm, fm, side)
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


@njit(cache=True, nogil=True, error_model="numpy")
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
    rate_step = np.zeros(nb)  # ṙ of the pinned blocks at the step start (their samples' radial rate)
    stage_fmin = np.empty(nb)
    ftmp = np.empty(n)
    wbak = np.empty(work.shape[0])  # the work array, restored after the penetration rates' right-hand side
    rates = np.zeros(nb)  # dδ_s/dt of the pinned blocks at the step end
    r_exp = np.zeros(nb)  # r + ṙ h of the pinned blocks from the step start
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
    # the sampled controller (module docstring of kernels, "Sampled controller"): steps end at its instants,
    # the sample k_s T_s and the hold k_h T_s + δ, which are taken at the start of the step from there
    sampled = opts[O_LAW] >= LAW_PID and opts[O_CONTROLLER] == CONTROLLER_SAMPLED
    ts_c = p[P_CTRL_PERIOD] if sampled else 0.0
    tol_c = CONTROLLER_TIME_RTOL * ts_c
    frac_c = 0.0
    k_s = 0
    k_h = 0
    if sampled:
        frac_c = controller_phase(p, opts)
        k_s, k_h = first_instants(t0, p, opts)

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
        if sampled:
            # the controller's instants due at t (within tol_c): samples before holds at one instant
            fired = False
            while k_s * ts_c <= t + tol_c or k_h * ts_c + frac_c <= t + tol_c:
                if k_s * ts_c <= k_h * ts_c + frac_c + tol_c:
                    controller_sample(k_s * ts_c, y, p, opts)
                    k_s += 1
                else:
                    controller_hold(y, opts)
                    k_h += 1
                fired = True
            if fired:  # the command jumped: the first stage is the right-hand side after it (no FSAL)
                rhs(t, y, p, opts, k1, work)
                stats[S_NFEV] += 1
                for kb in range(nb):
                    d_old[kb] = work[kb]
                    f_old[kb] = work[nb + kb]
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
        if sampled:  # the step ends at the next instant (one within tol_c of the stop is taken there)
            nxt = min(k_s * ts_c, k_h * ts_c + frac_c)
            if nxt < stop - tol_c:
                stop = nxt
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
            _step_start_radii(t, y, p, opts, work, pinned_step, h, r_exp, rate_step)
            if _switch_modes(t_new, ynew, p, opts, k7, work, f_new, d_new, open_imp, stats, ytmp, drift_max, h,
                             ftmp, wbak, rates, r_exp):
                _pinned_tolerances(rtol_eff, tangent_only, rtol_vec, work, nb)
        while iout < m_out and t_out[iout] <= t_new:
            if t_out[iout] >= t_new:
                for j in range(store_idx.shape[0]):
                    y_store[iout, j] = ynew[store_idx[j]]
            else:
                _dense(rc, n, (t_out[iout] - t) / h, ytmp)
                if hybrid and store_idx.shape[0] > 8:
                    # a pinned block's sample on its constraint (its normal error is not step-controlled:
                    # the projection removes it at the step end; the interpolant does not know that),
                    # carried on at the step start's radial rate (rate_step, from the state: the same in any
                    # chunking)
                    _project_samples(t_out[iout], ytmp, p, opts, work, pinned_step, radius_step, rate_step,
                                     t_out[iout] - t)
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

__all__ = ['SAFETY', 'FAC_MIN', 'FAC_MAX', 'EVENT_EDGE', 'MAX_EVENT_CUTS', 'SUB_POINTS', '_locate_onset', '_touchdown_plane', 'integrate_core', 'integrate_one', 'integrate_batch', 'advance_batch', 'outputs_from_states', 'rhs_once']
