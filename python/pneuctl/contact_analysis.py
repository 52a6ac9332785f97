"""Linearised, sampled-data model of the contact loops: a prediction of
contact stability against the wall stiffness K_env (and the baseline's
force gain k_f), to set beside the simulated verdicts of
:mod:`pneuctl.contact`.

SI units throughout, pressures absolute; deviations from the operating
point are written δ(·) where it matters and dropped where it is clear.

1. Operating point (:func:`equilibrium`)
----------------------------------------
The piston rests on the wall, v = 0, the valves (nearly) closed, the
actuator force (1) ``F = P_a A_a - P_b A_b - P_atm A_r`` equal to the wall
force ``F_eq = K_env (x_eq - x_w)``. The wall is placed as the study places
it (``ContactSetup.wall``). F_eq = F_c for the contact and PI laws; for the
impedance law, with x_0 stopped at ``x_w + F_c/K_d`` (the study's rule),
``F_eq = F_c (1 + k_f) / (1 + k_f + K_d/K_env)``. The chamber pressures
follow from the force and the stiffness (18), ``K = n (P_a A_a/l_a + P_b
A_b/l_b)``, ``l_a = x_mid,a + x``, ``l_b = x_mid,b - x``: with
``F' = F + P_atm A_r`` and ``y = P_b A_b``,

    y = (K/n - F'/l_a) / (1/l_a + 1/l_b),   P_a = (F' + y)/A_a,   P_b = y/A_b.

Track mode at K_d = 6 kN/m, x ≈ 0, F = 50 N gives P_a ≈ 335 kPa, P_b ≈ 256
kPa. A K_d outside the feasible band puts the allocation on the band edge,
which is the min or max mode below. Min stiffness (point A of Fig. 3): at
F_c = 50 N chamber b is vented, ``P_b = P_atm``, ``P_a = (F' + P_atm
A_b)/A_a`` ≈ 189 kPa. Max stiffness (point B): chamber a at supply,
``P_a = P_s``, ``P_b = (P_s A_a - F')/A_b`` ≈ 593 kPa. The 4-way valve has
one degree of freedom: its pressure sum is not controlled and drifts. The
study's runs start both chambers near 300 kPa and end near 420-560 kPa,
K ≈ 9-10.6 kN/m; a likely cause is the port-gain asymmetry (the fill port
passes more than the vent port, P_s/P at choked flow, 2.2 at 300 kPa), so
an opening that swings about zero pumps air in. For the 4-way, ``k_d`` is
therefore the assumed air-spring stiffness at rest (default of
:func:`study_config`: 9.5 kN/m), not a demand.

2. Plant in contact (continuous time, linearised)
-------------------------------------------------
Mechanics, wall ``F_env = K_env (x - x_w) + B_env (v - ẋ_w)`` with
``B_env = 2 ζ_env sqrt(K_env M)`` (N s/m; the damping acts on the velocity
relative to the wall, which matters only when the wall moves)::

    ẋ = v
    M v̇ = δF - B v - K_env (x - x_w) - B_env (v - ẋ_w)

Chambers, Eq. (3) polytropic, V_a = A_a l_a, V̇_a = A_a v, V_b = A_b l_b,
V̇_b = -A_b v. Linearised at v = 0, ṁ = 0 (the x-dependence of l multiplies
ṁ or v, both zero there)::

    δṖ_a = n R T/(A_a l_a) ṁ_a - n P_a/l_a v          (Pa/s)
    δṖ_b = n R T/(A_b l_b) ṁ_b + n P_b/l_b v

so ``δḞ = b11 ṁ_a + b12 ṁ_b - K v`` with b11, b12 of (26)-(27) and K of
(18): the air springs give the actuator its stiffness K.

Valves. The controller allocates net inflows ṁ and inverts the valve at
the measured pressure, ``A_cmd = ṁ/g(P)`` (g the port gain of (4) for the
side the flow's sign picks). The spool lags the area, ``τ Ȧ = A_cmd - A``.
Near closed (A ≈ 0) the flow is ``ṁ = g(P) A + A ∂g/∂P δP ≈ g(P_0) A``, so
the flow reaching the chamber is the allocated flow through the same first
order lag: ``τ ṁ̇ = ṁ_cmd - ṁ`` (valve_tau = None: no lag). Neglected: the
port-gain kink at zero opening (fill and vent gains differ, g_s/|g_e| ≈
P_s/P at choked flow, about 2 at 300 kPa: while the lagged area and the
command have opposite signs the flow passes the other port with the other
gain; the linear model is exact only when the command keeps its sign over a
lag, or τ → 0), the pressure dependence of g when the valve is open, and
the clip at ±A_v,max (saturation).

Pinned chamber (min / max modes). At point A (B) of Fig. 3 one valve is
fully open to exhaust (supply). Its orifice is at zero pressure drop, where
the flow of (4) rises as the square root of the drop: its linearised
conductance is infinite, so to first order that chamber is pinned at its
reservoir pressure (``δP_b = 0`` in min, ``δP_a = 0`` in max) and passes
whatever flow the volume change needs, ``ṁ_b = -A_b P_b v/(R T)`` (vent)
or ``ṁ_a = A_a P_a v/(R T)`` (supply); e.g. 10 µm at 100 Hz on chamber a
at supply needs a drop of 0.5 Pa, against 120 Pa were the chamber closed.
The other valve closes the force row (35). Only the other chamber's air
spring remains in the plant: ``δḞ = b11 ṁ_a - K_a v`` (min),
``δḞ = b12 ṁ_b - K_b v`` (max), ``K_a = n P_a A_a/l_a``,
``K_b = n P_b A_b/l_b``. The controller reads the open valve's flow (at the
measured pressure: the sampled ``-A_b P_b v_k/(R T)``) and takes it off the
force row. Neglected: the pinning is one-sided (a vent cannot pull the
chamber below P_atm, a supply cannot push it above P_s: there the
controller's bound is zero flow, it closes the valve and the chamber is a
closed air spring), and with pressure noise the open valve's allocated flow
is noise (the measured drop is noise, not the v² the flow needs). Checked
against the nonlinear plant with :func:`ripple_nonlinear`.

4-way valve. Areas (u, -u) give ``ṁ = d± u`` with directions
``d+ = (g_s(P_a), g_e(P_b))``, ``d- = (-g_e(P_a), -g_s(P_b))`` per unit u;
the controller divides by β± = (b11, b12)·d± so the force rate
``w = b11 ṁ_a + b12 ṁ_b`` equals its demand on either side. Only F enters
the mechanics, so the plant is reduced to ``δḞ = w - K v`` with w through
the valve lag; the pressure sum is driven but never fed back (an
unobservable integrator at z = 1), and is left out.

Plant state: ``[x, v, P_a, P_b, (ṁ_a, ṁ_b)]`` (track), ``[x, v, P_a, (ṁ_a)]``
(min), ``[x, v, P_b, (ṁ_b)]`` (max), ``[x, v, F, (w)]`` (4-way); inputs the
commanded ṁ (kg/s) or w (N/s); disturbance ``[x_w, ẋ_w]``.

3. Measurement, sampled at t_k = k T
------------------------------------
Position x_k (encoder quantisation ignored); pressures (noise ignored), so
the controller's F_k and ``K_k = n (P_a A_a/l_a + P_b A_b/l_b)`` (with its
x-dependence ``∂K/∂x = n (-P_a A_a/l_a² + P_b A_b/l_b²)``); the load cell
``F_meas,k = F_env(t_k)``; and, in the pinned modes, the flow through the
open valve (it is a function of the measured pressure), i.e. the true
velocity v_k. Velocity estimate, backward difference through a first-order
low-pass::

    v̂_k = α v̂_{k-1} + (1 - α)(x_k - x_{k-1})/T,    α = exp(-2π f_c T).

4. Inner laws, linearised
-------------------------
Sliding-mode law (31)-(32) inside its boundary layer, ``U = B̂⁻¹(Ẋ_d - T̂ -
(κ/Φ) S)``, S = (F - F_d, K - K_d), K_d constant, with T̂ from v̂:
``t1 = -K v̂``, ``t2 = (n+1) ∂K/∂x v̂`` ((24)-(25) at v = v̂). At the
operating point U = 0, so only the right-hand side varies:

    c1 = Ḟ_d + K v̂ - λ1 (F - F_d),        λ1 = k1/φ1   (1/s)
    c2 = -(n+1) ∂K/∂x v̂ - λ2 (K - K_d),    λ2 = k2/φ2

track: ``U = B₀⁻¹ [c1, c2]``; min: ``ṁ_a = (c1 - b12 ṁ_b,open)/b11``; max:
``ṁ_b = (c1 - b11 ṁ_a,open)/b12`` (the open valve's flow read at the
measured pressure, Fig. 3 points A/B); 4-way: ``w = c1``.

5. Outer laws, linearised
-------------------------
- contact: ``F_d = F_c - w_d B_d v̂``, ``Ḟ_d = 0`` (w_d = 1 damping kept,
  0 released);
- impedance: ``F_d = K_d (x_0 - x) + B_d (ẋ_0 - v̂) + k_f (F_c - F_meas)``,
  ``Ḟ_d = K_d (ẋ_0 - v̂) + B_d (ẍ_0 - â)``, ``â = (F - B v̂ - F_meas)/M``,
  x_0 at rest;
- PI on the load cell (``ContactForceLaw(..., force_p=k_p, force_i=k_i)``
  in detected contact): ``F_d = F_c - w_d B_d v̂ + k_p e_k + k_i I_k``,
  ``e_k = F_c - F_meas,k``, ``I_k = I_{k-1} + T e_k`` (the integral includes
  the present sample), ``Ḟ_d = Ḟ_c = 0`` (as in the simulator: the
  feedback's rate is left to the sliding term, like the damping's).

6. Closed loop
--------------
The plant ``ẋ_p = A x_p + B u + E d`` is discretised exactly with the
command held (ZOH): ``Φ = e^{AT}``, ``Γ = ∫_0^T e^{As} ds B`` (one matrix
exponential of ``[[A, B], [0, 0]]``). The controller is ``x_c' = A_c x_c +
B_c y``, ``u = C_c x_c + D_c y`` with states (x_{k-1}, v̂_{k-1}, [I_{k-1}]);
the one-sample computation delay adds the pending command as a state. The
loop is stable iff the spectral radius of the closed-loop matrix is < 1
(:func:`closed_loop`); the dominant eigenvalue z gives the mode
``s = ln(z)/T``: frequency ``|Im s|/2π`` Hz, damping ratio ``-Re s/|s|``.

The generic part (:class:`ContinuousPlant`, :class:`DiscreteController`,
:func:`closed_loop`) is checked on textbook cases in the tests: a sampled
damper on a mass-spring, ``0 < B_d < M ω cot(ωT/2)``; sampled proportional
control of a first-order lag, ``K < a (1 + e^{-aT})/(1 - e^{-aT})``; the
damper with a one-sample delay, ``β < 2 cos ωT - 1``.

7. The velocity term and its phase lag
--------------------------------------
:func:`velocity_phase_lag` gives, in closed form, the lag of the path from
the true v to the force the term B_d v̂ makes at frequency ω: backward
difference ωT/2, low-pass atan(α sin ωT/(1 - α cos ωT)), hold ωT/2, delay
ωT, valve atan(ωτ); or, with the inner force loop closed (what the contact
law sees, its Ḟ_d leaving the term out), the lag of ``L/(1 + L)``,
``L = λ1 e^{-jω(T/2 + T_d)}/(jω(1 + jωτ))``, plus the difference and the
filter. :func:`wall_mode_damping` turns it into the damping the term adds
at the wall mode ω_w = sqrt((K_env + K)/M), ``b_eff = B_d |H| cos φ``:
negative once φ passes π/2, and a predicted growth where ``B + B_env +
b_eff < 0`` (:func:`velocity_term_boundaries` finds both K_env). It is a
single-mode, first-order estimate: for a small B_d it matches the full
model's wall-mode shift (tests: same sign, within 25 %), but with the
study's B_d the wall mode couples with the inner loop's own lightly damped
mode (~67 Hz at 1 kHz) and the full model fails on walls about 2x softer.

8. Wall motion and sensor noise
-------------------------------
:func:`disturbance_ripple`: the wall moving as ``x_w0 + a sin(2π f t)`` is a
disturbance d = (x_w, ẋ_w); the sampled loop's steady state is computed
exactly by a phasor over one period plus the intersample response
(:func:`sinusoid_response`, checked against a brute-force time simulation),
and the peak-to-peak is taken over t. :func:`ripple_nonlinear` measures the
same on the nonlinear plant (it is how the pinned chamber was checked:
within 15 % at 2 µm). :func:`noise_response`: the sensors' white noise
through the closed loop, a discrete Lyapunov equation.

9. Verdicts
-----------
"stable" ⇔ spectral radius < 1. A simulated "sustained oscillation" or
"unstable" both count as "not stable": a linearly unstable equilibrium
shows in the nonlinear loop either as growth or, once saturation and loss
of contact bound it, as a limit cycle. :func:`validate` also reports
refinements: "slow" (a stable loop whose impact transient, about
``v_a sqrt(K_env M)``, would not decay under 5 % of F_c before the judged
window; or an unstable one growing less than 2x over the whole contact),
and the noise amplitude 3σ of the wall force (above 5 % of F_c the
simulator must call a stable loop "sustained"). The model describes the
contact law in detected contact; the simulator's law detects contact with
a latch (load cell >= F_c, lost after 50 ms below), which the model does
not have. :func:`validate` re-runs each disagreement to name its cause.
The kinds found: an unstable loop that the nonlinear loop holds as a limit
cycle of the actuator force, which the wall-force verdict does not see on
soft walls (the mass filters it): at 500 Hz the inner force loop itself (a
~60 Hz mode, λ1 T = 1 against T + T_d + τ of lag), with the PI a slow
ringing on the soft wall; the contact latch
(a slow growing ringing, or a force that creeps toward F_c on a soft wall,
keeps the load cell under F_c: the PI is switched off, its integrator
restarted, so the growth never builds); impacts and loss of contact
(persistent bouncing on stiff, lightly damped walls, stable when started at
rest on the wall); slow decay; and sensor noise ringing a lightly damped
wall mode (stable with exact sensors, and the noise estimate is at the
simulated amplitude).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from . import _json
from ._core import ActuatorParams, InfeasibleError, InputError

__all__ = [
    "INNER_COLUMNS",
    "OUTER_COLUMNS",
    "VALIDATION_CONTROLLERS",
    "ContinuousPlant",
    "DiscreteController",
    "Equilibrium",
    "LoopConfig",
    "NoiseResponse",
    "PhaseLag",
    "Prediction",
    "Ripple",
    "WallModeDamping",
    "closed_loop",
    "disturbance_ripple",
    "dominant_mode",
    "equilibrium",
    "inner_law_jacobian",
    "k_env_boundary",
    "loop_matrices",
    "noise_response",
    "outer_law_jacobian",
    "predict",
    "ripple_nonlinear",
    "simulate_linear",
    "sinusoid_response",
    "stability_boundary_k_f",
    "study_config",
    "unstable_k_env",
    "validate",
    "velocity_phase_lag",
    "velocity_term_boundaries",
    "wall_mode_damping",
    "write_validation",
    "zoh",
]

Array = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
ControllerKind = Literal["track", "min", "max", "4-way"]
LawKind = Literal["contact", "impedance", "pi"]

#: Columns of :func:`inner_law_jacobian`: measured x (m), v̂ (m/s), P_a, P_b
#: (Pa), the demands F_d (N) and Ḟ_d (N/s), and the flow read through the
#: fully open valve of the min/max modes (kg/s).
INNER_COLUMNS = ("x", "v_hat", "p_a", "p_b", "f_d", "df_d", "mdot_open")
#: Columns of :func:`outer_law_jacobian`: measured x (m), v̂ (m/s), P_a, P_b
#: (Pa), the load cell F_meas (N) and the PI integral I_{k-1} (N s).
OUTER_COLUMNS = ("x", "v_hat", "p_a", "p_b", "f_meas", "integral")


# ============================================================ generic machinery

def _mat(a: ArrayLike, rows: int | None = None, cols: int | None = None) -> Array:
    m = np.array(a, dtype=np.float64, ndmin=2)
    if m.size == 0:
        m = m.reshape(rows or 0, cols or 0)
    return m


@dataclass(frozen=True)
class ContinuousPlant:
    """A continuous-time plant ``ẋ = A x + B u + E d``, sampled output
    ``y = C x + D d``; u is held over each period (zero-order hold).

    Attributes:
        a: (n, n) state matrix.
        b: (n, m) input matrix.
        c: (p, n) measurement matrix.
        e: (n, q) disturbance matrix (default: no disturbance, q = 0).
        d: (p, q) direct disturbance-to-measurement matrix.
    """

    a: Array
    b: Array
    c: Array
    e: Array = field(default_factory=lambda: np.zeros((0, 0)))
    d: Array = field(default_factory=lambda: np.zeros((0, 0)))

    @staticmethod
    def of(a: ArrayLike, b: ArrayLike, c: ArrayLike, e: ArrayLike | None = None,
           d: ArrayLike | None = None) -> ContinuousPlant:
        """Build from array-likes, checking the shapes agree."""
        am, bm, cm = _mat(a), _mat(b), _mat(c)
        n = am.shape[0]
        em = _mat(e, n, 0) if e is not None else np.zeros((n, 0))
        dm = _mat(d, cm.shape[0], em.shape[1]) if d is not None else np.zeros((cm.shape[0], em.shape[1]))
        if am.shape != (n, n) or bm.shape[0] != n or cm.shape[1] != n or em.shape[0] != n \
                or dm.shape != (cm.shape[0], em.shape[1]):
            raise InputError(f"inconsistent plant shapes A {am.shape}, B {bm.shape}, C {cm.shape}, "
                             f"E {em.shape}, D {dm.shape}")
        return ContinuousPlant(am, bm, cm, em, dm)


@dataclass(frozen=True)
class DiscreteController:
    """A discrete-time controller ``x_c' = A x_c + B y``, ``u = C x_c + D y``
    (static when it has no state: A (0, 0), B (0, p), C (m, 0))."""

    a: Array
    b: Array
    c: Array
    d: Array

    @staticmethod
    def of(a: ArrayLike, b: ArrayLike, c: ArrayLike, d: ArrayLike) -> DiscreteController:
        """Build from array-likes; a static gain is ``of([], [], [], D)``."""
        dm = _mat(d)
        m, p = dm.shape
        am = _mat(a, 0, 0)
        nc = am.shape[0]
        return DiscreteController(am, _mat(b, nc, p).reshape(nc, p), _mat(c, m, nc).reshape(m, nc), dm)


def zoh(a: Array, b: Array, dt: float) -> tuple[Array, Array]:
    """Exact discretisation with the input held: ``(Φ, Γ) = (e^{A dt},
    ∫_0^dt e^{As} ds B)``, the blocks of ``expm([[A, B], [0, 0]] dt)``."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n] = a
    big[:n, n:] = b
    ex = np.asarray(expm(big * dt), dtype=np.float64)
    return ex[:n, :n], ex[:n, n:]


def closed_loop(plant: ContinuousPlant, ctrl: DiscreteController, dt: float, delay: bool = False) -> Array:
    """The closed-loop matrix of the sampled-data loop, state
    ``z_k = [x_p(t_k), x_c,k, (u_pending,k)]``.

    No delay, ``u_k = C_c x_c + D_c C x_p`` acts over [t_k, t_k+1)::

        [[Φ + Γ D_c C, Γ C_c],
         [B_c C,       A_c  ]]

    One-sample delay, the command computed at t_k acts over [t_k+1, t_k+2)::

        [[Φ,      0,   Γ],
         [B_c C,  A_c, 0],
         [D_c C,  C_c, 0]]

    Args:
        plant: the continuous plant (its disturbance is ignored here).
        ctrl: the controller, run every dt seconds.
        dt: sample period T, s.
        delay: one sample of computation delay.
    """
    acl, _ = _assemble(plant, ctrl, dt, delay, None)
    return acl


def _assemble(plant: ContinuousPlant, ctrl: DiscreteController, dt: float, delay: bool,
              g_w: ComplexArray | None) -> tuple[Array, ComplexArray]:
    """Closed-loop matrix and, for a disturbance phasor, the per-step
    forcing ``B_d`` of ``z_{k+1} = A_cl z_k + B_d W e^{jΩkT}`` given
    ``g_w = ∫_0^T e^{A(T-s)} E e^{jΩs} ds`` (None: zeros)."""
    phi, gam = zoh(plant.a, plant.b, dt)
    n, m = plant.b.shape
    nc = ctrl.a.shape[0]
    c, dm = plant.c, plant.d
    q = plant.e.shape[1]
    nz = n + nc + (m if delay else 0)
    acl = np.zeros((nz, nz))
    bd = np.zeros((nz, q), dtype=np.complex128)
    gw = np.zeros((n, q), dtype=np.complex128) if g_w is None else g_w
    xc = slice(n, n + nc)
    if delay:
        up = slice(n + nc, nz)
        acl[:n, :n] = phi
        acl[:n, up] = gam
        acl[xc, :n] = ctrl.b @ c
        acl[xc, xc] = ctrl.a
        acl[up, :n] = ctrl.d @ c
        acl[up, xc] = ctrl.c
        bd[:n] = gw
        bd[xc] = ctrl.b @ dm
        bd[up] = ctrl.d @ dm
    else:
        acl[:n, :n] = phi + gam @ ctrl.d @ c
        acl[:n, xc] = gam @ ctrl.c
        acl[xc, :n] = ctrl.b @ c
        acl[xc, xc] = ctrl.a
        bd[:n] = gw + gam @ ctrl.d @ dm
        bd[xc] = ctrl.b @ dm
    return acl, bd


def dominant_mode(acl: Array, dt: float) -> tuple[float, float, float]:
    """``(spectral radius, frequency Hz, damping ratio)`` of the eigenvalue
    of largest modulus: z = e^{sT}, s = ln(z)/T, f = |Im s|/2π, ζ = -Re s/|s|
    (a real negative z is a mode at the Nyquist frequency 1/(2T))."""
    eig = np.linalg.eigvals(acl)
    if eig.size == 0:
        return 0.0, 0.0, 1.0
    z = complex(eig[int(np.argmax(np.abs(eig)))])
    r = abs(z)
    if r == 0.0:
        return 0.0, 0.0, 1.0
    s = complex(math.log(r), math.atan2(z.imag, z.real)) / dt
    if s == 0:
        return r, 0.0, 0.0  # z = 1: an integrator
    return r, abs(s.imag) / (2.0 * math.pi), -s.real / abs(s)


# ============================================================ configuration

@dataclass(frozen=True)
class LoopConfig:
    """One contact loop: inner controller, outer law, sampling, sensors.

    Attributes:
        controller: "track" (sliding mode tracking K_d), "min" / "max"
            (force control at minimum / maximum stiffness, Fig. 3 points A /
            B), or "4-way" (the baseline's single-DOF force loop).
        k_d: track: stiffness demand K_d, N/m; 4-way: the air-spring
            stiffness the uncontrolled pressures are assumed to rest at, N/m;
            ignored by min / max.
        law: outer law, "contact" (F_d = F_c - w B_d v̂), "impedance" or "pi".
        damping: B_d, N s/m (contact and PI laws: the damping on v̂;
            impedance: its damping). Study value F_c/v_a - B = 986.9.
        damping_kept: contact / PI: keep w = 1 in contact (False: released, w = 0).
        imp_stiffness: impedance K_d, N/m.
        force_gain: impedance k_f, dimensionless.
        k_p: PI proportional gain on F_c - F_meas, dimensionless.
        k_i: PI integral gain, 1/s.
        dt_control: controller period T, s.
        delay: one sample of computation delay.
        valve_tau: valve spool time constant τ, s (None: ideal valves).
        velocity_cutoff: velocity low-pass cutoff f_c, Hz.
        smc_k: sliding-mode gains κ = (k1 N/s, k2 N/(m s)); the 4-way uses k1.
        smc_phi: boundary layers Φ = (φ1 N, φ2 N/m); the 4-way uses φ1.
        f_c: contact force demand F_c, N.
        x_wall: wall position, m (None: the study's placement, ``ContactSetup.wall``).
        params: the actuator (plant and controller model alike).
    """

    controller: ControllerKind = "track"
    k_d: float = 6000.0
    law: LawKind = "contact"
    damping: float = 986.9
    damping_kept: bool = False
    imp_stiffness: float = 5000.0
    force_gain: float = 0.0
    k_p: float = 0.0
    k_i: float = 0.0
    dt_control: float = 1e-3
    delay: bool = True
    valve_tau: float | None = 1.6e-3
    velocity_cutoff: float = 200.0
    smc_k: tuple[float, float] = (5.0e3, 5.0e5)
    smc_phi: tuple[float, float] = (10.0, 1000.0)
    f_c: float = 50.0
    x_wall: float | None = None
    params: ActuatorParams = field(default_factory=ActuatorParams)

    def __post_init__(self) -> None:
        if self.controller not in ("track", "min", "max", "4-way"):
            raise InputError(f"controller = {self.controller!r}: one of 'track', 'min', 'max', '4-way'")
        if self.law not in ("contact", "impedance", "pi"):
            raise InputError(f"law = {self.law!r}: one of 'contact', 'impedance', 'pi'")
        for name in ("dt_control", "velocity_cutoff"):
            if not (getattr(self, name) > 0.0 and math.isfinite(getattr(self, name))):
                raise InputError(f"{name} = {getattr(self, name)}: must be finite and > 0")
        for name in ("k_d", "damping", "imp_stiffness", "force_gain", "k_p", "k_i"):
            if not (getattr(self, name) >= 0.0 and math.isfinite(getattr(self, name))):
                raise InputError(f"{name} = {getattr(self, name)}: must be finite and >= 0")
        if self.valve_tau is not None and not self.valve_tau > 0.0:
            raise InputError(f"valve_tau = {self.valve_tau}: must be > 0 s, or None")
        if min(self.smc_phi) <= 0.0 or min(self.smc_k) < 0.0:
            raise InputError("smc_phi must be > 0 (the model is the law inside its boundary layer) and smc_k >= 0")

    def replace(self, **changes: Any) -> LoopConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)


def study_config(name: str, dt_control: float = 1e-3, **changes: Any) -> LoopConfig:
    """The :class:`LoopConfig` of one of the study's controllers
    (:data:`pneuctl.contact.CONTROLLERS`, plus "proposed_four_way" and
    "proposed_four_way_damping_kept": the contact law on the baseline's
    4-way valve, and "proposed_pi_<k_p>_<k_i>": the proposed law with a PI
    on the load cell in contact) with the study's defaults (``ContactSetup()``), at
    controller period ``dt_control`` s; ``changes`` override fields."""
    from .contact import ContactSetup

    cs = ContactSetup()
    p = ActuatorParams()
    sens = cs.sensors
    base: dict[str, Any] = {"dt_control": dt_control, "delay": bool(sens["delay"]),
                            "valve_tau": cs.valve_time_constant, "velocity_cutoff": float(sens["velocity_cutoff"]),
                            "f_c": cs.f_c, "params": p}
    b_d = cs.f_c / cs.v_approach - p.damping
    four_way_k = 9.5e3
    if name in ("proposed", "proposed_damping_kept"):
        base |= {"controller": "track", "k_d": cs.k_d, "law": "contact", "damping": b_d,
                 "damping_kept": name == "proposed_damping_kept"}
    elif name in ("proposed_four_way", "proposed_four_way_damping_kept"):
        base |= {"controller": "4-way", "k_d": four_way_k, "law": "contact", "damping": b_d,
                 "damping_kept": name.endswith("kept")}
    elif name.startswith("proposed_pi_"):
        k_p, k_i = (float(v) for v in name.removeprefix("proposed_pi_").split("_"))
        base |= {"controller": "track", "k_d": cs.k_d, "law": "pi", "damping": b_d, "k_p": k_p, "k_i": k_i}
    elif name in ("impedance", "impedance_force_feedback"):
        base |= {"controller": "4-way", "k_d": four_way_k, "law": "impedance",
                 "damping": cs.approach_damping(p),
                 "imp_stiffness": cs.imp_stiffness,
                 "force_gain": 1.0 if name == "impedance_force_feedback" else 0.0}
    else:
        raise InputError(f"unknown controller {name!r}")
    return LoopConfig(**(base | changes))


# ============================================================ operating point

@dataclass(frozen=True)
class Equilibrium:
    """The operating point of a loop on a wall.

    Attributes:
        mode: the allocation actually linearised ("track" becomes "min" or
            "max" when K_d lies outside the feasible band there).
        x: piston position, m.
        x_wall: wall position, m.
        f: actuator force = wall force, N.
        p_a: chamber a pressure, Pa absolute.
        p_b: chamber b pressure, Pa absolute.
        k_a: chamber a air spring n P_a A_a/l_a, N/m.
        k_b: chamber b air spring n P_b A_b/l_b, N/m.
        k: K = k_a + k_b, Eq. (18), N/m (what the controller's T̂ assumes).
        k_passive: the air spring the piston feels: k, or k_a (min: b
            pinned), or k_b (max: a pinned), N/m.
        dk_dx: ∂K/∂x at fixed pressures, N/m².
        l_a: chamber a length, m.
        l_b: chamber b length, m.
    """

    mode: ControllerKind
    x: float
    x_wall: float
    f: float
    p_a: float
    p_b: float
    k_a: float
    k_b: float
    k: float
    k_passive: float
    dk_dx: float
    l_a: float
    l_b: float


def _wall_x(cfg: LoopConfig, k_env: float) -> float:
    if cfg.x_wall is not None:
        return cfg.x_wall
    from .contact import ContactSetup

    return ContactSetup(f_c=cfg.f_c).wall(k_env)[0]


def equilibrium(cfg: LoopConfig, k_env: float) -> Equilibrium:
    """The contact operating point of ``cfg`` on a wall of stiffness
    ``k_env`` (N/m); see section 1 of the module doc.

    Raises:
        InfeasibleError: the force is out of reach of the pressures.
    """
    if not (k_env > 0.0 and math.isfinite(k_env)):
        raise InputError(f"k_env = {k_env}: must be finite and > 0 N/m")
    p = cfg.params
    n = p.polytropic_n
    x_w = _wall_x(cfg, k_env)
    if cfg.law == "impedance":
        f = cfg.f_c * (1.0 + cfg.force_gain) / (1.0 + cfg.force_gain + cfg.imp_stiffness / k_env)
    else:
        f = cfg.f_c
    x = x_w + f / k_env
    l_a, l_b = p.x_mid_a + x, p.x_mid_b - x
    fp = f + p.p_atm * p.area_rod
    y_lo = max(p.p_atm * p.area_b, p.p_atm * p.area_a - fp)
    y_hi = min(p.p_supply * p.area_b, p.p_supply * p.area_a - fp)
    if y_lo > y_hi:
        raise InfeasibleError(f"force {f} N is out of reach of pressures in [p_atm, p_supply]")
    mode: ControllerKind = cfg.controller
    if mode in ("track", "4-way"):
        y = (cfg.k_d / n - fp / l_a) / (1.0 / l_a + 1.0 / l_b)
        if y < y_lo:
            if mode == "4-way":
                raise InfeasibleError(f"4-way: stiffness {cfg.k_d} N/m is below the band at F = {f} N")
            mode, y = "min", y_lo
        elif y > y_hi:
            if mode == "4-way":
                raise InfeasibleError(f"4-way: stiffness {cfg.k_d} N/m is above the band at F = {f} N")
            mode, y = "max", y_hi
    else:
        y = y_lo if mode == "min" else y_hi
    p_b = y / p.area_b
    p_a = (fp + y) / p.area_a
    # The pinned chamber sits exactly at its reservoir (y_lo, y_hi round).
    if mode == "min" and y_lo == p.p_atm * p.area_b:
        p_b = p.p_atm
    elif mode == "max" and y_hi == p.p_supply * p.area_a - fp:
        p_a = p.p_supply
    k_a = n * p_a * p.area_a / l_a
    k_b = n * p_b * p.area_b / l_b
    k_pass = {"min": k_a, "max": k_b}.get(mode, k_a + k_b)
    dk_dx = n * (-p_a * p.area_a / l_a**2 + p_b * p.area_b / l_b**2)
    return Equilibrium(mode, x, x_w, f, p_a, p_b, k_a, k_b, k_a + k_b, k_pass, dk_dx, l_a, l_b)


# ============================================================ linear maps

# Measurement vector y of the contact plants (all kinds): x, v (true: read
# through the open valve's flow in the pinned modes), F (from the measured
# pressures), K (18) with its x-dependence, F_meas (load cell).
_Y = {"x": 0, "v": 1, "f": 2, "k": 3, "fm": 4}
_NY = 5


def _inner_rows(cfg: LoopConfig, eq: Equilibrium) -> tuple[Array, tuple[str, ...]]:
    """The linearised inner law over (x, v̂, F, K, F_d, Ḟ_d, ṁ_open): rows
    of its outputs (section 4 of the module doc)."""
    p = cfg.params
    n, rt = p.polytropic_n, p.gas_constant * p.temperature
    lam1 = cfg.smc_k[0] / cfg.smc_phi[0]
    lam2 = cfg.smc_k[1] / cfg.smc_phi[1]
    b11, b12 = n * rt / eq.l_a, -n * rt / eq.l_b
    b21, b22 = n * n * rt / eq.l_a**2, n * n * rt / eq.l_b**2
    #        x    v̂       F      K      F_d    Ḟ_d  ṁ_open
    c1 = np.array([0.0, eq.k, -lam1, 0.0, lam1, 1.0, 0.0])
    if eq.mode == "4-way":
        return c1[None, :], ("force_rate",)
    if eq.mode == "track":
        c2 = np.array([0.0, -(n + 1.0) * eq.dk_dx, 0.0, -lam2, 0.0, 0.0, 0.0])
        binv = np.linalg.inv(np.array([[b11, b12], [b21, b22]]))
        return binv @ np.vstack([c1, c2]), ("mdot_a", "mdot_b")
    open_flow = np.zeros(7)
    open_flow[6] = 1.0
    if eq.mode == "min":
        return np.vstack([(c1 - b12 * open_flow) / b11, open_flow]), ("mdot_a", "mdot_b")
    return np.vstack([open_flow, (c1 - b11 * open_flow) / b12]), ("mdot_a", "mdot_b")


def _outer_rows(cfg: LoopConfig) -> Array:
    """The linearised outer law over (x, v̂, F, F_meas, I_{k-1}): rows (F_d, Ḟ_d)
    (section 5 of the module doc)."""
    p = cfg.params
    t = cfg.dt_control
    w = 1.0 if cfg.damping_kept else 0.0
    if cfg.law == "contact":
        return np.array([[0.0, -w * cfg.damping, 0.0, 0.0, 0.0], [0.0] * 5])
    if cfg.law == "impedance":
        kd, bd, kf = cfg.imp_stiffness, cfg.damping, cfg.force_gain
        return np.array([[-kd, -bd, 0.0, -kf, 0.0],
                         [0.0, -kd + bd * p.damping / p.mass, -bd / p.mass, bd / p.mass, 0.0]])
    # PI: I_k = I_{k-1} - T F_meas (deviation of e = F_c - F_meas is -F_meas); Ḟ_d = Ḟ_c.
    return np.array([[0.0, -w * cfg.damping, 0.0, -cfg.k_p - cfg.k_i * t, cfg.k_i],
                     [0.0] * 5])


def _pressure_chain(cfg: LoopConfig, eq: Equilibrium) -> Array:
    """d(x, v̂, F, K)/d(x, v̂, P_a, P_b): the measured force (1) and stiffness (18)."""
    p = cfg.params
    n = p.polytropic_n
    return np.array([[1.0, 0.0, 0.0, 0.0],
                     [0.0, 1.0, 0.0, 0.0],
                     [0.0, 0.0, p.area_a, -p.area_b],
                     [eq.dk_dx, 0.0, n * p.area_a / eq.l_a, n * p.area_b / eq.l_b]])


def inner_law_jacobian(cfg: LoopConfig, k_env: float) -> tuple[Array, tuple[str, ...]]:
    """The linearised inner law at the contact operating point, in the
    compiled controllers' own arguments: rows are the outputs (allocated
    ``ṁ_a, ṁ_b`` kg/s of the sliding-mode controller, or the 4-way's force
    rate ``w = b11 ṁ_a + b12 ṁ_b`` N/s), columns :data:`INNER_COLUMNS`
    (measured x, v̂, P_a, P_b, F_d, Ḟ_d, flow of the open valve). For checking
    against ``SlidingModeController.step`` / ``FourWayForceController.step``.

    Returns:
        (matrix, output names)
    """
    eq = equilibrium(cfg, k_env)
    rows, names = _inner_rows(cfg, eq)
    chain = _pressure_chain(cfg, eq)
    out = np.hstack([rows[:, :4] @ chain, rows[:, 4:]])
    return out, names


def outer_law_jacobian(cfg: LoopConfig, k_env: float) -> Array:
    """The linearised outer law at the operating point: rows (F_d N, Ḟ_d
    N/s), columns :data:`OUTER_COLUMNS` (measured x, v̂, P_a, P_b, F_meas,
    integral). For checking against ``ImpedanceLaw.demand``."""
    eq = equilibrium(cfg, k_env)
    rows = _outer_rows(cfg)
    chain = _pressure_chain(cfg, eq)[:3]  # (x, v̂, F) from (x, v̂, P_a, P_b)
    return np.hstack([rows[:, :3] @ chain, rows[:, 3:]])


# ============================================================ the contact loop

def _plant(cfg: LoopConfig, eq: Equilibrium, k_env: float, zeta_env: float) -> ContinuousPlant:
    """The linearised plant of section 2; disturbance d = [x_w, ẋ_w]."""
    p = cfg.params
    n, rt = p.polytropic_n, p.gas_constant * p.temperature
    m = p.mass
    b_env = 2.0 * zeta_env * math.sqrt(k_env * m)
    lag = cfg.valve_tau is not None
    # Pressure-like states and how each enters F, with its flow gain and v-coefficient.
    if eq.mode == "4-way":
        chambers = [("f", 1.0, 1.0, -eq.k)]                     # Ḟ = w - K v
    else:
        ga, ca = n * rt / (p.area_a * eq.l_a), -n * eq.p_a / eq.l_a
        gb, cb = n * rt / (p.area_b * eq.l_b), n * eq.p_b / eq.l_b
        chambers = {"track": [("pa", p.area_a, ga, ca), ("pb", -p.area_b, gb, cb)],
                    "min": [("pa", p.area_a, ga, ca)],
                    "max": [("pb", -p.area_b, gb, cb)]}[eq.mode]
    nch = len(chambers)
    nx = 2 + nch + (nch if lag else 0)
    nu = 2 if eq.mode == "track" else 1
    a = np.zeros((nx, nx))
    b = np.zeros((nx, nu))
    e = np.zeros((nx, 2))
    a[0, 1] = 1.0
    a[1, 0] = -k_env / m
    a[1, 1] = -(p.damping + b_env) / m
    e[1] = [k_env / m, b_env / m]
    c = np.zeros((_NY, nx))
    d = np.zeros((_NY, 2))
    c[_Y["x"], 0] = 1.0
    c[_Y["v"], 1] = 1.0
    c[_Y["fm"], 0], c[_Y["fm"], 1] = k_env, b_env
    d[_Y["fm"]] = [-k_env, -b_env]
    c[_Y["k"], 0] = eq.dk_dx
    for j, (name, f_coef, gain, v_coef) in enumerate(chambers):
        i = 2 + j
        a[1, i] = f_coef / m
        a[i, 1] = v_coef
        c[_Y["f"], i] = f_coef
        if name == "pa":
            c[_Y["k"], i] = n * p.area_a / eq.l_a
        elif name == "pb":
            c[_Y["k"], i] = n * p.area_b / eq.l_b
        # Which input drives this chamber: track (ṁ_a, ṁ_b); others one input.
        u = j if eq.mode == "track" else 0
        if cfg.valve_tau is not None:
            il = 2 + nch + j
            tau = cfg.valve_tau
            a[i, il] = gain
            a[il, il] = -1.0 / tau
            b[il, u] = 1.0 / tau
        else:
            b[i, u] = gain
    return ContinuousPlant(a, b, c, e, d)


def _controller(cfg: LoopConfig, eq: Equilibrium) -> DiscreteController:
    """The sampled controller of sections 3-5 on measurement y (see _Y):
    states (x_{k-1}, v̂_{k-1}, [I_{k-1}])."""
    p = cfg.params
    t = cfg.dt_control
    alpha = math.exp(-2.0 * math.pi * cfg.velocity_cutoff * t)
    pi = cfg.law == "pi" and cfg.k_i > 0.0  # k_i = 0: no integrator state (it would sit at z = 1, unused)
    nc = 3 if pi else 2
    width = nc + _NY

    def unit(i: int) -> Array:
        r = np.zeros(width)
        r[i] = 1.0
        return r

    x, v_true = unit(nc + _Y["x"]), unit(nc + _Y["v"])
    f, k, fm = unit(nc + _Y["f"]), unit(nc + _Y["k"]), unit(nc + _Y["fm"])
    v_hat = alpha * unit(1) + (1.0 - alpha) / t * (x - unit(0))
    integral = unit(2) if pi else np.zeros(width)
    outer = _outer_rows(cfg)
    basis_o = np.vstack([x, v_hat, f, fm, integral])
    f_d, df_d = outer @ basis_o
    # The open valve's flow (pinned chamber, volume change at v_k), kg/s.
    rt = p.gas_constant * p.temperature
    if eq.mode == "min":
        m_open = -p.area_b * eq.p_b / rt * v_true
    elif eq.mode == "max":
        m_open = p.area_a * eq.p_a / rt * v_true
    else:
        m_open = np.zeros(width)
    inner, _ = _inner_rows(cfg, eq)
    u = inner @ np.vstack([x, v_hat, f, k, f_d, df_d, m_open])
    if eq.mode == "min":
        u = u[:1]
    elif eq.mode == "max":
        u = u[1:]
    nxt = [x, v_hat] + ([integral - t * fm] if pi else [])
    nxt_m = np.vstack(nxt)
    return DiscreteController(nxt_m[:, :nc], nxt_m[:, nc:], u[:, :nc], u[:, nc:])


@dataclass(frozen=True)
class Prediction:
    """The linear model's verdict on one loop and wall.

    Attributes:
        stable: spectral radius < 1.
        spectral_radius: largest |z| of the closed-loop matrix.
        mode_hz: frequency of that dominant mode, Hz.
        mode_damping: its damping ratio (negative: growing).
        equilibrium: the operating point linearised.
        eigenvalues: every closed-loop eigenvalue z.
    """

    stable: bool
    spectral_radius: float
    mode_hz: float
    mode_damping: float
    equilibrium: Equilibrium
    eigenvalues: NDArray[np.complex128]


def loop_matrices(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1
                  ) -> tuple[ContinuousPlant, DiscreteController, Equilibrium]:
    """The linearised plant, controller and operating point of ``cfg`` on a
    wall (k_env N/m, damping ratio zeta_env)."""
    if not (zeta_env >= 0.0 and math.isfinite(zeta_env)):
        raise InputError(f"zeta_env = {zeta_env}: must be finite and >= 0")
    eq = equilibrium(cfg, k_env)
    return _plant(cfg, eq, k_env, zeta_env), _controller(cfg, eq), eq


def predict(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1) -> Prediction:
    """Linear sampled-data stability of loop ``cfg`` resting on a wall of
    stiffness ``k_env`` (N/m) and damping ratio ``zeta_env``
    (B_env = 2 ζ_env sqrt(K_env M)); see the module doc."""
    plant, ctrl, eq = loop_matrices(cfg, k_env, zeta_env)
    acl = closed_loop(plant, ctrl, cfg.dt_control, cfg.delay)
    r, hz, zeta = dominant_mode(acl, cfg.dt_control)
    return Prediction(bool(r < 1.0), r, hz, zeta, eq, np.asarray(np.linalg.eigvals(acl), dtype=np.complex128))


def unstable_k_env(cfg: LoopConfig, k_envs: ArrayLike, zeta_env: float = 0.1) -> Array:
    """The walls of ``k_envs`` (N/m) on which ``cfg`` is predicted unstable."""
    ks = np.asarray(k_envs, dtype=np.float64).ravel()
    return ks[[not predict(cfg, float(k), zeta_env).stable for k in ks]]


def k_env_boundary(cfg: LoopConfig, zeta_env: float = 0.1, lo: float = 1e3, hi: float = 1e7,
                   points: int = 41, rtol: float = 1e-4) -> float | None:
    """The lowest K_env in [lo, hi] (N/m) at which ``cfg`` turns unstable:
    a log-spaced scan of ``points`` walls, then bisection (in log K_env) of
    the first stable-to-unstable step to relative width ``rtol``. None when
    stable on the whole scan; ``lo`` when already unstable there."""
    ks = np.logspace(math.log10(lo), math.log10(hi), points)
    ok = [predict(cfg, float(k), zeta_env).stable for k in ks]
    if all(ok):
        return None
    i = ok.index(False)
    if i == 0:
        return float(ks[0])
    a, b = float(ks[i - 1]), float(ks[i])
    while b / a - 1.0 > rtol:
        mid = math.sqrt(a * b)
        if predict(cfg, mid, zeta_env).stable:
            a = mid
        else:
            b = mid
    return b


def stability_boundary_k_f(cfg: LoopConfig, k_envs: ArrayLike, zeta_env: float = 0.1,
                           k_f_max: float = 100.0, rtol: float = 1e-4) -> Array:
    """For each K_env (N/m), the largest force-feedback gain k_f of the
    impedance law for which the loop is stable: scan k_f on a log grid up to
    ``k_f_max``, bisect the first stable-to-unstable step to ``rtol``. NaN
    where unstable already at k_f = 0, ``inf`` where stable up to k_f_max
    (the stable set is taken to be an interval [0, k_f*], as the scan checks
    from below)."""
    if cfg.law != "impedance":
        raise InputError("stability_boundary_k_f needs law = 'impedance'")
    grid = np.concatenate([[0.0], np.logspace(-3.0, math.log10(k_f_max), 31)])
    out = []
    for k in np.asarray(k_envs, dtype=np.float64).ravel():
        def stable(kf: float, k: float = float(k)) -> bool:
            return predict(cfg.replace(force_gain=kf), k, zeta_env).stable
        ok = [stable(float(g)) for g in grid]
        if not ok[0]:
            out.append(math.nan)
            continue
        if all(ok):
            out.append(math.inf)
            continue
        i = ok.index(False)
        a, b = float(grid[i - 1]), float(grid[i])
        while b - a > rtol * b:
            mid = 0.5 * (a + b)
            if stable(mid):
                a = mid
            else:
                b = mid
        out.append(a)
    return np.array(out)


# ============================================================ the velocity term

@dataclass(frozen=True)
class PhaseLag:
    """Phase lag (rad) and gain of the path from the true velocity v to the
    force the damping term B_d v̂ makes, at angular frequency ``omega``.

    Open chain (each exact at the fundamental, for a sampled sinusoid):

    - ``difference``: the backward difference (1 - e^{-jωT})/T against jω:
      lag ωT/2, gain sin(ωT/2)/(ωT/2);
    - ``filter``: the low-pass (1 - α)/(1 - α e^{-jωT}):
      lag atan(α sin ωT / (1 - α cos ωT)) (less than the continuous
      filter's atan(ω/(2π f_c)): at f_c = 200 Hz, T = 1 ms, 80 Hz it is
      0.18 rad against 0.38; the numerator z of (1 - α) z/(z - α) leads);
    - ``zoh``: the hold, lag ωT/2, gain sin(ωT/2)/(ωT/2);
    - ``delay``: the computation delay, lag ωT (0 without);
    - ``valve``: the spool lag, atan(ωτ) (0 without).

    ``force_loop``: when the inner loop's bandwidth λ1 = k1/φ1 is given, the
    lag of the closed inner force loop ``H = L/(1 + L)``, ``L = λ1
    e^{-jω(T/2 + T_d)}/(jω (1 + jωτ))`` (the hold, delay and valve lag sit
    inside it, so they are then not added again); NaN otherwise.

    ``total`` = difference + filter + (force_loop, or zoh + delay + valve);
    ``gain`` the matching product of magnitudes.
    """

    omega: float
    difference: float
    filter: float
    zoh: float
    delay: float
    valve: float
    force_loop: float
    total: float
    gain: float


def velocity_phase_lag(omega: float, dt: float, velocity_cutoff: float, delay: bool = True,
                       valve_tau: float | None = None, force_bandwidth: float | None = None) -> PhaseLag:
    """Closed-form phase lag of the v̂ damping path at ω (rad/s); see
    :class:`PhaseLag`. ``dt`` the controller period (s), ``velocity_cutoff``
    f_c (Hz), ``valve_tau`` τ (s), ``force_bandwidth`` λ1 (1/s)."""
    wt = omega * dt
    alpha = math.exp(-2.0 * math.pi * velocity_cutoff * dt)
    sinc = math.sin(wt / 2.0) / (wt / 2.0) if wt > 0 else 1.0
    lp = (1.0 - alpha) / (1.0 - alpha * complex(math.cos(wt), -math.sin(wt)))
    lag_f = -math.atan2(lp.imag, lp.real)
    t_d = dt if delay else 0.0
    lag_v = math.atan(omega * valve_tau) if valve_tau else 0.0
    gain_v = 1.0 / math.hypot(1.0, omega * valve_tau) if valve_tau else 1.0
    if force_bandwidth is not None:
        s = 1j * omega
        loop = force_bandwidth * np.exp(-s * (dt / 2.0 + t_d)) / (s * (1.0 + s * (valve_tau or 0.0)))
        h = complex(loop / (1.0 + loop))
        lag_h = -math.atan2(h.imag, h.real)
        if lag_h < -0.5 * math.pi:  # keep the lag continuous past π
            lag_h += 2.0 * math.pi
        total = wt / 2.0 + lag_f + lag_h
        gain = sinc * abs(lp) * abs(h)
    else:
        lag_h = math.nan
        total = wt / 2.0 + lag_f + wt / 2.0 + omega * t_d + lag_v
        gain = sinc * abs(lp) * sinc * gain_v
    return PhaseLag(omega, wt / 2.0, lag_f, wt / 2.0, omega * t_d, lag_v, lag_h, total, gain)


@dataclass(frozen=True)
class WallModeDamping:
    """The damping term's effect at the wall mode, from the closed form.

    Attributes:
        omega_w: wall mode sqrt((K_env + K)/M), rad/s (K the passive air spring).
        lag: the phase lag of the v̂ path there (inner force loop closed).
        b_eff: effective damping it adds, w B_d gain cos(lag), N s/m.
        b_net: B + B_env + b_eff, N s/m: negative predicts growth.
    """

    omega_w: float
    lag: PhaseLag
    b_eff: float
    b_net: float


def wall_mode_damping(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1) -> WallModeDamping:
    """The closed-form damping the term w B_d v̂ adds at the wall mode
    ω_w = sqrt((K_env + K)/M): ``b_eff = w B_d |H| cos φ`` with φ, |H| from
    :func:`velocity_phase_lag` (inner loop λ1 = k1/φ1 closed). It turns
    negative where φ passes π/2, and the loop is predicted to grow where
    ``B + B_env + b_eff < 0`` (a first-order, single-mode estimate: it
    ignores what the air-spring compensation K v̂ and the impedance's
    position terms do; :func:`predict` has them all)."""
    eq = equilibrium(cfg, k_env)
    p = cfg.params
    omega = math.sqrt((k_env + eq.k_passive) / p.mass)
    lag = velocity_phase_lag(omega, cfg.dt_control, cfg.velocity_cutoff, cfg.delay, cfg.valve_tau,
                             cfg.smc_k[0] / cfg.smc_phi[0])
    w = 1.0 if (cfg.damping_kept or cfg.law == "impedance") else 0.0
    b_eff = w * cfg.damping * lag.gain * math.cos(lag.total)
    b_env = 2.0 * zeta_env * math.sqrt(k_env * p.mass)
    return WallModeDamping(omega, lag, b_eff, p.damping + b_env + b_eff)


# ============================================================ disturbance response

@dataclass(frozen=True)
class Ripple:
    """Steady-state response to a wall moving as x_w0 + a sin(2π f t).

    Attributes:
        freqs: f, Hz.
        amplitude: a, m.
        actuator: peak-to-peak of the actuator force (1), N.
        contact: peak-to-peak of the wall (contact) force, N.
        air_spring: 2 K a, the peak-to-peak an uncontrolled air spring
            (the passive K of the operating point) would give, N.
    """

    freqs: Array
    amplitude: float
    actuator: Array
    contact: Array
    air_spring: float


def _aug_exp(plant: ContinuousPlant, omega: float, s: float) -> tuple[Array, Array, ComplexArray]:
    """(e^{As}, Γ(s), G_w(s)) with ``G_w(s) = ∫_0^s e^{A(s-r)} E e^{jΩr} dr``:
    blocks of expm of [[A, B, E], [0, 0, 0], [0, 0, jΩ I]] s."""
    n, m = plant.b.shape
    q = plant.e.shape[1]
    big = np.zeros((n + m + q, n + m + q), dtype=np.complex128)
    big[:n, :n] = plant.a
    big[:n, n:n + m] = plant.b
    big[:n, n + m:] = plant.e
    big[n + m:, n + m:] = 1j * omega * np.eye(q)
    ex = np.asarray(expm(big * s))
    return ex[:n, :n].real, ex[:n, n:n + m].real, ex[:n, n + m:]


def _output_rows(cfg: LoopConfig, plant: ContinuousPlant, k_env: float, zeta_env: float) -> tuple[Array, Array]:
    """Rows of (actuator force, contact force) over the plant state and d."""
    b_env = 2.0 * zeta_env * math.sqrt(k_env * cfg.params.mass)
    c = np.vstack([plant.c[_Y["f"]], plant.c[_Y["fm"]]])
    d = np.array([[0.0, 0.0], [-k_env, -b_env]])
    return c, d


def sinusoid_response(plant: ContinuousPlant, ctrl: DiscreteController, dt: float, delay: bool,
                      c_out: Array, d_out: Array, omega: float, w: ComplexArray,
                      points: int = 32) -> ComplexArray:
    """Steady-state response of the sampled-data loop to the disturbance
    ``d(t) = Re(W e^{jΩt})``: the output is ``y(kT + s) = Re(e^{jΩkT} Y(s))``
    for every sample k and s in [0, T); returns Y at s = i T/points, an
    array (points, outputs).

    Derivation: over a period the plant gains ``G_w = ∫_0^T e^{A(T-s)} E
    e^{jΩs} ds W`` from the disturbance, so the loop is ``z_{k+1} = A_cl z_k
    + B_d W e^{jΩkT}``, whose steady state is ``z_k = Z e^{jΩkT}``,
    ``Z = (e^{jΩT} I - A_cl)⁻¹ B_d W`` (A_cl stable). Between samples
    ``x(kT+s) = e^{As} x_k + Γ(s) u_k + G_w(s) W e^{jΩkT}``."""
    n = plant.b.shape[0]
    nc = ctrl.a.shape[0]
    _, _, g_w = _aug_exp(plant, omega, dt)
    acl, bd = _assemble(plant, ctrl, dt, delay, g_w)
    zz = np.linalg.solve(np.exp(1j * omega * dt) * np.eye(acl.shape[0]) - acl, bd @ w)
    x = zz[:n]
    if delay:
        u = zz[n + nc:]
    else:
        u = ctrl.c @ zz[n:n + nc] + ctrl.d @ (plant.c @ x + plant.d @ w)
    out = np.empty((points, c_out.shape[0]), dtype=np.complex128)
    for i in range(points):
        s = i * dt / points
        e_as, gam_s, gw_s = _aug_exp(plant, omega, s)
        xs = e_as @ x + gam_s @ u + gw_s @ w
        out[i] = c_out @ xs + d_out @ w * np.exp(1j * omega * s)
    return out


def _peak_to_peak(y: ComplexArray, omega: float, dt: float) -> Array:
    """max - min over t of Re(e^{jΩkT} Y(s)), per output column, over at
    least one period of the disturbance (and 50 samples)."""
    k = max(50, math.ceil(2.0 * math.pi / (omega * dt)) + 1)
    ph = np.exp(1j * omega * dt * np.arange(k))
    sig = np.real(ph[:, None, None] * y[None, :, :])  # (k, points, outputs)
    return np.asarray(sig.max(axis=(0, 1)) - sig.min(axis=(0, 1)), dtype=np.float64)


def disturbance_ripple(cfg: LoopConfig, k_env: float, freqs: ArrayLike, amplitude: float = 1e-5,
                       zeta_env: float = 0.1, points: int = 32, relative_damping: bool = True) -> Ripple:
    """Predicted steady-state peak-to-peak ripple of the actuator force and
    of the contact force when the wall moves as ``x_w0 + a sin(2π f t)``
    (a = ``amplitude`` m, f in ``freqs`` Hz), from the sampled-data loop
    computed exactly (:func:`sinusoid_response`; ``points`` instants per
    controller period resolve the ripple between samples).

    Expected physics: below the force loop's bandwidth (λ1 = k1/φ1 = 500
    1/s, about 80 Hz, less its lags) the controller holds F, so the actuator
    ripple is small and the piston rides the wall; above it the actuator
    force follows the air spring, ripple → 2 K a (``air_spring``; K the
    passive stiffness: low in min mode, high in max); the contact force
    adds the mass's inertia and peaks at the wall mode sqrt((K_env + K)/M).
    All of this holds while the piston rides the wall, i.e. below the wall
    mode: above it the mass stays put and the actuator sees no motion.
    What it gives at 1 kHz (:func:`write_validation` tabulates it): the
    actuator ripple over 2 K a is about the same for every stiffness
    setting, so the ripple scales with K (min stiffness rejects wall motion
    best, about 6x better than 12 kN/m); it grows as f² below ~30 Hz (about
    1 % of 2 K a at 5 Hz, 3 % at 10 Hz), passes 2 K a near 50 Hz, is 5-9x
    2 K a between 70 and 150 Hz (the inner loop's own lightly damped mode
    near 70 Hz and, on 1e7 N/m, the wall mode at 156 Hz), falls above the
    wall mode, and on a rigid wall (1e9 N/m) settles near 1.1-1.4 x 2 K a
    at 300-500 Hz.

    ``relative_damping``: the wall's damping acts on v - ẋ_w (a moving
    surface); False: on v (as :class:`pneuctl.Plant`'s wall, whose damping
    knows no wall velocity).

    Raises:
        InputError: the loop is not stable (no steady state).
    """
    plant, ctrl, eq = loop_matrices(cfg, k_env, zeta_env)
    acl = closed_loop(plant, ctrl, cfg.dt_control, cfg.delay)
    if dominant_mode(acl, cfg.dt_control)[0] >= 1.0:
        raise InputError("the loop is predicted unstable on this wall: no steady-state ripple")
    c_out, d_out = _output_rows(cfg, plant, k_env, zeta_env)
    fs = np.asarray(freqs, dtype=np.float64).ravel()
    act, con = [], []
    for f in fs:
        om = 2.0 * math.pi * float(f)
        # x_w = a sin Ωt, ẋ_w = a Ω cos Ωt (0: the damping sees the absolute v)
        w = amplitude * np.array([-1j, om if relative_damping else 0.0], dtype=np.complex128)
        y = sinusoid_response(plant, ctrl, cfg.dt_control, cfg.delay, c_out, d_out, om, w, points)
        pp = _peak_to_peak(y, om, cfg.dt_control)
        act.append(pp[0])
        con.append(pp[1])
    return Ripple(fs, amplitude, np.array(act), np.array(con), 2.0 * eq.k_passive * amplitude)


_SMC_MODES: dict[str, Literal["track", "min_stiffness", "max_stiffness"]] = {
    "track": "track", "min": "min_stiffness", "max": "max_stiffness"}


def ripple_nonlinear(cfg: LoopConfig, k_env: float, freqs: ArrayLike, amplitude: float = 2e-6,
                     zeta_env: float = 0.1, substeps: int = 20, settle: float = 0.5) -> Ripple:
    """The ripple of :func:`disturbance_ripple` measured on the nonlinear
    plant (:class:`pneuctl.Plant`: flow (4), valve lag, wall) with the
    compiled inner controller in a Python loop, the wall moved every plant
    step, exact sensors but the filtered-difference velocity, the contact
    law with its damping released (F_d = F_c). Not run in CI: a check of
    the linearisation, in particular of the pinned chamber at points A/B
    (compare with ``disturbance_ripple(..., relative_damping=False)``)."""
    from . import _core

    p = cfg.params
    eq = equilibrium(cfg, k_env)
    t_c = cfg.dt_control
    h = t_c / substeps
    b_env = 2.0 * zeta_env * math.sqrt(k_env * p.mass)
    alpha = math.exp(-2.0 * math.pi * cfg.velocity_cutoff * t_c)
    act, con = [], []
    fs = np.asarray(freqs, dtype=np.float64).ravel()
    for f in fs:
        om = 2.0 * math.pi * float(f)
        plant = _core.Plant(p, dt=h, state=(eq.x, 0.0, eq.p_a, eq.p_b))
        plant.valve_time_constant = cfg.valve_tau
        if cfg.controller == "4-way":
            four = _core.FourWayForceController(p, k=cfg.smc_k[0], phi=cfg.smc_phi[0])
            smc = None
        else:
            smc = _core.SlidingModeController(p, k=cfg.smc_k, phi=cfg.smc_phi, mode=_SMC_MODES[cfg.controller])
        periods = max(1, math.ceil(0.1 * f))
        n = round((settle + periods / f) / t_c)
        x_prev, v_hat = eq.x, 0.0
        pending = (0.0, 0.0)
        f_act, f_con = [], []
        for k in range(n):
            x, _, pa, pb = plant.state
            v_hat = alpha * v_hat + (1.0 - alpha) * (x - x_prev) / t_c
            x_prev = x
            meas = (x, v_hat, pa, pb)
            if smc is not None:
                area = smc.step(meas, cfg.f_c, 0.0, cfg.k_d, 0.0)
            else:
                area = four.step(meas, cfg.f_c, 0.0)
            applied, pending = (pending, area) if cfg.delay else (area, area)
            for i in range(substeps):
                t = k * t_c + i * h
                x_w = eq.x_wall + amplitude * math.sin(om * (t + 0.5 * h))
                plant.wall = (x_w, k_env, b_env)
                s = plant.step(applied[0], applied[1], n=1)
                if t >= settle:
                    f_act.append(_core.force(s, p))
                    f_con.append(_core.wall_force(s[0], s[1], eq.x_wall + amplitude * math.sin(om * (t + h)),
                                                  k_env, b_env))
        act.append(float(np.ptp(f_act)))
        con.append(float(np.ptp(f_con)))
    return Ripple(fs, amplitude, np.array(act), np.array(con), 2.0 * eq.k_passive * amplitude)


def simulate_linear(plant: ContinuousPlant, ctrl: DiscreteController, dt: float, delay: bool,
                    disturbance: Callable[[float], Array], duration: float, substeps: int = 16,
                    c_out: Array | None = None, d_out: Array | None = None) -> tuple[Array, Array]:
    """Brute-force time simulation of the linear sampled-data loop from
    rest, for checking :func:`sinusoid_response`: the plant advances
    ``substeps`` exact ZOH steps per period with the disturbance held at its
    mid-step value (d(t) a callable returning the q-vector). Returns
    (t, outputs) at every substep."""
    n, m = plant.b.shape
    h = dt / substeps
    big = np.zeros((n + m + plant.e.shape[1],) * 2)
    big[:n, :n] = plant.a
    big[:n, n:n + m] = plant.b
    big[:n, n + m:] = plant.e
    ex = np.asarray(expm(big * h), dtype=np.float64)
    phi, gam, gw = ex[:n, :n], ex[:n, n:n + m], ex[:n, n + m:]
    nc = ctrl.a.shape[0]
    x, xc, pend = np.zeros(n), np.zeros(nc), np.zeros(m)
    co = plant.c if c_out is None else c_out
    do = np.zeros((co.shape[0], plant.e.shape[1])) if d_out is None else d_out
    steps = round(duration / dt)
    ts, ys = [], []
    for k in range(steps):
        t0 = k * dt
        y = plant.c @ x + plant.d @ disturbance(t0)
        u = ctrl.c @ xc + ctrl.d @ y
        xc = ctrl.a @ xc + ctrl.b @ y
        applied = pend if delay else u
        if delay:
            pend = u
        for i in range(substeps):
            t = t0 + i * h
            ts.append(t)
            ys.append(co @ x + do @ disturbance(t))
            x = phi @ x + gam @ applied + gw @ disturbance(t + 0.5 * h)
    return np.array(ts), np.array(ys)


# ============================================================ sensor noise

@dataclass(frozen=True)
class NoiseResponse:
    """Steady-state response of the linear loop to white sensor noise.

    Attributes:
        contact_std: standard deviation of the wall force at the samples, N.
        actuator_std: standard deviation of the actuator force (1), N.
        contact_amplitude: 3 contact_std, N: about the half peak-to-peak a
            0.5 s window of a narrow-band ringing shows (compare with the
            verdict's 5 % of F_c).
    """

    contact_std: float
    actuator_std: float
    contact_amplitude: float


def _lyapunov_doubling(a: Array, q: Array) -> Array:
    """``P = Σ_k A^k Q (A^k)ᵀ``, the solution of ``P = A P Aᵀ + Q`` for a
    stable A, by doubling: P ← P + A P Aᵀ, A ← A² (converges as ρ^(2^k);
    robust where the Kronecker form is ill-conditioned)."""
    p, ak = q.copy(), a.copy()
    for _ in range(64):
        p = p + ak @ p @ ak.T
        ak = ak @ ak
        if not np.any(np.abs(ak) > 1e-18 * max(1.0, float(np.max(np.abs(p))))):
            break
    return p


def noise_response(cfg: LoopConfig, k_env: float, zeta_env: float = 0.1,
                   sensors: dict[str, Any] | None = None) -> NoiseResponse:
    """Steady-state force fluctuation the sensors' noise drives through the
    linear loop: discrete Lyapunov equation ``P = A_cl P A_clᵀ + B_n Σ B_nᵀ``
    for the closed loop of :func:`closed_loop`, with independent, white,
    per-sample noise on the encoder (quantisation, variance q_x²/12), both
    pressure transducers (σ_p² + q_p²/12 each, entering the measured F and
    K) and the load cell (σ_f² + q_f²/12). ``sensors`` takes the keywords of
    :class:`pneuctl.Sensors` (default: the study's). Neglected: the noise of
    the open valve's flow in the min/max modes (a square root of the
    measured pressure drop, not linear), and that quantisation is not white
    when the signal is still.

    Raises:
        InputError: the loop is not stable (no steady state).
    """
    from .contact import ContactSetup

    sp = dict(ContactSetup().sensors if sensors is None else sensors)
    var_x = float(sp.get("encoder_resolution", 0.0)) ** 2 / 12.0
    var_p = float(sp.get("pressure_noise", 0.0)) ** 2 + float(sp.get("pressure_resolution", 0.0)) ** 2 / 12.0
    var_f = float(sp.get("force_noise", 0.0)) ** 2 + float(sp.get("force_resolution", 0.0)) ** 2 / 12.0
    plant, ctrl, eq = loop_matrices(cfg, k_env, zeta_env)
    p = cfg.params
    n = p.polytropic_n
    # Noise (n_x, n_pa, n_pb, n_f) into y = (x, v, F, K, F_meas).
    ny = np.zeros((_NY, 4))
    ny[_Y["x"], 0] = 1.0
    ny[_Y["k"], 0] = eq.dk_dx
    ny[_Y["f"], 1:3] = [p.area_a, -p.area_b]
    ny[_Y["k"], 1:3] = [n * p.area_a / eq.l_a, n * p.area_b / eq.l_b]
    ny[_Y["fm"], 3] = 1.0
    noisy = ContinuousPlant(plant.a, plant.b, plant.c, np.zeros((plant.a.shape[0], 4)), ny)
    acl, bn = _assemble(noisy, ctrl, cfg.dt_control, cfg.delay, None)
    if dominant_mode(acl, cfg.dt_control)[0] >= 1.0:
        raise InputError("the loop is predicted unstable on this wall: no steady-state noise response")
    b = bn.real
    q = b @ np.diag([var_x, var_p, var_p, var_f]) @ b.T
    cov = _lyapunov_doubling(acl, q)
    nz = acl.shape[0]
    c_out, _ = _output_rows(cfg, plant, k_env, zeta_env)
    rows = np.zeros((2, nz))
    rows[:, :plant.a.shape[0]] = c_out
    # The load cell reads F_env; its own noise is not part of the force.
    var = np.einsum("ij,jk,ik->i", rows, cov, rows)
    s_act, s_con = (math.sqrt(max(0.0, float(v))) for v in var)
    return NoiseResponse(s_con, s_act, 3.0 * s_con)


# ============================================================ validation

def _sim_cell(name: str, k_env: float, zeta_env: float, dt_control: float, from_rest: bool = False,
              noise: bool = True) -> dict[str, Any]:
    """One simulated cell with today's simulator and verdict thresholds,
    the plant step held at 50 µs. ``from_rest``: start at rest on the wall
    at the linear model's operating point (no approach, no impact);
    ``noise``: False makes every sensor exact (the velocity estimate stays
    a filtered difference)."""
    from ._core import ImpedanceLaw, Sensors
    from .contact import CONTROLLERS, ContactSetup, Contender, contact_metrics, run_contact

    cs = ContactSetup(zeta_env=zeta_env, dt_control=dt_control)
    cfg = _cell_config(name, dt_control)
    p = cfg.params
    over: dict[str, Any] = {}
    sim: Contender | str = name
    if name.startswith("impedance_kf_"):
        sim = Contender("impedance", "4-way", "4-way", "kept", x0="rigid", k_f=cfg.force_gain)
    elif name.startswith("proposed_four_way"):
        sim = Contender("exogenous", "4-way", "4-way", "kept" if cfg.damping_kept else "released")
    elif name.startswith("proposed_pi_"):
        sim = Contender("pi", "3-way x2", cs.k_d, "released", k_p=cfg.k_p, k_i=cfg.k_i)
    else:
        sim = CONTROLLERS[name]
    if from_rest:
        eq = equilibrium(cfg, k_env)
        over["state"] = (eq.x, 0.0, eq.p_a, eq.p_b)
        if cfg.law == "impedance":
            over["force_law"] = ImpedanceLaw(p, eq.x_wall + cs.f_c / cs.imp_stiffness, cfg.imp_stiffness,
                                             cfg.damping, cfg.force_gain, cs.f_c)
    if not noise:
        exact: dict[str, Any] = {"pressure_noise": 0.0, "pressure_resolution": 0.0, "encoder_resolution": 0.0,
                 "force_noise": 0.0, "force_resolution": 0.0}
        over["sensors"] = Sensors(**(cs.sensors | exact))
    r = run_contact(sim, k_env, cs, **over)
    m = contact_metrics(r.t, r.f_env, cs.f_c, r.v)
    last = r.t >= r.t[-1] - 0.5
    f = r.f[last] - np.mean(r.f[last])
    spec = np.abs(np.fft.rfft(f))
    m["actuator_amplitude"] = 0.5 * float(np.ptp(r.f[last]))
    m["actuator_hz"] = float(np.fft.rfftfreq(f.size, dt_control)[int(np.argmax(spec))])
    m["saturated_late"] = float(np.mean(r.saturated[last]))
    # The contact law's latch, replayed on the load cell (contact at F_meas >= release F_c,
    # lost after hold s below): in detected contact at the end of the run?
    latched, below, drops = False, 0.0, 0
    late = r.t[-1] - 2.0
    for t, fm in zip(r.t, r.f_meas, strict=True):
        if fm >= cs.release * cs.f_c:
            latched, below = True, 0.0
        elif latched:
            below += dt_control
            latched = below < cs.hold
            drops += int(not latched and t >= late)
    m["latched_end"] = latched
    m["latch_drops_late"] = drops
    return m


def _cell_config(name: str, dt_control: float) -> LoopConfig:
    if name.startswith("impedance_kf_"):
        return study_config("impedance_force_feedback", dt_control,
                            force_gain=float(name.removeprefix("impedance_kf_")))
    return study_config(name, dt_control)


#: The validation's controllers: the study's proposed law (damping released
#: and kept), the baseline's k_f sweep (k_f = 0 is "impedance", 1 is
#: "impedance_force_feedback"), the contact law on the 4-way valve, and the
#: proposed law with a PI on the load cell ("proposed_pi_<k_p>_<k_i>").
VALIDATION_CONTROLLERS = ("proposed", "proposed_damping_kept", "impedance_kf_0", "impedance_kf_0.1",
                          "impedance_kf_0.3", "impedance_kf_1", "impedance_kf_3", "proposed_four_way",
                          "proposed_four_way_damping_kept", "proposed_pi_0_3", "proposed_pi_0_10",
                          "proposed_pi_0_30", "proposed_pi_0.3_3", "proposed_pi_1_3")


def _least_damped(cfg: LoopConfig, k_env: float, zeta_env: float) -> tuple[float, float]:
    """(Hz, damping ratio) of the least damped oscillating closed-loop mode."""
    ev = predict(cfg, k_env, zeta_env).eigenvalues
    ev = ev[(np.abs(ev) > 1e-12) & (np.abs(ev.imag) > 1e-12)]
    if ev.size == 0:
        return math.nan, math.nan
    s = np.log(ev.astype(np.complex128)) / cfg.dt_control
    zeta = -s.real / np.abs(s)
    i = int(np.argmin(zeta))
    return float(abs(s[i].imag) / (2.0 * math.pi)), float(zeta[i])


def _diagnose(row: dict[str, Any], name: str, k: float, zeta: float, dt: float, f_c: float) -> str:
    """Why the simulator and the linear model disagree on one cell, found by
    re-running it (see :func:`validate`)."""
    small = 0.05 * f_c
    cfg = _cell_config(name, dt)
    hz, zz = _least_damped(cfg, k, zeta)
    if row["predicted"] == "unstable":
        latch_law = cfg.law in ("contact", "pi") and not (cfg.damping_kept and cfg.k_p == 0.0 and cfg.k_i == 0.0)
        if row["actuator_amplitude"] > small:
            latch = f"; latch dropped {row['latch_drops_late']} times in the last 2 s" if latch_law else ""
            return (f"limit cycle in the actuator force ({row['actuator_amplitude']:.0f} N at "
                    f"{row['actuator_hz']:.0f} Hz; predicted unstable mode {row['mode_hz']:.0f} Hz), bounded by "
                    f"the nonlinearities (|s1| past the boundary layer φ1; valve allocation saturated "
                    f"{100 * row['saturated_late']:.0f} % of samples{latch}); the verdict reads the wall force, "
                    "which the mass filters on a soft wall")
        if row["slow"]:
            return (f"growth too slow to show: spectral radius {row['radius']:.6f} ({hz:.1f} Hz, ζ = {zz:.4f}) "
                    "grows less than 2x over the run")
        if latch_law and not row["latched_end"]:
            # The law the simulator ends with: no contact detected, damping on, no feedback.
            running = cfg.replace(law="contact", damping_kept=True, k_p=0.0, k_i=0.0)
            alt = "stable" if predict(running, k, zeta).stable else "unstable"
            return (f"contact latch not set at the end (the load cell under F_c, {row['latch_drops_late']} "
                    "drops in the last 2 s): the simulator runs the law with its damping on and no force "
                    f"feedback, which the model predicts {alt}")
        if latch_law and row["latch_drops_late"] > 0:
            return (f"contact latch toggles ({row['latch_drops_late']} times in the last 2 s): the growing "
                    f"{hz:.0f} Hz ringing (ζ = {zz:.3f}) keeps the load cell under F_c for longer than the hold "
                    "time, which switches the force feedback off and restarts its integrator (or puts the "
                    "damping back), so the growth never builds")
        return "predicted unstable, simulated stable with a quiet actuator: unexplained"
    if row["slow"]:
        return (f"slow decay: spectral radius {row['radius']:.5f} leaves the impact transient above "
                f"{small:.1f} N when the verdict's window opens")
    rest = _sim_cell(name, k, zeta, dt, from_rest=True)
    if rest["verdict"] == "stable":
        return (f"impact and loss of contact: {row['bounces']} bounces after the impact; started at rest "
                "on the wall it is stable")
    quiet = _sim_cell(name, k, zeta, dt, from_rest=True, noise=False)
    if quiet["verdict"] == "stable":
        return (f"sensor noise keeps a lightly damped mode ringing (ζ = {zz:.3f} at {hz:.0f} Hz; linear "
                f"noise estimate {row['noise_amplitude']:.1f} N against the {small:.1f} N threshold); with "
                "exact sensors it is stable")
    return "stable in the linear model, not in the simulator even from rest without noise: unexplained"


def validate(controllers: Sequence[str] = VALIDATION_CONTROLLERS, k_envs: ArrayLike | None = None,
             zetas: Sequence[float] = (0.1, 0.01), rates: Sequence[float] = (500.0, 1000.0, 2000.0),
             diagnose: bool = True, progress: bool = False) -> list[dict[str, Any]]:
    """Predicted against simulated verdicts, cell by cell (not run in CI:
    a minute or two on two cores).

    Each cell (controller, ζ_env, rate Hz, K_env N/m) gets the simulator's
    verdict (:func:`pneuctl.contact.contact_metrics` on today's simulator,
    plant step held at 50 µs) and the linear prediction; ``agree`` compares
    "stable" with spectral radius < 1 (section 9 of the module doc). With
    ``diagnose``, each disagreement gets its cause: a predicted-unstable
    cell whose actuator force (not the wall force) oscillates is a limit
    cycle hidden from the verdict; one that grows too
    slowly is "slow"; one whose contact latch (replayed on the load cell)
    is off at the end, or dropped in the last 2 s, ran without its force
    feedback. A predicted-stable cell is "slow", or is re-run at rest on the
    wall (no impact: if now stable, the cause is the impact and loss of
    contact) and then also with exact sensors (if now stable, sensor noise
    rings a lightly damped mode).

    Returns:
        one dict per cell: controller, zeta_env, rate, k_env, sim (verdict),
        sim_amplitude (N), bounces, actuator_amplitude (N), actuator_hz,
        saturated_late (fraction), latched_end (the contact law's latch was
        set at the end), latch_drops_late (times it dropped in the last 2 s), radius, mode_hz, mode_damping, predicted
        ("stable" / "unstable"), slow (stable: the impact transient
        v_a sqrt(K_env M) would still exceed 5 % of F_c when the verdict's
        window opens; unstable: it grows less than 2x over the contact),
        noise_amplitude (N, :func:`noise_response`;
        NaN when unstable), agree, agree_refined (the prediction "stable"
        means: stable, not slow and a noise amplitude under 5 % of F_c; or
        unstable but slow),
        reason (of a disagreement, with ``diagnose``).
    """
    import sys

    from .contact import ContactSetup

    ks = np.logspace(3.0, 7.0, 9) if k_envs is None else np.asarray(k_envs, dtype=np.float64)
    cs = ContactSetup()
    rows = []
    for zeta in zetas:
        for rate in rates:
            dt = 1.0 / rate
            for name in controllers:
                cfg = _cell_config(name, dt)
                for k in ks:
                    kf = float(k)
                    m = _sim_cell(name, kf, zeta, dt)
                    pr = predict(cfg, kf, zeta)
                    a0 = cs.v_approach * math.sqrt(kf * cfg.params.mass)
                    t_c = m["t_contact"] if math.isfinite(m["t_contact"]) else 1.0
                    n_dec = max(0.0, (cs.duration - 0.5 - t_c) / dt)
                    # Stable but decaying too slowly for the verdict, or unstable but growing too slowly.
                    if pr.stable:
                        slow = a0 * pr.spectral_radius ** n_dec > 0.05 * cs.f_c
                    else:
                        slow = n_dec * math.log(pr.spectral_radius) < math.log(2.0)
                    noise = noise_response(cfg, kf, zeta).contact_amplitude if pr.stable else math.nan
                    row: dict[str, Any] = {
                        "controller": name, "zeta_env": zeta, "rate": rate, "k_env": kf, "sim": m["verdict"],
                        "sim_amplitude": m["osc_amplitude"], "bounces": m["bounces"],
                        "actuator_amplitude": m["actuator_amplitude"], "actuator_hz": m["actuator_hz"],
                        "saturated_late": m["saturated_late"], "latched_end": m["latched_end"],
                        "latch_drops_late": m["latch_drops_late"],
                        "radius": pr.spectral_radius,
                        "mode_hz": pr.mode_hz, "mode_damping": pr.mode_damping,
                        "predicted": "stable" if pr.stable else "unstable", "slow": bool(slow),
                        "noise_amplitude": noise, "agree": (m["verdict"] == "stable") == pr.stable,
                        "agree_refined": (m["verdict"] == "stable")
                        == ((pr.stable and not slow and not noise > 0.05 * cs.f_c) or (not pr.stable and slow)),
                        "reason": ""}
                    if diagnose and not row["agree"]:
                        row["reason"] = _diagnose(row, name, kf, zeta, dt, cs.f_c)
                    rows.append(row)
                if progress:
                    done = [r for r in rows if r["controller"] == name and r["zeta_env"] == zeta
                            and r["rate"] == rate]
                    print(f"zeta {zeta:g} {rate:g} Hz {name}: "
                          + " ".join("." if r["agree"] else "X" for r in done), file=sys.stderr, flush=True)
    return rows


# ============================================================ report

def velocity_term_boundaries(cfg: LoopConfig, zeta_env: float = 0.1, lo: float = 1e3, hi: float = 1e7,
                             points: int = 81) -> tuple[float | None, float | None]:
    """From the closed form (:func:`wall_mode_damping`): the lowest K_env
    in [lo, hi] (N/m) at which the damping term's effective damping b_eff
    turns negative, and the lowest at which the net damping B + B_env + b_eff
    does (the closed form's prediction of the "damping kept" instability);
    each None if it does not happen on the scan (log-spaced, ``points``
    walls, then bisected to 1e-4)."""
    def first(f: Callable[[float], bool]) -> float | None:
        ks = np.logspace(math.log10(lo), math.log10(hi), points)
        hit = [f(float(k)) for k in ks]
        if not any(hit):
            return None
        i = hit.index(True)
        if i == 0:
            return float(ks[0])
        a, b = float(ks[i - 1]), float(ks[i])
        while b / a - 1.0 > 1e-4:
            mid = math.sqrt(a * b)
            a, b = (a, mid) if f(mid) else (mid, b)
        return b

    return (first(lambda k: wall_mode_damping(cfg, k, zeta_env).b_eff < 0.0),
            first(lambda k: wall_mode_damping(cfg, k, zeta_env).b_net < 0.0))


def _fmt_k(k: float | None) -> str:
    return "none" if k is None else f"{k:.2g}"


def _short(verdict: str) -> str:
    return {"stable": "S", "sustained oscillation": "osc", "unstable": "U", "no contact": "nc"}[verdict]


def write_validation(out: str = "pneuctl-results", rows: list[dict[str, Any]] | None = None,
                     plots: bool = True, quiet: bool = False) -> list[dict[str, Any]]:
    """Run :func:`validate` (unless ``rows`` are given) and write
    ``contact_analysis.md``, ``contact_analysis.json`` and, with ``plots``,
    ``contact_analysis.png`` (predicted-unstable K_env bands under the
    simulated verdicts), ``contact_force_gain.png`` (the impedance's k_f
    sweep over its predicted boundary) and ``contact_ripple.png`` into
    ``out``."""
    import sys
    from pathlib import Path

    path = Path(out)
    path.mkdir(parents=True, exist_ok=True)
    rows = validate(progress=not quiet) if rows is None else rows
    n = len(rows)

    def aware(r: dict[str, Any]) -> bool:
        return bool(r["sim"] == "stable" and r["actuator_amplitude"] < 0.05 * 50.0)

    frac = sum(r["agree"] for r in rows) / n
    frac_aware = sum(aware(r) == (r["predicted"] == "stable") for r in rows) / n
    md = ["# Contact stability: the linear sampled-data model against the simulator", "",
          "Generated by `python -m pneuctl.contact_analysis` (see the module doc of "
          "`pneuctl.contact_analysis` for the model).", "",
          "Each cell: simulated verdict / predicted (S stable, osc sustained oscillation, U unstable; the "
          "prediction is stable iff the spectral radius < 1). **Bold**: they disagree.", "",
          f"Agreement: **{sum(r['agree'] for r in rows)} of {n} cells ({100 * frac:.1f} %)**; "
          f"with a verdict that also reads the actuator force (stable only if its half peak-to-peak over the "
          f"last 0.5 s is under 5 % of F_c): {100 * frac_aware:.1f} %.", ""]
    refined = sum(r["agree_refined"] for r in rows)
    md.append(f"Refined prediction (stable also requires no slow decay and a noise amplitude under 5 % of F_c; "
              f"an unstable loop growing less than 2x over the run counts as stable): {refined} of {n} "
              f"({100 * refined / n:.1f} %).")
    md.append("")
    by_rate = {rate: [r for r in rows if r["rate"] == rate] for rate in sorted({r["rate"] for r in rows})}
    md.append("By controller rate: " + "; ".join(
        f"{rate:g} Hz {sum(r['agree'] for r in sub)}/{len(sub)}" for rate, sub in by_rate.items()) + ". "
        "By controller: " + "; ".join(
        f"{name} {sum(r['agree'] for r in rows if r['controller'] == name)}/"
        f"{sum(r['controller'] == name for r in rows)}" for name in dict.fromkeys(r["controller"] for r in rows))
        + ".")
    causes: dict[str, int] = {}
    for r in rows:
        if not r["agree"]:
            key = r["reason"].split(" (")[0].split(":")[0] or "not diagnosed"
            causes[key] = causes.get(key, 0) + 1
    if causes:
        md += ["", "Causes of the disagreements: " + "; ".join(f"{v} × {k}" for k, v in causes.items()) + "."]
    md.append("")
    ks = sorted({r["k_env"] for r in rows})
    keys = sorted({(r["zeta_env"], r["rate"]) for r in rows}, key=lambda t: (-t[0], t[1]))
    names = list(dict.fromkeys(r["controller"] for r in rows))
    for zeta, rate in keys:
        sub = [r for r in rows if r["zeta_env"] == zeta and r["rate"] == rate]
        md += [f"## zeta_env = {zeta:g}, controller at {rate:g} Hz "
               f"({sum(r['agree'] for r in sub)} of {len(sub)} agree)", "",
               "| controller | " + " | ".join(f"{k:.0e}" for k in ks) + " |", "|---|" + "---|" * len(ks)]
        for name in names:
            cells = []
            for k in ks:
                r = next(r for r in sub if r["controller"] == name and r["k_env"] == k)
                c = f"{_short(r['sim'])}/{_short(r['predicted'])}"
                cells.append(c if r["agree"] else f"**{c}**")
            md.append(f"| {name} | " + " | ".join(cells) + " |")
        md.append("")
    md += ["## Disagreements and their causes", "",
           "Found by re-running each disagreeing cell: at rest on the wall (no impact), then also with exact "
           "sensors; see `validate`.", "",
           "| controller | zeta_env | rate [Hz] | K_env [N/m] | simulated | spectral radius | cause |",
           "|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["agree"]:
            md.append(f"| {r['controller']} | {r['zeta_env']:g} | {r['rate']:g} | {r['k_env']:.2g} | {r['sim']} | "
                      f"{r['radius']:.4f} | {r['reason']} |")
    md += ["", "## The velocity term: closed form against the full model", "",
           "Damping kept in contact (B_d = 986.9 N s/m). Closed form: the lag of the v̂ path at the wall mode "
           "sqrt((K_env + K)/M), inner force loop closed (`wall_mode_damping`); full: `k_env_boundary`.", "",
           "| zeta_env | rate [Hz] | b_eff < 0 from K_env | B + B_env + b_eff < 0 from | full model unstable from |",
           "|---|---|---|---|---|"]
    for zeta, rate in keys:
        cfg = study_config("proposed_damping_kept", 1.0 / rate)
        neg, net = velocity_term_boundaries(cfg, zeta)
        full = k_env_boundary(cfg, zeta)
        md.append(f"| {zeta:g} | {rate:g} | {_fmt_k(neg)} | {_fmt_k(net)} | {_fmt_k(full)} |")
    kf_grid = np.logspace(3.0, 7.0, 9)
    md += ["", "## Impedance: the largest stable force-feedback gain k_f (`stability_boundary_k_f`)", "",
           "| zeta_env | rate [Hz] | " + " | ".join(f"{k:.0e}" for k in kf_grid) + " |",
           "|---|---|" + "---|" * len(kf_grid)]
    kf_star: dict[tuple[float, float], Array] = {}
    for zeta, rate in keys:
        kf_star[(zeta, rate)] = stability_boundary_k_f(study_config("impedance", 1.0 / rate), kf_grid, zeta)
        md.append(f"| {zeta:g} | {rate:g} | " + " | ".join(
            "unstable at 0" if math.isnan(v) else ("> 100" if math.isinf(v) else f"{v:.3g}")
            for v in kf_star[(zeta, rate)]) + " |")
    grid = np.logspace(3.0, 7.0, 9)
    md += ["", "## PI force law on the load cell (`ContactForceLaw(force_p, force_i)`)", "",
           "`F_d = F_c - w B_d v̂ + k_p e + k_i ∫e`, e = F_c - F_meas, sliding-mode track 6 kN/m, 1 kHz, "
           "zeta_env = 0.1: the walls of the study's grid predicted unstable.", "",
           "| damping in contact | k_p | k_i [1/s] | unstable at K_env [N/m] |", "|---|---|---|---|"]
    for kept in (False, True):
        for k_p in (0.0, 0.3, 1.0):
            for k_i in (0.0, 3.0, 10.0, 30.0):
                bad = unstable_k_env(LoopConfig(law="pi", k_p=k_p, k_i=k_i, damping_kept=kept), grid, 0.1)
                md.append(f"| {'kept' if kept else 'released'} | {k_p:g} | {k_i:g} | "
                          + (", ".join(f"{k:.0e}" for k in bad) or "none") + " |")
    freqs = np.array([1, 2, 5, 10, 20, 30, 50, 70, 100, 150, 200, 300, 500], dtype=np.float64)
    settings = _ripple_settings()
    a_rip = 1e-5
    ripples = {k_rip: {label: disturbance_ripple(cfg, k_rip, freqs, a_rip) for label, cfg in settings.items()}
               for k_rip in (1e7, 1e9)}
    for k_rip, by_setting in ripples.items():
        md += ["", f"## Wall motion ripple (K_env = {k_rip:.0e} N/m, zeta_env = 0.1, a = {a_rip * 1e6:g} µm, "
               "1 kHz)", "",
               "Peak-to-peak actuator force / contact force [N] against the wall's frequency; 2Ka is the "
               "ripple of the bare passive air spring (K of the chambers that are closed).", "",
               "| setting | 2Ka [N] | " + " | ".join(f"{f:g} Hz" for f in freqs) + " |",
               "|---|---|" + "---|" * len(freqs)]
        for label, rp in by_setting.items():
            md.append(f"| {label} | {rp.air_spring:.3f} | " + " | ".join(
                f"{a:.3f} / {c:.1f}" for a, c in zip(rp.actuator, rp.contact, strict=True)) + " |")
    check_f = np.array([5.0, 30.0, 60.0, 100.0, 300.0])
    md += ["", "## The linearisation against the nonlinear plant (wall motion, a = 2 µm, K_env = 1e7 N/m)", "",
           "Actuator force peak-to-peak [N], linear (`disturbance_ripple`, wall damping on the absolute "
           "velocity as in the plant) / nonlinear (`ripple_nonlinear`: flow (4), valve lag, the compiled "
           "controller, exact sensors). The min/max rows test the pinned chamber.", "",
           "| setting | " + " | ".join(f"{f:g} Hz" for f in check_f) + " |", "|---|" + "---|" * len(check_f)]
    for label in ("min stiffness", "track 6 kN/m", "max stiffness", "4-way (K ≈ 9.5 kN/m)"):
        lin = disturbance_ripple(settings[label], 1e7, check_f, 2e-6, relative_damping=False)
        nl = ripple_nonlinear(settings[label], 1e7, check_f, 2e-6)
        md.append(f"| {label} | " + " | ".join(
            f"{a:.4f} / {b:.4f}" for a, b in zip(lin.actuator, nl.actuator, strict=True)) + " |")
    (path / "contact_analysis.md").write_text("\n".join(md) + "\n")
    _json.write(path / "contact_analysis.json",
                {"cells": rows, "ripple": {f"{k:.0e}": {label: {"freqs": v.freqs, "actuator": v.actuator,
                                                                "contact": v.contact, "air_spring": v.air_spring}
                                                        for label, v in by.items()} for k, by in ripples.items()}})
    if plots:
        _plot_validation(rows, keys, names, path / "contact_analysis.png")
        _plot_force_gain(rows, keys, path / "contact_force_gain.png")
        _plot_ripple(ripples, path / "contact_ripple.png")
    if not quiet:
        print(f"wrote {path / 'contact_analysis.md'} ({100 * frac:.1f} % of {n} cells agree)", file=sys.stderr)
    return rows


def _ripple_settings() -> dict[str, LoopConfig]:
    return {"min stiffness": LoopConfig(controller="min"), "track 3 kN/m": LoopConfig(k_d=3e3),
            "track 6 kN/m": LoopConfig(k_d=6e3), "track 12 kN/m": LoopConfig(k_d=12e3),
            "max stiffness": LoopConfig(controller="max"), "4-way (K ≈ 9.5 kN/m)": study_config("proposed_four_way")}


def _plot_validation(rows: list[dict[str, Any]], keys: list[tuple[float, float]], names: list[str],
                     path: Any) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fine = np.logspace(3.0, 7.0, 61)
    fig, axes = plt.subplots(len(keys) // 3 if len(keys) % 3 == 0 else len(keys), 3 if len(keys) % 3 == 0 else 1,
                             figsize=(16, 9), sharex=True, sharey=True, squeeze=False, constrained_layout=True)
    marker = {"stable": ("o", "tab:green"), "sustained oscillation": ("s", "tab:orange"),
              "unstable": ("X", "tab:red"), "no contact": ("d", "0.5")}
    for ax, (zeta, rate) in zip(axes.ravel(), keys, strict=False):
        for j, name in enumerate(names):
            cfg = _cell_config(name, 1.0 / rate)
            bad = np.array([not predict(cfg, float(k), zeta).stable for k in fine])
            edges = np.sqrt(fine[1:] * fine[:-1])
            lo_e = np.concatenate([[fine[0]], edges])
            hi_e = np.concatenate([edges, [fine[-1]]])
            for a, b, u in zip(lo_e, hi_e, bad, strict=True):
                if u:
                    ax.fill_between([a, b], j - 0.4, j + 0.4, color="tab:red", alpha=0.18, lw=0)
            for r in rows:
                if r["controller"] == name and r["zeta_env"] == zeta and r["rate"] == rate:
                    m, c = marker[r["sim"]]
                    ax.plot(r["k_env"], j, m, color=c, ms=7, mec="k" if not r["agree"] else c,
                            mew=1.8 if not r["agree"] else 0.5)
        ax.set_xscale("log")
        ax.set_title(f"zeta_env = {zeta:g}, {rate:g} Hz", fontsize=10)
        ax.grid(alpha=0.3, which="both", axis="x")
    for ax in axes[:, 0]:
        ax.set_yticks(range(len(names)), names, fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("wall stiffness K_env [N/m]")
    fig.suptitle("Simulated verdicts (green o stable, orange square sustained, red X unstable; black edge: "
                 "disagrees) over the linear model's predicted-unstable K_env (red bands)", fontsize=11)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_force_gain(rows: list[dict[str, Any]], keys: list[tuple[float, float]], path: Any) -> None:
    """The impedance law's k_f sweep: simulated verdicts over the predicted
    largest stable k_f (k_f = 0 drawn at the bottom of the axis)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    zero = 0.02
    fine = np.logspace(3.0, 7.0, 25)
    ncol = 3 if len(keys) % 3 == 0 else 1
    fig, axes = plt.subplots(len(keys) // ncol, ncol, figsize=(15, 8), sharex=True, sharey=True, squeeze=False,
                             constrained_layout=True)
    marker = {"stable": ("o", "tab:green"), "sustained oscillation": ("s", "tab:orange"),
              "unstable": ("X", "tab:red"), "no contact": ("d", "0.5")}
    for ax, (zeta, rate) in zip(axes.ravel(), keys, strict=False):
        star = stability_boundary_k_f(study_config("impedance", 1.0 / rate), fine, zeta)
        y = np.where(np.isinf(star), 100.0, np.where(np.isnan(star), zero, np.maximum(star, zero)))
        ax.fill_between(fine, y, 100.0, color="tab:red", alpha=0.15, lw=0)
        ax.plot(fine, y, "r-", lw=1.2, label="predicted largest stable k_f")
        for r in rows:
            if r["zeta_env"] == zeta and r["rate"] == rate and r["controller"].startswith("impedance_kf_"):
                kf = float(r["controller"].removeprefix("impedance_kf_"))
                m, c = marker[r["sim"]]
                ax.plot(r["k_env"], max(kf, zero), m, color=c, ms=7, mec="k" if not r["agree"] else c,
                        mew=1.8 if not r["agree"] else 0.5)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(zero / 1.5, 10.0)
        ax.set_title(f"zeta_env = {zeta:g}, {rate:g} Hz", fontsize=10)
        ax.grid(alpha=0.3, which="both")
    for ax in axes[:, 0]:
        ax.set_ylabel(f"force gain k_f (k_f = 0 drawn at {zero})")
    for ax in axes[-1]:
        ax.set_xlabel("wall stiffness K_env [N/m]")
    axes[0][0].legend(fontsize=8, loc="lower left")
    fig.suptitle("Impedance with force feedback: simulated verdicts (green o stable, orange square sustained, "
                 "red X unstable; black edge: disagrees) over the predicted unstable region (red)", fontsize=11)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_ripple(ripples: dict[float, dict[str, Ripple]], path: Any) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(len(ripples), 2, figsize=(12, 4.2 * len(ripples)), constrained_layout=True,
                           squeeze=False)
    for row, (k_env, by_setting) in zip(ax, ripples.items(), strict=True):
        for label, r in by_setting.items():
            line, = row[0].loglog(r.freqs, r.actuator / r.air_spring, "o-", ms=3, label=label)
            row[1].loglog(r.freqs, r.contact, "o-", ms=3, color=line.get_color(), label=label)
        row[0].axhline(1.0, color="k", ls=":", lw=1)
        row[0].set_ylabel("actuator force p-p / (2 K a)")
        row[1].set_ylabel("contact force p-p [N]")
        for a in row:
            a.set_title(f"K_env = {k_env:.0e} N/m", fontsize=10)
            a.set_xlabel("wall motion frequency [Hz]")
            a.grid(alpha=0.3, which="both")
    ax[0][0].legend(fontsize=8)
    amp = next(iter(next(iter(ripples.values())).values())).amplitude
    fig.suptitle(f"Wall moving a sin(2π f t), a = {amp * 1e6:g} µm, zeta_env = 0.1, 1 kHz: linear sampled-data "
                 "prediction", fontsize=11)
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ============================================================ the study's cells

def config_for(contender: Any, cs: Any) -> LoopConfig:
    """The :class:`LoopConfig` of a :class:`pneuctl.contact.Contender` on the
    setup ``cs`` (a :class:`pneuctl.contact.ContactSetup`).

    The impedance law's damping switch is modelled as its damping: released
    in contact means B_d = 0 there. x_0's placement (rigid or known K_env)
    moves only the operating force F_eq, which the model takes from the
    law; the 4-way valve's uncontrolled pressures rest at the 9.5 kN/m its
    runs end at.
    """
    p = ActuatorParams()
    if contender.valves == "4-way":
        controller, k_d = "4-way", 9.5e3
    elif contender.stiffness in ("min", "max"):
        controller, k_d = str(contender.stiffness), cs.k_d
    else:
        controller, k_d = "track", float(contender.stiffness)
    base: dict[str, Any] = {"controller": controller, "k_d": k_d, "dt_control": cs.dt_control,
                            "delay": bool(cs.sensors["delay"]), "valve_tau": cs.valve_time_constant,
                            "velocity_cutoff": float(cs.sensors["velocity_cutoff"]), "f_c": cs.f_c, "params": p,
                            "smc_phi": tuple(cs.boundary_layer)}
    kept = contender.damping == "kept"
    if contender.law == "impedance":
        base |= {"law": "impedance", "damping": cs.approach_damping(p) if kept else 0.0,
                 "imp_stiffness": cs.imp_stiffness,
                 "force_gain": contender.k_f}
    else:
        base |= {"law": "pi" if contender.law == "pi" else "contact", "damping": cs.approach_damping(p),
                 "damping_kept": kept, "k_p": contender.k_p, "k_i": contender.k_i}
    return LoopConfig(**base)


def _predict_stable(contender: Any, cs: Any, k_env: float) -> tuple[bool | None, float]:
    """(predicted stable, spectral radius) of a cell; (None, nan) when the
    operating point is out of reach (an infeasible force)."""
    try:
        pr = predict(config_for(contender, cs), k_env, cs.zeta_env)
    except (InfeasibleError, InputError, np.linalg.LinAlgError):
        return None, float("nan")
    return bool(pr.stable), float(pr.spectral_radius)


def _likely_cause(c: dict[str, Any]) -> str:
    """What the linear model leaves out that most likely explains a
    disagreement, read from the simulated runs of the cell."""
    if not c["predicted_stable"]:
        return ("linearly unstable, bounded in the simulation (valve saturation, the port kink) or growing too "
                "slowly to show in the run")
    if c.get("stiffness") in ("min", "max"):
        return "the one-sided flow of the valve held open at a reservoir (the model pins that chamber)"
    if c.get("bounces", 0.0) >= 1.0:
        return "the impact and the losses of contact after it (the model starts in contact)"
    if c["spectral_radius"] > 0.99:
        return "a lightly damped mode (spectral radius above 0.99) kept ringing by sensor noise"
    if c.get("amplitude", 0.0) < max(0.1 * c.get("f_c", 50.0), 1.0):
        return "a residual ripple just over the verdict's threshold (noise and quantisation, not a linear mode)"
    return "a nonlinear limit cycle (saturation, contact latch)"


def agreement_scores(pairs: Sequence[tuple[bool, bool]]) -> dict[str, Any]:
    """How well predicted verdicts match simulated ones, against the base
    rate: ``pairs`` of (predicted stable, simulated stable). Returns the
    confusion matrix (``pred_stable_sim_stable``, ``pred_stable_sim_not``,
    ``pred_not_sim_stable``, ``pred_not_sim_not``), the ``accuracy``, the
    ``base_rate`` (the accuracy of always predicting the more common
    simulated verdict, and ``base_verdict`` which that is), the
    ``balanced_accuracy`` (the mean of the hit rates on simulated-stable and
    simulated-not cells; nan when one class is empty) and Cohen's ``kappa``
    (agreement beyond chance: 0 is no better than guessing with the same
    rates, 1 perfect; nan when chance agreement is 1)."""
    n = len(pairs)
    tt = sum(p and q for p, q in pairs)
    tf = sum(p and not q for p, q in pairs)
    ft = sum(q and not p for p, q in pairs)
    ff = n - tt - tf - ft
    nan = float("nan")
    out: dict[str, Any] = {"cells": n, "pred_stable_sim_stable": tt, "pred_stable_sim_not": tf,
                           "pred_not_sim_stable": ft, "pred_not_sim_not": ff}
    if not n:
        return out | {"accuracy": nan, "base_rate": nan, "base_verdict": "-", "balanced_accuracy": nan, "kappa": nan}
    sim_stable = tt + ft
    acc = (tt + ff) / n
    base = max(sim_stable, n - sim_stable) / n
    bal = (0.5 * (tt / sim_stable + ff / (n - sim_stable)) if 0 < sim_stable < n else nan)
    chance = ((tt + tf) * sim_stable + (ft + ff) * (n - sim_stable)) / (n * n)
    kappa = (acc - chance) / (1.0 - chance) if chance < 1.0 else nan
    return out | {"accuracy": acc, "base_rate": base,
                  "base_verdict": "stable" if sim_stable * 2 >= n else "not stable",
                  "balanced_accuracy": bal, "kappa": kappa}


def sweep_key(value: float, k_env: float, zeta_env: float) -> str:
    """The key of a sweep cell in ``sweep_predictions``: value, K_env and ζ_env."""
    return f"{value:g}|{k_env:g}|{zeta_env:g}"


def study_predictions(study: dict[str, Any]) -> dict[str, Any]:
    """The analysis of a :func:`pneuctl.contact.run_study` result: the
    predicted verdict of every simulated cell of the ablation and the
    sweeps (stable iff the linearised loop's spectral radius < 1; a
    simulated cell counts as stable by :func:`pneuctl.contact.cell_verdict`: more than half its seeds), the
    agreement, the disagreeing cells, the impedance law's predicted k_f
    boundary and the wall mode's predicted damping with the velocity damping
    released and kept."""
    from .contact import CONTROLLERS, STRONGEST_BASELINE, ContactSetup, Contender, sweep_setup

    cells: list[dict[str, Any]] = []
    for r in study["ablation_rows"]:
        stable, rho = _predict_stable(r["contender"], r["cs"], r["k_env"])
        if stable is None:
            continue
        runs = r["runs"]
        cells.append({"part": "ablation", "contender": r["contender"].name, "k_env": r["k_env"],
                      "zeta_env": r["cs"].zeta_env, "spectral_radius": rho, "predicted_stable": stable,
                      "simulated": r["summary"]["verdict"], "fraction_stable": r["summary"]["fraction_stable"],
                      "bounces": float(np.median([m["bounces_fine"] for m in runs])),
                      "amplitude": r["summary"]["osc_amplitude_median"],
                      "actuator_amplitude": float(np.nanmedian([m["actuator_amplitude"] for m in runs])),
                      "stiffness": str(r["contender"].stiffness), "f_c": r["cs"].f_c})
    sweep_pred: dict[str, dict[str, dict[str, bool]]] = {}
    contenders = {c.name: c for c in (CONTROLLERS["proposed"], STRONGEST_BASELINE)}
    for var, rows in study["sweeps"].items():
        for r in rows:
            who = contenders.get(r["controller"])
            if who is None:
                continue
            cs = sweep_setup(var, r[var], r.get("zeta_env", 0.1))
            stable, rho = _predict_stable(who, cs, r["k_env"])
            if stable is None:
                continue
            sweep_pred.setdefault(var, {}).setdefault(who.name, {})[sweep_key(r[var], r["k_env"], cs.zeta_env)] = stable
            cells.append({"part": f"sweep {var}", "contender": who.name, var: r[var], "k_env": r["k_env"],
                          "zeta_env": cs.zeta_env, "spectral_radius": rho, "predicted_stable": stable,
                          "simulated": r["verdict"], "fraction_stable": r["fraction_stable"],
                          "amplitude": r["osc_amplitude_median"], "f_c": cs.f_c, "stiffness": str(who.stiffness)})
    for cell in cells:
        cell["agrees"] = cell["predicted_stable"] == (cell["simulated"] == "stable")
        if not cell["agrees"]:
            cell["cause"] = _likely_cause(cell)
    agreeing = sum(cell["agrees"] for cell in cells)
    # the predicted boundaries on 41 walls (9 on a quick run: the k_f boundary's bisection is most of its cost)
    ks = np.logspace(3, 7, 9 if study.get("quick") else 41)
    cs0 = ContactSetup()
    kf = stability_boundary_k_f(config_for(STRONGEST_BASELINE, cs0), ks, cs0.zeta_env)
    lag = {"k_env": ks.tolist(), "damping_released": [], "damping_kept": []}
    for kind in ("released", "kept"):
        cfg = config_for(Contender("exogenous", "3-way x2", 6000.0, kind), cs0)
        lag[f"damping_{kind}"] = [float(predict(cfg, k, cs0.zeta_env).mode_damping) for k in ks]
    by_part: dict[str, list[int]] = {}
    for cell in cells:
        by_part.setdefault(cell["part"], [0, 0])
        by_part[cell["part"]][0] += cell["agrees"]
        by_part[cell["part"]][1] += 1
    pairs = [(c["predicted_stable"], c["simulated"] == "stable") for c in cells]
    parts = dict.fromkeys(c["part"] for c in cells)
    scores = {"all": agreement_scores(pairs),
              "without the min/max modes": agreement_scores(
                  [(c["predicted_stable"], c["simulated"] == "stable") for c in cells
                   if c["stiffness"] not in ("min", "max")]),
              **{part: agreement_scores([(c["predicted_stable"], c["simulated"] == "stable") for c in cells
                                         if c["part"] == part]) for part in parts}}
    return {"cells": len(cells), "agreeing": agreeing, "agreement": agreeing / len(cells) if cells else float("nan"),
            "agreement_by_part": {k: v[0] / v[1] for k, v in by_part.items()}, "scores": scores,
            "min_max_misses": sum(not c["agrees"] for c in cells if c["stiffness"] in ("min", "max")),
            "disagreements": [cell for cell in cells if not cell["agrees"]], "predictions": cells,
            "sweep_predictions": sweep_pred,
            "k_f_boundary": {"k_env": ks.tolist(), "k_f_max": [float(v) for v in np.asarray(kf)]},
            "velocity_lag": lag,
            "mapping": "predicted stable iff the spectral radius of the linearised sampled-data loop is < 1; a "
                       "simulated cell is stable when more than half its seeds are (pneuctl.contact.cell_verdict, the "
                       "rule of the whole study)"}


def report_lines(a: dict[str, Any]) -> list[str]:
    """The analysis section of contact.md."""
    sc = a["scores"]
    al = sc["all"]
    out = [f"The linearised sampled-data model of each loop (module `pneuctl.contact_analysis`: the plant in contact "
           f"at its operating point, the valve lag, the sampled controller with its delay, velocity filter and "
           f"outer law) predicts {a['agreeing']} of {a['cells']} simulated cells ({a['agreement'] * 100:.0f} %), "
           f"against a base rate of {al['base_rate'] * 100:.0f} % (always predicting \"{al['base_verdict']}\"): "
           f"balanced accuracy {_pct(al['balanced_accuracy'])}, Cohen's kappa {_num(al['kappa'])}. Rule: "
           + a["mapping"] + ".", "",
           "| cells | n | predicted stable, simulated stable | predicted stable, simulated not | predicted not, "
           "simulated stable | predicted not, simulated not | accuracy | base rate | balanced accuracy | kappa |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    out += [f"| {part} | {v['cells']} | {v['pred_stable_sim_stable']} | {v['pred_stable_sim_not']} | "
            f"{v['pred_not_sim_stable']} | {v['pred_not_sim_not']} | {_pct(v['accuracy'])} | {_pct(v['base_rate'])} | "
            f"{_pct(v['balanced_accuracy'])} | {_num(v['kappa'])} |" for part, v in sc.items()]
    out += ["", "Where the base rate equals the accuracy the model adds nothing over guessing the common verdict. The "
            "minimum- and maximum-stiffness modes are modelled with the chamber whose valve is held open at a "
            "reservoir pinned at that reservoir's pressure; the one-sided flow of that valve is not modelled, and "
            f"{a['min_max_misses']} of the misses are in those modes.", "",
           "Where they disagree, the linear model cannot see: impacts and loss of contact after them (a cell "
           "predicted stable that bounces), the valves' saturation and port kink that bound a linearly unstable "
           "loop into a limit cycle, sensor noise exciting a lightly damped but stable mode, the contact latch "
           "switching the damping back on. Disagreeing cells:", ""]
    dis = a["disagreements"]
    causes: dict[str, int] = {}
    for c in dis:
        causes[c["cause"]] = causes.get(c["cause"], 0) + 1
    out += [f"- {n} cells: {cause}" for cause, n in sorted(causes.items(), key=lambda kv: -kv[1])]
    out += ["", "The disagreeing cells:", ""]
    skip = ("part", "contender", "k_env", "zeta_env", "spectral_radius", "predicted_stable", "simulated",
            "fraction_stable", "agrees", "cause", "bounces", "amplitude", "actuator_amplitude", "stiffness", "f_c")
    out += [f"- {c['part']}, {c['contender']}, K_env {c['k_env']:.3g}"
            + "".join(f", {k} {v:g}" for k, v in c.items() if k not in skip)
            + f", ζ {c['zeta_env']:g}: predicted {'stable' if c['predicted_stable'] else 'unstable'} (spectral "
              f"radius {c['spectral_radius']:.3f}), simulated {c['simulated']} ({c['fraction_stable'] * 100:.0f} % "
              f"of seeds stable): {c['cause']}" for c in dis[:60]]
    if len(dis) > 60:
        out.append(f"- ... and {len(dis) - 60} more (contact.json, analysis.disagreements)")
    kf = a["k_f_boundary"]
    out += ["", "Predicted largest stable force-feedback gain k_f of the impedance law (x_0 for the known K_env, "
            "damping released), against K_env: " + ", ".join(f"{k:.0e}: {g:.2g}" for k, g in list(
                zip(kf["k_env"], kf["k_f_max"], strict=True))[::5]) + "."]
    lag = a["velocity_lag"]
    neg = [k for k, d in zip(lag["k_env"], lag["damping_kept"], strict=True) if d < 0]
    out.append("Predicted wall-mode damping with the velocity damping kept turns negative "
               + (f"from K_env = {min(neg):.2g} N/m" if neg else "nowhere on 1e3-1e7 N/m")
               + "; released, it stays " + ("positive" if min(lag["damping_released"]) > 0 else "negative somewhere")
               + " (the delayed, filtered velocity estimate's phase lag passes 90 degrees near the wall mode).")
    return out


def _pct(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v * 100:.0f} %"


def _num(v: float) -> str:
    return "-" if not np.isfinite(v) else f"{v:.2f}"


def _main(argv: Sequence[str] | None = None) -> int:
    import argparse
    import json
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m pneuctl.contact_analysis",
                                 description="Validate the linear contact model against the simulator.")
    ap.add_argument("--out", default="pneuctl-results", help="output folder")
    ap.add_argument("--rows", help="reuse the cells of a previous contact_analysis.json instead of simulating")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    rows = json.loads(Path(args.rows).read_text())["cells"] if args.rows else None
    write_validation(args.out, rows, plots=not args.no_plots, quiet=args.quiet)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main())
