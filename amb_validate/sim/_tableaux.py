"""Runge–Kutta tableaux and interpolants: Dormand–Prince 5(4) with Hairer's dense output, the cubic Hermite
interpolant of RK4/RKF45 steps, Fehlberg's 4(5) pair, and the Illinois steps of the root finding on an
interpolant (contact onsets and separations, releases of pinned blocks).
"""

from __future__ import annotations

from amb_validate.sim._jit_cache import njit

from amb_validate.sim._layout import *  # noqa: F403 (the kernels share their constants and callees)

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


# ---- Illinois regula falsi on a dense interpolant (the contact onsets/separations and the releases) -------


@njit(cache=True, error_model="numpy")
def _illinois_trial(ta, fa, tb, fb):
    """The next trial point of the bracket [ta, tb] (θ units): the secant's root, or the midpoint when the
    secant leaves the bracket."""
    tm = (ta * fb - tb * fa) / (fb - fa)
    if not (ta < tm < tb):
        tm = 0.5 * (ta + tb)
    return tm


@njit(cache=True, error_model="numpy")
def _illinois_update(ta, fa, tb, fb, tm, fm, side):
    """The bracket after the value fm at tm (fa <= 0 < fb): the Illinois variant halves the value kept at the
    end that stayed twice, so the secant cannot stall on one side.  ``side`` (a float: 0 at the start, +1 / −1
    the end last moved) is returned with the bracket: (ta, fa, tb, fb, side)."""
    if fm > 0.0:
        tb, fb = tm, fm
        if side == 1.0:
            fa *= 0.5
        side = 1.0
    else:
        ta, fa = tm, fm
        if side == -1.0:
            fb *= 0.5
        side = -1.0
    return ta, fa, tb, fb, side


__all__ = ['_illinois_trial', '_illinois_update', 'C2', 'C3', 'C4', 'C5', 'A21', 'A31', 'A32', 'A41', 'A42', 'A43', 'A51', 'A52', 'A53', 'A54', 'A61', 'A62', 'A63', 'A64', 'A65', 'A71', 'A73', 'A74', 'A75', 'A76', 'E1', 'E3', 'E4', 'E5', 'E6', 'E7', 'D1', 'D3', 'D4', 'D5', 'D6', 'D7', '_dense', '_dense_coefficients', '_hermite', 'F_C', 'F_A2', 'F_A3', 'F_A4', 'F_A5', 'F_A6', 'F_B4', 'F_B5']
