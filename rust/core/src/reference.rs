//! Reference signals with the time derivatives the laws need: position
//! references feed x_d, ẋ_d, ẍ_d, x_d''' to the PD loop; stiffness and force
//! references feed a value and its rate to (32).

use crate::control::RefSample;
use crate::error::{finite, positive, CoreError, Result};

/// A reference r(t) and its first three derivatives.
#[derive(Debug, Clone, PartialEq)]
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
    /// `times[i]`, each transition a C³ septic smoothstep of duration `rise`.
    Steps {
        /// value before the first step
        initial: f64,
        /// step start times, s, strictly increasing
        times: Vec<f64>,
        /// level after each step
        values: Vec<f64>,
        /// duration of each transition, s (> 0)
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
        t: Vec<f64>,
        /// sample values
        y: Vec<f64>,
    },
}

/// Natural cubic spline: C² with a piecewise-constant third derivative.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline {
    t: Vec<f64>,
    y: Vec<f64>,
    /// second derivatives at the knots
    m: Vec<f64>,
}

impl Spline {
    /// Spline through `(t[i], y[i])`: at least 2 points, t strictly increasing, all finite.
    pub fn new(t: Vec<f64>, y: Vec<f64>) -> Result<Self> {
        if t.len() != y.len() {
            return Err(CoreError::arg("y", y.len() as f64, format!("the same length as t ({})", t.len())));
        }
        if t.len() < 2 {
            return Err(CoreError::arg("t", t.len() as f64, "at least 2 samples long"));
        }
        for (i, (&ti, &yi)) in t.iter().zip(&y).enumerate() {
            finite(&format!("t[{i}]"), ti)?;
            finite(&format!("y[{i}]"), yi)?;
            if i > 0 && ti <= t[i - 1] {
                return Err(CoreError::arg(
                    format!("t[{i}]"),
                    ti,
                    format!("> t[{}] = {} (strictly increasing)", i - 1, t[i - 1]),
                ));
            }
        }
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
        Ok(Self { t, y, m })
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
    /// Validated sine.
    pub fn sine(amplitude: f64, freq: f64, offset: f64, phase: f64) -> Result<Self> {
        Ok(Self::Sine {
            amplitude: finite("amplitude", amplitude)?,
            freq: crate::error::non_negative("freq", freq)?,
            offset: finite("offset", offset)?,
            phase: finite("phase", phase)?,
        })
    }

    /// Validated constant.
    pub fn constant(value: f64) -> Result<Self> {
        Ok(Self::Constant(finite("value", value)?))
    }

    /// Validated staircase.
    pub fn steps(initial: f64, times: Vec<f64>, values: Vec<f64>, rise: f64) -> Result<Self> {
        finite("initial", initial)?;
        positive("rise", rise)?;
        if times.len() != values.len() {
            return Err(CoreError::arg(
                "values",
                values.len() as f64,
                format!("the same length as times ({})", times.len()),
            ));
        }
        for (i, (&ti, &vi)) in times.iter().zip(&values).enumerate() {
            finite(&format!("times[{i}]"), ti)?;
            finite(&format!("values[{i}]"), vi)?;
            if i > 0 && ti <= times[i - 1] {
                return Err(CoreError::arg(
                    format!("times[{i}]"),
                    ti,
                    format!("> times[{}] (strictly increasing)", i - 1),
                ));
            }
        }
        Ok(Self::Steps { initial, times, values, rise })
    }

    /// `[r, ṙ, r̈, r⃛](t)`.
    pub fn eval(&self, t: f64) -> RefSample {
        match self {
            Self::Constant(c) => [*c, 0.0, 0.0, 0.0],
            Self::Sine { amplitude, freq, offset, phase } => {
                let w = 2.0 * core::f64::consts::PI * freq;
                let (s, c) = (w * t + phase).sin_cos();
                let a = *amplitude;
                [offset + a * s, a * w * c, -a * w * w * s, -a * w * w * w * c]
            }
            Self::Steps { initial, times, values, rise } => {
                let mut out = [*initial, 0.0, 0.0, 0.0];
                let mut prev = *initial;
                let inv = 1.0 / rise;
                for (&ti, &vi) in times.iter().zip(values) {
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

    /// Validated piecewise-linear reference through (t, y).
    pub fn linear(t: Vec<f64>, y: Vec<f64>) -> Result<Self> {
        // Same sample rules as the spline.
        Spline::new(t.clone(), y.clone())?;
        Ok(Self::Linear { t, y })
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
        let lin = Reference::linear(vec![0.0, 1.0, 2.0], vec![0.0, 2.0, 2.0]).unwrap();
        assert_eq!(lin.eval(0.5), [1.0, 2.0, 0.0, 0.0]);
        assert_eq!(lin.eval(1.5), [2.0, 0.0, 0.0, 0.0]);
        assert_eq!(lin.eval(-1.0)[0], 0.0);
    }
}
