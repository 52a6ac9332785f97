//! Controllers: the MIMO sliding-mode force/stiffness law
//! (30)-(32) with the single allocation mechanism of Sec. VI / Fig. 3, and
//! the outer PD position loop of Sec. VII.
//!
//! A controller is its own system: `step` takes a measured state and
//! references and returns a valve command; it never reaches into the plant.
//! Its command is held (zero-order hold) over the plant steps until the next
//! controller sample.

#[allow(unused_imports)]
use crate::prelude::*;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::error::{at_most, bounded, positive_at_most, CoreError, Result};
use crate::fidelity::ValveModel;
use crate::model::{
    check_state, control_matrices, force, force_range, stiffness, stiffness_band_unchecked, PortGains, State,
};
use crate::params::Params;
use crate::reference::{RefSample, Reference};

/// How the stiffness degree of freedom is used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Track K_d: the exact 2x2 solution of (31) when the valves allow it,
    /// otherwise force first and stiffness as close as the valves allow.
    Track,
    /// Force control with the highest stiffness: point B of Fig. 3, (38)-(39).
    MaxStiffness,
    /// Force control with the lowest stiffness: point A of Fig. 3, (40)-(41).
    MinStiffness,
}

impl Mode {
    /// Parse "track", "max_stiffness" or "min_stiffness".
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "track" => Ok(Self::Track),
            "max_stiffness" => Ok(Self::MaxStiffness),
            "min_stiffness" => Ok(Self::MinStiffness),
            _ => Err(CoreError::InvalidChoice {
                name: "mode",
                given: s.to_string(),
                choices: "\"track\", \"max_stiffness\", \"min_stiffness\"",
            }),
        }
    }

    /// The public name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Track => "track",
            Self::MaxStiffness => "max_stiffness",
            Self::MinStiffness => "min_stiffness",
        }
    }
}

/// What the last controller step saw and decided.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Diagnostics {
    /// measured force F (1), N
    pub f: f64,
    /// measured stiffness K (18), N/m
    pub k: f64,
    /// sliding variables (30) `[s1, s2] = [F - F_d, K - K_d]`, N and N/m
    pub s: Vector2<f64>,
    /// allocated net inflows `[mdot_a, mdot_b]`, kg/s
    pub mdot: Vector2<f64>,
    /// the commanded signed valve areas `[A_v,a, A_v,b]`, m^2
    pub area: Vector2<f64>,
    /// the exact solution of (31) was outside the box (36)-(37), or the force
    /// line (35) missed it (then force tracking is also compromised)
    pub saturated: bool,
    /// the force line (35) missed the box: even force could not be tracked
    pub force_saturated: bool,
    /// K_d outside the feasible band at (x, F_d), or F_d out of reach
    pub infeasible: bool,
    /// the feasible stiffness band `[K_min, K_max]` at (x, F_d), N/m
    pub band: (f64, f64),
}

/// The MIMO sliding-mode force/stiffness controller, Eqs. (30)-(32) with
/// boundary layers and the allocation of Sec. VI.
///
/// `U = B̂⁻¹ (Ẋ_d - T̂ - κ sat(S/Φ))` (31)-(32), with `S = [F - F_d, K - K_d]`
/// (30), κ = (k1, k2) in N/s and N/(m s), Φ = (φ1, φ2) in N and N/m
/// (Φ = 0 gives the paper's sgn). B̂, T̂ come from the controller's own
/// model parameters, which may differ from the plant's, and so does the
/// valve it inverts ([`ValveModel`]: Eq. (4) by default, or ISO 6358, with
/// a deadband to compensate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SlidingModeController {
    model: Params,
    kappa: Vector2<f64>,
    phi: Vector2<f64>,
    mode: Mode,
    valve: ValveModel,
    last: Diagnostics,
}

/// sat(y) = clamp(y, -1, 1), and sgn when the layer φ is 0.
#[inline]
fn sat(s: f64, phi: f64) -> f64 {
    if phi > 0.0 {
        (s / phi).clamp(-1.0, 1.0)
    } else if s > 0.0 {
        1.0
    } else if s < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl SlidingModeController {
    /// Default robustness gains κ = (k1 N/s, k2 N/(m s)). With the default
    /// boundary layers the sliding loops have bandwidth k/φ = 500 1/s, half
    /// the rate at which a 1 kHz controller was seen to chatter (2000 1/s
    /// saturates the valves in the Fig. 4 scenario).
    pub const DEFAULT_KAPPA: [f64; 2] = [5.0e3, 5.0e5];
    /// Default boundary layers Φ = (φ1 N, φ2 N/m).
    pub const DEFAULT_PHI: [f64; 2] = [10.0, 1000.0];
    /// Largest gain or boundary layer, in its unit.
    pub const GAIN_MAX: f64 = 1.0e12;
    /// Largest |F_d| (N), |K_d| (N/m) and their rates (per s) a step takes.
    pub const DEMAND_MAX: f64 = 1.0e12;

    /// Robustness gains κ = (k1 N/s, k2 N/(m s)) and boundary layers
    /// Φ = (φ1 N, φ2 N/m), each within [0, [`Self::GAIN_MAX`]].
    pub fn new(model: Params, kappa: [f64; 2], phi: [f64; 2], mode: Mode) -> Result<Self> {
        at_most("k[0]", kappa[0], Self::GAIN_MAX, "N/s")?;
        at_most("k[1]", kappa[1], Self::GAIN_MAX, "N/(m s)")?;
        at_most("phi[0]", phi[0], Self::GAIN_MAX, "N")?;
        at_most("phi[1]", phi[1], Self::GAIN_MAX, "N/m")?;
        Ok(Self {
            model,
            kappa: Vector2::new(kappa[0], kappa[1]),
            phi: Vector2::new(phi[0], phi[1]),
            mode,
            valve: ValveModel::default(),
            last: Diagnostics::default(),
        })
    }

    /// The same controller inverting the valve model `valve` (checked).
    pub fn with_valve(self, valve: ValveModel) -> Result<Self> {
        valve.validate()?;
        Ok(Self { valve, ..self })
    }

    /// The controller's model of its valves.
    pub fn valve(&self) -> &ValveModel {
        &self.valve
    }

    /// The controller's model.
    pub fn model(&self) -> &Params {
        &self.model
    }
    /// Robustness gains κ.
    pub fn kappa(&self) -> [f64; 2] {
        [self.kappa[0], self.kappa[1]]
    }
    /// Boundary layers Φ.
    pub fn phi(&self) -> [f64; 2] {
        [self.phi[0], self.phi[1]]
    }
    /// Allocation mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// Diagnostics of the last step.
    pub fn last(&self) -> &Diagnostics {
        &self.last
    }

    /// Check what a restored controller holds (its model is checked when
    /// it is deserialized): gains, layers, finite diagnostics.
    pub fn validate(&self) -> Result<()> {
        Self::new(self.model.clone(), self.kappa(), self.phi(), self.mode)?.with_valve(self.valve)?;
        let d = &self.last;
        let finite = [d.f, d.k, d.s[0], d.s[1], d.mdot[0], d.mdot[1], d.area[0], d.area[1], d.band.0, d.band.1];
        if finite.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(CoreError::BadSnapshot { what: "SlidingModeController", why: "non-finite diagnostics".into() })
        }
    }

    /// One controller sample: measured `state`, force demand `f_d` (N) and
    /// its rate `df_d` (N/s), stiffness demand `k_d` (N/m) and its rate
    /// `dk_d` (N/(m s); both ignored in the min/max modes). Returns the
    /// signed valve areas `[A_v,a, A_v,b]`, m^2, within ±A_v,max.
    pub fn step(&mut self, state: &State, f_d: f64, df_d: f64, k_d: f64, dk_d: f64) -> Result<[f64; 2]> {
        check_state(&self.model, state)?;
        check_demands(f_d, df_d, k_d, dk_d)?;
        Ok(self.step_unchecked(state, f_d, df_d, k_d, dk_d))
    }

    /// [`SlidingModeController::step`] for arguments already checked.
    pub fn step_unchecked(&mut self, state: &State, f_d: f64, df_d: f64, k_d: f64, dk_d: f64) -> [f64; 2] {
        let p = &self.model;
        let f = force(p, state);
        let k = stiffness(p, state);
        let s = Vector2::new(f - f_d, k - k_d);
        let (t, b) = control_matrices(p, state);
        // Right-hand sides of the two rows of B U = Ẋ_d - T - κ sat(S/Φ).
        let c1 = df_d - t[0] - self.kappa[0] * sat(s[0], self.phi[0]);
        let c2 = dk_d - t[1] - self.kappa[1] * sat(s[1], self.phi[1]);
        // One pair of flow evaluations per chamber serves the bounds and the inversion.
        let ideal = self.valve.is_ideal();
        let (g_a, g_b) = if ideal {
            (PortGains::at(p, state.p_a), PortGains::at(p, state.p_b))
        } else {
            (self.valve.gains(p, state.p_a), self.valve.gains(p, state.p_b))
        };
        let (ma_lo, ma_hi) = g_a.bounds(p.a_v_max);
        let (mb_lo, mb_hi) = g_b.bounds(p.a_v_max);
        let (b11, b12, b21, b22) = (b[(0, 0)], b[(0, 1)], b[(1, 0)], b[(1, 1)]);

        // Fig. 3: the force row (35) b11 ma + b12 mb = c1 has positive slope
        // (b11 > 0 > b12); over the box its left side ranges in [h_min, h_max].
        let h_max = b11 * ma_hi + b12 * mb_lo;
        let h_min = b11 * ma_lo + b12 * mb_hi;
        let (mdot_a, mdot_b, saturated, force_saturated) = if c1 > h_max {
            // The line passes below-right of the box: the corner that raises F hardest.
            (ma_hi, mb_lo, true, true)
        } else if c1 < h_min {
            (ma_lo, mb_hi, true, true)
        } else {
            // Segment AB: ma in [lo, hi], mb = (c1 - b11 ma)/b12 rising with ma.
            let lo = ma_lo.max((c1 - b12 * mb_lo) / b11);
            let hi = ma_hi.min((c1 - b12 * mb_hi) / b11);
            // G = b21 ma + b22 mb (33) increases toward B (= hi).
            let (ma, clamped) = match self.mode {
                Mode::MaxStiffness => (hi, false),
                Mode::MinStiffness => (lo, false),
                Mode::Track => {
                    // The ma of the exact 2x2 solution (Cramer) is where G = c2 on the line.
                    let ma_exact = (c1 * b22 - b12 * c2) / (b11 * b22 - b12 * b21);
                    // max/min, not clamp: rounding can leave lo a hair above hi when
                    // c1 sits on the box edge, and clamp panics on an inverted range.
                    let ma = ma_exact.max(lo).min(hi);
                    (ma, ma != ma_exact)
                }
            };
            let mb = ((c1 - b11 * ma) / b12).clamp(mb_lo, mb_hi);
            (ma, mb, clamped, false)
        };
        let mut area = [g_a.area_for(mdot_a, p.a_v_max), g_b.area_for(mdot_b, p.a_v_max)];
        if !ideal {
            // The command that opens the wanted area past the deadband.
            area = area.map(|a| self.valve.command(a, p.a_v_max));
        }

        let (f_lo, f_hi) = force_range(p);
        let f_reach = f_d.clamp(f_lo, f_hi);
        let band = stiffness_band_unchecked(p, state.x, f_reach);
        let infeasible = f_reach != f_d || (self.mode == Mode::Track && !(k_d >= band.0 && k_d <= band.1));
        self.last = Diagnostics {
            f,
            k,
            s,
            mdot: Vector2::new(mdot_a, mdot_b),
            area: Vector2::new(area[0], area[1]),
            saturated,
            force_saturated,
            infeasible,
            band,
        };
        area
    }
}

/// Check a controller step's demands: each |.| <= [`SlidingModeController::DEMAND_MAX`].
pub fn check_demands(f_d: f64, df_d: f64, k_d: f64, dk_d: f64) -> Result<()> {
    let m = SlidingModeController::DEMAND_MAX;
    bounded("f_d", f_d, m, "N")?;
    bounded("df_d", df_d, m, "N/s")?;
    bounded("k_d", k_d, m, "N/m")?;
    bounded("dk_d", dk_d, m, "N/(m s)")?;
    Ok(())
}

/// Outer PD position loop of Sec. VII: makes the force demand
///
/// `F_d = M (ẍ_d - 2λ ė - λ² e) + B v`, e = x - x_d, ė = v - ẋ_d,
///
/// so that with F = F_d the error obeys ë + 2λė + λ²e = 0 (critically
/// damped, bandwidth λ). Its rate is analytic, with no numerical
/// differentiation of a measured signal: the acceleration comes from the
/// model and the measured force, a = (F - B v)/M, so
///
/// `Ḟ_d = M (x_d''' - 2λ (a - ẍ_d) - λ² (v - ẋ_d)) + B a`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PositionController {
    model: Params,
    lam: f64,
}

impl PositionController {
    /// Largest bandwidth λ, 1/s.
    pub const LAM_MAX: f64 = 1.0e6;

    /// Loop with bandwidth `lam` (λ in (0, 1e6] 1/s; Table 1: 20) on the model `model`.
    pub fn new(model: Params, lam: f64) -> Result<Self> {
        positive_at_most("lam", lam, Self::LAM_MAX, "1/s")?;
        Ok(Self { model, lam })
    }

    /// Check what a restored loop holds.
    pub fn validate(&self) -> Result<()> {
        Self::new(self.model.clone(), self.lam).map(|_| ())
    }

    /// Bandwidth λ, 1/s.
    pub fn lam(&self) -> f64 {
        self.lam
    }

    /// The controller's model.
    pub fn model(&self) -> &Params {
        &self.model
    }

    /// `(F_d, Ḟ_d)` in N and N/s from the measured `state` and the position
    /// reference `x_ref = [x_d, ẋ_d, ẍ_d, x_d''']` (m, m/s, m/s², m/s³).
    #[inline]
    pub fn step(&self, state: &State, x_ref: &RefSample) -> (f64, f64) {
        let p = &self.model;
        let lam = self.lam;
        let e = state.x - x_ref[0];
        let de = state.v - x_ref[1];
        let f_d = p.m * (x_ref[2] - 2.0 * lam * de - lam * lam * e) + p.b * state.v;
        let a = (force(p, state) - p.b * state.v) / p.m;
        let df_d = p.m * (x_ref[3] - 2.0 * lam * (a - x_ref[2]) - lam * lam * de) + p.b * a;
        (f_d, df_d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::flow_bounds;

    #[test]
    fn exact_solution_when_inside_the_box() {
        let p = Params::default();
        let mut c = SlidingModeController::new(p.clone(), [0.0, 0.0], [1.0, 1.0], Mode::Track).unwrap();
        let s = State::new(0.01, 0.05, 3.5e5, 3.2e5);
        let f = force(&p, &s);
        let k = stiffness(&p, &s);
        c.step(&s, f, 50.0, k, 100.0).unwrap();
        let d = *c.last();
        assert!(!d.saturated);
        let (t, b) = control_matrices(&p, &s);
        let xdot = t + b * d.mdot;
        assert!((xdot[0] - 50.0).abs() < 1e-8 && (xdot[1] - 100.0).abs() < 1e-6, "{xdot}");
    }

    #[test]
    fn modes_order_stiffness_rate_and_keep_force_row() {
        let p = Params::default();
        let s = State::new(-0.02, -0.1, 4.0e5, 2.5e5);
        let (t, b) = control_matrices(&p, &s);
        let (lo, hi) = flow_bounds(&p, &s);
        let mut g = [0.0; 3];
        for (i, mode) in [Mode::MinStiffness, Mode::Track, Mode::MaxStiffness].into_iter().enumerate() {
            let mut c = SlidingModeController::new(p.clone(), [100.0, 100.0], [1.0, 10.0], mode).unwrap();
            c.step(&s, force(&p, &s) + 3.0, 10.0, 6e3, 0.0).unwrap();
            let d = *c.last();
            assert!(!d.force_saturated);
            let row = b * d.mdot + t;
            // Force row holds in every mode.
            let want = 10.0 - 100.0 * (-3.0_f64 / 1.0).clamp(-1.0, 1.0);
            assert!((row[0] - want).abs() < 1e-6 * want.abs().max(1.0), "{row} vs {want}");
            for j in 0..2 {
                assert!(d.mdot[j] >= lo[j] - 1e-15 && d.mdot[j] <= hi[j] + 1e-15);
            }
            g[i] = row[1];
        }
        assert!(g[0] <= g[1] && g[1] <= g[2], "{g:?}");
    }

    #[test]
    fn line_missing_box_takes_the_corner() {
        let p = Params::default();
        let mut c = SlidingModeController::new(p.clone(), [1e9, 0.0], [0.0, 0.0], Mode::Track).unwrap();
        let s = State::new(0.0, 0.0, 3e5, 3e5);
        // Huge force demand above: fill a, vent b, fully open.
        let a = c.step(&s, 1e3, 0.0, 5e3, 0.0).unwrap();
        assert!(c.last().force_saturated);
        assert!((a[0] - p.a_v_max).abs() < 1e-15 && (a[1] + p.a_v_max).abs() < 1e-15, "{a:?}");
        assert!(c.last().infeasible, "1 kN is out of reach");
    }
}

/// The baseline's inner loop: sliding-mode force control with ONE control
/// degree of freedom, a 4-way valve (the two chambers driven in
/// opposition: `A_v,a = u`, `A_v,b = -u`), as in a typical pneumatic
/// servo. With the 3-way flow gains g_s, g_e and (21),
///
/// `Ḟ = t1 + u β₊` for u >= 0, `β₊ = b11 g_s(P_a) + b12 g_e(P_b)` (> 0),
/// `Ḟ = t1 + u β₋` for u < 0,  `β₋ = -(b11 g_e(P_a) + b12 g_s(P_b))` (> 0),
///
/// and the law makes `Ḟ = Ḟ_d - k1 sat(s1/φ1)` (s1 = F - F_d), clipped to
/// ±A_v,max. The stiffness is whatever the pressures settle to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FourWayController {
    model: Params,
    k1: f64,
    phi1: f64,
    /// the valve it inverts (Eq. (4) by default)
    valve: ValveModel,
}

impl FourWayController {
    /// Gain k1 (N/s) and boundary layer φ1 (N), each within [0, 1e12].
    pub fn new(model: Params, k1: f64, phi1: f64) -> Result<Self> {
        let m = SlidingModeController::GAIN_MAX;
        Ok(Self {
            model,
            k1: at_most("k", k1, m, "N/s")?,
            phi1: at_most("phi", phi1, m, "N")?,
            valve: ValveModel::default(),
        })
    }

    /// The same controller inverting the valve model `valve` (checked).
    pub fn with_valve(self, valve: ValveModel) -> Result<Self> {
        valve.validate()?;
        Ok(Self { valve, ..self })
    }

    /// The controller's model of its valve.
    pub fn valve(&self) -> &ValveModel {
        &self.valve
    }

    /// Check what a restored controller holds.
    pub fn validate(&self) -> Result<()> {
        Self::new(self.model.clone(), self.k1, self.phi1)?.with_valve(self.valve).map(|_| ())
    }

    /// The controller's model.
    pub fn model(&self) -> &Params {
        &self.model
    }

    /// Gain k1 (N/s) and boundary layer φ1 (N).
    pub fn gains(&self) -> (f64, f64) {
        (self.k1, self.phi1)
    }

    /// Valve areas `[u, -u]` (m^2) for force demand `f_d` (N) and its rate `df_d` (N/s).
    #[inline]
    pub fn step(&self, state: &State, f_d: f64, df_d: f64) -> [f64; 2] {
        let p = &self.model;
        let s1 = force(p, state) - f_d;
        let (t, b) = control_matrices(p, state);
        let want = df_d - self.k1 * sat(s1, self.phi1) - t[0];
        let ideal = self.valve.is_ideal();
        let (g_a, g_b) = if ideal {
            (PortGains::at(p, state.p_a), PortGains::at(p, state.p_b))
        } else {
            (self.valve.gains(p, state.p_a), self.valve.gains(p, state.p_b))
        };
        let u = if want >= 0.0 {
            let beta = b[(0, 0)] * g_a.g_s + b[(0, 1)] * g_b.g_e;
            if beta > 0.0 {
                want / beta
            } else {
                p.a_v_max
            }
        } else {
            let beta = -(b[(0, 0)] * g_a.g_e + b[(0, 1)] * g_b.g_s);
            if beta > 0.0 {
                want / beta
            } else {
                -p.a_v_max
            }
        };
        let u = u.clamp(-p.a_v_max, p.a_v_max);
        if ideal {
            [u, -u]
        } else {
            [self.valve.command(u, p.a_v_max), self.valve.command(-u, p.a_v_max)]
        }
    }
}

/// Contact detection on the load cell, shared by the outer laws: contact
/// once the load cell reads `F_meas >= release F_ref`, lost only after it
/// has read less than that for `hold` seconds on end (a ringing contact's
/// brief zero-force half-cycles do not count as loss). `release = 0` never
/// detects contact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactLatch {
    /// fraction of the reference force the load cell must read to count as contact (0: never)
    pub release: f64,
    /// time below that threshold that counts as contact lost, s
    pub hold: f64,
    /// contact detected
    contact: bool,
    /// time spent below the threshold while in contact, s
    below: f64,
}

impl ContactLatch {
    /// Validated latch: release within [0, 10], hold within [0, 1e6] s.
    pub fn new(release: f64, hold: f64) -> Result<Self> {
        Ok(Self {
            release: at_most("release", release, 10.0, "")?,
            hold: at_most("hold", hold, 1.0e6, "s")?,
            contact: false,
            below: 0.0,
        })
    }

    /// Whether contact is detected.
    pub fn in_contact(&self) -> bool {
        self.contact
    }

    /// Back to "no contact".
    pub fn reset(&mut self) {
        self.contact = false;
        self.below = 0.0;
    }

    /// Update with a load-cell reading `f_meas` (N) against the reference
    /// force `f_ref` (N), `dt` (s) after the previous update; returns
    /// whether contact is detected now.
    #[inline]
    pub fn update(&mut self, f_meas: f64, f_ref: f64, dt: f64) -> bool {
        if self.release > 0.0 {
            if f_meas >= self.release * f_ref {
                self.contact = true;
                self.below = 0.0;
            } else if self.contact {
                self.below += dt;
                if self.below >= self.hold {
                    self.contact = false;
                }
            }
        }
        self.contact
    }

    fn validate(&self) -> Result<()> {
        Self::new(self.release, self.hold)?;
        if self.below.is_finite() && self.below >= 0.0 && self.below <= 2.0e6 {
            Ok(())
        } else {
            Err(CoreError::BadSnapshot { what: "contact latch", why: "time below out of range".into() })
        }
    }
}

/// Standard atmosphere, Pa: the reference of the gauge-pressure hint of
/// [`check_state_loosely`] (no parameter set gives one there).
const ATM: f64 = 101_325.0;

/// Check a state that no parameter set judges: finite, |x| <= 100 m,
/// |v| <= V_MAX, pressures within (0, 1e9] Pa.
pub fn check_state_loosely(s: &State) -> Result<()> {
    bounded("state.x", s.x, 100.0, "m")?;
    bounded("state.v", s.v, crate::model::V_MAX, "m/s")?;
    for (name, p) in [("state.p_a", s.p_a), ("state.p_b", s.p_b)] {
        if !(p.is_finite() && p > 0.0 && p <= 1.0e9) {
            let slip = crate::model::pressure_slip(p, ATM, ATM * crate::model::P_MIN_FRACTION, 1.0e9);
            return Err(CoreError::arg(name, p, format!("finite and within (0, 1e+09] Pa absolute{slip}")));
        }
    }
    Ok(())
}

/// Largest damping (N s/m) or stiffness (N/m) an outer law takes.
pub const LAW_GAIN_MAX: f64 = 1.0e9;
/// Largest |f_meas| (N) a law's demand takes, and largest |F_c|.
pub const F_MEAS_MAX: f64 = 1.0e9;

/// Check the arguments of an outer law's `demand`: |t| <= T_MAX, the
/// measured state plausible for `model` (without a model: |x| <= 100 m,
/// |v| <= V_MAX, pressures within (0, 1e9] Pa), |f_meas| <= [`F_MEAS_MAX`],
/// dt within [0, 1e3] s.
pub fn check_demand_args(model: Option<&Params>, t: f64, s: &State, f_meas: f64, dt: f64) -> Result<()> {
    bounded("t", t, crate::plant::T_MAX, "s")?;
    match model {
        Some(m) => check_state(m, s)?,
        None => check_state_loosely(s)?,
    }
    bounded("f_meas", f_meas, F_MEAS_MAX, "N")?;
    at_most("dt", dt, 1.0e3, "s")?;
    Ok(())
}

/// The proposed controller's force demand in contact: the contact force
/// F_c is an exogenous input, plus a passive damping term on the measured
/// velocity,
///
/// `F_d = F_c(t) - w B_d v̂ + c (k_p e + k_i ∫e dt)`,  `Ḟ_d = Ḟ_c(t)`,
///
/// e = F_c - F_meas the load-cell error. With no contact detection
/// (`release = 0`) the damping is always on (`w = 1`); with `release > 0`
/// the latch ([`ContactLatch`]) detects contact and `w = 0` there (unless
/// `keep_damping`): in contact the law is then a pure force source, and the
/// sampled, lagged damping term, which near the wall's frequency would feed
/// the ringing instead of damping it, is out of the loop. `c = 1` in
/// detected contact, else 0: the optional explicit force feedback (a PI on
/// the load cell, gains k_p (1) and k_i (1/s); 0 by default, the proposed
/// law) acts only in contact, and its integrator restarts from 0 at each
/// contact (no wind-up during the approach).
///
/// In free space this is a velocity loop: the piston approaches at
/// `v_a = F_c / (B_d + B)`; at rest on the wall F_d = F_c exactly. Without
/// force feedback nothing depends on position or on the wall force, so the
/// wall's stiffness never enters a loop gain. Ḟ_d leaves out the damping
/// term's rate -B_d a (it would need the acceleration, i.e. differentiating
/// a measured signal) and the feedback's; the sliding term absorbs them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactLaw {
    /// contact force reference F_c, N
    pub f_c: Reference,
    /// damping on measured velocity B_d, N s/m
    pub b_d: f64,
    /// contact detection (and the damping release)
    pub latch: ContactLatch,
    /// keep the damping term in detected contact
    pub keep_damping: bool,
    /// proportional gain of the force feedback in contact, 1
    pub k_p: f64,
    /// integral gain of the force feedback in contact, 1/s
    pub k_i: f64,
    /// ∫ e dt since contact, N s
    integral: f64,
}

impl ContactLaw {
    /// Largest force-feedback gain k_p (1) or k_i (1/s).
    pub const FEEDBACK_MAX: f64 = 1.0e6;

    /// Validated law: damping within [0, 1e9] N s/m, release within [0, 10],
    /// hold within [0, 1e6] s; no force feedback, damping released in contact.
    pub fn new(f_c: Reference, b_d: f64, release: f64, hold: f64) -> Result<Self> {
        Ok(Self {
            f_c,
            b_d: at_most("damping", b_d, LAW_GAIN_MAX, "N s/m")?,
            latch: ContactLatch::new(release, hold)?,
            keep_damping: false,
            k_p: 0.0,
            k_i: 0.0,
            integral: 0.0,
        })
    }

    /// The same law with explicit force feedback in contact (a PI on the
    /// load cell, k_p and k_i within [0, 1e6]) and the damping kept or
    /// released there.
    pub fn with_feedback(self, k_p: f64, k_i: f64, keep_damping: bool) -> Result<Self> {
        Ok(Self {
            k_p: at_most("force_p", k_p, Self::FEEDBACK_MAX, "")?,
            k_i: at_most("force_i", k_i, Self::FEEDBACK_MAX, "1/s")?,
            keep_damping,
            ..self
        })
    }

    /// Whether the law has detected contact.
    pub fn in_contact(&self) -> bool {
        self.latch.in_contact()
    }

    /// ∫ (F_c - F_meas) dt since contact was detected, N s.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Back to the state before any contact.
    pub fn reset(&mut self) {
        self.latch.reset();
        self.integral = 0.0;
    }

    /// Check what a restored law holds.
    pub fn validate(&self) -> Result<()> {
        Self::new(self.f_c.clone(), self.b_d, self.latch.release, self.latch.hold)?.with_feedback(
            self.k_p,
            self.k_i,
            self.keep_damping,
        )?;
        self.latch.validate()?;
        bounded("integral", self.integral, 1.0e12, "N s").map(|_| ())
    }

    /// `(F_d, Ḟ_d)` at time `t` for measured state `s` and load cell
    /// `f_meas` (N), `dt` (s) after the previous call.
    #[inline]
    pub fn demand(&mut self, t: f64, s: &State, f_meas: f64, dt: f64) -> (f64, f64) {
        let r = self.f_c.eval(t);
        let was = self.latch.in_contact();
        let contact = self.latch.update(f_meas, r[0], dt);
        let w = if contact && !self.keep_damping { 0.0 } else { 1.0 };
        let mut f_d = r[0] - w * self.b_d * s.v;
        if contact {
            let e = r[0] - f_meas;
            if !was {
                self.integral = 0.0;
            }
            // Clamped so that no run can overflow it (1e12 N s is far past any use).
            self.integral = (self.integral + e * dt).clamp(-1.0e12, 1.0e12);
            if self.k_p != 0.0 || self.k_i != 0.0 {
                f_d += self.k_p * e + self.k_i * self.integral;
            }
        }
        (f_d, r[1])
    }
}

/// The baseline's outer law, a classic stiffness/impedance controller with
/// explicit force feedback, in An and Hollerbach's setting:
///
/// `F_d = K_d (x_0(t) - x̂) + w B_d (ẋ_0(t) - v̂) + k_f (F_c - F_meas)`
///
/// with F_meas the load cell and x_0(t) the virtual equilibrium (where it
/// stops is the caller's choice: `x_w + F_c/K_d` for a rigid wall, or
/// `x_w + F_c/K_env + F_c/K_d` when the wall's stiffness is known, so that
/// the impedance alone makes F_c). On a wall of stiffness K_env the force
/// term is a position feedback of gain k_f K_env, the instability mechanism
/// the paper removes. `w` is 1, or 0 in detected contact when the latch is
/// on (`release > 0`: the same damping switch as [`ContactLaw`]'s, so both
/// laws can be compared like for like). Rate (no differentiation of the
/// load cell): `Ḟ_d = K_d (ẋ_0 - v̂) + w B_d (ẍ_0 - â)`,
/// `â = (F - B v̂ - F_meas)/M`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImpedanceLaw {
    /// virtual equilibrium x_0(t), m
    pub x0: Reference,
    /// impedance stiffness K_d, N/m
    pub k_d: f64,
    /// impedance damping B_d, N s/m
    pub b_d: f64,
    /// explicit force-feedback gain k_f, 1
    pub k_f: f64,
    /// desired contact force F_c, N
    pub f_c: f64,
    /// contact detection (releases the damping in contact when on)
    pub latch: ContactLatch,
    /// model for the acceleration estimate
    model: Params,
}

impl ImpedanceLaw {
    /// Validated law on the controller's model `model`: stiffness and
    /// damping within [0, 1e9], k_f within [0, 1e6], |F_c| <= 1e9 N; the
    /// damping kept in contact.
    pub fn new(model: Params, x0: Reference, k_d: f64, b_d: f64, k_f: f64, f_c: f64) -> Result<Self> {
        Ok(Self {
            x0,
            k_d: at_most("stiffness", k_d, LAW_GAIN_MAX, "N/m")?,
            b_d: at_most("damping", b_d, LAW_GAIN_MAX, "N s/m")?,
            k_f: at_most("force_gain", k_f, ContactLaw::FEEDBACK_MAX, "")?,
            f_c: bounded("f_c", f_c, F_MEAS_MAX, "N")?,
            latch: ContactLatch::new(0.0, 0.05)?,
            model,
        })
    }

    /// The same law with the damping released in detected contact
    /// (`release > 0`, see [`ContactLatch`]).
    pub fn with_release(self, release: f64, hold: f64) -> Result<Self> {
        Ok(Self { latch: ContactLatch::new(release, hold)?, ..self })
    }

    /// The controller's model.
    pub fn model(&self) -> &Params {
        &self.model
    }

    /// Whether the law has detected contact.
    pub fn in_contact(&self) -> bool {
        self.latch.in_contact()
    }

    /// Back to the state before any contact.
    pub fn reset(&mut self) {
        self.latch.reset();
    }

    /// Check what a restored law holds.
    pub fn validate(&self) -> Result<()> {
        Self::new(self.model.clone(), self.x0.clone(), self.k_d, self.b_d, self.k_f, self.f_c)?;
        self.latch.validate()
    }

    /// `(F_d, Ḟ_d)` at time `t` for measured state `s` and load cell
    /// `f_meas`, `dt` (s) after the previous call.
    #[inline]
    pub fn demand(&mut self, t: f64, s: &State, f_meas: f64, dt: f64) -> (f64, f64) {
        let r = self.x0.eval(t);
        let p = &self.model;
        let contact = self.latch.update(f_meas, self.f_c, dt);
        let w = if contact { 0.0 } else { 1.0 };
        let f_d = self.k_d * (r[0] - s.x) + w * self.b_d * (r[1] - s.v) + self.k_f * (self.f_c - f_meas);
        let a = (force(p, s) - p.b * s.v - f_meas) / p.m;
        let df_d = self.k_d * (r[1] - s.v) + w * self.b_d * (r[2] - a);
        (f_d, df_d)
    }
}
