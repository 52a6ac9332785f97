"""General linear tools of the contact analysis: a continuous plant under a
discrete controller (zero-order hold, an optional sample of delay), the
closed loop's matrix, its dominant mode, its response to a sinusoid, a
linear simulation and a discrete Lyapunov solver. Nothing here knows the
actuator; the derivation is in the documentation's "Contact analysis" page."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ...._core import InputError

Array = NDArray[np.float64]


ComplexArray = NDArray[np.complex128]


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
    acl, _ = assemble(plant, ctrl, dt, delay, None)
    return acl


def assemble(plant: ContinuousPlant, ctrl: DiscreteController, dt: float, delay: bool,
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
    acl, bd = assemble(plant, ctrl, dt, delay, g_w)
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


def peak_to_peak(y: ComplexArray, omega: float, dt: float) -> Array:
    """max - min over t of Re(e^{jΩkT} Y(s)), per output column, over at
    least one period of the disturbance (and 50 samples)."""
    k = max(50, math.ceil(2.0 * math.pi / (omega * dt)) + 1)
    ph = np.exp(1j * omega * dt * np.arange(k))
    sig = np.real(ph[:, None, None] * y[None, :, :])  # (k, points, outputs)
    return np.asarray(sig.max(axis=(0, 1)) - sig.min(axis=(0, 1)), dtype=np.float64)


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


def lyapunov_doubling(a: Array, q: Array) -> Array:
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
