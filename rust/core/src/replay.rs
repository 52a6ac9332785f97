//! Replay of a log through the model: the logged valve commands, held
//! (zero-order hold) from each sample to the next, drive either the whole
//! plant ([`Method::Plant`], [`crate::Plant::step`] with an [`Input`]) or
//! the chambers alone with the logged motion as input ([`Method::Chambers`],
//! [`Chambers::step`] with x and v linear between samples). The outputs are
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
        let s0 = log.start(p, start);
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
                        ok = c.step_unchecked(&log.input(i), &m, substeps).is_ok();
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
        let m = Model { params: p.clone(), tau: Some(2e-3) };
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
        assert!(worst < 1e-3, "{worst}");
        let batch = replay_batch(
            &[m.clone(), Model { params: Params::with(&[("damping", 50.0)]).unwrap(), tau: None }],
            &log,
            Method::Plant,
            4,
            10_000,
            2,
        )
        .unwrap();
        assert_eq!(batch[0].0, out);
        assert_ne!(batch[1].0, out);
    }
}
