//! Replay of a log through the model: the logged valve commands, held
//! (zero-order hold) from each sample to the next, drive either the whole
//! plant ([`Method::Plant`], [`crate::Plant::step`] with an [`Input`]) or
//! the chambers alone with the logged motion as input ([`Method::Chambers`],
//! [`Chambers::step`] with x on the cubic Hermite through the samples'
//! (x, v), v its derivative). The outputs are
//! `(x, v, P_a, P_b)` at the log's times; a batch replays one log under many
//! parameter sets side by side (a Jacobian's perturbed runs), on threads.
//!
//! A whole open-loop replay of an integrating plant drifts: the replay
//! restarts every `window` samples from the logged state (multiple
//! shooting), the actual valve areas carried on from the run so far.

use crate::chambers::{clamp_motion, Chambers, Motion};
use crate::error::{CoreError, Result};
use crate::model::State;
use crate::params::Params;
use crate::plant::{FullState, Input, Plant};

/// A uniformly sampled log, columns of equal length (SI, pressures absolute).
#[derive(Debug, Clone, Copy)]
pub struct LogView<'a> {
    /// sample period, s
    pub dt: f64,
    /// commanded signed valve areas, m^2, held from each sample to the next
    pub area_a: &'a [f64],
    /// the same for valve b, m^2
    pub area_b: &'a [f64],
    /// external load opposing +x, N (held like the areas), if logged
    pub f_ext: Option<&'a [f64]>,
    /// measured position, m
    pub x: &'a [f64],
    /// measured (or differentiated) velocity, m/s
    pub v: &'a [f64],
    /// measured chamber a pressure, Pa absolute
    pub p_a: &'a [f64],
    /// measured chamber b pressure, Pa absolute
    pub p_b: &'a [f64],
}

/// What a replay drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// the whole plant from the commands (x, v, P_a, P_b simulated)
    Plant,
    /// the chambers with the logged motion as input (P_a, P_b simulated; x, v as logged)
    Chambers,
}

/// One parameter set of a replay: the parameters and the valve time constant τ (s, `None`: ideal).
#[derive(Debug, Clone)]
pub struct Model {
    /// the parameters
    pub params: Params,
    /// valve time constant τ, s
    pub tau: Option<f64>,
    /// the chamber pressures `[P_a, P_b]`, Pa absolute, the replay starts
    /// from instead of the log's first sample (`None`: as logged): a fit
    /// estimates them, the first logged pressures being as noisy as the rest
    pub p_start: Option<[f64; 2]>,
}

impl LogView<'_> {
    /// Check the columns are of equal length (at least 2) and the commands within ±A_v,max of `p`.
    pub fn check(&self, p: &Params) -> Result<usize> {
        let n = self.x.len();
        let cols =
            [("area_a", self.area_a), ("area_b", self.area_b), ("v", self.v), ("p_a", self.p_a), ("p_b", self.p_b)];
        for (name, c) in cols {
            if c.len() != n {
                return Err(CoreError::arg(name, c.len() as f64, format!("as many samples as x ({n})")));
            }
        }
        if let Some(f) = self.f_ext {
            if f.len() != n {
                return Err(CoreError::arg("f_env", f.len() as f64, format!("as many samples as x ({n})")));
            }
        }
        if n < 2 {
            return Err(CoreError::arg("x", n as f64, "a log of at least 2 samples"));
        }
        for i in 0..n {
            crate::plant::check_area(p, "area_a", self.area_a[i]).map_err(|e| at_row(e, i))?;
            crate::plant::check_area(p, "area_b", self.area_b[i]).map_err(|e| at_row(e, i))?;
        }
        Ok(n)
    }

    fn input(&self, i: usize) -> Input {
        Input { area_a: self.area_a[i], area_b: self.area_b[i], f_ext: self.f_ext.map_or(0.0, |f| f[i]) }
    }

    /// The logged state at sample i, made a valid starting state: x and v
    /// by the soft-stop rule, pressures as logged.
    fn start(&self, p: &Params, i: usize) -> State {
        let (x, v) = clamp_motion(p, self.x[i], self.v[i]);
        State::new(x, v, self.p_a[i], self.p_b[i])
    }
}

/// `(x, v)` at the fraction `s` in [0, 1] of a sample period `h` (s) on
/// the cubic Hermite through `(x0, v0)` and `(x1, v1)`: x in m, v = dx/dt in
/// m/s (exact at both ends).
fn hermite(m: &Motion, h: f64, s: f64) -> (f64, f64) {
    if s >= 1.0 {
        return (m.x1, m.v1);
    }
    let (s2, s3) = (s * s, s * s * s);
    let x = (2.0 * s3 - 3.0 * s2 + 1.0) * m.x0
        + (s3 - 2.0 * s2 + s) * h * m.v0
        + (3.0 * s2 - 2.0 * s3) * m.x1
        + (s3 - s2) * h * m.v1;
    let v = (6.0 * s2 - 6.0 * s) * (m.x0 - m.x1) / h + (3.0 * s2 - 4.0 * s + 1.0) * m.v0 + (3.0 * s2 - 2.0 * s) * m.v1;
    (x, v)
}

fn at_row(e: CoreError, i: usize) -> CoreError {
    match e {
        CoreError::InvalidArgument { name, value, bound } => {
            CoreError::InvalidArgument { name: format!("{name}[{i}]"), value, bound }
        }
        other => other,
    }
}

/// Replay `log` under `model` with `substeps` RK4 steps per sample,
/// restarting from the logged state every `window` samples (>= 2). Returns
/// `(x, v, P_a, P_b)` per sample and whether the run diverged somewhere (a
/// diverged window holds its last good state to the window's end, so the
/// residual stays finite and large).
pub fn replay(
    model: &Model,
    log: &LogView<'_>,
    method: Method,
    substeps: usize,
    window: usize,
) -> Result<(Vec<[f64; 4]>, bool)> {
    let p = &model.params;
    let n = log.check(p)?;
    crate::Plant::check_steps(substeps as u64)?;
    if window < 2 {
        return Err(CoreError::arg("window", window as f64, "at least 2 samples"));
    }
    let dt = log.dt / substeps as f64;
    let mut out = Vec::with_capacity(n);
    let mut diverged = false;
    let mut area = [log.area_a[0], log.area_b[0]];
    let mut start = 0;
    while start < n {
        let end = (start + window).min(n);
        let mut s0 = log.start(p, start);
        if let (0, Some([pa, pb])) = (start, model.p_start) {
            for (name, value) in [("p_start[0]", pa), ("p_start[1]", pb)] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(CoreError::arg(name, value, "a pressure > 0 Pa absolute"));
                }
            }
            (s0.p_a, s0.p_b) = (pa, pb);
        }
        out.push(s0.to_array());
        match method {
            Method::Plant => {
                let mut plant = Plant::new(p.clone(), dt, Some(s0))?;
                plant.set_valve_lag(model.tau)?;
                // The plant may start pressing a stop (as the log shows it); else the clamped state.
                let logged = State::new(log.x[start], log.v[start], s0.p_a, s0.p_b);
                let s0 = if crate::model::check_state(p, &logged).is_ok() { logged } else { s0 };
                plant.set_full_state(&FullState { state: s0, valve_area: area, mass_in: [0.0; 2], t: 0.0 })?;
                if let Some(first) = out.last_mut() {
                    *first = s0.to_array();
                }
                let (mut last, mut ok) = (s0, true);
                // Through the step into the next window's first sample (its
                // output the logged state), so the valve lag sees every command.
                for i in start..end.min(n - 1) {
                    if ok {
                        match plant.step_unchecked(&log.input(i), substeps) {
                            Ok(s) => last = s,
                            Err(_) => ok = false,
                        }
                        diverged |= !ok;
                    }
                    if i + 1 < end {
                        out.push(last.to_array());
                    }
                }
                area = plant.valve_area();
            }
            Method::Chambers => {
                let mut c = Chambers::new(p.clone(), dt, s0.p_a, s0.p_b)?;
                c.set_valve_lag(model.tau)?;
                c.set_valve_area(area)?;
                let mut ok = true;
                for i in start..end.min(n - 1) {
                    let m = Motion::linear(log.x[i], log.v[i], log.x[i + 1], log.v[i + 1]);
                    if ok {
                        m.check(p).map_err(|e| at_row(e, i))?;
                        // Each RK4 substep sees the motion linear between
                        // points of the cubic Hermite through the samples:
                        // x and v consistent (v = dx/dt), not both linear.
                        // Against a stop (|x| >= L/2) v jumps at the contact
                        // and the Hermite would overshoot: linear there.
                        let u = log.input(i);
                        let smooth = m.x0.abs().max(m.x1.abs()) < p.half_stroke();
                        let mut a = (m.x0, m.v0);
                        for k in 1..=substeps {
                            let sk = k as f64 / substeps as f64;
                            let b = if smooth {
                                hermite(&m, log.dt, sk)
                            } else {
                                (m.x0 + (m.x1 - m.x0) * sk, m.v0 + (m.v1 - m.v0) * sk)
                            };
                            let sub = Motion::linear(a.0, a.1, b.0, b.1);
                            ok = ok && sub.check(p).is_ok() && c.step_unchecked(&u, &sub, 1).is_ok();
                            a = b;
                        }
                        diverged |= !ok;
                    }
                    if i + 1 < end {
                        let (pa, pb) = c.pressures();
                        out.push([log.x[i + 1], log.v[i + 1], pa, pb]);
                    }
                }
                area = c.valve_area();
            }
        }
        start = end;
    }
    Ok((out, diverged))
}

/// [`replay`] of one log under each of `models`, on up to `threads` threads.
pub fn replay_batch(
    models: &[Model],
    log: &LogView<'_>,
    method: Method,
    substeps: usize,
    window: usize,
    threads: usize,
) -> Result<Vec<(Vec<[f64; 4]>, bool)>> {
    let threads = threads.clamp(1, models.len().max(1));
    let chunk = models.len().div_ceil(threads).max(1);
    std::thread::scope(|sc| {
        let handles: Vec<_> = models
            .chunks(chunk)
            .map(|ms| sc.spawn(move || ms.iter().map(|m| replay(m, log, method, substeps, window)).collect::<Vec<_>>()))
            .collect();
        let mut out = Vec::with_capacity(models.len());
        for h in handles {
            let part = h.join().map_err(|_| CoreError::arg("models", 0.0, "a replay that does not panic"))?;
            for r in part {
                out.push(r?);
            }
        }
        Ok(out)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(p: &Params, n: usize, dt: f64) -> (Vec<f64>, Vec<f64>, Vec<State>) {
        let mut plant = Plant::new(p.clone(), dt / 4.0, None).unwrap();
        plant.set_valve_lag(Some(2e-3)).unwrap();
        let (mut aa, mut ab, mut s) = (vec![], vec![], vec![plant.state()]);
        for i in 0..n {
            let ph = i as f64 * dt;
            aa.push(1e-6 * (5.0 * ph).sin());
            ab.push(-1e-6 * (4.0 * ph).sin());
            if i + 1 < n {
                s.push(plant.step(&Input { area_a: aa[i], area_b: ab[i], f_ext: 0.0 }, 4).unwrap());
            }
        }
        (aa, ab, s)
    }

    #[test]
    fn a_plant_replay_of_a_plant_log_is_that_run_bitwise() {
        let p = Params::default();
        let dt = 1e-3;
        let (aa, ab, s) = synthetic(&p, 400, dt);
        let col = |f: fn(&State) -> f64| s.iter().map(f).collect::<Vec<_>>();
        let (x, v, pa, pb) = (col(|s| s.x), col(|s| s.v), col(|s| s.p_a), col(|s| s.p_b));
        let log = LogView { dt, area_a: &aa, area_b: &ab, f_ext: None, x: &x, v: &v, p_a: &pa, p_b: &pb };
        let m = Model { params: p.clone(), tau: Some(2e-3), p_start: None };
        let (out, bad) = replay(&m, &log, Method::Plant, 4, 10_000).unwrap();
        assert!(!bad);
        for (o, s) in out.iter().zip(&s) {
            assert_eq!(*o, s.to_array());
        }
        // Windows restart from the logged state: still that run (the log is the run itself).
        let (w, _) = replay(&m, &log, Method::Plant, 4, 50).unwrap();
        assert_eq!(w, out);
        // The chambers with the logged motion: close to the pressures, not bitwise.
        let (c, _) = replay(&m, &log, Method::Chambers, 4, 10_000).unwrap();
        let worst = c.iter().zip(&s).map(|(o, s)| ((o[2] - s.p_a) / s.p_a).abs()).fold(0.0, f64::max);
        let at = c.iter().zip(&s).position(|(o, s)| ((o[2] - s.p_a) / s.p_a).abs() == worst).unwrap();
        assert!(worst < 1e-3, "{worst} at {at}: x {} v {} v_prev {}", x[at], v[at], v[at.max(1) - 1]);
        let batch = replay_batch(
            &[m.clone(), Model { params: Params::with(&[("damping", 50.0)]).unwrap(), tau: None, p_start: None }],
            &log,
            Method::Plant,
            4,
            10_000,
            2,
        )
        .unwrap();
        assert_eq!(batch[0].0, out);
        assert_ne!(batch[1].0, out);
        // A start given for the pressures replaces the log's first sample only.
        let moved = Model { p_start: Some([pa[0] + 1e3, pb[0]]), ..m.clone() };
        let (o, _) = replay(&moved, &log, Method::Chambers, 4, 10_000).unwrap();
        assert_eq!(o[0][2], pa[0] + 1e3);
        assert!((o[1][2] - c[1][2]).abs() > 1.0);
        let bad = Model { p_start: Some([f64::NAN, pb[0]]), ..m.clone() };
        assert!(replay(&bad, &log, Method::Plant, 4, 50).is_err());
    }
}
