//! A group of up to `W` runs in lockstep: each lane's controller samples
//! in scalar code (the run's own [`Controls`], as the scalar loop), the
//! plant's RK4 substeps of all lanes at once ([`Kernel::period`](crate::lanes::kernel::Kernel::period)).

use super::isa::{Tables, F};
use super::kernel::Kernel;
use super::plant::{Clock, Consts, Group, Inputs, Lags, State as Lanes, Walls};
use crate::error::{CoreError, Result};
use crate::model::State;
use crate::plant::Plant;
use crate::reference::SinCosMemo;
use crate::sim::{run, samples_per_poll, Controls, Record, Rows, Setup};

/// Whether two runs can share a group: they sample at the same instants,
/// the same number of times, with the same plant step, and record the same
/// samples.
pub(crate) fn same_clock(a: &Setup, b: &Setup) -> bool {
    a.dt_control.to_bits() == b.dt_control.to_bits()
        && a.substeps == b.substeps
        && a.duration.to_bits() == b.duration.to_bits()
        && a.record_every == b.record_every
}

/// The scalar loop's setup of run `s` with plant step `dt`, in its order:
/// the plant's start state and the run's controller side; `None` where the
/// scalar loop would refuse it.
fn lane_setup(s: &Setup, dt: f64) -> Option<(State, Controls<'_>)> {
    let mut plant = Plant::new(s.plant.clone(), dt, s.initial).ok()?;
    plant.set_valve_lag(s.valve_tau).ok()?;
    Some((plant.state(), Controls::new(s).ok()?))
}

/// Run `runs` (1 to `W` runs, each with its recorder, all of the same
/// clock, [`same_clock`]) side by side on `isa`, `n` controller samples
/// each; the runs' results, in order. Lanes past the last run step copies
/// of it, recorded nowhere.
///
/// A run whose lane fails (its controller refuses a sample, or its plant
/// leaves the valid states) is run again alone by the scalar loop, which
/// gives its error (or, should the lane have erred, its result) as the run
/// would have alone.
pub(crate) fn run_group<const W: usize, I: Kernel<W>, R: Record + ?Sized>(
    isa: I,
    runs: &mut [(&Setup, &mut R)],
    n: usize,
    poll: &mut dyn FnMut() -> bool,
    out: &mut [Result<()>],
) {
    let k = runs.len();
    debug_assert!((1..=W).contains(&k) && out.len() == k);
    let lanes: [&Setup; W] = core::array::from_fn(|l| runs[l.min(k - 1)].0);
    let setup = |l: usize| lanes[l];
    let first = setup(0);
    let dt = first.dt_control / first.substeps as f64;
    // A lane whose run the scalar loop would refuse is dead from the start
    // (the run gives its error alone, below).
    let built: [Option<(State, Controls<'_>)>; W] = core::array::from_fn(|l| lane_setup(setup(l), dt));
    let mut dead: [bool; W] = core::array::from_fn(|l| built[l].is_none());
    let start: [State; W] = core::array::from_fn(|l| built[l].as_ref().map_or(State::rest(&setup(l).plant), |b| b.0));
    let mut controls: [Option<Controls<'_>>; W] = built.map(|b| b.map(|b| b.1));
    let g = Group {
        consts: Consts::new(isa, core::array::from_fn(|l| &setup(l).plant)),
        walls: Walls::new(isa, core::array::from_fn(|l| setup(l).wall.as_ref())),
        lags: Lags::new(isa, core::array::from_fn(|l| setup(l).valve_tau), dt),
        dt,
        substeps: first.substeps,
        tables: Tables::new(&core::array::from_fn::<_, W, _>(|l| &*setup(l).plant.flow)),
    };
    let lane = |f: &dyn Fn(&State) -> f64| F::from_fn(isa, |l| f(&start[l]));
    let zero = F::splat(isa, 0.0);
    let mut st = Lanes {
        x: lane(&|s| s.x),
        v: lane(&|s| s.v),
        p_a: lane(&|s| s.p_a),
        p_b: lane(&|s| s.p_b),
        area_a: zero,
        area_b: zero,
        mass_a: zero,
        mass_b: zero,
    };
    // One memo for the group: its runs sample at the same instants.
    let mut memo = SinCosMemo::default();
    let per_poll = samples_per_poll(first, W);
    let mut until_poll = per_poll;
    // On the heap: W blocks of rows (~7.5 kB each) are too much for a stack.
    let mut rows: Vec<Rows> = (0..W).map(|_| Rows::new()).collect();
    for i in 0..n {
        until_poll -= 1;
        if until_poll == 0 {
            until_poll = per_poll;
            if !poll() {
                for ((_, rec), o) in runs.iter_mut().zip(out.iter_mut()) {
                    *o = rec.finish(Err(CoreError::Interrupted));
                }
                return;
            }
        }
        let (x, v, p_a, p_b) = (st.x.to_array(), st.v.to_array(), st.p_a.to_array(), st.p_b.to_array());
        let (mut area_a, mut area_b, mut f_ext, mut f_env) = ([0.0; W], [0.0; W], [0.0; W], [0.0; W]);
        let record = first.record_every != 0 && i % first.record_every == 0;
        for l in 0..W {
            let Some(c) = controls[l].as_mut().filter(|_| !dead[l]) else { continue };
            match c.sample(i, &State::new(x[l], v[l], p_a[l], p_b[l]), &mut memo) {
                Ok(smp) => {
                    (area_a[l], area_b[l], f_ext[l], f_env[l]) = (smp.u.area_a, smp.u.area_b, smp.u.f_ext, smp.f_env);
                    // The row, but for what the period adds (`Rows::commit`);
                    // lanes past the last run record nowhere.
                    if record && l < k {
                        *rows[l].slot() = smp.row(&setup(l).plant, 0.0, 0.0);
                    }
                }
                Err(_) => dead[l] = true,
            }
        }
        let u = Inputs {
            area_a: F::from_array(isa, area_a),
            area_b: F::from_array(isa, area_b),
            f_ext: F::from_array(isa, f_ext),
            f_env: F::from_array(isa, f_env),
        };
        let period = isa.period::<false>(&g, &mut st, &u, &Clock::at((i * first.substeps) as u64));
        let failed = period.failed.bits();
        let (peak, losses) = (period.peak.to_array(), period.losses.to_array());
        for (l, (_, rec)) in runs.iter_mut().enumerate() {
            dead[l] |= failed >> l & 1 == 1;
            if record && !dead[l] {
                rows[l].commit(peak[l], losses[l], &mut **rec);
            }
        }
        if dead[..k].iter().all(|&d| d) {
            break;
        }
    }
    let (x, v, p_a, p_b) = (st.x.to_array(), st.v.to_array(), st.p_a.to_array(), st.p_b.to_array());
    for (l, ((s, rec), o)) in runs.iter_mut().zip(out.iter_mut()).enumerate() {
        rows[l].flush(&mut **rec);
        *o = if dead[l] {
            rec.restart();
            let end = run(s, n, poll, &mut **rec);
            rec.finish(end)
        } else {
            rec.finish(Ok(State::new(x[l], v[l], p_a[l], p_b[l])))
        };
    }
}
