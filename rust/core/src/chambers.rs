//! The chamber-only component: the pneumatic part of the plant alone.
//!
//! State: the chamber pressures `(P_a, P_b)` and the actual valve areas of
//! the spool lag; the piston's position x and velocity v come from outside
//! (a log, another simulator, a MuJoCo body) and the component returns the
//! piston force (1). [`crate::Plant`] is this plus the piston's mass,
//! friction and end stops: its pressure rates are bitwise
//! [`Chambers::derivative`]'s at the same `(x, v, P_a, P_b)` inside the
//! stroke (tested), and the valve lag is the same [`ValveLag`] with the
//! same `hold` rule.
//!
//! # The motion given from outside
//! Over one call of [`Chambers::step`] (n RK4 steps of `dt`), the motion is
//! either held (x and v constant, [`Motion::held`]) or linearly
//! interpolated from `(x0, v0)` at the call's start to `(x1, v1)` at its end
//! ([`Motion::linear`]); each RK4 stage evaluates the motion at its own
//! time. An RK4 step of the chambers alone is therefore not bitwise a step
//! of the coupled plant (whose stages move x and v with their own slopes):
//! the two agree to the order of the step (tested to a stated tolerance),
//! while the derivative agrees bitwise.
//!
//! # Soft stops
//! A position slightly outside the stroke (the piston pressing an end stop,
//! or a measured x with an offset) is clamped to the stroke,
//! `x_c = clamp(x, -L/2, L/2)`, so each chamber keeps at least its dead
//! volume `A l_dead`; at a clamped position the velocity that would shrink
//! the chamber further is set to 0 (a volume at its floor does not change):
//! `v_c = 0` when `x > L/2, v > 0` or `x < -L/2, v < 0`, else `v_c = v`.
//! Positions beyond the cylinder, `|x| >= L/2 + l_dead`, are refused.

use serde::{Deserialize, Serialize};

use crate::error::{bounded, fmt_g, CoreError, Result};
use crate::model::{chamber_rates, check_state, force, State, V_MAX};
use crate::params::Params;
use crate::plant::{check_area, hold, Input, ValveLag, T_MAX};
use crate::snapshot::Snapshot;

/// The piston's motion over one call of [`Chambers::step`], given from
/// outside: position (m) and velocity (m/s) at the call's start and end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// position x at the start, m
    pub x0: f64,
    /// velocity v at the start, m/s
    pub v0: f64,
    /// position x at the end, m (= x0 when held)
    pub x1: f64,
    /// velocity v at the end, m/s (= v0 when held)
    pub v1: f64,
}

impl Motion {
    /// x and v constant over the call.
    pub fn held(x: f64, v: f64) -> Self {
        Self { x0: x, v0: v, x1: x, v1: v }
    }

    /// x and v linear in time from `(x0, v0)` to `(x1, v1)` over the call.
    pub fn linear(x0: f64, v0: f64, x1: f64, v1: f64) -> Self {
        Self { x0, v0, x1, v1 }
    }

    /// `(x, v)` at the fraction `s` in [0, 1] of the call.
    #[inline]
    fn at(&self, s: f64) -> (f64, f64) {
        if s == 0.0 {
            (self.x0, self.v0)
        } else {
            (self.x0 + (self.x1 - self.x0) * s, self.v0 + (self.v1 - self.v0) * s)
        }
    }

    /// Check every position is inside the cylinder and every speed plausible.
    pub fn check(&self, p: &Params) -> Result<()> {
        for (name, x) in [("x", self.x0), ("x_end", self.x1)] {
            check_x(p, name, x)?;
        }
        bounded("v", self.v0, V_MAX, "m/s")?;
        bounded("v_end", self.v1, V_MAX, "m/s")?;
        Ok(())
    }
}

/// Check a position named `name` is inside the cylinder, `-(L/2 + l_dead) < x < L/2 + l_dead`.
pub fn check_x(p: &Params, name: &str, x: f64) -> Result<f64> {
    if x.is_finite() && x > -p.x_mid_a && x < p.x_mid_b {
        Ok(x)
    } else {
        Err(CoreError::arg(
            name,
            x,
            format!(
                "inside the cylinder, |x| < stroke/2 + dead_length = {} m (positions past the stroke \
                 are clamped to it, the dead volume kept)",
                fmt_g(p.x_mid_a.min(p.x_mid_b))
            ),
        ))
    }
}

/// The soft-stop rule: `(x_c, v_c)` with x clamped to [-L/2, L/2] and the
/// velocity that would shrink a chamber below its dead volume set to 0.
#[inline]
pub fn clamp_motion(p: &Params, x: f64, v: f64) -> (f64, f64) {
    let h = p.half_stroke();
    if x > h {
        (h, v.min(0.0))
    } else if x < -h {
        (-h, v.max(0.0))
    } else {
        (x, v)
    }
}

/// Eq. (3), polytropic, for both chambers at piston `(x, v)` (m, m/s, used
/// as given: clamp first with [`clamp_motion`]) and pressures `(P_a, P_b)`
/// (Pa) with the valve areas of `u` (m^2): `Ṗ_a = (n R T/A_a ṁ_a - n v P_a)/l_a`,
/// `Ṗ_b = (n R T/A_b ṁ_b + n v P_b)/l_b` with V_a = A_a l_a, V_b = A_b l_b
/// (Eqs. (9), (14)) and ṁ from the valve flow (4). Pa/s: the plant's
/// own function, [`chamber_rates`], so bitwise its Ṗ_a, Ṗ_b.
#[inline]
pub fn pressure_rates(p: &Params, x: f64, v: f64, p_a: f64, p_b: f64, u: &Input) -> [f64; 2] {
    chamber_rates(p, x, v, p_a, p_b, u.area_a, u.area_b).0
}

/// The two chambers of the cylinder with their valves, stepped with the
/// piston's motion given from outside (see the module's documentation for
/// the interpolation and the soft-stop rule).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ChambersData", into = "ChambersData")]
pub struct Chambers {
    params: Params,
    /// RK4 step, s
    dt: f64,
    /// chamber a pressure P_a, Pa absolute
    p_a: f64,
    /// chamber b pressure P_b, Pa absolute
    p_b: f64,
    /// valve spool lag, if any
    lag: Option<ValveLag>,
    /// actual signed valve areas [A_v,a, A_v,b] after the last step, m^2
    area: [f64; 2],
    /// the clock's origin, s
    t0: f64,
    /// steps since t0
    steps: u64,
}

/// The fields of [`Chambers`] as saved (validated again when loaded).
#[derive(Serialize, Deserialize)]
struct ChambersData {
    params: Params,
    dt: f64,
    p_a: f64,
    p_b: f64,
    valve_tau: Option<f64>,
    area: [f64; 2],
    t0: f64,
    steps: u64,
}

impl TryFrom<ChambersData> for Chambers {
    type Error = CoreError;
    fn try_from(d: ChambersData) -> Result<Self> {
        let mut c = Chambers::new(d.params, d.dt, d.p_a, d.p_b)?;
        c.set_valve_lag(d.valve_tau)?;
        c.set_valve_area(d.area)?;
        c.t0 = bounded("t", d.t0, T_MAX, "s")?;
        if d.steps > 1 << 53 || !(c.t0 + d.steps as f64 * c.dt).abs().le(&T_MAX) {
            return Err(CoreError::BadSnapshot { what: "Chambers", why: "its clock is beyond t_max".into() });
        }
        c.steps = d.steps;
        Ok(c)
    }
}

impl From<Chambers> for ChambersData {
    fn from(c: Chambers) -> Self {
        Self {
            dt: c.dt,
            p_a: c.p_a,
            p_b: c.p_b,
            valve_tau: c.valve_lag(),
            area: c.area,
            t0: c.t0,
            steps: c.steps,
            params: c.params,
        }
    }
}

impl Snapshot for Chambers {
    const NAME: &'static str = "Chambers";
}

impl Chambers {
    /// Most RK4 steps one [`Chambers::step`] takes: a fraction of a second of
    /// work (~40 ns a step), so a call never needs a stop check; loop for more.
    pub const MAX_STEPS: u64 = 10_000_000;

    /// Chambers at pressures `p_a`, `p_b` (Pa absolute, plausible as a
    /// plant state's), stepping with RK4 step `dt` (s, within the plant's
    /// [[`crate::Plant::DT_MIN`], [`crate::Plant::DT_MAX`]]), valves closed, ideal.
    pub fn new(params: Params, dt: f64, p_a: f64, p_b: f64) -> Result<Self> {
        crate::error::within("dt", dt, crate::Plant::DT_MIN, crate::Plant::DT_MAX, "s")?;
        check_pressures(&params, p_a, p_b)?;
        Ok(Self { params, dt, p_a, p_b, lag: None, area: [0.0; 2], t0: 0.0, steps: 0 })
    }

    /// Give the valves a first-order spool lag of time constant `tau` (s),
    /// the plant's [`ValveLag`], or make them ideal with `None`.
    pub fn set_valve_lag(&mut self, tau: Option<f64>) -> Result<()> {
        self.lag = tau.map(|t| ValveLag::new(t, self.dt)).transpose()?;
        Ok(())
    }

    /// Valve time constant τ, s (`None`: ideal valves).
    pub fn valve_lag(&self) -> Option<f64> {
        self.lag.map(|l| l.tau)
    }

    /// Parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// RK4 step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// `(P_a, P_b)`, Pa absolute.
    pub fn pressures(&self) -> (f64, f64) {
        (self.p_a, self.p_b)
    }

    /// Set the pressures (Pa absolute, plausible as a plant state's).
    pub fn set_pressures(&mut self, p_a: f64, p_b: f64) -> Result<()> {
        check_pressures(&self.params, p_a, p_b)?;
        self.p_a = p_a;
        self.p_b = p_b;
        Ok(())
    }

    /// The actual signed valve areas after the last step, m^2.
    pub fn valve_area(&self) -> [f64; 2] {
        self.area
    }

    /// Set the actual valve areas (m^2, within ±A_v,max).
    pub fn set_valve_area(&mut self, area: [f64; 2]) -> Result<()> {
        check_area(&self.params, "valve_area_a", area[0])?;
        check_area(&self.params, "valve_area_b", area[1])?;
        self.area = area;
        Ok(())
    }

    /// The clock, s: t0 + steps dt.
    pub fn t(&self) -> f64 {
        self.t0 + self.steps as f64 * self.dt
    }

    /// Set the clock, s (|t| <= T_MAX).
    pub fn set_t(&mut self, t: f64) -> Result<()> {
        self.t0 = bounded("t", t, T_MAX, "s")?;
        self.steps = 0;
        Ok(())
    }

    /// Piston force F of Eq. (1) at the present pressures, N (x and v do
    /// not enter it).
    pub fn force(&self) -> f64 {
        force(&self.params, &State::new(0.0, 0.0, self.p_a, self.p_b))
    }

    /// `(Ṗ_a, Ṗ_b)` (Pa/s) at the present pressures with the piston at
    /// `(x, v)` (clamped by the soft-stop rule) and valve areas `u` taken
    /// as the actual areas: Eq. (3) as in [`pressure_rates`].
    pub fn derivative(&self, x: f64, v: f64, u: &Input) -> Result<[f64; 2]> {
        check_x(&self.params, "x", x)?;
        bounded("v", v, V_MAX, "m/s")?;
        check_area(&self.params, "area_a", u.area_a)?;
        check_area(&self.params, "area_b", u.area_b)?;
        let (x, v) = clamp_motion(&self.params, x, v);
        Ok(pressure_rates(&self.params, x, v, self.p_a, self.p_b, u))
    }

    /// Advance `n` RK4 steps (1 ..= [`Chambers::MAX_STEPS`]) with the valve commands `u`
    /// held (through the valve lag, if any, as the plant does) and the
    /// piston moving as `motion` over the n steps. Returns the piston force
    /// (1) at the end, N. On divergence (a non-finite or non-positive
    /// pressure) the chambers keep their last good state and an error names `dt`.
    pub fn step(&mut self, u: &Input, motion: &Motion, n: usize) -> Result<f64> {
        check_area(&self.params, "area_a", u.area_a)?;
        check_area(&self.params, "area_b", u.area_b)?;
        motion.check(&self.params)?;
        if n == 0 || n as u64 > Self::MAX_STEPS {
            return Err(CoreError::arg(
                "n",
                n as f64,
                format!("an integer within [1, {}]", fmt_g(Self::MAX_STEPS as f64)),
            ));
        }
        self.step_unchecked(u, motion, n)
    }

    /// [`Chambers::step`] without the checks (the caller made them).
    pub fn step_unchecked(&mut self, u: &Input, motion: &Motion, n: usize) -> Result<f64> {
        let p = &self.params;
        let dt = self.dt;
        let inv_n = 1.0 / n as f64;
        let (mut pa, mut pb) = (self.p_a, self.p_b);
        let mut area = self.area;
        let mut done = 0;
        let mut diverged = false;
        for i in 0..n {
            let held = hold(self.lag.as_ref(), u, &mut area);
            let s0 = i as f64 * inv_n;
            let (sm, s1) = ((i as f64 + 0.5) * inv_n, (i + 1) as f64 * inv_n);
            let at = |s: f64| {
                let (x, v) = motion.at(s);
                clamp_motion(p, x, v)
            };
            let ((x0, v0), (xm, vm), (x1, v1)) = (at(s0), at(sm), at(s1));
            let h = 0.5 * dt;
            let k1 = pressure_rates(p, x0, v0, pa, pb, &held);
            let k2 = pressure_rates(p, xm, vm, pa + k1[0] * h, pb + k1[1] * h, &held);
            let k3 = pressure_rates(p, xm, vm, pa + k2[0] * h, pb + k2[1] * h, &held);
            let k4 = pressure_rates(p, x1, v1, pa + k3[0] * dt, pb + k3[1] * dt, &held);
            let w = dt / 6.0;
            let na = pa + (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]) * w;
            let nb = pb + (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]) * w;
            if !(na.is_finite() && nb.is_finite() && na > 0.0 && nb > 0.0) {
                diverged = true;
                break;
            }
            pa = na;
            pb = nb;
            done += 1;
        }
        self.p_a = pa;
        self.p_b = pb;
        self.area = area;
        self.steps += done;
        if diverged {
            return Err(CoreError::arg(
                "dt",
                dt,
                format!(
                    "short enough for the chambers' fastest dynamics: integration diverged at t = {} s",
                    fmt_g(self.t())
                ),
            ));
        }
        Ok(self.force())
    }
}

/// Check two chamber pressures as a plant state's ([`check_state`]).
fn check_pressures(p: &Params, p_a: f64, p_b: f64) -> Result<()> {
    check_state(p, &State::new(0.0, 0.0, p_a, p_b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{derivative, Plant};

    #[test]
    fn derivative_is_the_plants_bitwise_inside_the_stroke() {
        let p = Params::with(&[("polytropic_n", 1.2)]).unwrap();
        for &(x, v, pa, pb, aa, ab) in &[
            (0.01, 0.2, 3.1e5, 2.7e5, 5e-6, -3e-6),
            (-0.049, -0.5, 6.0e5, 1.2e5, -1e-6, 12e-6),
            (0.0, 0.0, 1.0e5, 1.1e5, 0.0, 0.0),
        ] {
            let c = Chambers::new(p.clone(), 1e-4, pa, pb).unwrap();
            let u = Input { area_a: aa, area_b: ab, f_ext: 0.0 };
            let d = c.derivative(x, v, &u).unwrap();
            let (dp, _) = derivative(&p, &State::new(x, v, pa, pb), &u, None, 0.0);
            assert_eq!(d[0].to_bits(), dp[2].to_bits());
            assert_eq!(d[1].to_bits(), dp[3].to_bits());
            assert_eq!(c.force().to_bits(), force(&p, &State::new(x, v, pa, pb)).to_bits());
        }
    }

    #[test]
    fn driven_by_a_plants_motion_it_follows_its_pressures() {
        let p = Params::default();
        let dt = 1e-4;
        let mut plant = Plant::new(p.clone(), dt, None).unwrap();
        plant.set_valve_lag(Some(1.6e-3)).unwrap();
        let s0 = plant.state();
        let mut c = Chambers::new(p.clone(), dt, s0.p_a, s0.p_b).unwrap();
        c.set_valve_lag(Some(1.6e-3)).unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            let ph = f64::from(k) * 1e-3;
            let u = Input { area_a: 1e-6 * (5.0 * ph).sin(), area_b: -1e-6 * (5.0 * ph).sin(), f_ext: 0.0 };
            let a = plant.state();
            let b = plant.step(&u, 1).unwrap();
            c.step(&u, &Motion::linear(a.x, a.v, b.x, b.v), 1).unwrap();
            let (pa, pb) = c.pressures();
            assert!(b.x.abs() < p.half_stroke(), "inside the stroke: {b:?}");
            worst = worst.max(((pa - b.p_a) / b.p_a).abs()).max(((pb - b.p_b) / b.p_b).abs());
            assert_eq!(c.valve_area(), plant.valve_area());
        }
        assert!(worst < 1e-6, "relative pressure difference {worst}");
    }

    #[test]
    fn past_the_stroke_is_clamped_beyond_the_cylinder_refused() {
        let p = Params::default();
        let c = Chambers::new(p.clone(), 1e-4, 3e5, 3e5).unwrap();
        let u = Input::default();
        let h = p.half_stroke();
        // Pressing on the stop: the same as at the stop, at rest.
        assert_eq!(c.derivative(h + 1e-4, 0.3, &u).unwrap(), c.derivative(h, 0.0, &u).unwrap());
        assert_eq!(c.derivative(-h - 1e-4, -0.3, &u).unwrap(), c.derivative(-h, 0.0, &u).unwrap());
        assert!(c.derivative(h + p.l_dead, 0.0, &u).is_err());
        assert!(c.derivative(f64::NAN, 0.0, &u).is_err());
        assert!(Chambers::new(p.clone(), 1e-4, 3.0, 3e5).is_err());
        let mut c2 = c.clone();
        assert!(c2.step(&Input { area_a: 1.0, ..u }, &Motion::held(0.0, 0.0), 1).is_err());
        assert!(c2.step(&u, &Motion::held(0.0, 0.0), 0).is_err());
        assert!(c2.step(&u, &Motion::held(0.0, 0.0), 10_000_001).is_err());
    }

    #[test]
    fn a_snapshot_continues_bitwise() {
        let p = Params::default();
        let mut c = Chambers::new(p, 1e-4, 3e5, 2e5).unwrap();
        c.set_valve_lag(Some(2e-3)).unwrap();
        let u = Input { area_a: 3e-6, area_b: -2e-6, f_ext: 0.0 };
        c.step(&u, &Motion::held(0.01, 0.1), 7).unwrap();
        let mut d: Chambers = crate::snapshot::load(&crate::snapshot::save(&c).unwrap()).unwrap();
        assert_eq!(d, c);
        let m = Motion::linear(0.01, 0.1, 0.02, 0.0);
        assert_eq!(c.step(&u, &m, 5).unwrap().to_bits(), d.step(&u, &m, 5).unwrap().to_bits());
        assert_eq!(c.pressures(), d.pressures());
        assert_eq!(c.t().to_bits(), d.t().to_bits());
    }
}
