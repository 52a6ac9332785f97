//! Batches in SIMD lanes are bitwise the runs alone: every dispatch path
//! this CPU has, forced, against `simulate` of each run (the scalar loop),
//! over random parameters, states, walls (fixed and moving), sensors with
//! noise and delay, valve lag, Coulomb friction, loads, every inner
//! controller and mode and every force demand, with batch sizes that are
//! not multiples of the lanes; and runs that cannot go in lanes, runs that
//! fail, batches of mixed clocks and interrupted batches.

use std::sync::atomic::AtomicBool;

use pneuctl_core::batch::simulate_batch_into_with;
use pneuctl_core::model::State;
use pneuctl_core::plant::Wall;
use pneuctl_core::reference::{Reference, Spline};
use pneuctl_core::sim::{simulate, ForceDemand, Setup, Trace, ValveController};
use pneuctl_core::{
    ContactLaw, CoreError, FourWayController, ImpedanceLaw, Mode, Params, PositionController, SensorSpec, SimdPath,
    SlidingModeController,
};

/// xorshift64*: reproducible draws without a dependency.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn pick(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n - 1)
    }
    fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

/// The channels of a trace as bits (NaN == NaN where the runs agree).
fn bits(tr: &Trace) -> Vec<Vec<u64>> {
    let f = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let b = |v: &[bool]| v.iter().map(|&x| u64::from(x)).collect::<Vec<_>>();
    vec![
        f(&tr.t),
        f(&tr.x),
        f(&tr.v),
        f(&tr.p_a),
        f(&tr.p_b),
        f(&tr.x_d),
        f(&tr.f),
        f(&tr.f_d),
        f(&tr.k),
        f(&tr.k_d),
        f(&tr.k_min),
        f(&tr.k_max),
        f(&tr.area_a),
        f(&tr.area_b),
        f(&tr.mdot_a),
        f(&tr.mdot_b),
        f(&tr.f_env),
        f(&tr.x_meas),
        f(&tr.v_meas),
        f(&tr.f_meas),
        f(&tr.f_env_peak),
        f(&tr.contact_losses),
        b(&tr.saturated),
        b(&tr.infeasible),
        f(&tr.final_state.to_array()),
    ]
}

/// A run's result as something comparable bitwise: its trace's bits, or
/// its error's text.
fn outcome(r: &Result<Trace, CoreError>) -> Result<Vec<Vec<u64>>, String> {
    r.as_ref().map(bits).map_err(ToString::to_string)
}

/// A random run of `duration` s: random plant (mass, damping, kappa,
/// polytropic n, Coulomb friction, supply), start, inner controller and
/// mode, force demand, references, load, wall, sensors and valve lag.
fn random_setup(r: &mut Rng, duration: f64) -> Setup {
    let mut v = *Params::default().values();
    v.m = r.range(5.0, 15.0);
    v.b = r.range(5.0, 30.0);
    v.p_s = r.range(5.0e5, 7.0e5);
    if r.chance(0.5) {
        v.k = r.range(1.3, 1.67);
        v.n = r.range(1.0, v.k);
    }
    if r.chance(0.25) {
        v.f_coulomb = r.range(0.5, 8.0);
    }
    let plant = Params::new(v).expect("valid");
    // The controller's model is the plant's, or the defaults (a mismatch).
    let model = if r.chance(0.5) { plant.clone() } else { Params::default() };
    let mut s0 = State::rest(&plant);
    s0.x = r.range(-0.04, 0.04);
    s0.p_a = r.range(1.5e5, 5.0e5);
    s0.p_b = r.range(1.5e5, 5.0e5);
    let mode = [Mode::Track, Mode::MinStiffness, Mode::MaxStiffness][r.pick(3)];
    let ctrl = if r.chance(0.75) {
        let kappa = [r.range(2e3, 8e3), r.range(2e5, 8e5)];
        ValveController::Independent(
            SlidingModeController::new(model.clone(), kappa, [10.0, 1000.0], mode).expect("valid"),
        )
    } else {
        ValveController::FourWay(FourWayController::new(model.clone(), r.range(2e3, 8e3), 10.0).expect("valid"))
    };
    let x_w = r.range(-0.01, 0.03);
    let demand = match r.pick(5) {
        0 => ForceDemand::Position {
            outer: PositionController::new(model.clone(), r.range(10.0, 30.0)).expect("valid"),
            x_ref: Reference::sine(r.range(0.01, 0.04), r.range(0.3, 3.0), 0.0, 0.0).expect("valid"),
        },
        1 => ForceDemand::Direct {
            f_ref: Reference::sine(r.range(5.0, 40.0), 1.0, r.range(-10.0, 30.0), 0.3).expect("valid"),
        },
        2 => ForceDemand::Contact(
            ContactLaw::new(
                Reference::constant(r.range(20.0, 60.0)).expect("valid"),
                r.range(200.0, 1200.0),
                1.0,
                0.02,
            )
            .expect("valid")
            .with_feedback(r.range(0.0, 0.5), r.range(0.0, 30.0), r.chance(0.5))
            .expect("valid"),
        ),
        3 => ForceDemand::Contact(
            ContactLaw::new(Reference::constant(30.0).expect("valid"), 800.0, 0.0, 0.05).expect("valid"),
        ),
        _ => {
            let x0 =
                Reference::Samples(Spline::new(vec![0.0, duration], vec![x_w - 0.02, x_w + 0.004]).expect("valid"));
            let law = ImpedanceLaw::new(model, x0, r.range(3e3, 8e3), r.range(100.0, 500.0), r.range(0.0, 1.0), 40.0)
                .expect("valid");
            ForceDemand::Impedance(if r.chance(0.5) { law.with_release(1.0, 0.02).expect("valid") } else { law })
        }
    };
    let wall = r.chance(0.6).then(|| {
        let k_env = 10f64.powf(r.range(4.0, 6.5));
        let w = Wall::new(x_w, k_env, 0.2 * (k_env * plant.m).sqrt()).expect("valid");
        if r.chance(0.4) {
            w.moving(r.range(1e-5, 1e-3), r.range(2.0, 40.0)).expect("valid")
        } else {
            w
        }
    });
    let sensors = r.chance(0.5).then(|| SensorSpec {
        pressure_noise: r.range(0.0, 500.0),
        pressure_resolution: if r.chance(0.5) { 10.0 } else { 0.0 },
        force_noise: r.range(0.0, 1.0),
        delay: r.chance(0.5),
        seed: r.0,
        ..SensorSpec::default()
    });
    Setup {
        plant,
        initial: Some(s0),
        ctrl,
        demand,
        k_ref: Reference::sine(r.range(1e3, 3e3), 0.5, r.range(5e3, 9e3), 0.0).expect("valid"),
        f_ext: r.chance(0.3).then(|| Reference::constant(r.range(-20.0, 20.0)).expect("valid")),
        wall,
        sensors,
        valve_tau: r.chance(0.5).then(|| r.range(2e-4, 3e-3)),
        dt_control: 1e-3,
        substeps: 10,
        duration,
        record_every: 1,
        fidelity: pneuctl_core::fidelity::Fidelity::default(),
    }
}

/// The batch's outcomes on `path`, one per run.
fn batch(setups: &[Setup], path: SimdPath, threads: usize) -> Vec<Result<Vec<Vec<u64>>, String>> {
    let mut out: Vec<Option<Trace>> = vec![None; setups.len()];
    let go = AtomicBool::new(true);
    let done = simulate_batch_into_with(
        setups,
        &mut out,
        Some(threads),
        |tr, o| {
            *o = Some(tr);
            Ok(())
        },
        &go,
        path,
    )
    .expect("a valid batch");
    done.into_iter().zip(out).map(|(d, o)| outcome(&d.map(|()| o.expect("a trace")))).collect()
}

/// Every path this CPU has gives every run of `setups` what it gives alone.
fn assert_paths_equal_alone(setups: &[Setup], what: &str) {
    let alone: Vec<_> = setups.iter().map(|s| outcome(&simulate(s))).collect();
    for path in SimdPath::ALL.into_iter().filter(|p| p.available()) {
        for threads in [1, 2] {
            let got = batch(setups, path, threads);
            for (i, (a, b)) in alone.iter().zip(&got).enumerate() {
                assert!(a == b, "{what}: run {i} on {} ({threads} threads) differs from the run alone", path.name());
            }
        }
    }
}

#[test]
fn random_batches_in_lanes_are_the_runs_alone() {
    let mut r = Rng(0x9e37_79b9_7f4a_7c15);
    // 37 runs: no lane count (4, 8, 16 per group) divides it.
    let setups: Vec<Setup> = (0..37).map(|_| random_setup(&mut r, 0.25)).collect();
    assert!(setups.iter().any(|s| s.wall.is_some_and(|w| w.amplitude > 0.0)), "a moving wall");
    assert!(setups.iter().any(|s| s.sensors.is_some() && s.valve_tau.is_some()), "sensors with valve lag");
    assert_paths_equal_alone(&setups, "random batch");
}

#[test]
fn every_controller_and_law_on_a_wall_is_its_run_alone() {
    let mut r = Rng(7);
    let mut setups = Vec::new();
    for i in 0..21 {
        let mut s = random_setup(&mut r, 0.3);
        let p = s.plant.clone();
        s.ctrl = match i % 4 {
            0 => ValveController::Independent(
                SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1e3], Mode::Track).expect("ok"),
            ),
            1 => ValveController::Independent(
                SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1e3], Mode::MinStiffness).expect("ok"),
            ),
            2 => ValveController::Independent(
                SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1e3], Mode::MaxStiffness).expect("ok"),
            ),
            _ => ValveController::FourWay(FourWayController::new(p.clone(), 5e3, 10.0).expect("ok")),
        };
        s.demand = match i % 3 {
            0 => ForceDemand::Contact(
                ContactLaw::new(Reference::constant(50.0).expect("ok"), 987.0, 1.0, 0.05)
                    .expect("ok")
                    .with_feedback(0.5, 30.0, false)
                    .expect("ok"),
            ),
            1 => ForceDemand::Contact(
                ContactLaw::new(Reference::constant(40.0).expect("ok"), 700.0, 1.0, 0.05).expect("ok"),
            ),
            _ => ForceDemand::Impedance(
                ImpedanceLaw::new(
                    p.clone(),
                    Reference::linear(vec![0.0, 0.3], vec![-0.02, 0.01]).expect("ok"),
                    6e3,
                    500.0,
                    1.0,
                    50.0,
                )
                .expect("ok")
                .with_release(1.0, 0.02)
                .expect("ok"),
            ),
        };
        let w = Wall::new(0.0, 1e5 * (1.0 + f64::from(i)), 300.0).expect("ok");
        s.wall = Some(if i % 2 == 0 { w.moving(2e-5 * f64::from(i), 15.0).expect("ok") } else { w });
        s.initial = Some(State::new(-0.02, 0.0, 3e5, 2.8e5));
        s.substeps = 20;
        setups.push(s);
    }
    assert_paths_equal_alone(&setups, "controllers on walls");
}

#[test]
fn runs_lanes_cannot_take_fall_back_and_mixed_clocks_group_apart() {
    let mut r = Rng(11);
    let mut setups: Vec<Setup> = (0..30).map(|_| random_setup(&mut r, 0.2)).collect();
    // kappa far above any gas's: no tabulated flow, the scalar path runs these
    for s in setups.iter_mut().step_by(7) {
        let mut v = *s.plant.values();
        v.k = 8.0;
        s.plant = Params::new(v).expect("valid");
        assert!(!s.plant.flow.is_tabulated());
    }
    // other clocks: other durations, controller periods and sample thinning
    for (i, s) in setups.iter_mut().enumerate().skip(1).step_by(3) {
        s.duration = 0.1 + 0.05 * (i % 2) as f64;
        s.record_every = 1 + i % 3;
        if i % 4 == 0 {
            s.dt_control = 2e-3;
            s.substeps = 15;
        }
    }
    assert_paths_equal_alone(&setups, "fallbacks and mixed clocks");
}

#[test]
fn failing_runs_fail_as_alone_and_do_not_disturb_their_lanes() {
    let mut r = Rng(3);
    let mut setups: Vec<Setup> = (0..19).map(|_| random_setup(&mut r, 0.2)).collect();
    // a plant step far too long for the stiff end stops: the plant diverges
    for s in setups.iter_mut().step_by(4) {
        s.substeps = 1;
        s.dt_control = 2e-2;
        s.duration = 0.2;
    }
    // a load no end stop holds
    setups[5].f_ext = Some(Reference::constant(1e8).expect("valid"));
    // stiff end stops met with a long plant step
    let mut v = *setups[6].plant.values();
    v.k_stop = 1e12;
    setups[6].plant = Params::new(v).expect("valid");
    setups[6].initial = Some(State::new(0.05, 0.0, 6e5, 1.2e5));
    setups[6].f_ext = Some(Reference::constant(-500.0).expect("valid"));
    let alone: Vec<_> = setups.iter().map(|s| outcome(&simulate(s))).collect();
    let errors: Vec<&String> = alone.iter().filter_map(|o| o.as_ref().err()).collect();
    assert!(errors.len() >= 3 && alone.len() - errors.len() >= 10, "{errors:?}");
    assert!(errors.iter().any(|e| e.contains("substeps")), "{errors:?}");
    assert_paths_equal_alone(&setups, "failing runs");
}

#[test]
fn a_cleared_flag_interrupts_every_path() {
    let mut r = Rng(5);
    let setups: Vec<Setup> = (0..20).map(|_| random_setup(&mut r, 0.2)).collect();
    for path in SimdPath::ALL.into_iter().filter(|p| p.available()) {
        let mut out: Vec<Option<Trace>> = vec![None; setups.len()];
        let stop = AtomicBool::new(false);
        let done = simulate_batch_into_with(&setups, &mut out, Some(2), |_, _| Ok(()), &stop, path).expect("valid");
        assert!(done.iter().all(|d| matches!(d, Err(CoreError::Interrupted))), "{}", path.name());
    }
}

#[test]
fn paths_are_named_and_checked() {
    for p in SimdPath::ALL {
        assert_eq!(SimdPath::parse(p.name()).expect("a name"), p);
        assert!(p.group() >= p.lanes());
    }
    assert!(SimdPath::Scalar.available() && SimdPath::Sse2.available());
    assert!(SimdPath::parse("auto").expect("auto").available());
    assert!(SimdPath::parse("neon").is_err());
    assert_eq!(SimdPath::best(), SimdPath::ALL.into_iter().rev().find(|p| p.available()).expect("scalar at least"));
    for p in SimdPath::ALL.into_iter().filter(|p| !p.available()) {
        assert!(p.checked().is_err(), "{}", p.name());
    }
}
