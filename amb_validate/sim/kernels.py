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
         PID integrals I (4), PID filter states w (4)       — pid laws only
         controller chain (pid laws, each part only when its option is on; "The controller chain"):
         anti-alias filter s_f (4), amplifier current i (4), held command (4) and delay line (4·(m + 1))
         of a sampled controller]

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
31     P_CTRL_PERIOD  sample period T_s of the sampled PID [s] (0: continuous)
32     P_CTRL_DELAY   loop delay T [s]
33     P_AMP_TAU      current amplifier time constant τ_a = 1/(2π f_a) [s] (0: ideal)
34     P_AA_TAU       anti-alias filter time constant τ_f = 1/(2π f_f) [s] (0: none)
35, 36 P_UCX, P_UCY couple unbalance C = Σ z_i U_i e^{jβ_i} as (Re C, Im C) in the shaft frame [kg m²]:
                    moments M_y = ω² Re(C e^{jφ}), M_x = −ω² Im(C e^{jφ}) (plus the ω̇ terms with a profile);
                    (0, 0) = none (the default: the arithmetic is skipped, outputs bit-identical)
37...  P_ALPHA      hole angles α_k at t = 0, n_blocks entries, left plane first [rad]
37+nb  P_ALPHA+nb   speed profile (optional): n_knots, then t_i (n) [s], ω_i (n) [rad/s], φ_i (n) [rad]
...    (after it)   injection (optional, PID laws): n_comp, then 7 numbers per component
=====  ===========  =====================================================================

Injection (the ISO 14839-3 sensitivity measurement).  A vector that continues after the speed-profile
block (which is then present, n_knots = 0 for constant speed) carries at index
``P_ALPHA + nb + 1 + 3 n_knots`` the count n_comp and per component [axis (0..3), amplitude [m], f0 [Hz],
rate [Hz/s], phase [rad], t_start [s], t_end [s]] (:meth:`amb_validate.model.injection.Injection.packed`).
For the PID laws the controller then sees e = s + d(t) instead of the sensed displacement s, with
d_axis(t) = Σ a sin(phase + 2π (f0 τ + ½ rate τ²)), τ = t − t_start, on t_start <= t < t_end
(:func:`injection_value`); the magnet force keeps the physical bearing-plane displacement.  Without
the block nothing is read and the arithmetic is unchanged (bit for bit).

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

The controller chain (docs/model_equations.md, "The controller as the rig has it")
--------------------------------------------------------------------------------
PID laws: with ``opts[O_ANTIALIAS]`` the controller sees the filter state s_f, ṡ_f = (s − s_f)/τ_f; with
``opts[O_AMPLIFIER]`` the coil current is the state i, di/dt = (u − i)/τ_a, following the command u
(clipped to the current limit first for ``pid_nonlinear``).  All zero: the arithmetic of the continuous
PID, bit for bit.  For eqs. 5/6 the chain enters K(ω), C(ω), K_d(ω) only (the controller's response at the
shaft frequency: :func:`controller_response`; packed P_K, P_C, P_KDYN at constant speed).

Sampled controller (``opts[O_CONTROLLER] == CONTROLLER_SAMPLED``, :mod:`amb_validate.sim._controller`):
the PID's states I, w, the held command and the delay line have derivative 0; they change at the
controller's instants only, which :func:`integrate_core` makes step ends, like a chunk boundary.  At a
sample t_k = k T_s (absolute time) e_k = s_f(t_k) + d(t_k) (the injection enters here), the command u_k
goes into the line's slot m = ``opts[O_DELAY_PERIODS]`` and I, w take the exact zero-order-hold step; at a
hold t_k + δ (δ = T − m T_s ∈ [0, T_s)) the line's oldest command becomes the held one and the line moves
up.  So u_k acts from t_k + T until t_{k+1} + T.  Instants are taken at the *start* of the step that
begins there (a sample before a hold at one instant): a state returned at t1 is the state just before any
instant at t1, and the next call, starting at t1, takes it — one call and a run in chunks are the same
run.  Instants within CONTROLLER_TIME_RTOL·T_s of a step end are taken at that end.  After an instant the
first stage is recomputed (the command jumped).  Only the DOPRI5 ``integrate_core`` has instants (the
wrappers refuse RK4/RKF45 with a sampled controller).

Hybrid block model (``opts[O_BLOCK_MODEL] == BLOCK_HYBRID``; docs/model_equations.md)
--------------------------------------------------------------------------------------
A block pressed on its wall is *pinned*: ``rhs`` gives it the constrained dynamics (normal force
F_n = m_s (c_k − w_kᵀ q̈), solved with the rotor's equation (M + react m_s Σ w_k w_kᵀ) q̈ = Q + react m_s Σ
c_k w_k by :func:`_solve_sym4` on scalars, so no array call in the right-hand side), the block sliding
freely along the wall.  Its mode lives in the work array (slot ``mode_index(nb) + k``: 0 free, ≠ 0
pinned).  After each accepted step :func:`_switch_modes` releases pinned blocks whose F_n reached zero (the
zero located on the dense output by :func:`_locate_release`, like an onset), projects drifted pinned blocks
back onto r = cl + δ_s(F_n), ṙ = dδ_s/dt (:func:`_penetration_rates`, one right-hand side a little
before the step end; :func:`_project_block`: a momentum-conserving block–rotor impulse along the normal, the
block's angular momentum about its hole centre kept), and captures free blocks that meet the capture
criterion (:func:`capture_amplitude` ≤ CAPTURE_KAPPA·δ_s).  The error test weighs a pinned block along its
wall's tangent only, with the rotor's relative tolerance.  Modes are carried across calls in ``open_imp[n_blocks:]`` (2·n_blocks entries) or derived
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


# The kernels live in modules by concept; this module is their import facade (every name the project and
# its users import from amb_validate.sim.kernels stays here):
#   _layout        packed parameters, option/status codes, statistics, work array
#   _rhs           right-hand side and contact laws
#   _tableaux      Runge–Kutta tableaux and interpolants (DOPRI5 dense output, Hermite, Fehlberg)
#   _block_modes   the hybrid block model's mode switching
#   _controller    the sampled controller's instants (sample, hold)
#   _stepping      the DOPRI5 loop with chunked output and event location, drivers, outputs
#   _study_steppers  RK4 and RKF45 (the numerical study's steppers)
from amb_validate.sim._layout import *  # noqa: F403
from amb_validate.sim._rhs import *  # noqa: F403
from amb_validate.sim._tableaux import *  # noqa: F403
from amb_validate.sim._block_modes import *  # noqa: F403
from amb_validate.sim._controller import *  # noqa: F403
from amb_validate.sim._stepping import *  # noqa: F403
from amb_validate.sim._study_steppers import *  # noqa: F403
from amb_validate.sim import _block_modes, _controller, _layout, _rhs, _stepping, _study_steppers, _tableaux

__all__ = [name for module in (_layout, _rhs, _tableaux, _block_modes, _controller, _stepping, _study_steppers)
           for name in module.__all__]
