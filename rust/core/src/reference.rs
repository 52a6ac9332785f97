//! Reference signals with the time derivatives the laws need: position
//! references feed x_d, ẋ_d, ẍ_d, x_d''' to the PD loop; stiffness and force
//! references feed a value and its rate to (32).
//!
//! Sampled references keep their samples behind an `Arc`: cloning one (a
//! batch gives every run its own copy) shares the samples, it does not copy
//! them. Every constructor bounds its arguments so that no evaluation at
//! |t| <= [`T_MAX`](crate::plant::T_MAX) overflows.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::math;

use alloc::sync::Arc;

use serde::{Deserialize, Serialize};

use crate::error::{bounded, fmt_g, CoreError, Result};

/// One sample of a reference: value and its first three time derivatives.
pub type RefSample = [f64; 4];

/// Largest |value| any reference may take (in its own unit).
pub const VALUE_MAX: f64 = 1.0e15;
/// Largest sine frequency, Hz.
pub const FREQ_MAX: f64 = 1.0e6;
/// Shortest step transition and shortest spacing of samples, s.
pub const DT_MIN: f64 = 1.0e-9;
/// Most samples (or steps) a reference may hold.
pub const MAX_SAMPLES: usize = 10_000_000;

/// A reference r(t) and its first three derivatives.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RefData", into = "RefData")]
pub enum Reference {
    /// r(t) = value.
    Constant(f64),
    /// r(t) = offset + amplitude sin(2π f t + phase).
    Sine {
        /// amplitude, units of r
        amplitude: f64,
        /// frequency f, Hz
        freq: f64,
        /// offset, units of r
        offset: f64,
        /// phase, rad
        phase: f64,
    },
    /// A staircase: `initial` until `times[0]`, then `values[i]` from
    /// `times[i]`, each transition a C³ septic smoothstep of duration `rise`
    /// (`rise = 0`: true steps, the value jumping at `times[i]` with zero
    /// derivatives: the jump is not differentiated).
    Steps {
        /// value before the first step
        initial: f64,
        /// step start times, s, strictly increasing
        times: Arc<[f64]>,
        /// level after each step
        values: Arc<[f64]>,
        /// duration of each transition, s (0: true steps)
        rise: f64,
    },
    /// Natural cubic spline through samples (t_i, y_i); held at the end
    /// values (zero derivatives) outside [t_0, t_last].
    Samples(Spline),
    /// Piecewise-linear interpolation of samples (t_i, y_i), held outside;
    /// the first derivative is piecewise constant, the higher ones zero
    /// (a ramp: e.g. a virtual point approaching a wall at a set speed).
    Linear {
        /// sample times, s, strictly increasing
        t: Arc<[f64]>,
        /// sample values
        y: Arc<[f64]>,
    },
}

/// A [`Reference`] as saved: its constructor's arguments, validated again
/// (and the spline refitted, bitwise the same) when loaded.
#[derive(Serialize, Deserialize)]
enum RefData {
    Constant(f64),
    Sine { amplitude: f64, freq: f64, offset: f64, phase: f64 },
    Steps { initial: f64, times: Vec<f64>, values: Vec<f64>, rise: f64 },
    Samples { t: Vec<f64>, y: Vec<f64> },
    Linear { t: Vec<f64>, y: Vec<f64> },
}

impl TryFrom<RefData> for Reference {
    type Error = CoreError;
    fn try_from(d: RefData) -> Result<Self> {
        match d {
            RefData::Constant(v) => Reference::constant(v),
            RefData::Sine { amplitude, freq, offset, phase } => Reference::sine(amplitude, freq, offset, phase),
            RefData::Steps { initial, times, values, rise } => Reference::steps(initial, times, values, rise),
            RefData::Samples { t, y } => Ok(Reference::Samples(Spline::new(t, y)?)),
            RefData::Linear { t, y } => Reference::linear(t, y),
        }
    }
}

impl From<Reference> for RefData {
    fn from(r: Reference) -> Self {
        match r {
            Reference::Constant(v) => RefData::Constant(v),
            Reference::Sine { amplitude, freq, offset, phase } => RefData::Sine { amplitude, freq, offset, phase },
            Reference::Steps { initial, times, values, rise } => {
                RefData::Steps { initial, times: times.to_vec(), values: values.to_vec(), rise }
            }
            Reference::Samples(sp) => RefData::Samples { t: sp.t.to_vec(), y: sp.y.to_vec() },
            Reference::Linear { t, y } => RefData::Linear { t: t.to_vec(), y: y.to_vec() },
        }
    }
}

/// Natural cubic spline: C² with a piecewise-constant third derivative.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline {
    t: Arc<[f64]>,
    y: Arc<[f64]>,
    /// second derivatives at the knots
    m: Arc<[f64]>,
}

/// Check sampled (t, y): the same length, 2 ..= [`MAX_SAMPLES`] samples,
/// |t| <= T_MAX, spacing >= [`DT_MIN`], |y| <= [`VALUE_MAX`].
fn check_samples(t: &[f64], y: &[f64]) -> Result<()> {
    if t.len() != y.len() {
        return Err(CoreError::arg("y", y.len() as f64, format!("the same length as t ({})", t.len())));
    }
    if t.len() < 2 || t.len() > MAX_SAMPLES {
        return Err(CoreError::arg(
            "t",
            t.len() as f64,
            format!("between 2 and {} samples long", fmt_g(MAX_SAMPLES as f64)),
        ));
    }
    for (i, (&ti, &yi)) in t.iter().zip(y).enumerate() {
        bounded(&format!("t[{i}]"), ti, crate::plant::T_MAX, "s")?;
        bounded(&format!("y[{i}]"), yi, VALUE_MAX, "")?;
        if i > 0 && ti - t[i - 1] < DT_MIN {
            return Err(CoreError::arg(
                format!("t[{i}]"),
                ti,
                format!(">= t[{}] + {} s (strictly increasing)", i - 1, fmt_g(DT_MIN)),
            ));
        }
    }
    Ok(())
}

impl Spline {
    /// Spline through `(t[i], y[i])`: 2 ..= [`MAX_SAMPLES`] points, t
    /// strictly increasing (spacing >= [`DT_MIN`]), all finite and bounded.
    pub fn new(t: Vec<f64>, y: Vec<f64>) -> Result<Self> {
        check_samples(&t, &y)?;
        let n = t.len();
        // Tridiagonal system for the knot curvatures, natural ends (m0 = mn = 0).
        let mut m = vec![0.0; n];
        if n > 2 {
            let mut c = vec![0.0; n];
            let mut d = vec![0.0; n];
            for i in 1..n - 1 {
                let h0 = t[i] - t[i - 1];
                let h1 = t[i + 1] - t[i];
                let a = h0;
                let b = 2.0 * (h0 + h1);
                let cc = h1;
                let rhs = 6.0 * ((y[i + 1] - y[i]) / h1 - (y[i] - y[i - 1]) / h0);
                let denom = b - a * c[i - 1];
                c[i] = cc / denom;
                d[i] = (rhs - a * d[i - 1]) / denom;
            }
            for i in (1..n - 1).rev() {
                m[i] = d[i] - c[i] * m[i + 1];
            }
        }
        Ok(Self { t: t.into(), y: y.into(), m: m.into() })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Never empty (at least 2 samples).
    pub fn is_empty(&self) -> bool {
        false
    }

    fn eval(&self, t: f64) -> RefSample {
        let n = self.t.len();
        if t < self.t[0] {
            return [self.y[0], 0.0, 0.0, 0.0];
        }
        if t > self.t[n - 1] {
            return [self.y[n - 1], 0.0, 0.0, 0.0];
        }
        let i = self.t.partition_point(|&ti| ti <= t).saturating_sub(1).min(n - 2);
        let h = self.t[i + 1] - self.t[i];
        let (m0, m1) = (self.m[i], self.m[i + 1]);
        let (y0, y1) = (self.y[i], self.y[i + 1]);
        let a = self.t[i + 1] - t;
        let b = t - self.t[i];
        let val = m0 * a * a * a / (6.0 * h)
            + m1 * b * b * b / (6.0 * h)
            + (y0 / h - m0 * h / 6.0) * a
            + (y1 / h - m1 * h / 6.0) * b;
        let d1 = -m0 * a * a / (2.0 * h) + m1 * b * b / (2.0 * h) - (y0 / h - m0 * h / 6.0) + (y1 / h - m1 * h / 6.0);
        let d2 = m0 * a / h + m1 * b / h;
        let d3 = (m1 - m0) / h;
        [val, d1, d2, d3]
    }

    /// A range `(lo, hi)` that holds every value of the spline: the
    /// samples' range widened on each interval by an upper bound of the
    /// cubic's excursion from its chord, h² (|m_i| + |m_i+1|)/15.
    fn range(&self) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for i in 0..self.t.len() - 1 {
            let h = self.t[i + 1] - self.t[i];
            let bulge = h * h * (self.m[i].abs() + self.m[i + 1].abs()) / 15.0;
            lo = lo.min(self.y[i].min(self.y[i + 1]) - bulge);
            hi = hi.max(self.y[i].max(self.y[i + 1]) + bulge);
        }
        (lo, hi)
    }
}

/// `[r, ṙ, r̈, r⃛]` of `offset + a sin(w t + phase)` from `(sin, cos)` of
/// its argument.
#[inline]
fn sine_sample(a: f64, w: f64, offset: f64, (s, c): (f64, f64)) -> RefSample {
    [offset + a * s, a * w * c, -a * w * w * s, -a * w * w * w * c]
}

/// The last few `(sin, cos)` a closed loop computed, keyed by the argument's
/// bits: `sin_cos` is a pure function, so a hit is bitwise what computing
/// it again would give.
#[derive(Debug, Clone, Default)]
pub struct SinCosMemo {
    /// arguments' bits, values (the first `len` are filled)
    entries: [(u64, (f64, f64)); 4],
    len: usize,
    /// the entry the next miss replaces
    next: usize,
}

impl SinCosMemo {
    /// `x.sin_cos()`, remembered.
    #[inline]
    pub fn sin_cos(&mut self, x: f64) -> (f64, f64) {
        let key = x.to_bits();
        if let Some((_, v)) = self.entries[..self.len].iter().find(|(k, _)| *k == key) {
            return *v;
        }
        let v = math::sin_cos(x);
        self.entries[self.next] = (key, v);
        self.next = (self.next + 1) % self.entries.len();
        self.len = (self.len + 1).min(self.entries.len());
        v
    }
}

/// Septic smoothstep s(u) = 35u⁴ - 84u⁵ + 70u⁶ - 20u⁷ on [0, 1] and its
/// first three derivatives in u (all zero at both ends: C³).
#[inline]
fn smoothstep7(u: f64) -> [f64; 4] {
    if u <= 0.0 {
        return [0.0; 4];
    }
    if u >= 1.0 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let u2 = u * u;
    let u3 = u2 * u;
    let u4 = u3 * u;
    [
        u4 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3),
        u3 * (140.0 - 420.0 * u + 420.0 * u2 - 140.0 * u3),
        u2 * (420.0 - 1680.0 * u + 2100.0 * u2 - 840.0 * u3),
        u * (840.0 - 5040.0 * u + 8400.0 * u2 - 4200.0 * u3),
    ]
}

impl Reference {
    /// Validated sine: |amplitude|, |offset| <= [`VALUE_MAX`], freq in
    /// [0, [`FREQ_MAX`]] Hz, |phase| <= 1e6 rad.
    pub fn sine(amplitude: f64, freq: f64, offset: f64, phase: f64) -> Result<Self> {
        Ok(Self::Sine {
            amplitude: bounded("amplitude", amplitude, VALUE_MAX, "")?,
            freq: crate::error::at_most("freq", freq, FREQ_MAX, "Hz")?,
            offset: bounded("offset", offset, VALUE_MAX, "")?,
            phase: bounded("phase", phase, 1.0e6, "rad")?,
        })
    }

    /// Validated constant (|value| <= [`VALUE_MAX`]).
    pub fn constant(value: f64) -> Result<Self> {
        Self::constant_named(value, "value")
    }

    /// [`Reference::constant`] with the argument named as the caller calls it.
    pub fn constant_named(value: f64, name: &str) -> Result<Self> {
        Ok(Self::Constant(bounded(name, value, VALUE_MAX, "")?))
    }

    /// Validated staircase: at most [`MAX_SAMPLES`] steps, times strictly
    /// increasing and |times| <= T_MAX, levels |.| <= [`VALUE_MAX`], rise 0
    /// (true steps) or in [[`DT_MIN`], 1e6] s.
    pub fn steps(initial: f64, times: Vec<f64>, values: Vec<f64>, rise: f64) -> Result<Self> {
        bounded("initial", initial, VALUE_MAX, "")?;
        if rise != 0.0 || rise.is_sign_negative() {
            crate::error::within("rise", rise, DT_MIN, 1.0e6, "s").map_err(|_| {
                CoreError::arg("rise", rise, format!("0 (true steps) or within [{}, 1e+06] s", fmt_g(DT_MIN)))
            })?;
        }
        if times.len() != values.len() {
            return Err(CoreError::arg(
                "values",
                values.len() as f64,
                format!("the same length as times ({})", times.len()),
            ));
        }
        if times.len() > MAX_SAMPLES {
            return Err(CoreError::arg(
                "times",
                times.len() as f64,
                format!("at most {} steps", fmt_g(MAX_SAMPLES as f64)),
            ));
        }
        for (i, (&ti, &vi)) in times.iter().zip(&values).enumerate() {
            bounded(&format!("times[{i}]"), ti, crate::plant::T_MAX, "s")?;
            bounded(&format!("values[{i}]"), vi, VALUE_MAX, "")?;
            if i > 0 && ti <= times[i - 1] {
                return Err(CoreError::arg(
                    format!("times[{i}]"),
                    ti,
                    format!("> times[{}] (strictly increasing)", i - 1),
                ));
            }
        }
        Ok(Self::Steps { initial, times: times.into(), values: values.into(), rise })
    }

    /// Validated piecewise-linear reference through (t, y) (the same sample
    /// rules as [`Spline::new`]).
    pub fn linear(t: Vec<f64>, y: Vec<f64>) -> Result<Self> {
        check_samples(&t, &y)?;
        Ok(Self::Linear { t: t.into(), y: y.into() })
    }

    /// `[r, ṙ, r̈, r⃛](t)`.
    pub fn eval(&self, t: f64) -> RefSample {
        match self {
            Self::Constant(c) => [*c, 0.0, 0.0, 0.0],
            Self::Sine { amplitude, freq, offset, phase } => {
                let w = 2.0 * core::f64::consts::PI * freq;
                sine_sample(*amplitude, w, *offset, math::sin_cos(w * t + phase))
            }
            Self::Steps { initial, times, values, rise } if *rise == 0.0 => {
                // True steps: the last level whose time has come, no derivatives.
                let i = times.partition_point(|&ti| ti <= t);
                [if i == 0 { *initial } else { values[i - 1] }, 0.0, 0.0, 0.0]
            }
            Self::Steps { initial, times, values, rise } => {
                let mut out = [*initial, 0.0, 0.0, 0.0];
                let mut prev = *initial;
                let inv = 1.0 / rise;
                for (&ti, &vi) in times.iter().zip(values.iter()) {
                    let u = (t - ti) * inv;
                    if u <= 0.0 {
                        break;
                    }
                    let s = smoothstep7(u);
                    let jump = vi - prev;
                    out[0] += jump * s[0];
                    out[1] += jump * s[1] * inv;
                    out[2] += jump * s[2] * inv * inv;
                    out[3] += jump * s[3] * inv * inv * inv;
                    prev = vi;
                }
                out
            }
            Self::Samples(sp) => sp.eval(t),
            Self::Linear { t: ts, y } => {
                let n = ts.len();
                if t < ts[0] {
                    return [y[0], 0.0, 0.0, 0.0];
                }
                if t > ts[n - 1] {
                    return [y[n - 1], 0.0, 0.0, 0.0];
                }
                let i = ts.partition_point(|&ti| ti <= t).saturating_sub(1).min(n - 2);
                let slope = (y[i + 1] - y[i]) / (ts[i + 1] - ts[i]);
                [y[i] + slope * (t - ts[i]), slope, 0.0, 0.0]
            }
        }
    }

    /// [`Reference::eval`], a sine's `sin_cos` taken from `memo` when an
    /// evaluation since the memo's start had the same argument (bitwise the
    /// same result: the references of one controller sample with one
    /// frequency and phase share one `sin_cos`).
    #[inline]
    pub fn eval_memo(&self, t: f64, memo: &mut SinCosMemo) -> RefSample {
        match self {
            Self::Sine { amplitude, freq, offset, phase } => {
                let w = 2.0 * core::f64::consts::PI * freq;
                sine_sample(*amplitude, w, *offset, memo.sin_cos(w * t + phase))
            }
            _ => self.eval(t),
        }
    }

    /// A range `(lo, hi)` holding every value r(t) takes (exact for all but
    /// the spline, whose range is bounded from above; see `Spline`).
    pub fn range(&self) -> (f64, f64) {
        let span = |init: f64, v: &[f64]| v.iter().fold((init, init), |(lo, hi), &x| (lo.min(x), hi.max(x)));
        match self {
            Self::Constant(c) => (*c, *c),
            Self::Sine { amplitude, offset, .. } => (offset - amplitude.abs(), offset + amplitude.abs()),
            Self::Steps { initial, values, .. } => span(*initial, values),
            Self::Samples(sp) => sp.range(),
            Self::Linear { y, .. } => span(y[0], y),
        }
    }

    /// Samples (or steps) held: 0 for a constant or a sine.
    pub fn samples(&self) -> usize {
        match self {
            Self::Constant(_) | Self::Sine { .. } => 0,
            Self::Steps { times, .. } => times.len(),
            Self::Samples(sp) => sp.len(),
            Self::Linear { t, .. } => t.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives(r: &Reference, ts: &[f64]) {
        let h = 1e-6;
        for &t in ts {
            let a = r.eval(t - h);
            let b = r.eval(t + h);
            let c = r.eval(t);
            for j in 0..3 {
                let fd = (b[j] - a[j]) / (2.0 * h);
                let scale = c[j + 1].abs().max(1.0);
                assert!((fd - c[j + 1]).abs() < 1e-4 * scale, "t={t} order {j}: fd {fd} vs {}", c[j + 1]);
            }
        }
    }

    #[test]
    fn sine_and_steps_derivatives_are_consistent() {
        check_derivatives(&Reference::sine(0.04, 0.5, 0.01, 0.3).unwrap(), &[0.0, 0.3, 1.7]);
        let st = Reference::steps(0.0, vec![1.0, 2.0], vec![0.03, -0.02], 0.2).unwrap();
        check_derivatives(&st, &[1.05, 1.1, 1.19, 2.07, 2.15]);
        assert_eq!(st.eval(0.5)[0], 0.0);
        assert!((st.eval(1.5)[0] - 0.03).abs() < 1e-15);
        assert!((st.eval(3.0)[0] + 0.02).abs() < 1e-15);
    }

    #[test]
    fn spline_interpolates_and_is_smooth() {
        let t: Vec<f64> = (0..20).map(|i| f64::from(i) * 0.1).collect();
        let y: Vec<f64> = t.iter().map(|t| (2.0 * t).sin()).collect();
        let r = Reference::Samples(Spline::new(t.clone(), y.clone()).unwrap());
        for (ti, yi) in t.iter().zip(&y) {
            assert!((r.eval(*ti)[0] - yi).abs() < 1e-12);
        }
        check_derivatives(&r, &[0.33, 0.77, 1.41]);
        assert!(Spline::new(vec![0.0, 0.0], vec![1.0, 2.0]).is_err());
        assert!(Spline::new(vec![0.0, 1e-300], vec![1.0, 2.0]).is_err(), "spacing below DT_MIN");
        let lin = Reference::linear(vec![0.0, 1.0, 2.0], vec![0.0, 2.0, 2.0]).unwrap();
        assert_eq!(lin.eval(0.5), [1.0, 2.0, 0.0, 0.0]);
        assert_eq!(lin.eval(1.5), [2.0, 0.0, 0.0, 0.0]);
        assert_eq!(lin.eval(-1.0)[0], 0.0);
    }

    #[test]
    fn clones_share_the_samples_and_ranges_hold_the_values() {
        let t: Vec<f64> = (0..1000).map(|i| f64::from(i) * 1e-3).collect();
        let y: Vec<f64> = t.iter().map(|t| (9.0 * t).sin() + 0.3 * (41.0 * t).cos()).collect();
        let r = Reference::Samples(Spline::new(t, y).unwrap());
        let c = r.clone();
        match (&r, &c) {
            (Reference::Samples(a), Reference::Samples(b)) => assert!(Arc::ptr_eq(&a.t, &b.t)),
            _ => unreachable!(),
        }
        let (lo, hi) = r.range();
        for k in 0..20_000 {
            let v = r.eval(f64::from(k) * 5e-5)[0];
            assert!(v >= lo && v <= hi, "{v} outside [{lo}, {hi}]");
        }
        let st = Reference::steps(0.5, vec![1.0, 2.0], vec![-1.0, 3.0], 0.1).unwrap();
        assert_eq!(st.range(), (-1.0, 3.0));
    }

    #[test]
    fn no_evaluation_overflows() {
        let refs = [
            Reference::sine(1e15, 1e6, 1e15, 1e6).unwrap(),
            Reference::steps(-1e15, vec![-1e12, 1e12], vec![1e15, -1e15], DT_MIN).unwrap(),
            Reference::Samples(Spline::new(vec![0.0, DT_MIN, 2.0 * DT_MIN], vec![1e15, -1e15, 1e15]).unwrap()),
            Reference::linear(vec![0.0, DT_MIN], vec![-1e15, 1e15]).unwrap(),
        ];
        for r in &refs {
            for t in [-1e12, -1.0, 0.0, 0.5 * DT_MIN, 1.5 * DT_MIN, 1.0, 1e12] {
                assert!(r.eval(t).iter().all(|v| v.is_finite()), "{r:?} at {t}");
            }
        }
        assert!(Reference::sine(1.0, 2e6, 0.0, 0.0).is_err());
        assert!(Reference::steps(0.0, vec![1.0], vec![1.0], 5e-324).is_err());
    }

    #[test]
    fn true_steps_jump_without_derivatives() {
        let st = Reference::steps(0.5, vec![1.0, 2.0], vec![-1.0, 3.0], 0.0).unwrap();
        assert_eq!(st.eval(0.999), [0.5, 0.0, 0.0, 0.0]);
        assert_eq!(st.eval(1.0), [-1.0, 0.0, 0.0, 0.0]);
        assert_eq!(st.eval(2.5), [3.0, 0.0, 0.0, 0.0]);
        assert!(Reference::steps(0.0, vec![1.0], vec![1.0], -0.0).is_err());
        assert!(Reference::steps(0.0, vec![1.0], vec![1.0], 1e-12).is_err());
    }
}
