//! No heap allocation in the hot paths: plant steps, RK4, the derivative,
//! both controllers, every reference, the loop of `sim::simulate`, the lane
//! kernels of every instruction set and the loop of a batch in lanes.
//!
//! A counting global allocator wraps `System`. Counting is per thread and
//! only while that thread has armed it, so the test harness (or any other
//! test running in parallel on another thread) allocating meanwhile cannot
//! disturb a measurement.

// A `GlobalAlloc` impl is necessarily `unsafe impl` (the trait is unsafe:
// the implementor promises to return valid memory). Ours only forwards to
// `System` and bumps a thread-local counter, so the workspace-wide
// `unsafe_code = "deny"` is lifted for this test file alone.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;

use pneuctl_core::batch::simulate_batch_here;
use pneuctl_core::fidelity::{
    Deadband, Fidelity, FidelityPlant, FlowLaw, Friction, HeatTransfer, Leakage, LuGre, Stribeck, Tube, Valve,
    ValveModel,
};
#[cfg(target_arch = "x86_64")]
use pneuctl_core::lanes::isa::{Avx2, Avx2x2, Avx512, Avx512x2, Sse2, Sse2x2, Tables, F};
use pneuctl_core::lanes::kernel::Kernel;
#[cfg(target_arch = "x86_64")]
use pneuctl_core::lanes::plant::{Clock, Consts, Group, Inputs, Lags, State as Lanes, Walls};
use pneuctl_core::model::State;
use pneuctl_core::plant::{derivative, rk4_step, Input, Plant, Wall};
use pneuctl_core::reference::RefSample;
use pneuctl_core::reference::{Reference, Spline};
use pneuctl_core::sim::{simulate, ForceDemand, Record, Row, Setup, ValveController};
use pneuctl_core::{ContactLaw, FourWayController, ImpedanceLaw, SensorSpec, SimdPath};
use pneuctl_core::{Mode, Params, PositionController, SlidingModeController};

struct Counting;

thread_local! {
    // `const` initialisers: no lazy initialisation, no destructor, so
    // touching these from inside the allocator can neither allocate nor
    // recurse.
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note_allocation() {
    // `try_with`: during thread teardown the slots may be gone; then we
    // are not measuring anyway.
    let _ = ARMED.try_with(|armed| {
        if armed.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to `System`, which upholds the
// `GlobalAlloc` contract; the bookkeeping touches only `Cell`s.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Run `f` with counting armed on this thread; its result and the number of
/// allocations (alloc, alloc_zeroed, realloc) it made on this thread.
fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    COUNT.with(|c| c.set(0));
    ARMED.with(|a| a.set(true));
    let r = black_box(f());
    ARMED.with(|a| a.set(false));
    (r, COUNT.with(Cell::get))
}

/// Assert `f` does not allocate, on several calls (the first included).
fn assert_no_alloc<R>(what: &str, mut f: impl FnMut() -> R) {
    for call in 0..3 {
        let (_, n) = count(&mut f);
        assert_eq!(n, 0, "{what}: {n} heap allocation(s) on call {call}");
    }
}

#[test]
fn the_counter_sees_allocations() {
    // The instrument works: a Vec allocates, a reallocation counts, and
    // nothing is counted unarmed.
    let (v, n) = count(|| {
        let mut v: Vec<u64> = Vec::with_capacity(1);
        v.extend([1, 2, 3]);
        v
    });
    assert_eq!(n, 2, "one alloc and one realloc");
    drop(v);
    let _unarmed = Box::new(1u8);
    assert_eq!(COUNT.with(Cell::get), 2);
}

fn states(p: &Params) -> [State; 5] {
    [
        State::rest(p),
        State::new(0.012, 0.08, 3.6e5, 2.7e5),
        State::new(-0.03, -0.2, 1.5e5, 6.0e5),
        // slightly past the stroke: end stop engaged
        State::new(0.0502, 0.1, 6.0e5, 1.1e5),
        // chamber a above supply: reverse flow through the supply port
        State::new(0.0, 0.0, 7.0e5, 1.2e5),
    ]
}

#[test]
fn plant_derivative_rk4_and_step_do_not_allocate() {
    let p = Params::with(&[("coulomb_friction", 5.0)]).expect("valid");
    let fixed = Wall::new(0.02, 1e5, 100.0).expect("valid wall");
    let moving = fixed.moving(1e-3, 30.0).expect("valid motion");
    let inputs = [
        Input::default(),
        Input { area_a: 0.4 * p.a_v_max, area_b: -0.3 * p.a_v_max, f_ext: 5.0 },
        Input { area_a: -p.a_v_max, area_b: p.a_v_max, f_ext: -20.0 },
    ];
    for s in states(&p) {
        for u in &inputs {
            for w in [None, Some(&fixed), Some(&moving)] {
                assert_no_alloc("derivative", || derivative(&p, &s, u, w, 0.01));
                assert_no_alloc("rk4_step", || rk4_step(&p, &s, u, w, 0.01, 1e-4));
            }
        }
    }

    for (n, wall) in [(1, None), (100, None), (1, Some(fixed)), (100, Some(moving))] {
        let with_wall = wall.is_some();
        let mut plant = Plant::new(p.clone(), 1e-4, None).expect("valid");
        plant.set_wall(wall);
        for u in &inputs {
            assert_no_alloc(&format!("Plant::step n={n} wall={with_wall}"), || plant.step(u, n).expect("stable"));
            assert_no_alloc(&format!("Plant::step_unchecked n={n} wall={with_wall}"), || {
                plant.step_unchecked(u, n).expect("stable")
            });
        }
    }
}

#[test]
fn controllers_do_not_allocate() {
    let p = Params::default();
    for mode in [Mode::Track, Mode::MaxStiffness, Mode::MinStiffness] {
        // Moderate gains (exact / clamped solutions) and huge gains (the
        // force line misses the box: corner), with and without boundary layer.
        for (kappa, phi) in [([5e3, 5e5], [10.0, 1000.0]), ([1e9, 1e9], [0.0, 0.0]), ([0.0, 0.0], [1.0, 1.0])] {
            let mut c = SlidingModeController::new(p.clone(), kappa, phi, mode).expect("valid");
            for s in states(&p) {
                for (f_d, df_d, k_d, dk_d) in [
                    (0.0, 0.0, 8000.0, 0.0),
                    (40.0, 300.0, 5000.0, -2000.0),
                    // infeasible force and stiffness
                    (1e4, 0.0, 1e6, 0.0),
                    (-1e4, 0.0, 1.0, 0.0),
                ] {
                    assert_no_alloc(&format!("SlidingModeController::step {mode:?}"), || {
                        c.step(&s, f_d, df_d, k_d, dk_d).expect("valid args")
                    });
                }
            }
        }
    }

    let outer = PositionController::new(p.clone(), 20.0).expect("valid");
    let x_ref = Reference::sine(0.04, 0.5, 0.0, 0.0).expect("valid");
    for s in states(&p) {
        for t in [0.0, 0.37, 1.9] {
            let r = x_ref.eval(t);
            assert_no_alloc("PositionController::step", || outer.step(&s, &r));
        }
    }
}

#[test]
fn references_do_not_allocate() {
    let t: Vec<f64> = (0..50).map(|i| f64::from(i) * 0.05).collect();
    let y: Vec<f64> = t.iter().map(|t| (3.0 * t).sin()).collect();
    let refs = [
        Reference::constant(0.02).expect("valid"),
        Reference::sine(0.04, 0.5, 0.01, 0.3).expect("valid"),
        Reference::steps(0.0, vec![0.5, 1.0, 1.5], vec![0.03, -0.02, 0.0], 0.1).expect("valid"),
        Reference::Samples(Spline::new(t, y).expect("valid")),
    ];
    for r in &refs {
        for i in 0..=60 {
            let t = -0.1 + 0.05 * f64::from(i);
            assert_no_alloc("Reference::eval", || -> RefSample { r.eval(t) });
        }
    }
}

fn setup(duration: f64, demand: ForceDemand, wall: Option<Wall>) -> Setup {
    let p = Params::default();
    Setup {
        plant: p.clone(),
        initial: None,
        ctrl: ValveController::Independent(
            SlidingModeController::new(p, [5e3, 5e5], [10.0, 1000.0], Mode::Track).expect("valid"),
        ),
        demand,
        k_ref: Reference::sine(3000.0, 0.5, 8000.0, 0.0).expect("valid"),
        f_ext: Some(Reference::steps(0.0, vec![0.05], vec![3.0], 0.01).expect("valid")),
        wall,
        sensors: None,
        valve_tau: None,
        fidelity: Fidelity::default(),
        dt_control: 1e-3,
        substeps: 10,
        duration,
        record_every: 1,
    }
}

#[test]
fn simulate_allocates_independently_of_run_length() {
    let p = Params::default();
    let position = ForceDemand::Position {
        outer: PositionController::new(p.clone(), 20.0).expect("valid"),
        x_ref: Reference::sine(0.04, 0.5, 0.0, 0.0).expect("valid"),
    };
    let direct = ForceDemand::Direct { f_ref: Reference::sine(20.0, 1.0, 10.0, 0.0).expect("valid") };
    let wall = Wall::new(0.03, 1e5, 2.0 * 0.1 * (1e5_f64 * p.m).sqrt()).expect("valid");
    for (name, demand, wall) in
        [("position", position.clone(), None), ("direct", direct, None), ("position + wall", position, Some(wall))]
    {
        let short = setup(0.1, demand.clone(), wall);
        let long = setup(2.0, demand, wall);
        let (tr_short, n_short) = count(|| simulate(&short).expect("runs"));
        let (tr_long, n_long) = count(|| simulate(&long).expect("runs"));
        assert_eq!(tr_short.len(), 100);
        assert_eq!(tr_long.len(), 2000);
        assert!(n_short > 0, "{name}: the trace itself must be counted");
        assert_eq!(
            n_short, n_long,
            "{name}: simulate() allocations depend on run length \
             ({n_short} for 100 samples, {n_long} for 2000): the loop allocates"
        );
        println!("{name}: simulate() made {n_long} allocations (trace buffers)");
    }
}

#[test]
fn simulate_with_sensors_lag_and_contact_laws_allocates_independently_of_run_length() {
    let p = Params::default();
    let wall = Wall::new(0.0, 1e6, 2.0 * 0.1 * (1e6_f64 * p.m).sqrt()).expect("valid");
    let sensors = SensorSpec { pressure_noise: 300.0, force_noise: 0.2, delay: true, seed: 3, ..SensorSpec::default() };
    let contact = ForceDemand::Contact(
        ContactLaw::new(Reference::constant(50.0).expect("valid"), 1000.0, 0.5, 0.05).expect("valid"),
    );
    let x0 = Reference::Samples(Spline::new(vec![0.0, 1.0], vec![-0.04, 0.01]).expect("valid"));
    let impedance = ForceDemand::Impedance(ImpedanceLaw::new(p.clone(), x0, 5e3, 300.0, 1.0, 50.0).expect("valid"));
    let four_way = ValveController::FourWay(FourWayController::new(p, 5e3, 10.0).expect("valid"));
    for (name, demand, inner) in [("proposed", contact, None), ("baseline", impedance, Some(four_way))] {
        let make = |duration| {
            let mut s = setup(duration, demand.clone(), Some(wall));
            s.sensors = Some(sensors);
            s.valve_tau = Some(1.6e-3);
            s.f_ext = None;
            s.initial = Some(State::new(-0.04, 0.0, 3e5, 3e5));
            if let Some(i) = &inner {
                s.ctrl = i.clone();
            }
            s
        };
        let (short, long) = (make(0.1), make(2.0));
        let (_, n_short) = count(|| simulate(&short).expect("runs"));
        let (_, n_long) = count(|| simulate(&long).expect("runs"));
        assert_eq!(n_short, n_long, "{name}: {n_short} vs {n_long}: the loop allocates");
    }
}

/// Every fidelity option on (ISO 6358 valve with deadband and leakage, the
/// energy equation, `friction`, delayed and resisting tubes).
fn full_fidelity(p: &Params, friction: Friction) -> Fidelity {
    Fidelity {
        valve: Valve {
            law: FlowLaw::iso_matching(p).expect("valid"),
            deadband: Some(Deadband { fraction: 0.02 }),
            leakage: Some(Leakage::symmetric(1e-3).expect("valid")),
        },
        heat: Some(HeatTransfer::new(p)),
        friction: Some(friction),
        tube: Some(Tube::new(0.5, 4e-3).expect("valid")),
    }
}

#[test]
fn the_full_plant_steps_without_allocating() {
    let p = Params::default();
    for friction in [Friction::Stribeck(Stribeck::default()), Friction::LuGre(LuGre::default())] {
        let mut plant = FidelityPlant::new(p.clone(), full_fidelity(&p, friction), 5e-5, None).expect("valid");
        plant.set_valve_lag(Some(1.6e-3)).expect("valid");
        plant.set_wall(Some(Wall::new(0.03, 1e5, 100.0).expect("valid")));
        let u = Input { area_a: 4e-6, area_b: -4e-6, f_ext: 1.0 };
        assert_no_alloc("FidelityPlant::step", || plant.step(&u, 50).expect("steps"));
    }
}

#[test]
fn the_full_plant_with_segmented_lines_steps_without_allocating() {
    // Every option on, the tubes as 8-segment lines (fixed-size state, the
    // valve node's bracketed solve): no heap allocation in a step.
    let p = Params::default();
    let mut fid = full_fidelity(&p, Friction::Stribeck(Stribeck::default()));
    fid.tube = Some(Tube::new(0.5, 4e-3).and_then(|t| t.segmented(8)).expect("valid"));
    let mut plant = FidelityPlant::new(p.clone(), fid, 5e-5, None).expect("valid");
    plant.set_valve_lag(Some(1.6e-3)).expect("valid");
    plant.set_wall(Some(Wall::new(0.03, 1e5, 100.0).expect("valid")));
    for u in
        [Input { area_a: 4e-6, area_b: -4e-6, f_ext: 1.0 }, Input { area_a: -p.a_v_max, area_b: p.a_v_max, f_ext: 0.0 }]
    {
        assert_no_alloc("FidelityPlant::step (segmented)", || plant.step(&u, 50).expect("steps"));
    }
}

#[test]
fn simulate_on_the_full_plant_allocates_independently_of_run_length() {
    let p = Params::default();
    let position = ForceDemand::Position {
        outer: PositionController::new(p.clone(), 20.0).expect("valid"),
        x_ref: Reference::sine(0.04, 0.5, 0.0, 0.0).expect("valid"),
    };
    let wall = Wall::new(0.03, 1e5, 2.0 * 0.1 * (1e5_f64 * p.m).sqrt()).expect("valid");
    let valve =
        ValveModel { law: FlowLaw::iso_matching(&p).expect("valid"), deadband: Some(Deadband { fraction: 0.02 }) };
    let ctrl = SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1000.0], Mode::Track)
        .and_then(|c| c.with_valve(valve))
        .expect("valid");
    for (name, wall) in [("free", None), ("wall", Some(wall))] {
        let make = |duration| {
            let mut s = setup(duration, position.clone(), wall);
            s.fidelity = full_fidelity(&p, Friction::Stribeck(Stribeck::default()));
            s.ctrl = ValveController::Independent(ctrl.clone());
            s.valve_tau = Some(1.6e-3);
            s
        };
        let (tr_short, n_short) = count(|| simulate(&make(0.1)).expect("runs"));
        let (tr_long, n_long) = count(|| simulate(&make(1.0)).expect("runs"));
        assert_eq!((tr_short.t_a.len(), tr_long.k_true.len()), (100, 1000));
        assert_eq!(n_short, n_long, "{name}: {n_short} vs {n_long}: the full plant's loop allocates");
    }
}

fn env_spec(kind: pneuctl_core::vecenv::Kind, task: pneuctl_core::vecenv::Task) -> pneuctl_core::vecenv::EnvSpec {
    use pneuctl_core::vecenv::{EnvSpec, Randomize};
    EnvSpec {
        params: Params::default(),
        kind,
        task,
        dt_control: 1e-3,
        substeps: 10,
        // Short episodes: the steps below cross episode ends, so the
        // autoresets (new randomised parameters, wall, sensors) are counted too.
        max_episode_steps: 7,
        sensors: Some(SensorSpec { pressure_noise: 100.0, force_noise: 0.1, delay: true, ..SensorSpec::default() }),
        valve_time_constant: None,
        initial_x: (-0.02, -0.01),
        randomize: Randomize {
            params: vec![("mass".into(), 9.0, 12.0), ("discharge_coeff".into(), 0.6, 0.9)],
            valve_time_constant: Some((1e-3, 2e-3)),
            k_env: None,
        },
        error_scale: 0.01,
        action_cost: 0.01,
        termination_penalty: 10.0,
    }
}

#[test]
fn vector_env_steps_do_not_allocate() {
    use pneuctl_core::vecenv::{Autoreset, DemandSpec, Kind, Randomize, StepBuffers, Target, Task, VecEnv};
    use std::sync::atomic::AtomicBool;
    let p = Params::default();
    let ctrl = SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1000.0], Mode::Track).expect("valid");
    let demand = Kind::Demand(DemandSpec {
        ctrl,
        control_per_step: 4,
        rates: true,
        force: (-200.0, 200.0),
        stiffness: (3e3, 12e3),
        force_rate: 2e3,
        stiffness_rate: 5e4,
    });
    let random = Task::Position(Target::Random { amplitude: 0.03, freq: (0.2, 1.0) });
    let fig4 = Task::Position(Target::Given(Reference::sine(0.04, 0.5, 0.0, 0.0).expect("valid")));
    let contact = Task::Contact { x_wall: 0.0, k_env: 1e5, zeta_env: 0.1, f_c: (20.0, 60.0) };
    for (kind, task) in
        [(Kind::Valves, random.clone()), (Kind::Valves, contact.clone()), (demand.clone(), fig4), (demand, contact)]
    {
        let mut spec = env_spec(kind, task.clone());
        if matches!(task, Task::Contact { .. }) {
            spec.randomize = Randomize { k_env: Some((1e4, 1e6)), ..spec.randomize };
        }
        for mode in [Autoreset::NextStep, Autoreset::SameStep] {
            // 4 environments run serially on this thread (in one lane group on
            // a SIMD path); 64 go through rayon. Every path this CPU has.
            for (n, path) in [4, 64]
                .into_iter()
                .flat_map(|n| SimdPath::ALL.into_iter().filter(|p| p.available()).map(move |p| (n, p)))
            {
                let mut v = VecEnv::new(spec.clone(), n, mode).expect("valid");
                v.set_simd(path).expect("available");
                let d = v.obs_dim();
                let seeds: Vec<Option<u64>> = (0..n as u64).map(Some).collect();
                let mut b = StepBuffers::new(n, d);
                v.reset(&seeds, None, &mut b.obs).expect("seeded");
                let actions: Vec<f64> = (0..2 * n).map(|i| (i as f64 * 0.37).sin()).collect();
                let go = AtomicBool::new(true);
                let mut step = || v.step(&actions, b.out(), &go).expect("runs");
                // Warm-up: rayon's first call from this thread sets up its latch.
                step();
                if n < 32 {
                    // Serial: every environment's step (and autoreset) runs on this thread.
                    for k in 0..20 {
                        let ((), allocs) = count(&mut step);
                        assert_eq!(allocs, 0, "VecEnv::step {mode:?} n={n} {path:?} step {k}: {allocs} allocation(s)");
                    }
                } else {
                    // Through rayon the same per-environment code runs on the workers
                    // (counted above); this thread only hands the job over, and rayon's
                    // job queue grows a block now and then (amortised, not per step).
                    let ((), allocs) = count(|| (0..64).for_each(|_| step()));
                    assert!(allocs <= 4, "VecEnv::step {mode:?} n={n} {path:?}: {allocs} allocations in 64 steps");
                }
            }
        }
    }
}

/// One controller period of the lane kernel of `isa` from `states`, valves
/// either way, walls fixed and moving, lag on half the lanes: no allocation.
#[cfg(target_arch = "x86_64")]
fn kernel_does_not_allocate<const W: usize, I: Kernel<W>>(name: &str, isa: Option<I>) {
    let Some(isa) = isa else { return };
    let p = Params::with(&[("coulomb_friction", 5.0)]).expect("valid");
    let q = Params::with(&[("kappa", 1.3)]).expect("valid");
    let fixed = Wall::new(0.0, 1e5, 100.0).expect("valid wall");
    let moving = fixed.moving(1e-3, 30.0).expect("valid motion");
    let params: [&Params; W] = core::array::from_fn(|i| if i % 3 == 0 { &q } else { &p });
    let walls: [Option<&Wall>; W] = core::array::from_fn(|i| [None, Some(&fixed), Some(&moving)][i % 3]);
    let tau: [Option<f64>; W] = core::array::from_fn(|i| (i % 2 == 0).then_some(1.6e-3));
    let g = Group {
        consts: Consts::new(isa, params),
        walls: Walls::new(isa, walls),
        lags: Lags::new(isa, tau, 1e-4),
        dt: 1e-4,
        substeps: 10,
        tables: Tables::new(&params.map(|p| &*p.flow)),
    };
    let st = states(&p);
    let s0 = |f: fn(&State) -> f64| F::from_fn(isa, |i| f(&st[i % st.len()]));
    let a = p.a_v_max;
    let u = Inputs {
        area_a: F::from_fn(isa, |i| [0.4 * a, -a, 0.0, a][i % 4]),
        area_b: F::from_fn(isa, |i| [-0.3 * a, a, -a, 0.0][i % 4]),
        f_ext: F::splat(isa, 5.0),
        f_env: F::splat(isa, 0.0),
    };
    let mut s = Lanes {
        x: s0(|s| s.x),
        v: s0(|s| s.v),
        p_a: s0(|s| s.p_a),
        p_b: s0(|s| s.p_b),
        area_a: u.area_a,
        area_b: u.area_b,
        mass_a: s0(|s| s.p_a * 0.0),
        mass_b: s0(|s| s.p_b * 0.0),
    };
    let mut steps = 0;
    assert_no_alloc(&format!("lane kernel {name}"), || {
        // without the air mass (a batch's runs) and with it (the vector env's plants)
        let r = (
            isa.period::<false>(&g, &mut s, &u, &Clock::at(steps)),
            isa.period::<true>(&g, &mut s, &u, &Clock::at(steps + 10)),
        );
        steps += 20;
        r
    });
}

#[test]
#[cfg(target_arch = "x86_64")]
fn lane_kernels_do_not_allocate() {
    kernel_does_not_allocate("sse2", Some(Sse2));
    kernel_does_not_allocate("sse2 x2", Sse2x2::new());
    kernel_does_not_allocate("avx2", Avx2::new());
    kernel_does_not_allocate("avx2 x2", Avx2x2::new());
    kernel_does_not_allocate("avx512", Avx512::new());
    kernel_does_not_allocate("avx512 x2", Avx512x2::new());
}

/// A recorder with room for every sample, made before the run: recording
/// allocates nothing.
struct Rows {
    x: Vec<f64>,
    n: usize,
}

impl Record for Rows {
    fn record(&mut self, rows: &[Row]) {
        for r in rows {
            if let Some(x) = self.x.get_mut(self.n) {
                *x = r.x;
            }
            self.n += 1;
        }
    }
    fn restart(&mut self) {
        self.n = 0;
    }
    fn finish(&mut self, end: pneuctl_core::Result<State>) -> pneuctl_core::Result<()> {
        end.map(|_| ())
    }
}

#[test]
fn batches_in_lanes_allocate_independently_of_run_length() {
    // 21 runs (groups of 4, 8, 16 and a partial one), on this thread so the
    // counter sees every allocation: each run's setup and the groups'
    // tables allocate, once per call; the loops must not.
    let p = Params::default();
    let wall = Wall::new(0.0, 1e6, 2.0 * 0.1 * (1e6_f64 * p.m).sqrt()).expect("valid");
    let sensors = SensorSpec { pressure_noise: 300.0, force_noise: 0.2, delay: true, seed: 3, ..SensorSpec::default() };
    let make = |duration: f64| -> Vec<Setup> {
        (0..21)
            .map(|i| {
                let demand = ForceDemand::Contact(
                    ContactLaw::new(Reference::constant(50.0).expect("valid"), 1000.0, 0.5, 0.05).expect("valid"),
                );
                let mut s =
                    setup(duration, demand, Some(if i % 2 == 0 { wall } else { wall.moving(1e-4, 20.0).expect("ok") }));
                s.sensors = (i % 3 != 0).then_some(sensors);
                s.valve_tau = (i % 2 == 1).then_some(1.6e-3);
                s.initial = Some(State::new(-0.04 + 0.001 * f64::from(i), 0.0, 3e5, 3e5));
                s
            })
            .collect()
    };
    let (short, long) = (make(0.1), make(2.0));
    let go = std::sync::atomic::AtomicBool::new(true);
    for path in SimdPath::ALL.into_iter().filter(|p| p.available()) {
        let mut counts = [0; 2];
        for (n, setups) in counts.iter_mut().zip([&short, &long]) {
            let mut recs: Vec<Rows> = setups.iter().map(|_| Rows { x: vec![0.0; 2000], n: 0 }).collect();
            let (done, made) = count(|| simulate_batch_here(setups, &mut recs, &go, path).expect("a valid batch"));
            assert!(done.iter().all(Result::is_ok), "{}: {done:?}", path.name());
            assert!(recs.iter().all(|r| r.n == setups[0].recorded((setups[0].duration / 1e-3).round() as usize)));
            *n = made;
        }
        assert_eq!(
            counts[0],
            counts[1],
            "{}: a batch's allocations depend on run length ({} for 100 samples, {} for 2000): the loop allocates",
            path.name(),
            counts[0],
            counts[1]
        );
    }
}
