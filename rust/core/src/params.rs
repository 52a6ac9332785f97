//! The validated parameter set of the actuator (the paper's Table 1 and the model's other constants).
//!
//! Each parameter is declared once, in the `params!` table below, with its
//! public name, symbol, unit, default and bound; construction checks every
//! bound and the cross-field conditions, then folds the constants the flow
//! law (4) needs so that a step does no redundant arithmetic.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::math;

use alloc::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::{fmt_g, CoreError, Result};
use crate::flow_table::{choked_power, critical_ratio, FlowTable};

/// The bound a single parameter must satisfy (checked at construction).
/// Every bound has an upper limit too, so that no folded constant and no
/// result of the model can overflow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    /// finite and within [lo, hi] (lo > 0: every positive quantity has a
    /// floor, so that no reciprocal overflows)
    Range(f64, f64),
    /// finite, >= 0 and <= the given limit
    NonNegative(f64),
    /// finite, > the first value and <= the second
    Above(f64, f64),
    /// finite and in (0, 1]
    UnitInterval,
}

impl Bound {
    fn check(self, name: &'static str, value: f64, unit: &str) -> Result<()> {
        let ok = match self {
            Bound::Range(lo, hi) => value >= lo && value <= hi,
            Bound::NonNegative(hi) => value >= 0.0 && value <= hi,
            Bound::Above(lo, hi) => value > lo && value <= hi,
            Bound::UnitInterval => value > 0.0 && value <= 1.0,
        };
        if ok && value.is_finite() {
            return Ok(());
        }
        // The words only on failure: a valid set is built without allocating
        // (the gym environments build one per episode inside a step).
        let u = if unit == "1" { String::new() } else { format!(" {unit}") };
        let words = match self {
            Bound::Range(lo, hi) => format!("finite and within [{}, {}]{u}", fmt_g(lo), fmt_g(hi)),
            Bound::NonNegative(hi) => format!("finite and within [0, {}]{u}", fmt_g(hi)),
            Bound::Above(lo, hi) => format!("finite and within ({}, {}]{u}", fmt_g(lo), fmt_g(hi)),
            Bound::UnitInterval => "finite and in (0, 1]".to_string(),
        };
        Err(CoreError::InvalidParameter { name, value, bound: words })
    }
}

/// The range a parameter's value is expected in on any real pneumatic
/// actuator; outside it (but inside its [`Bound`]) the value is accepted
/// with a warning, as it most likely comes from a unit slip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plausible {
    /// lower end of the expected range
    pub lo: f64,
    /// upper end of the expected range
    pub hi: f64,
    /// the likely slip, said to the user (e.g. "mm^2 given as m^2?")
    pub hint: &'static str,
}

/// Declaration of one parameter: public name, symbol, unit, meaning,
/// default, bound and plausible range.
#[derive(Debug, Clone, Copy)]
pub struct FieldSpec {
    /// Public name (the Python keyword).
    pub name: &'static str,
    /// Symbol in the paper.
    pub symbol: &'static str,
    /// SI unit.
    pub unit: &'static str,
    /// Meaning, one line.
    pub doc: &'static str,
    /// Default value (the paper's Table 1 where it has one).
    pub default: f64,
    /// Bound checked at construction.
    pub bound: Bound,
    /// Expected range (a warning outside it), if any.
    pub plausible: Option<Plausible>,
}

macro_rules! params {
    ($( $(#[doc = $fdoc:literal])* $field:ident : $name:literal, $symbol:literal, $unit:literal, $doc:literal, $default:expr, $bound:expr, $plausible:expr; )*) => {
        /// Raw, unvalidated parameter values (SI units, pressures absolute).
        /// Build a [`Params`] from it with [`Params::new`].
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        pub struct ParamValues {
            $( $(#[doc = $fdoc])* pub $field: f64, )*
        }

        impl Default for ParamValues {
            fn default() -> Self {
                Self { $( $field: $default, )* }
            }
        }

        impl ParamValues {
            /// Every parameter's declaration, in declaration order.
            pub const FIELDS: &'static [FieldSpec] = &[
                $( FieldSpec { name: $name, symbol: $symbol, unit: $unit, doc: $doc, default: $default,
                               bound: $bound, plausible: $plausible }, )*
            ];

            /// Value of the parameter with public name `name`.
            pub fn get(&self, name: &str) -> Result<f64> {
                match name {
                    $( $name => Ok(self.$field), )*
                    _ => Err(Self::unknown(name)),
                }
            }

            /// Set the parameter with public name `name` (validated later, by [`Params::new`]).
            pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
                match name {
                    $( $name => { self.$field = value; Ok(()) } )*
                    _ => Err(Self::unknown(name)),
                }
            }

            fn unknown(name: &str) -> CoreError {
                let known: Vec<&str> = Self::FIELDS.iter().map(|f| f.name).collect();
                CoreError::UnknownParameter { name: name.to_string(), known: known.join(", ") }
            }

            fn check_bounds(&self) -> Result<()> {
                $( $bound.check($name, self.$field, $unit)?; )*
                Ok(())
            }

            /// Values in declaration order.
            pub fn to_array(&self) -> [f64; Self::FIELDS.len()] {
                [$( self.$field, )*]
            }
        }
    };
}

/// "mm^2 given as m^2?": the slip behind an area far above any cylinder's.
const AREA: Option<Plausible> = Some(Plausible { lo: 0.0, hi: 0.01, hint: "mm^2 given as m^2?" });
/// "kPa given as Pa?": the slip behind a pressure far below any supply's.
const PRESSURE: Option<Plausible> = Some(Plausible { lo: 1.0e4, hi: 1.0e8, hint: "kPa or bar given as Pa?" });

params! {
    /// supply pressure P_s, Pa absolute
    p_s: "p_supply", "P_s", "Pa", "supply pressure, absolute", 653.0e3, Bound::Range(1.0, 1.0e8), PRESSURE;
    /// ambient (exhaust) pressure P_atm, Pa absolute
    p_atm: "p_atm", "P_atm", "Pa", "ambient (exhaust) pressure, absolute", 101_325.0, Bound::Range(1.0, 1.0e7), PRESSURE;
    /// cap-side piston area A_a, m^2
    a_a: "area_a", "A_a", "m^2", "piston area, cap side (chamber a)", 572.0e-6, Bound::Range(1.0e-12, 1.0), AREA;
    /// rod-side piston area A_b, m^2
    a_b: "area_b", "A_b", "m^2", "piston area, rod side (chamber b)", 540.0e-6, Bound::Range(1.0e-12, 1.0), AREA;
    /// rod cross-section A_r, m^2
    a_r: "area_rod", "A_r", "m^2", "rod cross-section (= A_a - A_b)", 32.0e-6, Bound::Range(1.0e-12, 1.0), AREA;
    /// valve orifice area fully open A_v,max, m^2
    a_v_max: "valve_area_max", "A_v,max", "m^2", "valve orifice area, fully open", 12.57e-6, Bound::Range(1.0e-12, 1.0), AREA;
    /// discharge coefficient C_f, 1
    c_f: "discharge_coeff", "C_f", "1", "valve discharge coefficient", 0.8, Bound::UnitInterval, None;
    /// moving mass M, kg
    m: "mass", "M", "kg", "moving mass", 10.43, Bound::Range(1.0e-6, 1.0e6),
        Some(Plausible { lo: 0.0, hi: 1000.0, hint: "g given as kg?" });
    /// viscous friction B, N s/m
    b: "damping", "B", "N s/m", "viscous friction coefficient", 13.1, Bound::NonNegative(1.0e9), None;
    /// stroke L, m (x in [-L/2, L/2])
    l: "stroke", "L", "m", "stroke; x in [-L/2, L/2]", 0.10, Bound::Range(1.0e-6, 10.0),
        Some(Plausible { lo: 0.0, hi: 2.0, hint: "mm given as m?" });
    /// dead length of each chamber at its end of stroke l_dead, m
    l_dead: "dead_length", "l_dead", "m", "dead length of each chamber at its end of stroke", 5.0e-3,
        Bound::Range(1.0e-6, 10.0), Some(Plausible { lo: 0.0, hi: 1.0, hint: "mm given as m?" });
    /// air temperature T (supply and chambers), K
    t: "temperature", "T", "K", "air temperature, supply and chambers", 293.15, Bound::Range(1.0, 1.0e4),
        Some(Plausible { lo: 150.0, hi: 1000.0, hint: "degrees Celsius given as kelvin?" });
    /// gas constant of air R, J/(kg K)
    r: "gas_constant", "R", "J/(kg K)", "specific gas constant of air", 287.0, Bound::Range(1.0, 1.0e5), None;
    /// ratio of specific heats k, 1
    k: "kappa", "k", "1", "ratio of specific heats", 1.4, Bound::Above(1.0, 10.0),
        Some(Plausible { lo: 1.0, hi: 2.0, hint: "no gas has a ratio of specific heats above 5/3" });
    /// polytropic exponent of chamber air n, 1 (1 isothermal ... k adiabatic)
    n: "polytropic_n", "n", "1", "polytropic exponent of chamber air, in [1, kappa]", 1.0, Bound::Range(1.0e-3, 10.0), None;
    /// end-stop contact stiffness, N/m
    k_stop: "stop_stiffness", "K_stop", "N/m", "end-stop contact stiffness at x = +-L/2", 1.0e7,
        Bound::Range(1.0e-3, 1.0e12), None;
    /// end-stop contact damping, N s/m (default: about critical for M on K_stop)
    c_stop: "stop_damping", "B_stop", "N s/m", "end-stop contact damping", 2.0e4, Bound::NonNegative(1.0e9), None;
    /// Coulomb friction level F_c, N (smoothed, F_c tanh(v / v_c); 0 = off)
    f_coulomb: "coulomb_friction", "F_coul", "N", "Coulomb friction level, smoothed as F_coul tanh(v / v_coul)", 0.0,
        Bound::NonNegative(1.0e7), None;
    /// velocity scale of the Coulomb smoothing v_c, m/s
    v_coulomb: "coulomb_velocity", "v_coul", "m/s", "velocity scale of the Coulomb friction smoothing", 1.0e-3,
        Bound::Range(1.0e-9, 1.0e3), None;
}

impl ParamValues {
    /// Likely unit slips: one message per parameter outside its
    /// [`Plausible`] range (the values are valid; the caller warns).
    pub fn warnings(&self) -> Vec<String> {
        Self::FIELDS
            .iter()
            .zip(self.to_array())
            .filter_map(|(f, v)| {
                let pl = f.plausible?;
                (v < pl.lo || v > pl.hi).then(|| {
                    let u = if f.unit == "1" { String::new() } else { format!(" {}", f.unit) };
                    format!(
                        "parameter {} = {}{u} is far outside the range of real pneumatic actuators [{}, {}]{u}: {}",
                        f.name,
                        fmt_g(v),
                        fmt_g(pl.lo),
                        fmt_g(pl.hi),
                        pl.hint
                    )
                })
            })
            .collect()
    }
}

/// A validated, immutable parameter set with the constants of (4) folded.
///
/// Dereferences to [`ParamValues`], so `p.a_a` reads a field. Cloning is
/// cheap (the flow table is shared). Serialized as its [`ParamValues`] and
/// validated again when deserialized.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ParamValues", into = "ParamValues")]
pub struct Params {
    v: ParamValues,
    /// chamber a length at x = 0, x_mid,a = L/2 + l_dead, m (Eq. (9))
    pub x_mid_a: f64,
    /// chamber b length at x = 0, x_mid,b = L/2 + l_dead, m (Eq. (14))
    pub x_mid_b: f64,
    /// critical pressure ratio C_r = (2/(k+1))^(k/(k-1)), 1
    pub c_r: f64,
    /// choked flow per unit area per Pa upstream, C_f sqrt(k/(RT) (2/(k+1))^((k+1)/(k-1))), kg/(s m^2 Pa)
    pub choked_coef: f64,
    /// unchoked flow prefactor C_f sqrt(2k/(RT(k-1))), kg/(s m^2 Pa)
    pub unchoked_coef: f64,
    /// R T, J/kg
    pub rt: f64,
    /// n R T / A_a, J/(kg m^2): Eq. (3) for chamber a, with V_a = A_a l_a
    pub nrt_a: f64,
    /// n R T / A_b, J/(kg m^2): Eq. (3) for chamber b, with V_b = A_b l_b
    pub nrt_b: f64,
    /// 1/M, 1/kg
    pub inv_m: f64,
    /// 1/P_s, 1/Pa: the supply port's pressure ratio r = P_c/P_s is a multiply
    pub inv_p_s: f64,
    /// 1/P_atm, 1/Pa: venting, the inverse ratio w = P_c/P_atm is a multiply
    pub inv_p_atm: f64,
    /// P_atm/C_r, Pa: outflow through the exhaust port is choked for P_c >= P_atm/C_r
    /// (r = P_atm/P_c <= C_r), tested without a division
    pub p_choke_exhaust: f64,
    /// the unchoked factor of (4), sqrt(r^(2/k) - r^((k+1)/k)), tabulated for this k
    pub flow: Arc<FlowTable>,
}

impl core::ops::Deref for Params {
    type Target = ParamValues;
    fn deref(&self) -> &ParamValues {
        &self.v
    }
}

impl TryFrom<ParamValues> for Params {
    type Error = CoreError;
    fn try_from(v: ParamValues) -> Result<Self> {
        Self::new(v)
    }
}

impl From<Params> for ParamValues {
    fn from(p: Params) -> Self {
        p.v
    }
}

impl Default for Params {
    fn default() -> Self {
        // The defaults satisfy every bound (tested), so this cannot fail.
        Self::fold(ParamValues::default())
    }
}

impl Params {
    /// Validate `v` (every field's bound, then p_supply > p_atm,
    /// polytropic_n in [1, kappa], area_rod < area_a) and fold the constants.
    pub fn new(v: ParamValues) -> Result<Self> {
        v.check_bounds()?;
        if v.p_s <= v.p_atm {
            let slip = if v.p_s * 1.0e3 > v.p_atm {
                " absolute (kPa given as Pa? 653 kPa is 653e3 Pa)"
            } else if v.p_s * 1.0e5 > v.p_atm {
                " absolute (bar given as Pa? 6.53 bar is 6.53e5 Pa)"
            } else {
                " absolute"
            };
            return Err(CoreError::InvalidParameter {
                name: "p_supply",
                value: v.p_s,
                bound: format!("> p_atm = {} Pa{slip}", fmt_g(v.p_atm)),
            });
        }
        if v.n < 1.0 || v.n > v.k {
            return Err(CoreError::InvalidParameter {
                name: "polytropic_n",
                value: v.n,
                bound: format!("within [1, kappa = {}]", fmt_g(v.k)),
            });
        }
        if v.a_r >= v.a_a {
            return Err(CoreError::InvalidParameter {
                name: "area_rod",
                value: v.a_r,
                bound: format!("< area_a = {} m^2", fmt_g(v.a_a)),
            });
        }
        Ok(Self::fold(v))
    }

    /// The defaults (Table 1 where it has them) with the named overrides, validated.
    pub fn with(overrides: &[(&str, f64)]) -> Result<Self> {
        let mut v = ParamValues::default();
        for &(name, value) in overrides {
            v.set(name, value)?;
        }
        Self::new(v)
    }

    fn fold(v: ParamValues) -> Self {
        let k = v.k;
        let rt = v.r * v.t;
        let c_r = critical_ratio(k);
        let choked_coef = v.c_f * math::sqrt(k / rt * choked_power(k));
        let unchoked_coef = v.c_f * math::sqrt(2.0 * k / (rt * (k - 1.0)));
        let x_mid = 0.5 * v.l + v.l_dead;
        let nrt = v.n * rt;
        Self {
            v,
            x_mid_a: x_mid,
            x_mid_b: x_mid,
            c_r,
            choked_coef,
            unchoked_coef,
            rt,
            nrt_a: nrt / v.a_a,
            nrt_b: nrt / v.a_b,
            inv_m: 1.0 / v.m,
            inv_p_s: 1.0 / v.p_s,
            inv_p_atm: 1.0 / v.p_atm,
            p_choke_exhaust: v.p_atm / c_r,
            flow: FlowTable::for_kappa(k),
        }
    }

    /// The raw values this set was built from.
    pub fn values(&self) -> &ParamValues {
        &self.v
    }

    /// Half stroke L/2, m.
    pub fn half_stroke(&self) -> f64 {
        0.5 * self.v.l
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_spec() {
        let p = Params::new(ParamValues::default()).expect("defaults valid");
        assert!((p.c_r - 0.528).abs() < 1e-3);
        assert!((p.x_mid_a - 0.055).abs() < 1e-15);
        assert_eq!(p.a_a, 572.0e-6);
    }

    #[test]
    fn every_field_is_named_and_settable() {
        let mut v = ParamValues::default();
        for f in ParamValues::FIELDS {
            assert_eq!(v.get(f.name).unwrap(), f.default);
            v.set(f.name, f.default * 1.01 + 1e-9).unwrap();
        }
        assert!(v.get("nope").is_err());
    }

    #[test]
    fn critical_ratio_is_accurate_for_kappa_next_to_one() {
        // The power as written gave C_r = 1 at k = 1 + 1 ulp (2/(k+1) rounds
        // to 1), so flow at equal pressures came out choked, not zero.
        let limit = (-0.5_f64).exp();
        for ulps in [1_u64, 5, 1000] {
            let k = f64::from_bits(1.0_f64.to_bits() + ulps);
            let p = Params::with(&[("kappa", k)]).unwrap();
            assert!((p.c_r - limit).abs() < 1e-6, "k = 1 + {ulps} ulp: C_r = {}", p.c_r);
            assert_eq!(crate::model::mass_flow(&p, 2e5, 2e5, 1e-5), 0.0);
        }
        // and agrees with the power as written where that is accurate
        for k in [1.1, 1.3, 1.4, 1.67, 3.0] {
            let p = Params::with(&[("kappa", k)]).unwrap();
            let spec = (2.0 / (k + 1.0)).powf(k / (k - 1.0));
            assert!((p.c_r - spec).abs() <= 4.0 * f64::EPSILON * spec, "k = {k}: {} vs {spec}", p.c_r);
        }
    }

    #[test]
    fn bounds_are_enforced() {
        for (name, bad) in [
            ("p_supply", 50_000.0),
            ("mass", 0.0),
            ("mass", f64::NAN),
            ("discharge_coeff", 1.5),
            ("kappa", 1.0),
            ("polytropic_n", 1.5),
            ("polytropic_n", 0.9),
            ("damping", -1.0),
            ("area_rod", 600e-6),
            ("area_a", 572.0),
            ("temperature", 1e308),
            ("p_supply", 1e9),
            ("kappa", 11.0),
        ] {
            match Params::with(&[(name, bad)]) {
                Err(CoreError::InvalidParameter { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{name}={bad}: {other:?}"),
            }
        }
    }

    #[test]
    fn unit_slips_warn_and_defaults_do_not() {
        assert!(ParamValues::default().warnings().is_empty());
        let v = ParamValues { a_v_max: 0.02, t: 20.0, ..ParamValues::default() };
        let w = v.warnings();
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].contains("valve_area_max = 0.02 m^2") && w[0].contains("mm^2 given as m^2?"), "{}", w[0]);
        assert!(w[1].contains("temperature = 20 K"), "{}", w[1]);
    }

    #[test]
    fn bound_messages_are_formatted() {
        let e = Params::with(&[("area_a", 572.0)]).unwrap_err().to_string();
        assert_eq!(e, "parameter area_a = 572 is invalid: must be finite and within [1e-12, 1] m^2");
    }
}
