//! Connecting tube between a valve and its chamber: a lumped model (and
//! the parameters of the segmented line of [`super::line`], chosen with
//! [`Tube::segments`]).
//!
//! Three effects, each switchable:
//!
//! 1. **Dead volume.** The tube's air, V_t = π D_t²/4 L_t, is lumped into
//!    the chamber (same pressure and temperature): V = A l + V_t. Always on
//!    when a tube is given.
//! 2. **Transport delay.** The flow leaving the valve reaches the chamber
//!    about τ = L_t/c later, c = sqrt(k R T) (343 m/s for air at 293 K),
//!    as a first-order lag of time constant τ: the chamber's inflow q is a
//!    state, `q̇ = (q_valve − q)/τ`, integrated with the plant's RK4
//!    ([`super::extended::rk4_step_lagged`]); the air in transit is τ q,
//!    conserved exactly. A lag, not a pure delay: the lumped tube has no
//!    waves, so it must have no gain where a real tube has its resonance
//!    (c/(4 L_t)). A pure delay does, and with a valve open near its
//!    source's pressure (a steep flow law, even with the laminar region of
//!    [`super::iso6358`]) the loop valve → delay → chamber → valve then has
//!    a gain above 1 at 1/(4τ): a 0.3 m × 4 mm tube, valve a open to
//!    supply, b to exhaust, held p_a in a 790 Pa peak-to-peak limit cycle
//!    at 280-300 Hz (measured before this change). The lag's loop
//!    (s² τ + s + λ = 0 for a valve of gain λ) is stable for every λ; it
//!    keeps the mean delay τ and the phase −ωτ at low frequency, and
//!    attenuates above 1/(2πτ) (183 Hz for 0.3 m). For waves, use the
//!    segmented line ([`super::line`]). The lag is on when τ >= dt/2 (RK4
//!    on it needs dt < 2.78 τ); a shorter τ is no delay at that step.
//!    Richer & Hurmuzlu (2000, Part I, their section on connecting tubes)
//!    delay the flow by L/c and, as recalled here (not re-verified),
//!    attenuate it by a factor φ = exp(−R_t R T L/(2 P c)) taken from a
//!    linearised distributed line model; that attenuation is not built,
//!    because applied to a steady flow it destroys mass (the steady flow
//!    through a tube is the same at both ends); the resistance below takes
//!    its place.
//! 3. **Flow resistance.** A quasi-steady, isothermal, compressible
//!    friction pressure drop in series with the valve (Darcy-Weisbach with
//!    ρ = P/(R T), acceleration neglected):
//!
//!    `p_1² − p_2² = f(Re) G² R T L_t / D_t`, G = ṁ/(π D_t²/4), Re = G D_t/μ,
//!
//!    `f = max(64/Re, 0.3164 Re^(−1/4))`: Hagen-Poiseuille (laminar) and
//!    Blasius (smooth turbulent, 4e3 < Re < 1e5); the max makes f
//!    continuous (the two cross at Re = 1189), so ṁ(p_1, p_2) is continuous
//!    and monotone and is inverted in closed form ([`Tube::flow`]). The
//!    pressure between valve and tube, p_m, solves
//!    q_valve(p_m) = q_tube(p_m → p_c) at every RHS evaluation (a bracketed
//!    Illinois iteration, [`solve_node`]); the valve sees p_m, not the
//!    chamber pressure.
//!
//! # Validity
//! The lumped model keeps the tube's mean behaviour: delay, resistance,
//! capacity. It has no wave dynamics (for those, the segmented line of
//! [`super::line`]), so it holds for frequencies well below the tube's
//! first acoustic resonance, about c/(4 L_t) (86 Hz for 1 m). The friction law assumes a smooth tube,
//! fully developed flow and a tube Mach number well below
//! 1/sqrt(k) (isothermal choking); beyond Re ≈ 1e5 Blasius underestimates f.
//! Typical use: D_t 2-8 mm, L_t 0.1-5 m.

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};
use crate::params::Params;

/// Most control volumes of a segmented line ([`Tube::segments`]): the line's
/// states live in fixed arrays of this length (no allocation in a step).
pub const MAX_SEGMENTS: usize = 32;

/// Dynamic viscosity of air at 20 °C, Pa s (1.81e-5; standard tables).
pub const MU_AIR: f64 = 1.81e-5;

/// Reynolds number where Hagen-Poiseuille 64/Re meets Blasius 0.3164 Re^(-1/4):
/// Re^(3/4) = 64/0.3164.
fn re_transition() -> f64 {
    (64.0 / 0.3164_f64).powf(4.0 / 3.0)
}

/// A connecting tube (module docs). The same tube is used for both chambers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tube {
    /// tube length L_t, m (> 0)
    pub length: f64,
    /// inner diameter D_t, m (> 0)
    pub diameter: f64,
    /// dynamic viscosity μ of the air, Pa s (> 0)
    pub viscosity: f64,
    /// delay the valve flow by L_t/c
    pub delay: bool,
    /// put the friction pressure drop in series with the valve (in the
    /// segmented line: the friction of each face; off, a frictionless line)
    pub resistance: bool,
    /// `None`: the lumped tube of this module. `Some(N)`, N in
    /// [[`Tube::SEGMENTS_MIN`], [`MAX_SEGMENTS`]]: the segmented
    /// (finite-volume) line of [`super::line`], N control volumes in series
    /// (then `delay` must be on: the line delays by its own waves)
    pub segments: Option<usize>,
}

impl Tube {
    /// A tube of `length` and inner `diameter` (m) with delay and resistance on, μ of air at 20 °C.
    pub fn new(length: f64, diameter: f64) -> Result<Self> {
        let t = Self { length, diameter, viscosity: MU_AIR, delay: true, resistance: true, segments: None };
        t.validate()?;
        Ok(t)
    }

    /// Longest tube, m.
    pub const LENGTH_MAX: f64 = 100.0;
    /// Widest tube, m.
    pub const DIAMETER_MAX: f64 = 0.1;

    /// Fewest segments of a segmented line.
    pub const SEGMENTS_MIN: usize = 2;

    /// A number of segments given as any integer `n`, checked within
    /// [[`Tube::SEGMENTS_MIN`], [`MAX_SEGMENTS`]].
    pub fn segments_from(n: i128) -> Result<usize> {
        match usize::try_from(n) {
            Ok(k) if (Self::SEGMENTS_MIN..=MAX_SEGMENTS).contains(&k) => Ok(k),
            _ => Err(CoreError::arg(
                "tube.segments",
                n as f64,
                format!("an integer in [{}, {MAX_SEGMENTS}]", Self::SEGMENTS_MIN),
            )),
        }
    }

    /// The same tube as a segmented line of `n` control volumes (checked).
    pub fn segmented(self, n: usize) -> Result<Self> {
        let t = Self { segments: Some(n), ..self };
        t.validate()?;
        Ok(t)
    }

    /// Check length within (0, 100] m, diameter within (0, 0.1] m,
    /// viscosity within (0, 1] Pa s, segments (if any) within
    /// [[`Tube::SEGMENTS_MIN`], [`MAX_SEGMENTS`]] and with the delay on.
    pub fn validate(&self) -> Result<()> {
        for (name, v, hi, unit) in [
            ("tube.length", self.length, Self::LENGTH_MAX, "m"),
            ("tube.diameter", self.diameter, Self::DIAMETER_MAX, "m"),
            ("tube.viscosity", self.viscosity, 1.0, "Pa s"),
        ] {
            crate::error::positive_at_most(name, v, hi, unit)?;
        }
        if let Some(n) = self.segments {
            Self::segments_from(n as i128)?;
            if !self.delay {
                return Err(CoreError::arg(
                    "tube.delay",
                    0.0,
                    "on with tube_segments (the segmented line delays by its own waves; the switch is the lumped tube's)",
                ));
            }
        }
        Ok(())
    }

    /// The lumped tube's options (`None` for a segmented line, whose volume,
    /// delay and friction live in its own states).
    pub fn lumped(&self) -> Option<Self> {
        self.segments.is_none().then_some(*self)
    }

    /// The share of the tube's volume and wall that its chamber counts as
    /// its own: all of it for the lumped tube, the last half segment,
    /// 1/(2N), for a segmented line ([`super::line`]).
    pub fn chamber_share(&self) -> f64 {
        self.segments.map_or(1.0, |n| 0.5 / n as f64)
    }

    /// Cross-section π D_t²/4, m².
    pub fn section(&self) -> f64 {
        0.25 * core::f64::consts::PI * self.diameter * self.diameter
    }

    /// Volume V_t = π D_t²/4 L_t, m³.
    pub fn volume(&self) -> f64 {
        self.section() * self.length
    }

    /// Inner wall area π D_t L_t, m².
    pub fn wall_area(&self) -> f64 {
        core::f64::consts::PI * self.diameter * self.length
    }

    /// Transport delay τ = L_t/sqrt(k R T) at the temperature T of `p`, s.
    pub fn delay_time(&self, p: &Params) -> f64 {
        self.length / (p.k * p.rt).sqrt()
    }

    /// Quarter-wave frequency c/(4 L_t), Hz: the lumped model holds well below it.
    pub fn quarter_wave_hz(&self, p: &Params) -> f64 {
        (p.k * p.rt).sqrt() / (4.0 * self.length)
    }

    /// Isothermal friction flow from `p1` to `p2` (Pa) at `rt` = R T (J/kg),
    /// kg/s, signed (negative when p2 > p1): the inverse of
    /// `p_1² − p_2² = f(Re) G² R T L_t/D_t` (module docs), laminar
    /// `G = Δ D²/(64 μ R T L)` while its Re is below 1189, else turbulent
    /// `G = (Δ D^(5/4)/(0.3164 μ^(1/4) R T L))^(4/7)`, Δ = |p_1² − p_2²|.
    pub fn flow(&self, p1: f64, p2: f64, rt: f64) -> f64 {
        self.law(rt).flow(p1, p2)
    }

    /// The constants of [`Tube::flow`] at `rt` = R T (J/kg), computed once
    /// (three powers) for the many flows of a node solve.
    pub fn law(&self, rt: f64) -> TubeLaw {
        let (d, mu, l) = (self.diameter, self.viscosity, self.length);
        TubeLaw {
            lam: d * d / (64.0 * mu * rt * l),
            re_d_mu: d / mu,
            re_tr: re_transition(),
            turb: d.powf(1.25) / (0.3164 * mu.powf(0.25) * rt * l),
            section: self.section(),
        }
    }
}

/// [`Tube::flow`] with its constants folded ([`Tube::law`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TubeLaw {
    /// D²/(64 μ R T L), laminar G per Pa²
    lam: f64,
    /// D/μ, Re per unit G
    re_d_mu: f64,
    /// Re where the laws meet
    re_tr: f64,
    /// D^(5/4)/(0.3164 μ^(1/4) R T L), turbulent G^(7/4) per Pa²
    turb: f64,
    /// π D²/4, m²
    section: f64,
}

impl TubeLaw {
    /// The upstream pressure (Pa) that drives flow `q` (kg/s, signed: > 0
    /// toward `p2`) into `p2` (Pa): the inverse of [`TubeLaw::flow`] in p1,
    /// `p1² = p2² + sgn(q) Δ(|q|)` (0 when a backflow would need p1² < 0).
    #[inline]
    pub fn upstream(&self, q: f64, p2: f64) -> f64 {
        (p2 * p2 + self.drop_sq(q)).max(0.0).sqrt()
    }

    /// The friction drop of flow `q` (kg/s, signed) in squared pressure,
    /// Pa², signed as `q`: `p_1² − p_2² = f(Re) G² R T L_t/D_t` (module
    /// docs), laminar `G/lam`, turbulent `G^(7/4)/turb`, G = |q|/(π D²/4).
    #[inline]
    pub fn drop_sq(&self, q: f64) -> f64 {
        let g = q.abs() / self.section;
        let delta = if g * self.re_d_mu <= self.re_tr { g / self.lam } else { g.powf(7.0 / 4.0) / self.turb };
        delta.copysign(q)
    }

    /// Signed flow from `p1` to `p2` (Pa), kg/s: [`Tube::flow`].
    #[inline]
    pub fn flow(&self, p1: f64, p2: f64) -> f64 {
        let delta = (p1 - p2) * (p1 + p2);
        let mag = delta.abs();
        let g_lam = mag * self.lam;
        let g = if g_lam * self.re_d_mu <= self.re_tr { g_lam } else { (mag * self.turb).powf(4.0 / 7.0) };
        (g * self.section).copysign(delta)
    }
}

/// Solve the node between valve and tube: the pressure p_m (Pa) at which
/// the net flow `valve(p_m)` from the valve ports into the node (kg/s,
/// decreasing in p_m) equals the tube flow from p_m into the chamber at
/// `p_c`, `tube.flow(p_m, p_c, rt)` (increasing in p_m).
///
/// The root lies between p_c (no tube flow: h = valve(p_c)) and the
/// pressure p_t that would drive the valve's flow at p_c, q_0, through the
/// tube ([`TubeLaw::upstream`]): the valve gives less than q_0 once the node
/// moves toward its source, so h(p_t) has the other sign. That bracket is
/// tight when the tube is a small restriction (the usual case); when its
/// signs do not hold (rounding) the wide bracket `[lo, hi]` is used
/// (h(lo) >= 0 >= h(hi) for h = valve − tube; for a 3-way valve
/// lo = min(P_atm, p_c), hi = max(P_s, p_c)). The root is then found by the
/// Illinois variant of regula falsi, until the flows balance to 1e-13 of
/// q_0 or the bracket is 1e-14 of `hi` wide (at most 200 iterations; no
/// allocation). Returns p_m.
pub fn solve_node(valve: impl Fn(f64) -> f64, tube: &Tube, p_c: f64, rt: f64, lo: f64, hi: f64) -> f64 {
    let law = tube.law(rt);
    let h = |pm: f64| valve(pm) - law.flow(pm, p_c);
    let q0 = valve(p_c);
    if q0 == 0.0 {
        return p_c;
    }
    let p_t = law.upstream(q0, p_c).clamp(lo, hi);
    let f_t = h(p_t);
    let (a, b, fa, fb) = if q0 > 0.0 && f_t <= 0.0 {
        (p_c, p_t, q0, f_t)
    } else if q0 < 0.0 && f_t >= 0.0 {
        (p_t, p_c, f_t, q0)
    } else {
        (lo, hi, h(lo), h(hi))
    };
    illinois(h, [a, b], [fa, fb], 1e-13 * q0.abs(), 1e-14 * hi.abs())
}

/// The root of a decreasing `h` in the bracket `[a, b]` with `h(a) = fa`,
/// `h(b) = fb` (`fa >= 0 >= fb` expected; an end where `h` already has
/// the other sign is returned as it is), by the Illinois variant of regula
/// falsi: until |h| <= `f_tol` or the bracket is `x_tol` wide, at most 200
/// iterations (no allocation).
pub fn illinois(h: impl Fn(f64) -> f64, bracket: [f64; 2], values: [f64; 2], f_tol: f64, x_tol: f64) -> f64 {
    let ([mut a, mut b], [mut fa, mut fb]) = (bracket, values);
    if fa <= 0.0 {
        return a;
    }
    if fb >= 0.0 {
        return b;
    }
    let mut side = 0_i8;
    let mut c = a;
    for _ in 0..200 {
        c = (a * fb - b * fa) / (fb - fa);
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let fc = h(c);
        if fc.abs() <= f_tol {
            return c;
        }
        if fc < 0.0 {
            b = c;
            fb = fc;
            if side == -1 {
                fa *= 0.5;
            }
            side = -1;
        } else {
            a = c;
            fa = fc;
            if side == 1 {
                fb *= 0.5;
            }
            side = 1;
        }
        if b - a <= x_tol {
            break;
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tube_flow_is_continuous_and_monotone() {
        let t = Tube::new(1.0, 4e-3).unwrap();
        let rt = 287.0 * 293.15;
        let mut last = 0.0;
        for i in 1..20_000 {
            let p1 = 3e5 + f64::from(i) * 10.0;
            let q = t.flow(p1, 3e5, rt);
            assert!(q > last, "{p1}");
            assert!(q - last < 2e-4, "jump at {p1}: {last} -> {q}");
            last = q;
        }
        assert_eq!(t.flow(3e5, 3e5, rt), 0.0);
        assert_eq!(t.flow(4e5, 3e5, rt), -t.flow(3e5, 4e5, rt));
        // Hagen-Poiseuille at a tiny drop.
        let (p1, p2) = (3e5 + 1.0, 3e5);
        let hp = core::f64::consts::PI * 4e-3_f64.powi(4) * (p1 * p1 - p2 * p2) / (256.0 * MU_AIR * rt * 1.0);
        assert!((t.flow(p1, p2, rt) - hp).abs() < 1e-12 * hp.abs().max(1e-30) + 1e-20);
    }

    #[test]
    fn upstream_inverts_the_flow_in_both_regimes() {
        let t = Tube::new(1.0, 4e-3).unwrap();
        let rt = 287.0 * 293.15;
        let law = t.law(rt);
        // laminar (tiny flows) and turbulent, both directions
        for q in [1e-7, 1e-5, 1e-3, 1e-2, -1e-6, -3e-3] {
            let p1 = law.upstream(q, 3e5);
            assert!((law.flow(p1, 3e5) - q).abs() <= 1e-9 * q.abs(), "q {q}: {}", law.flow(p1, 3e5));
        }
        // a node solve with a valve of constant flow gives that flow through the tube
        let pm = solve_node(|_| 2e-3, &t, 3e5, rt, 1e5, 7e5);
        assert!((t.flow(pm, 3e5, rt) - 2e-3).abs() <= 1e-12);
    }
}
