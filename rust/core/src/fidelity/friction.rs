//! Seal friction of the piston: a static Stribeck curve and the dynamic
//! LuGre model. Either replaces the default plant's viscous B v and
//! smoothed Coulomb F_coul tanh(v/v_coul) terms (the `damping`,
//! `coulomb_friction` parameters); end stops, wall and external load stay.
//!
//! # Stribeck (Armstrong-Hélouvry, "Control of Machines with Friction",
//! Kluwer 1991; Armstrong-Hélouvry, Dupont, Canudas de Wit, Automatica 30(7) 1994)
//! `F_f(v) = g(v) tanh(v/v_ε) + B v`, `g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²)`
//! (the Gaussian, exponent 2, as in the LuGre paper's g). The sign of v is
//! smoothed as tanh(v/v_ε) so the right-hand side is smooth for RK4: below
//! about v_ε the curve is a steep viscous slope of F_s/v_ε (N s/m), not true
//! sticking; for |v| > 20 v_ε, tanh is 1 to 1e-17 and the curve is exact.
//! RK4 stays stable while dt < 2.78 M v_ε / F_s (the steep slope as a
//! damper on the moving mass M).
//!
//! # LuGre (Canudas de Wit, Olsson, Åström, Lischinsky, "A new model for
//! control of systems with friction", IEEE TAC 40(3) 1995)
//! Bristle deflection z (m):
//!
//! `ż = v − σ0 |v| z / g(v)`, `F_f = σ0 z + σ1 ż + σ2 v`,
//! `g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²)`.
//!
//! At constant v, z → z_ss = g(v) sgn(v)/σ0 and F_f → g(v) sgn(v) + σ2 v:
//! the Stribeck curve with B = σ2, exactly. Defaults ([`LuGre::default`],
//! the same in Python): the project's cylinder, σ0 = 1e5 N/m, σ1 = 1e3 N s/m,
//! σ2 = 13.1 N s/m, F_c = 10 N, F_s = 15 N, v_s = 0.01 m/s (assumptions:
//! identify them; maker data not verified here). The paper's example values
//! (its Table I, [`LuGre::canudas_1995`]): σ0 = 1e5 N/m, σ1 = sqrt(1e5) ≈
//! 316 N s/m, σ2 = 0.4 N s/m, F_c = 1 N, F_s = 1.5 N, v_s = 0.001 m/s,
//! chosen there for a unit mass; a 27 mm pneumatic cylinder's seals give
//! forces one to two orders larger.
//!
//! RK4 limits: the bristle equation is stiff while sliding, with rate
//! σ0 |v|/g(v) (3e4 1/s at 0.3 m/s with Table I's values), so RK4 needs
//! dt < 2.78 g(v)/(σ0 |v|) ([`LuGre::max_step`]); and sticking makes a
//! mass-bristle oscillator of frequency sqrt(σ0/M) damped by σ1.

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};

/// Largest friction level (N), viscous coefficient (N s/m), bristle
/// stiffness (N/m) or damping (N s/m) accepted.
pub const FRICTION_MAX: f64 = 1.0e9;
/// Largest Stribeck or smoothing velocity, m/s.
pub const VELOCITY_MAX: f64 = 100.0;

fn check(name: &str, v: f64, allow_zero: bool) -> Result<f64> {
    let hi = if name.ends_with("v_s") || name.ends_with("v_eps") { VELOCITY_MAX } else { FRICTION_MAX };
    if allow_zero {
        crate::error::at_most(name, v, hi, "")
    } else {
        crate::error::positive_at_most(name, v, hi, "")
    }
}

/// `g(v) = F_c + (F_s − F_c) exp(−(v/v_s)²)`, N: the Stribeck level of both models.
#[inline]
fn stribeck_level(f_c: f64, f_s: f64, v_s: f64, v: f64) -> f64 {
    let w = v / v_s;
    f_c + (f_s - f_c) * (-w * w).exp()
}

/// Static Stribeck friction with a smoothed sign (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stribeck {
    /// static (break-away) level F_s, N (>= F_c)
    pub f_s: f64,
    /// Coulomb level F_c, N (>= 0)
    pub f_c: f64,
    /// viscous coefficient B, N s/m (>= 0)
    pub b: f64,
    /// Stribeck velocity v_s, m/s (> 0)
    pub v_s: f64,
    /// sign smoothing velocity v_ε, m/s (> 0; small against v_s)
    pub v_eps: f64,
}

impl Default for Stribeck {
    /// The project's 27 mm cylinder (assumptions, to be identified; the
    /// defaults of `pneuctl.Fidelity(friction="stribeck")` and the full
    /// plant's): F_s = 15 N, F_c = 10 N, B = Table 1's 13.1 N s/m,
    /// v_s = 10 mm/s, v_ε = 1 mm/s.
    fn default() -> Self {
        Self { f_s: 15.0, f_c: 10.0, b: 13.1, v_s: 0.01, v_eps: 1.0e-3 }
    }
}

impl Stribeck {
    /// Canudas de Wit et al. (1995)'s levels (F_s = 1.5 N, F_c = 1 N,
    /// v_s = 1 mm/s, B = σ2 = 0.4 N s/m), v_ε = v_s/10.
    pub fn canudas_1995() -> Self {
        Self { f_s: 1.5, f_c: 1.0, b: 0.4, v_s: 1.0e-3, v_eps: 1.0e-4 }
    }

    /// Check the bounds of the fields.
    pub fn validate(&self) -> Result<()> {
        check("stribeck.f_c", self.f_c, true)?;
        check("stribeck.b", self.b, true)?;
        check("stribeck.v_s", self.v_s, false)?;
        check("stribeck.v_eps", self.v_eps, false)?;
        check("stribeck.f_s", self.f_s, true)?;
        if self.f_s < self.f_c {
            return Err(CoreError::arg("stribeck.f_s", self.f_s, format!("finite and >= f_c = {} N", self.f_c)));
        }
        Ok(())
    }

    /// g(v), N.
    #[inline]
    pub fn level(&self, v: f64) -> f64 {
        stribeck_level(self.f_c, self.f_s, self.v_s, v)
    }

    /// Friction force opposing +x at velocity `v` (m/s), N.
    #[inline]
    pub fn force(&self, v: f64) -> f64 {
        self.level(v) * (v / self.v_eps).tanh() + self.b * v
    }
}

/// The LuGre dynamic friction model (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LuGre {
    /// bristle stiffness σ0, N/m (> 0)
    pub sigma0: f64,
    /// bristle damping σ1, N s/m (>= 0)
    pub sigma1: f64,
    /// viscous coefficient σ2, N s/m (>= 0)
    pub sigma2: f64,
    /// Coulomb level F_c, N (> 0: g must stay positive)
    pub f_c: f64,
    /// static level F_s, N (>= F_c)
    pub f_s: f64,
    /// Stribeck velocity v_s, m/s (> 0)
    pub v_s: f64,
}

impl Default for LuGre {
    /// The project's 27 mm cylinder (assumptions, to be identified; the
    /// defaults of `pneuctl.Fidelity(friction="lugre")`): the levels of
    /// [`Stribeck::default`] (F_s = 15 N, F_c = 10 N, σ2 = 13.1 N s/m,
    /// v_s = 10 mm/s), σ0 = 1e5 N/m and σ1 = 1e3 N s/m: the bristle mode
    /// on the paper's 10.43 kg, sqrt(σ0/M) = 98 rad/s, damped at
    /// ζ = σ1/(2 sqrt(σ0 M)) = 0.49 (Canudas de Wit's σ1 = sqrt(σ0) = 316
    /// is for their unit mass: ζ = 0.15 here).
    fn default() -> Self {
        Self { sigma0: 1.0e5, sigma1: 1.0e3, sigma2: 13.1, f_c: 10.0, f_s: 15.0, v_s: 0.01 }
    }
}

impl LuGre {
    /// Canudas de Wit et al. (1995), Table I (module docs), for a unit mass.
    pub fn canudas_1995() -> Self {
        Self { sigma0: 1.0e5, sigma1: 1.0e5_f64.sqrt(), sigma2: 0.4, f_c: 1.0, f_s: 1.5, v_s: 1.0e-3 }
    }

    /// Check the bounds of the fields.
    pub fn validate(&self) -> Result<()> {
        check("lugre.sigma0", self.sigma0, false)?;
        check("lugre.sigma1", self.sigma1, true)?;
        check("lugre.sigma2", self.sigma2, true)?;
        check("lugre.f_c", self.f_c, false)?;
        check("lugre.v_s", self.v_s, false)?;
        check("lugre.f_s", self.f_s, true)?;
        if self.f_s < self.f_c {
            return Err(CoreError::arg("lugre.f_s", self.f_s, format!("finite and >= f_c = {} N", self.f_c)));
        }
        Ok(())
    }

    /// g(v), N.
    #[inline]
    pub fn level(&self, v: f64) -> f64 {
        stribeck_level(self.f_c, self.f_s, self.v_s, v)
    }

    /// Bristle rate `ż = v − σ0 |v| z / g(v)`, m/s.
    #[inline]
    pub fn z_rate(&self, v: f64, z: f64) -> f64 {
        v - self.sigma0 * v.abs() * z / self.level(v)
    }

    /// Friction force opposing +x, `σ0 z + σ1 ż + σ2 v` (N), given `ż` from [`LuGre::z_rate`].
    #[inline]
    pub fn force(&self, v: f64, z: f64, z_rate: f64) -> f64 {
        self.sigma0 * z + self.sigma1 * z_rate + self.sigma2 * v
    }

    /// Steady-state bristle deflection at constant `v`: `g(v) sgn(v)/σ0`, m.
    #[inline]
    pub fn z_steady(&self, v: f64) -> f64 {
        if v == 0.0 {
            0.0
        } else {
            self.level(v).copysign(v) / self.sigma0
        }
    }

    /// Steady-state friction at constant `v`: `g(v) sgn(v) + σ2 v`, N.
    #[inline]
    pub fn steady_force(&self, v: f64) -> f64 {
        self.sigma0 * self.z_steady(v) + self.sigma2 * v
    }

    /// Largest RK4 step that keeps the bristle equation stable while sliding
    /// at speeds up to `v_max` (m/s): `2.78 g_min/(σ0 v_max)`, s, with g_min = F_c.
    pub fn max_step(&self, v_max: f64) -> f64 {
        2.78 * self.f_c / (self.sigma0 * v_max.abs())
    }

    /// The [`Stribeck`] curve this model settles to (B = σ2), with sign smoothing `v_eps`.
    pub fn stribeck(&self, v_eps: f64) -> Stribeck {
        Stribeck { f_s: self.f_s, f_c: self.f_c, b: self.sigma2, v_s: self.v_s, v_eps }
    }
}

/// The friction option of the extended plant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Friction {
    /// static Stribeck curve with smoothed sign
    Stribeck(Stribeck),
    /// LuGre, with the bristle deflection z as a state
    LuGre(LuGre),
}

impl Friction {
    /// Check the chosen model's bounds.
    pub fn validate(&self) -> Result<()> {
        match self {
            Self::Stribeck(s) => s.validate(),
            Self::LuGre(l) => l.validate(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds() {
        assert!(LuGre::default().validate().is_ok());
        assert!(Stribeck::default().validate().is_ok());
        assert!(LuGre { f_s: 0.5, ..LuGre::default() }.validate().is_err());
        assert!(Stribeck { v_eps: 0.0, ..Stribeck::default() }.validate().is_err());
    }

    #[test]
    fn one_default_for_the_cylinder() {
        // The defaults are the project's cylinder (and Python's), not Table I's unit mass.
        let (l, s) = (LuGre::default(), Stribeck::default());
        assert_eq!((l.sigma0, l.sigma1, l.sigma2, l.f_c, l.f_s, l.v_s), (1e5, 1e3, 13.1, 10.0, 15.0, 0.01));
        assert_eq!((s.f_s, s.f_c, s.b, s.v_s, s.v_eps), (l.f_s, l.f_c, l.sigma2, l.v_s, 1e-3));
        // the bristle mode on the paper's 10.43 kg is damped at ζ = σ1/(2 sqrt(σ0 M)) ≈ 0.49
        let zeta = l.sigma1 / (2.0 * (l.sigma0 * 10.43).sqrt());
        assert!((zeta - 0.49).abs() < 0.005, "{zeta}");
        assert_eq!(LuGre::canudas_1995().sigma1, 1e5_f64.sqrt());
    }
}
