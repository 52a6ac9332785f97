//! Closed-loop simulation, entirely in Rust: the controller samples at its
//! own period `dt_control`, its valve command is held (zero-order hold) over
//! `substeps` RK4 steps of the plant. Nothing allocates inside the loop: the
//! trace is sized before it starts.
//!
//! Three files: `setup` holds what one run needs ([`Setup`]), `trace` what
//! it records ([`Trace`], one [`Row`] per sample, handed to a [`Record`]),
//! `run` the loop itself; batches of runs are [`crate::batch`]'s.

mod run;
mod setup;
mod trace;

pub(crate) use run::{run, samples_per_poll, Controls};
pub use run::{simulate, simulate_polled};
pub use setup::{Setup, DT_CONTROL_MIN, MAX_SAMPLES, MAX_SUBSTEPS, MAX_THREADS};
pub(crate) use trace::Rows;
pub use trace::{Record, Row, Trace, MAX_RECORDED};

use serde::{Deserialize, Serialize};

use crate::control::{ContactLaw, FourWayController, ImpedanceLaw, PositionController, SlidingModeController};
use crate::reference::Reference;

/// The inner (valve-level) controller.
// One value per run, never moved in the loop: boxing the large variant buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ValveController {
    /// The proposed MIMO force/stiffness controller, two 3-way valves.
    Independent(SlidingModeController),
    /// The baseline's single-DOF force loop on a 4-way valve.
    FourWay(FourWayController),
}

/// Where the force demand F_d comes from.
// One value per run, never moved in the loop: boxing the large variant buys nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ForceDemand {
    /// The outer PD position loop of Sec. VII tracking `x_ref`.
    Position {
        /// the loop
        outer: PositionController,
        /// position reference, m
        x_ref: Reference,
    },
    /// A force reference given directly (force control), N.
    Direct {
        /// force reference, N
        f_ref: Reference,
    },
    /// The proposed controller's contact law: exogenous F_c plus passive damping.
    Contact(ContactLaw),
    /// The baseline's impedance law with explicit force feedback.
    Impedance(ImpedanceLaw),
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicBool;

    use super::*;
    use crate::batch::*;
    use crate::control::Mode;
    use crate::error::CoreError;
    use crate::fidelity::{ExtState, Fidelity, FidelityPlant};
    use crate::lanes::SimdPath;
    use crate::model::State;
    use crate::params::Params;
    use crate::plant::Wall;

    fn fig4(initial_x: f64) -> Setup {
        let p = Params::default();
        let mut s0 = State::rest(&p);
        s0.x = initial_x;
        Setup {
            plant: p.clone(),
            initial: Some(s0),
            ctrl: ValveController::Independent(
                SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1e3], Mode::Track).unwrap(),
            ),
            demand: ForceDemand::Position {
                outer: PositionController::new(p, 20.0).unwrap(),
                x_ref: Reference::sine(0.04, 0.5, 0.0, 0.0).unwrap(),
            },
            k_ref: Reference::sine(3000.0, 0.5, 8000.0, 0.0).unwrap(),
            f_ext: None,
            wall: None,
            sensors: None,
            valve_tau: None,
            dt_control: 1e-3,
            substeps: 10,
            duration: 0.5,
            record_every: 1,
            fidelity: Fidelity::default(),
        }
    }

    #[test]
    fn batch_is_bitwise_the_single_runs() {
        let setups: Vec<Setup> = (0..5).map(|i| fig4(-0.02 + 0.01 * f64::from(i))).collect();
        for threads in [None, Some(1), Some(2)] {
            let batch = simulate_batch(&setups, threads).unwrap();
            for (s, b) in setups.iter().zip(batch) {
                assert_eq!(simulate(s).unwrap(), b.unwrap());
            }
        }
        assert!(simulate_batch(&setups, Some(0)).is_err());
    }

    #[test]
    fn batch_into_hands_each_run_its_own_sink() {
        let setups: Vec<Setup> = (0..7).map(|i| fig4(-0.03 + 0.01 * f64::from(i))).collect();
        let mut finals = vec![[0.0; 4]; setups.len()];
        let go = AtomicBool::new(true);
        let done = simulate_batch_into(
            &setups,
            &mut finals,
            Some(2),
            |tr, out| {
                *out = tr.final_state.to_array();
                Ok(())
            },
            &go,
        )
        .unwrap();
        assert!(done.iter().all(Result::is_ok));
        for (s, f) in setups.iter().zip(&finals) {
            assert_eq!(simulate(s).unwrap().final_state.to_array(), *f);
        }
        // A sink's error is that run's result; a sink count that does not match is refused.
        let go = AtomicBool::new(true);
        let failed =
            simulate_batch_into(&setups, &mut finals, None, |_, _| Err(CoreError::arg("sink", 1.0, "ok")), &go);
        assert!(failed.unwrap().iter().all(Result::is_err));
        assert!(simulate_batch_into(&setups, &mut finals[..3], None, |_, _| Ok(()), &go).is_err());
        // A cleared flag stops every run.
        let stop = AtomicBool::new(false);
        let stopped = simulate_batch_into(&setups, &mut finals, Some(2), |_, _| Ok(()), &stop).unwrap();
        assert!(stopped.iter().all(|r| matches!(r, Err(CoreError::Interrupted))));
    }

    #[test]
    fn record_every_keeps_a_subset_and_the_same_final_state() {
        let full = simulate(&fig4(0.0)).unwrap();
        let mut s = fig4(0.0);
        s.record_every = 7;
        let part = simulate(&s).unwrap();
        assert_eq!(part.len(), full.len().div_ceil(7));
        assert_eq!(part.x[3], full.x[21]);
        assert_eq!(part.final_state, full.final_state);
        s.record_every = 0;
        let none = simulate(&s).unwrap();
        assert!(none.is_empty());
        assert_eq!(none.final_state, full.final_state);
    }

    #[test]
    fn fig4_tracks_with_matched_model() {
        let mut s = fig4(0.0);
        s.duration = 3.0;
        let tr = simulate(&s).unwrap();
        let sel: Vec<usize> = (0..tr.len()).filter(|&i| tr.t[i] >= 1.0).collect();
        let rms = |f: &dyn Fn(usize) -> f64| (sel.iter().map(|&i| f(i).powi(2)).sum::<f64>() / sel.len() as f64).sqrt();
        assert!(rms(&|i| tr.x[i] - tr.x_d[i]) < 0.5e-3);
        assert!(rms(&|i| tr.f[i] - tr.f_d[i]) < 2.0);
        assert!(rms(&|i| tr.k[i] - tr.k_d[i]) < 0.03 * 8000.0);
    }

    #[test]
    fn the_loop_on_the_full_plant_with_every_option_off_is_the_default_loop_bitwise() {
        use super::run::run_on;
        use crate::control::ContactLaw;
        use crate::sensors::SensorSpec;
        // Position control, and contact on a moving wall through sensors with a valve lag.
        let mut contact = fig4(-0.04);
        contact.demand =
            ForceDemand::Contact(ContactLaw::new(Reference::constant(50.0).unwrap(), 900.0, 0.9, 0.05).unwrap());
        contact.wall = Some(Wall::new(0.0, 1e6, 650.0).unwrap().moving(5e-4, 4.0).unwrap());
        contact.sensors =
            Some(SensorSpec { pressure_noise: 200.0, force_noise: 0.2, delay: true, seed: 5, ..SensorSpec::default() });
        contact.valve_tau = Some(1.6e-3);
        contact.substeps = 20;
        for setup in [fig4(0.01), contact] {
            let want = simulate(&setup).unwrap();
            let n = setup.check().unwrap();
            let dt = setup.dt_control / setup.substeps as f64;
            let mut plant = FidelityPlant::new(
                setup.plant.clone(),
                Fidelity::default(),
                dt,
                setup.initial.map(|s| ExtState::from_state(&setup.plant, &s)),
            )
            .unwrap();
            plant.set_wall(setup.wall);
            plant.set_valve_lag(setup.valve_tau).unwrap();
            let mut got = Trace::with_capacity(setup.recorded(n), true);
            let end = run_on(&setup, n, plant, &mut || true, &mut got);
            got.finish(end).unwrap();
            assert_eq!(got.k_true, got.k, "K_true is Eq. (18) with every option off");
            assert_eq!(got.t_a.len(), got.len());
            let bare = Trace { t_a: vec![], t_b: vec![], z: vec![], k_true: vec![], ..got };
            // Debug prints every f64 exactly (shortest round-trip form) and NaN as NaN
            // (x_d is NaN under a contact law, and NaN != NaN).
            assert!(format!("{bare:?}") == format!("{want:?}"), "the traces differ");
        }
    }

    #[test]
    fn a_fidelity_run_records_temperatures_and_the_true_stiffness() {
        let mut s = fig4(0.0);
        s.fidelity = Fidelity::full(&s.plant).unwrap();
        let tr = simulate(&s).unwrap();
        assert_eq!((tr.t_a.len(), tr.t_b.len(), tr.z.len(), tr.k_true.len()), (500, 500, 500, 500));
        assert!(tr.t_a.iter().chain(&tr.t_b).any(|&t| (t - s.plant.t).abs() > 0.5), "the air heats and cools");
        // K_true is the adiabatic stiffness with the tube volume: neither Eq. (18) nor k times it
        let ratio = tr.k_true[400] / tr.k[400];
        assert!(ratio > 1.0 && ratio < s.plant.k, "{ratio}");
        assert!(tr.z.iter().all(|&z| z == 0.0), "no LuGre here");
        // the default run records none of it
        let plain = simulate(&fig4(0.0)).unwrap();
        assert!(plain.t_a.is_empty() && plain.k_true.is_empty());
        // a bad option is refused before the run, naming it
        s.fidelity.tube =
            Some(crate::fidelity::Tube { length: -1.0, ..crate::fidelity::Tube::new(1.0, 4e-3).unwrap() });
        let e = simulate(&s).unwrap_err().to_string();
        assert!(e.contains("tube.length"), "{e}");
    }

    #[test]
    fn the_controller_inverts_its_own_valve_model() {
        use crate::fidelity::{Deadband, FlowLaw, ValveModel};
        let p = Params::default();
        let st = State::new(0.01, 0.05, 3.5e5, 3.2e5);
        let iso = FlowLaw::Iso6358(crate::fidelity::Iso6358::new(2.0e-8, 0.3, 0.5).unwrap());
        let valve = ValveModel { law: iso, deadband: Some(Deadband { fraction: 0.05 }) };
        let mut c = SlidingModeController::new(p.clone(), [100.0, 100.0], [10.0, 1e3], Mode::Track)
            .unwrap()
            .with_valve(valve)
            .unwrap();
        let k = crate::model::stiffness(&p, &st);
        let f = crate::model::force(&p, &st);
        let area = c.step(&st, f + 1.0, 30.0, k + 50.0, 0.0).unwrap();
        let d = *c.last();
        // the flow the ISO port gives through the area the command opens is the allocated flow
        for j in 0..2 {
            let p_c = [st.p_a, st.p_b][j];
            let opened = valve.effective(area[j], p.a_v_max);
            let q = valve.gains(&p, p_c).flow(opened);
            assert!((q - d.mdot[j]).abs() <= 1e-12 * d.mdot[j].abs(), "chamber {j}: {q} vs {}", d.mdot[j]);
        }
        // and with the default model it is the paper's controller, bitwise
        let mut plain = SlidingModeController::new(p.clone(), [100.0, 100.0], [10.0, 1e3], Mode::Track).unwrap();
        let mut same = plain.clone().with_valve(ValveModel::default()).unwrap();
        assert_eq!(plain.step(&st, f, 0.0, k, 0.0).unwrap(), same.step(&st, f, 0.0, k, 0.0).unwrap());
        assert!(c.clone().with_valve(ValveModel { law: iso, deadband: Some(Deadband { fraction: 1.0 }) }).is_err());
    }

    #[test]
    fn a_batch_mixing_fidelity_runs_with_default_ones_is_each_run_alone_on_every_path() {
        // The default runs go in lanes, the fidelity runs alone on their own plant.
        let setups: Vec<Setup> = (0..11)
            .map(|i| {
                let mut s = fig4(-0.02 + 0.004 * f64::from(i));
                s.duration = 0.1;
                if i % 4 == 1 {
                    s.fidelity = Fidelity::full(&s.plant).unwrap();
                }
                s
            })
            .collect();
        let go = AtomicBool::new(true);
        for path in SimdPath::ALL.into_iter().filter(|p| p.available()) {
            let mut out: Vec<Option<Trace>> = vec![None; setups.len()];
            let done = simulate_batch_into_with(
                &setups,
                &mut out,
                Some(2),
                |tr, slot| {
                    *slot = Some(tr);
                    Ok(())
                },
                &go,
                path,
            )
            .unwrap();
            assert!(done.iter().all(Result::is_ok), "{}", path.name());
            for (s, tr) in setups.iter().zip(out) {
                let (want, got) = (simulate(s).unwrap(), tr.unwrap());
                assert_eq!(got.k_true.len(), if s.fidelity.is_off() { 0 } else { got.len() });
                assert!(format!("{got:?}") == format!("{want:?}"), "{}: a run differs from itself alone", path.name());
            }
        }
    }
}
