"""The magnetic bearing and its control loop: eqs. 1–6 of the paper (see docs/model_equations.md).

Each function is one equation.  Frequency functions are vectorised over ``omega`` (any array shape).
Sign convention (stated once): the bearing force on one control axis is F = K·x + C·ẋ with K < 0 and
C < 0 for the paper's Table 1, i.e. restoring and damping.
"""

from __future__ import annotations

import numpy as np

from amb_validate.model.params import AMBParams


def displacement_stiffness(amb: AMBParams) -> float:
    """K_xx = μ0·A·N²·I0²/x0³ of eq. 2: the magnet's (negative) stiffness, as a positive number [N/m]."""
    return amb.mu0 * amb.pole_area * amb.coil_turns**2 * amb.bias_current**2 / amb.air_gap**3


def current_stiffness(amb: AMBParams) -> float:
    """K_ix = μ0·A·N²·I0/x0² of eq. 2 [N/A]."""
    return amb.mu0 * amb.pole_area * amb.coil_turns**2 * amb.bias_current / amb.air_gap**2


def control_gain(amb: AMBParams) -> float:
    """G_A·G_S of eq. 1: control current per metre of displacement before the PID [A/m] (8000 in the paper)."""
    return amb.amplifier_gain * amb.sensor_gain


def eq1_current_factor(amb: AMBParams, x1):
    """The factor [V_c − (x0/2 + x1)·G_S]·G_A that multiplies G_PID in eq. 1 [A].

    The paper's sensor reads V_c = 2.5 V at the balanced position only if x0/2·G_S = 2.5 V; then the
    factor reduces to −G_A·G_S·x1 = −8000·x1.  Kept as printed so that the air-gap readings can be
    checked against that identity.

    Parameters
    ----------
    x1 : float or array  rotor displacement from the balanced position [m]
    """
    x1 = np.asarray(x1, dtype=float)
    return (amb.sensor_centre_voltage - (0.5 * amb.air_gap + x1) * amb.sensor_gain) * amb.amplifier_gain


def pid_transfer(amb: AMBParams, s):
    """G_PID(s) = kp + ki/s + kd·s/(1 + τd·s) of eq. 4 (complex s [1/s]) [-]."""
    s = np.asarray(s, dtype=complex)
    return amb.kp + amb.ki / s + amb.kd * s / (1.0 + amb.tau_d * s)


def stiffness(amb: AMBParams, omega):
    """K(ω) = K_xx − G_A·G_S·K_ix·Re G_PID(jω) of eq. 5 [N/m] (negative: restoring in F = K x + C ẋ).

    Parameters
    ----------
    omega : float or array  rotor speed [rad/s], > 0
    """
    g = pid_transfer(amb, 1j * np.asarray(omega, dtype=float))
    return displacement_stiffness(amb) - control_gain(amb) * current_stiffness(amb) * g.real


def damping(amb: AMBParams, omega):
    """C(ω) = −G_A·G_S·K_ix·Im G_PID(jω)/ω of eq. 5 [N·s/m] (negative: damping in F = K x + C ẋ)."""
    omega = np.asarray(omega, dtype=float)
    g = pid_transfer(amb, 1j * omega)
    return -control_gain(amb) * current_stiffness(amb) * g.imag / omega


def dynamic_stiffness(amb: AMBParams, omega):
    """K_d(ω) = sqrt(K² + (C·ω)²) of eq. 6 [N/m] (positive; the law F = −K_d·x)."""
    omega = np.asarray(omega, dtype=float)
    return np.hypot(stiffness(amb, omega), damping(amb, omega) * omega)


def linearised_force(amb: AMBParams, x, i):
    """F = K_xx·x + K_ix·i of eq. 2 [N].

    Parameters
    ----------
    x : float or array  rotor displacement at the magnet from the balanced position [m]
    i : float or array  control current [A]
    """
    return displacement_stiffness(amb) * np.asarray(x, dtype=float) + current_stiffness(amb) * np.asarray(i, dtype=float)


def magnet_force(amb: AMBParams, x, i):
    """Differential nonlinear magnet force μ0AN²/4·[(I0+i)²/(x0−x)² − (I0−i)²/(x0+x)²] [N].

    Its derivatives at x = i = 0 are K_xx and K_ix (eq. 2 is its linearisation).  Valid for |x| < x0.
    """
    x = np.asarray(x, dtype=float)
    i = np.asarray(i, dtype=float)
    c = amb.mu0 * amb.pole_area * amb.coil_turns**2 / 4.0
    i0, x0 = amb.bias_current, amb.air_gap
    return c * ((i0 + i) ** 2 / (x0 - x) ** 2 - (i0 - i) ** 2 / (x0 + x) ** 2)


def pid_current(amb: AMBParams, s, integral, filtered):
    """Control current of the time-domain PID: i = −G_A·G_S·(kp·s + ki·I + kd·(s − w)/τd) [A].

    Parameters
    ----------
    s : float or array  sensed displacement [m]
    integral : float or array  I, the integral of s [m·s]
    filtered : float or array  w, the first-order low-pass of s with time constant τd [m]
    """
    s = np.asarray(s, dtype=float)
    derivative = (s - np.asarray(filtered, dtype=float)) / amb.tau_d  # = s·d/dt/(1+τd·d/dt) applied to s
    return -control_gain(amb) * (amb.kp * s + amb.ki * np.asarray(integral, dtype=float) + amb.kd * derivative)


def pid_state_derivatives(amb: AMBParams, s, filtered):
    """Time derivatives of the PID states: (İ, ẇ) = (s, (s − w)/τd) [m, m/s]."""
    s = np.asarray(s, dtype=float)
    return s, (s - np.asarray(filtered, dtype=float)) / amb.tau_d


__all__ = [
    "displacement_stiffness",
    "current_stiffness",
    "control_gain",
    "eq1_current_factor",
    "pid_transfer",
    "stiffness",
    "damping",
    "dynamic_stiffness",
    "linearised_force",
    "magnet_force",
    "pid_current",
    "pid_state_derivatives",
]
