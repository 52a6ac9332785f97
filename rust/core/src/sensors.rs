//! Sampled, imperfect measurement: what a controller on real hardware sees.
//!
//! At each controller sample the true plant state is read through
//! - pressure transducers: additive Gaussian noise (σ, Pa), then quantization
//!   to the converter's resolution (Pa);
//! - an incremental encoder: position quantized to its resolution (m);
//! - a velocity estimate from the encoder, never the true velocity: the
//!   backward difference `(x_k - x_{k-1})/T` through a first-order low-pass
//!   `v̂_k = α v̂_{k-1} + (1 - α)(x_k - x_{k-1})/T`, `α = exp(-2π f_c T)`,
//!   T the controller period, f_c the filter cutoff (Hz); v̂ starts at 0
//!   (the runs start at rest);
//! - a load cell reading the environment force F_env: Gaussian noise (σ, N)
//!   and quantization (N).
//!
//! Noise comes from a seeded xoshiro256++ generator: the same seed gives the
//! same run, bit for bit.
//!
//! With `delay`, each valve command is applied one controller sample late
//! (the computation delay of a real controller): [`Sensors::delay_command`]
//! holds the pending one.

#[allow(unused_imports)]
use crate::prelude::*;

use crate::math;

/// Shortest controller sample period, s (1 MHz): the sensors' velocity
/// estimate divides by it.
pub const DT_CONTROL_MIN: f64 = 1.0e-6;

use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_xoshiro::Xoshiro256PlusPlus;

use serde::{Deserialize, Serialize};

use crate::error::{at_most, fmt_g, positive_at_most, CoreError, Result};
use crate::model::State;

/// Sensor specification. All zeros but the velocity cutoff means exact
/// pressures and position, with velocity still estimated from position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorSpec {
    /// pressure noise standard deviation, Pa
    pub pressure_noise: f64,
    /// pressure quantization step, Pa (0: none)
    pub pressure_resolution: f64,
    /// encoder resolution, m (0: exact position)
    pub encoder_resolution: f64,
    /// cutoff of the velocity low-pass f_c, Hz
    pub velocity_cutoff: f64,
    /// load-cell noise standard deviation, N
    pub force_noise: f64,
    /// load-cell quantization step, N (0: none)
    pub force_resolution: f64,
    /// apply each command one controller sample late (computation delay)
    pub delay: bool,
    /// noise seed
    pub seed: u64,
}

impl Default for SensorSpec {
    /// Ideal converters, 1 µm encoder, 200 Hz velocity filter, no delay.
    fn default() -> Self {
        Self {
            pressure_noise: 0.0,
            pressure_resolution: 0.0,
            encoder_resolution: 1e-6,
            velocity_cutoff: 200.0,
            force_noise: 0.0,
            force_resolution: 0.0,
            delay: false,
            seed: 0,
        }
    }
}

impl SensorSpec {
    /// Largest noise standard deviation, in its unit (Pa or N).
    pub const NOISE_MAX: f64 = 1.0e7;
    /// Quantization steps are 0 (none) or within [RESOLUTION_MIN, RESOLUTION_MAX]
    /// of their unit (Pa, m or N): finer steps than 1e-12 mean nothing, and a
    /// subnormal step would overflow the rounding.
    pub const RESOLUTION_MIN: f64 = 1.0e-12;
    /// Largest quantization step, in its unit.
    pub const RESOLUTION_MAX: f64 = 1.0e7;
    /// Largest velocity filter cutoff, Hz.
    pub const CUTOFF_MAX: f64 = 1.0e9;

    /// Check every field's bound.
    pub fn check(&self) -> Result<()> {
        at_most("pressure_noise", self.pressure_noise, Self::NOISE_MAX, "Pa")?;
        resolution("pressure_resolution", self.pressure_resolution, "Pa")?;
        resolution("encoder_resolution", self.encoder_resolution, "m")?;
        positive_at_most("velocity_cutoff", self.velocity_cutoff, Self::CUTOFF_MAX, "Hz")?;
        at_most("force_noise", self.force_noise, Self::NOISE_MAX, "N")?;
        resolution("force_resolution", self.force_resolution, "N")?;
        Ok(())
    }
}

fn resolution(name: &str, v: f64, unit: &str) -> Result<f64> {
    if v == 0.0 || (v.is_finite() && (SensorSpec::RESOLUTION_MIN..=SensorSpec::RESOLUTION_MAX).contains(&v)) {
        Ok(v)
    } else {
        Err(CoreError::arg(
            name,
            v,
            format!(
                "0 (no quantization) or within [{}, {}] {unit}",
                fmt_g(SensorSpec::RESOLUTION_MIN),
                fmt_g(SensorSpec::RESOLUTION_MAX)
            ),
        ))
    }
}

/// Round `y` to a multiple of `step` (no-op for step 0).
#[inline]
fn quantize(y: f64, step: f64) -> f64 {
    if step > 0.0 {
        math::round(y / step) * step
    } else {
        y
    }
}

/// Running sensors: the spec, the noise generator, the velocity filter's
/// memory and the command waiting out the computation delay.
/// Saved (serde) with `std` only: the generator's serde support comes with std.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "std", derive(Serialize, Deserialize))]
#[cfg_attr(feature = "std", serde(try_from = "SensorsData", into = "SensorsData"))]
pub struct Sensors {
    spec: SensorSpec,
    rng: Xoshiro256PlusPlus,
    period: f64,
    alpha: f64,
    x_prev: Option<f64>,
    v_hat: f64,
    /// the command to apply at the next sample (with `delay`), m^2
    pending: [f64; 2],
}

/// [`Sensors`] as saved: the spec, the period and the running state
/// (validated again when loaded; alpha is recomputed, bitwise the same).
#[cfg(feature = "std")]
#[derive(Serialize, Deserialize)]
struct SensorsData {
    spec: SensorSpec,
    period: f64,
    rng: Xoshiro256PlusPlus,
    x_prev: Option<f64>,
    v_hat: f64,
    pending: [f64; 2],
}

#[cfg(feature = "std")]
impl TryFrom<SensorsData> for Sensors {
    type Error = CoreError;
    fn try_from(d: SensorsData) -> Result<Self> {
        let mut s = Sensors::new(d.spec, d.period)?;
        let finite = |name: &str, v: f64| crate::error::bounded(name, v, 1.0e12, "");
        if let Some(x) = d.x_prev {
            finite("x_prev", x)?;
        }
        finite("v_hat", d.v_hat)?;
        finite("pending[0]", d.pending[0])?;
        finite("pending[1]", d.pending[1])?;
        s.rng = d.rng;
        s.x_prev = d.x_prev;
        s.v_hat = d.v_hat;
        s.pending = d.pending;
        Ok(s)
    }
}

#[cfg(feature = "std")]
impl From<Sensors> for SensorsData {
    fn from(s: Sensors) -> Self {
        Self { spec: s.spec, period: s.period, rng: s.rng, x_prev: s.x_prev, v_hat: s.v_hat, pending: s.pending }
    }
}

/// What the controller sees at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// measured (x, v̂, p_a, p_b)
    pub state: State,
    /// load-cell reading of F_env, N
    pub f_env: f64,
}

impl Sensors {
    /// Sensors sampled every `period` seconds.
    pub fn new(spec: SensorSpec, period: f64) -> Result<Self> {
        spec.check()?;
        crate::error::within("dt_control", period, DT_CONTROL_MIN, 1.0e3, "s")?;
        Ok(Self {
            spec,
            rng: Xoshiro256PlusPlus::seed_from_u64(spec.seed),
            period,
            alpha: math::exp(-2.0 * core::f64::consts::PI * spec.velocity_cutoff * period),
            x_prev: None,
            v_hat: 0.0,
            pending: [0.0; 2],
        })
    }

    /// The spec.
    pub fn spec(&self) -> &SensorSpec {
        &self.spec
    }

    /// The sample period, s.
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The command to apply now: with `delay`, the one given at the previous
    /// sample (closed valves at the first), and `cmd` waits for the next;
    /// without, `cmd` itself. Signed valve areas, m^2.
    #[inline]
    pub fn delay_command(&mut self, cmd: [f64; 2]) -> [f64; 2] {
        if self.spec.delay {
            core::mem::replace(&mut self.pending, cmd)
        } else {
            cmd
        }
    }

    fn noise(&mut self, sigma: f64) -> f64 {
        if sigma > 0.0 {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            sigma * z
        } else {
            0.0
        }
    }

    /// Read the true state `s` and wall force `f_env` (see the module doc).
    pub fn measure(&mut self, s: &State, f_env: f64) -> Measurement {
        let sp = self.spec;
        let x = quantize(s.x, sp.encoder_resolution);
        let v_raw = self.x_prev.map_or(0.0, |xp| (x - xp) / self.period);
        self.v_hat = if self.x_prev.is_some() { self.alpha * self.v_hat + (1.0 - self.alpha) * v_raw } else { 0.0 };
        self.x_prev = Some(x);
        // A transducer never reads a non-positive absolute pressure.
        let floor = 1.0;
        let p_a = quantize(s.p_a + self.noise(sp.pressure_noise), sp.pressure_resolution).max(floor);
        let p_b = quantize(s.p_b + self.noise(sp.pressure_noise), sp.pressure_resolution).max(floor);
        let f = quantize(f_env + self.noise(sp.force_noise), sp.force_resolution);
        Measurement { state: State::new(x, self.v_hat, p_a, p_b), f_env: f }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_noise_is_reproducible_and_seed_dependent() {
        let spec = SensorSpec { pressure_noise: 500.0, force_noise: 0.5, seed: 7, ..SensorSpec::default() };
        let s = State::new(0.01, 0.0, 3e5, 2e5);
        let run = |seed| {
            let mut m = Sensors::new(SensorSpec { seed, ..spec }, 1e-3).unwrap();
            (0..50).map(|_| m.measure(&s, 10.0)).collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn velocity_estimate_follows_a_ramp() {
        let mut m = Sensors::new(SensorSpec { encoder_resolution: 0.0, ..SensorSpec::default() }, 1e-3).unwrap();
        let mut last = 0.0;
        for k in 0..200 {
            let t = f64::from(k) * 1e-3;
            last = m.measure(&State::new(0.1 * t, 0.1, 2e5, 2e5), 0.0).state.v;
        }
        assert!((last - 0.1).abs() < 1e-6, "{last}");
        let mut q = Sensors::new(SensorSpec { encoder_resolution: 1e-3, ..SensorSpec::default() }, 1e-3).unwrap();
        assert_eq!(q.measure(&State::new(0.0123, 0.0, 2e5, 2e5), 0.0).state.x, 0.012);
    }
}
