//! Criterion benches of the hot paths: orifice flow (4), the plant
//! derivative and RK4, the controllers and a whole closed-loop run.
//!
//! Measurement times are short on purpose (shared 2-core machine):
//! `cargo bench -p pneuctl-bench` takes well under a minute. The benches
//! live in their own crate so that `cargo test -p pneuctl-core` never
//! compiles criterion.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use pneuctl_core::batch::simulate_batch_into_with;
use pneuctl_core::flow_table::FlowTable;
#[cfg(target_arch = "x86_64")]
use pneuctl_core::lanes::isa::{Avx2, Avx2x2, Avx512, Avx512x2, Sse2, Sse2x2, Tables, F};
use pneuctl_core::lanes::kernel::Kernel;
#[cfg(target_arch = "x86_64")]
use pneuctl_core::lanes::plant::{Clock, Consts, Group, Inputs, Lags, State as Lanes, Walls};
use pneuctl_core::model::{mass_flow, State};
use pneuctl_core::plant::{derivative, rk4_step, Input, Plant};
use pneuctl_core::reference::Reference;
use pneuctl_core::sim::{simulate, ForceDemand, Setup, ValveController};
use pneuctl_core::{Mode, Params, PositionController, SimdPath, SlidingModeController};

/// A state inside the stroke, moving, with both chambers between exhaust and supply.
fn moving_state() -> State {
    State::new(0.012, 0.08, 3.6e5, 2.7e5)
}

/// Partly open valves: a fills, b vents.
fn some_input(p: &Params) -> Input {
    Input { area_a: 0.4 * p.a_v_max, area_b: -0.3 * p.a_v_max, f_ext: 5.0 }
}

/// The Fig. 4 scenario, 1 s long.
fn fig4_setup(p: Params) -> Setup {
    let ctrl = SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1000.0], Mode::Track).expect("valid gains");
    Setup {
        plant: p.clone(),
        initial: None,
        ctrl: ValveController::Independent(ctrl),
        demand: ForceDemand::Position {
            outer: PositionController::new(p, 20.0).expect("valid lambda"),
            x_ref: Reference::sine(0.04, 0.5, 0.0, 0.0).expect("valid sine"),
        },
        k_ref: Reference::sine(3000.0, 0.5, 8000.0, 0.0).expect("valid sine"),
        f_ext: None,
        wall: None,
        sensors: None,
        valve_tau: None,
        fidelity: pneuctl_core::fidelity::Fidelity::default(),
        dt_control: 1e-3,
        substeps: 10,
        duration: 1.0,
        record_every: 1,
    }
}

fn bench_flow(c: &mut Criterion) {
    let p = Params::default();
    let mut g = c.benchmark_group("mass_flow");
    // r = 101.325 / 653 = 0.155 < C_r: choked, no powf.
    g.bench_function("choked", |b| {
        b.iter(|| mass_flow(black_box(&p), black_box(653e3), black_box(101_325.0), black_box(1e-5)));
    });
    // r = 0.75 > C_r: unchoked, one powf.
    g.bench_function("unchoked", |b| {
        b.iter(|| mass_flow(black_box(&p), black_box(4e5), black_box(3e5), black_box(1e-5)));
    });
    g.finish();
}

fn bench_plant(c: &mut Criterion) {
    let p = Params::default();
    let s = moving_state();
    let u = some_input(&p);
    c.bench_function("plant/derivative", |b| {
        b.iter(|| derivative(black_box(&p), black_box(&s), black_box(&u), None, 0.0));
    });
    c.bench_function("plant/rk4_step", |b| {
        b.iter(|| rk4_step(black_box(&p), black_box(&s), black_box(&u), None, 0.0, 1e-4));
    });
    let plant = Plant::new(p, 1e-4, Some(s)).expect("valid plant");
    c.bench_function("plant/Plant::step n=10", |b| {
        b.iter_batched_ref(
            || plant.clone(),
            |pl| pl.step(black_box(&u), black_box(10)).expect("stable"),
            BatchSize::SmallInput,
        );
    });
}

fn bench_control(c: &mut Criterion) {
    let p = Params::default();
    let s = moving_state();
    let f_d = 30.0;
    let k_d = 8000.0;
    for (name, mode) in
        [("control/smc_step track", Mode::Track), ("control/smc_step max_stiffness", Mode::MaxStiffness)]
    {
        let mut ctrl = SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1000.0], mode).expect("valid");
        c.bench_function(name, |b| {
            b.iter(|| {
                ctrl.step(black_box(&s), black_box(f_d), black_box(100.0), black_box(k_d), black_box(500.0))
                    .expect("valid args")
            });
        });
    }
    let outer = PositionController::new(p.clone(), 20.0).expect("valid");
    let x_ref = Reference::sine(0.04, 0.5, 0.0, 0.0).expect("valid").eval(0.3);
    c.bench_function("control/position_step", |b| {
        b.iter(|| outer.step(black_box(&s), black_box(&x_ref)));
    });
    // One Fig. 4 sample of the control path: both references (their sin_cos),
    // the position loop, the sliding-mode step; t advances so no sin_cos repeats.
    let (x_sine, k_sine) = (
        Reference::sine(0.04, 0.5, 0.0, 0.0).expect("valid"),
        Reference::sine(3000.0, 0.5, 8000.0, 0.0).expect("valid"),
    );
    let mut ctrl = SlidingModeController::new(p, [5e3, 5e5], [10.0, 1000.0], Mode::Track).expect("valid");
    let mut t = 0.0;
    c.bench_function("control/fig4 sample (2 Reference::sine, position, smc)", |b| {
        b.iter(|| {
            t += 1e-3;
            let (r, kr) = (x_sine.eval(black_box(t)), k_sine.eval(black_box(t)));
            let (f_d, df_d) = outer.step(black_box(&s), &r);
            ctrl.step(black_box(&s), f_d, df_d, kr[0], kr[1]).expect("valid args")
        });
    });
    // The flow table's fit and verification (exp, ln, cos at construction).
    c.bench_function("control/FlowTable::build (params construction, uncached)", |b| {
        b.iter(|| FlowTable::build(black_box(1.4)));
    });
}

fn bench_sim(c: &mut Criterion) {
    let setup = fig4_setup(Params::default());
    let mut g = c.benchmark_group("sim");
    g.sample_size(10);
    g.bench_function("simulate fig4 1s (1000 samples x 10 RK4)", |b| {
        b.iter(|| simulate(black_box(&setup)).expect("runs"));
    });
    // The same run on the full plant (ISO 6358 valve, energy equation,
    // Stribeck friction, tubes): what the fidelity options cost.
    let mut full = fig4_setup(Params::default());
    full.fidelity = pneuctl_core::fidelity::Fidelity::full(&full.plant).expect("valid");
    g.bench_function("simulate fig4 1s full plant", |b| {
        b.iter(|| simulate(black_box(&full)).expect("runs"));
    });
    g.finish();
}

/// One controller period of `start`'s runs, `W` at a time, on lane kernel `isa`.
#[cfg(target_arch = "x86_64")]
fn kernel<const W: usize, I: Kernel<W>>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    isa: Option<I>,
    p: &Params,
    start: &[State],
    input: &dyn Fn(usize) -> Input,
) {
    let Some(isa) = isa else { return };
    let group = Group {
        consts: Consts::new(isa, [p; W]),
        walls: Walls::new(isa, [None; W]),
        lags: Lags::new(isa, [None; W], 1e-4),
        dt: 1e-4,
        substeps: 10,
        tables: Tables::new(&[&*p.flow; W]),
    };
    g.bench_function(format!("16 runs x 10 RK4, {name} ({W} lanes)"), |b| {
        b.iter(|| {
            for first in (0..start.len()).step_by(W) {
                let s = |f: fn(&State) -> f64| F::from_fn(isa, |i| f(&start[first + i]));
                let mut st = Lanes {
                    x: s(|s| s.x),
                    v: s(|s| s.v),
                    p_a: s(|s| s.p_a),
                    p_b: s(|s| s.p_b),
                    area_a: F::splat(isa, 0.0),
                    area_b: F::splat(isa, 0.0),
                    mass_a: F::splat(isa, 0.0),
                    mass_b: F::splat(isa, 0.0),
                };
                let u = Inputs {
                    area_a: F::from_fn(isa, |i| input(first + i).area_a),
                    area_b: F::from_fn(isa, |i| input(first + i).area_b),
                    f_ext: F::splat(isa, 0.0),
                    f_env: F::splat(isa, 0.0),
                };
                black_box(isa.period::<false>(&group, &mut st, &u, &Clock::at(0)));
                black_box(st);
            }
        });
    });
}

/// One controller period (10 RK4 steps of 0.1 ms) of 16 runs from moving
/// states, valves open either way: the scalar plant one run after the
/// other, and each lane kernel this CPU has, all 16 at once (per run-step:
/// divide by 160).
#[cfg(target_arch = "x86_64")]
fn bench_lanes(c: &mut Criterion) {
    const RUNS: usize = 16;
    let p = Params::default();
    let a = p.a_v_max;
    let start: Vec<State> = (0..RUNS)
        .map(|i| {
            let f = i as f64 / RUNS as f64;
            State::new(-0.03 + 0.06 * f, 0.1 - 0.2 * f, 2.0e5 + 3.0e5 * f, 5.0e5 - 3.0e5 * f)
        })
        .collect();
    let input = |i: usize| {
        let f = i as f64 / RUNS as f64;
        Input { area_a: a * (0.8 - 1.6 * f), area_b: a * (-0.6 + 1.2 * f), f_ext: 0.0 }
    };
    let mut g = c.benchmark_group("lanes");
    g.bench_function("16 runs x 10 RK4, scalar Plant::step_unchecked", |b| {
        let plants: Vec<Plant> = start.iter().map(|s| Plant::new(p.clone(), 1e-4, Some(*s)).expect("valid")).collect();
        b.iter_batched_ref(
            || plants.clone(),
            |pl| {
                for (i, plant) in pl.iter_mut().enumerate() {
                    black_box(plant.step_unchecked(&input(i), 10).expect("stable"));
                }
            },
            BatchSize::SmallInput,
        );
    });
    kernel(&mut g, "sse2", Some(Sse2), &p, &start, &input);
    kernel(&mut g, "sse2 x2", Sse2x2::new(), &p, &start, &input);
    kernel(&mut g, "avx2", Avx2::new(), &p, &start, &input);
    kernel(&mut g, "avx2 x2", Avx2x2::new(), &p, &start, &input);
    kernel(&mut g, "avx512", Avx512::new(), &p, &start, &input);
    kernel(&mut g, "avx512 x2", Avx512x2::new(), &p, &start, &input);
    g.finish();
}

/// The lane kernels are x86-64's.
#[cfg(not(target_arch = "x86_64"))]
fn bench_lanes(_: &mut Criterion) {}

/// The batch of benches/run.py, smaller: 256 runs of 0.2 s from x0 in
/// ±0.03 m, one thread, final states only, on every SIMD path this CPU has.
fn bench_batch(c: &mut Criterion) {
    let p = Params::default();
    let setups: Vec<Setup> = (0..256)
        .map(|i| {
            let mut s = fig4_setup(p.clone());
            let mut s0 = State::rest(&p);
            s0.x = -0.03 + 0.06 * f64::from(i) / 255.0;
            s.initial = Some(s0);
            s.duration = 0.2;
            s.record_every = 0;
            s
        })
        .collect();
    let mut g = c.benchmark_group("batch");
    g.sample_size(10);
    for path in SimdPath::ALL.into_iter().filter(|p| p.available()) {
        g.bench_function(format!("256 x fig4 0.2s, 1 thread, {}", path.name()), |b| {
            let go = std::sync::atomic::AtomicBool::new(true);
            let mut out = vec![(); setups.len()];
            b.iter(|| {
                simulate_batch_into_with(black_box(&setups), &mut out, Some(1), |_, ()| Ok(()), &go, path)
                    .expect("a valid batch")
            });
        });
    }
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500))
        .sample_size(30)
}

criterion_group! {
    name = benches;
    config = config();
    targets = bench_flow, bench_plant, bench_control, bench_sim, bench_lanes, bench_batch
}
criterion_main!(benches);
