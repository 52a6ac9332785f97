//! A group of up to `W` environments stepped side by side: each one's
//! controller, sensors, reward and autoreset in scalar code, as alone
//! ([`Env::begin`], [`Env::command`], [`Env::sampled`], [`Env::end`]), and
//! their plants' RK4 substeps of each controller sample in the lane kernel
//! ([`Kernel::period`](crate::lanes::kernel::Kernel::period)), all lanes at once.
//!
//! The plants stay the environments' own: each sample's period starts from
//! every plant's state, valve areas, air mass and clock, and writes the
//! result back into the plants of the environments that took the sample.
//! A lane whose plant left the valid states is stepped again alone from
//! where it was (the plant untouched), which gives the state and the error
//! it would have alone; every other lane is bitwise its plant's scalar
//! step (`lanes::tests`).

use super::{slot, Context, Env, Step, StepOut};
use crate::error::Result;
use crate::lanes::isa::{Tables, F};
use crate::lanes::kernel::Kernel;
use crate::lanes::plant::{Clock, Consts, Group, Inputs, Lags, State as Lanes, Walls};
use crate::model::State;
use crate::plant::{Input, LaneView};

/// One agent step of `envs` (1 to `W`) with `actions` (2 each) on `isa`,
/// results into `o` (their rows). Lanes past the last environment step
/// copies of its plant, written nowhere.
pub(super) fn step<const W: usize, I: Kernel<W>>(
    isa: I,
    cx: &Context<'_>,
    tables: &Tables,
    envs: &mut [Env],
    actions: &[f64],
    o: &mut StepOut<'_>,
) -> Result<()> {
    let (spec, k) = (cx.spec, envs.len());
    debug_assert!((1..=W).contains(&k) && actions.len() == 2 * k);
    // Each environment begins its step, or (next-step autoreset) resets instead.
    let mut steps: [Option<Step>; W] = [None; W];
    for (l, e) in envs.iter_mut().enumerate() {
        if !e.reset_slot(spec, cx.mode, &mut slot(o, l, cx.d))? {
            steps[l] = Some(e.begin(spec, [actions[2 * l], actions[2 * l + 1]]));
        }
    }
    let dt = spec.dt_control / spec.substeps as f64;
    let plant = |l: usize| &envs[l.min(k - 1)].plant;
    let g = Group {
        consts: Consts::new(isa, core::array::from_fn(|l| plant(l).params())),
        walls: Walls::new(isa, core::array::from_fn(|l| plant(l).wall())),
        lags: Lags::of(isa, core::array::from_fn(|l| plant(l).lag())),
        dt,
        substeps: spec.substeps,
        tables: tables.clone(),
    };
    // the environments still taking samples in this step
    let mut going: [bool; W] = core::array::from_fn(|l| steps[l].is_some());
    let closed = Input { area_a: 0.0, area_b: 0.0, f_ext: 0.0 };
    for _ in 0..spec.control_per_step() {
        let mut u = [closed; W];
        for ((e, st), (ul, go)) in envs.iter_mut().zip(steps.iter_mut()).zip(u.iter_mut().zip(going.iter_mut())) {
            if let Some(st) = st.as_mut().filter(|_| *go) {
                match e.command(spec, st) {
                    Some(input) => *ul = input,
                    None => *go = false,
                }
            }
        }
        if !going.contains(&true) {
            break;
        }
        let views: [_; W] = core::array::from_fn(|l| envs[l.min(k - 1)].plant.lane_view());
        let lane = |f: &dyn Fn(&LaneView) -> f64| F::from_fn(isa, |l| f(&views[l]));
        let mut s = Lanes {
            x: lane(&|v| v.state.x),
            v: lane(&|v| v.state.v),
            p_a: lane(&|v| v.state.p_a),
            p_b: lane(&|v| v.state.p_b),
            area_a: lane(&|v| v.area[0]),
            area_b: lane(&|v| v.area[1]),
            mass_a: lane(&|v| v.mass_in[0]),
            mass_b: lane(&|v| v.mass_in[1]),
        };
        let clock = Clock { t0: views.map(|v| v.t0), steps: views.map(|v| v.steps) };
        let zero = F::splat(isa, 0.0);
        let inputs = Inputs {
            area_a: F::from_fn(isa, |l| u[l].area_a),
            area_b: F::from_fn(isa, |l| u[l].area_b),
            f_ext: zero,
            f_env: zero,
        };
        let failed = isa.period::<true>(&g, &mut s, &inputs, &clock).failed.bits();
        let (x, v, p_a, p_b) = (s.x.to_array(), s.v.to_array(), s.p_a.to_array(), s.p_b.to_array());
        let (area_a, area_b) = (s.area_a.to_array(), s.area_b.to_array());
        let (mass_a, mass_b) = (s.mass_a.to_array(), s.mass_b.to_array());
        for (l, (e, st)) in envs.iter_mut().zip(steps.iter_mut()).enumerate() {
            let Some(st) = st.as_mut().filter(|_| going[l]) else { continue };
            let diverged = if failed >> l & 1 == 1 {
                // Again alone, from where the plant was: its state and error as alone.
                e.plant.step_unchecked(&u[l], spec.substeps).is_err()
            } else {
                let state = State::new(x[l], v[l], p_a[l], p_b[l]);
                e.plant.set_stepped(state, [area_a[l], area_b[l]], [mass_a[l], mass_b[l]], spec.substeps as u64);
                false
            };
            going[l] = e.sampled(spec, st, diverged);
        }
    }
    for (l, (e, st)) in envs.iter_mut().zip(steps).enumerate() {
        if let Some(st) = st {
            let r = e.end(spec, st);
            e.finish_slot(spec, cx.mode, r, &mut slot(o, l, cx.d))?;
        }
    }
    Ok(())
}
