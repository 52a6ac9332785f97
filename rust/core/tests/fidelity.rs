//! The fidelity options (`pneuctl_core::fidelity`) against their published
//! formulas, their limits, the default plant, and the balances of mass and
//! energy; that a full-plant step allocates nothing is tests/no_alloc.rs's.
//! Measured figures are printed (`cargo test --test fidelity --
//! --nocapture`) and bounded by the assertions.

use pneuctl_core::fidelity::extended::{self, chamber_masses, chamber_volumes, internal_energies, rk4_step};
use pneuctl_core::fidelity::iso6358::{Iso6358, LAMINAR_WIDTH, RHO0_ANR, T0_ANR};
use pneuctl_core::fidelity::line::{self, Line, LineState};
use pneuctl_core::fidelity::thermal::{self, Process};
use pneuctl_core::fidelity::tube::{solve_node, Tube, MAX_SEGMENTS};
use pneuctl_core::fidelity::valve::{port_gains, Deadband, FlowLaw, Leakage, Valve};
use pneuctl_core::fidelity::{ExtState, Fidelity, FidelityPlant, Friction, HeatTransfer, LuGre, Stribeck};
use pneuctl_core::model::{mass_flow, stiffness, valve_flow, PortGains, State};
use pneuctl_core::plant::{derivative, Input, Plant, Wall};
use pneuctl_core::{snapshot, Params};

// ------------------------------------------------------------------ helpers

fn rel(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / a.abs().max(b.abs())
    }
}

/// Every option on, at values that exercise them.
fn everything(p: &Params) -> Fidelity {
    Fidelity {
        valve: Valve {
            law: FlowLaw::iso_matching(p).unwrap(),
            deadband: Some(Deadband { fraction: 0.05 }),
            leakage: Some(Leakage::symmetric(2e-3).unwrap()),
        },
        heat: Some(HeatTransfer::new(p)),
        friction: Some(Friction::LuGre(LuGre {
            f_c: 20.0,
            f_s: 30.0,
            sigma0: 1e5,
            sigma1: 300.0,
            sigma2: 13.1,
            v_s: 5e-3,
        })),
        tube: Some(Tube::new(0.5, 4e-3).unwrap()),
    }
}

// ------------------------------------------------------------------ ISO 6358

/// ISO 6358-1:2013 as written, no shortcuts.
fn iso_reference(c: f64, b: f64, m: f64, p1: f64, t1: f64, p2: f64) -> f64 {
    let r = p2 / p1;
    let base = c * RHO0_ANR * p1 * (T0_ANR / t1).sqrt();
    if r <= b {
        base
    } else {
        base * (1.0 - ((r - b) / (1.0 - b)).powi(2)).powf(m)
    }
}

#[test]
fn iso6358_matches_the_published_law_at_its_own_points() {
    // A valve of C = 2 dm^3/(s bar), b = 0.3, at a 20 degC and a 60 degC upstream.
    let (c, b) = (2.0e-8, 0.3);
    for m in [0.5, 0.45, 0.6] {
        let v = Iso6358::new(c, b, m).unwrap();
        for t1 in [293.15, 333.15] {
            // choked: r = 0.2, 0.3 (= b)
            for r in [0.2, 0.3, 0.5, 0.8, 0.95, 0.999] {
                let (p1, p2) = (6e5, 6e5 * r);
                let want = iso_reference(c, b, m, p1, t1, p2);
                assert!(rel(v.flow_forward(p1, t1, p2), want) < 1e-14, "m {m} T {t1} r {r}");
                // reverse flow: the higher pressure is upstream, with its temperature
                assert_eq!(v.mass_flow(p2, 300.0, p1, t1), -v.mass_flow(p1, t1, p2, 300.0));
            }
        }
    }
    let v = Iso6358::new(c, b, 0.5).unwrap();
    // Choked at 6 bar: C rho0 p1 = 2e-8 * 1.185 * 6e5 = 14.22 g/s.
    assert!((v.flow_forward(6e5, T0_ANR, 1e5) - 0.014_22).abs() < 1e-12);
    // continuity at r = b and zero at r = 1
    let below = v.flow_forward(6e5, T0_ANR, 6e5 * b * (1.0 - 1e-12));
    let above = v.flow_forward(6e5, T0_ANR, 6e5 * b * (1.0 + 1e-12));
    assert!(rel(below, above) < 1e-9);
    assert_eq!(v.mass_flow(4e5, 293.0, 4e5, 350.0), 0.0);
    assert!(v.flow_forward(4e5, 293.0, 4e5 * (1.0 - 1e-12)) < 1e-5 * v.flow_forward(4e5, 293.0, 1e5));
}

#[test]
fn laminar_region_is_linear_at_ratio_one_and_smooth_at_its_edge() {
    // Next to r = 1 both laws of the fidelity valve are linear in the drop,
    // joining the law at r = 1 - δ in value and slope (iso6358's module docs).
    let p = Params::default();
    let r_l = 1.0 - LAMINAR_WIDTH;
    let laws = [
        ("iso b 0.3 m 0.5", FlowLaw::Iso6358(Iso6358::new(2e-8, 0.3, 0.5).unwrap())),
        ("iso b 0.2 m 1.0", FlowLaw::Iso6358(Iso6358::new(2e-8, 0.2, 1.0).unwrap())),
        ("iso b 0.9995", FlowLaw::Iso6358(Iso6358::new(2e-8, 0.9995, 0.5).unwrap())),
        ("Eq. (4)", FlowLaw::Isentropic),
    ];
    for (name, law) in laws {
        for (p_src, supply) in [(p.p_s, true), (p.p_atm, false)] {
            // gain into a chamber at p_c below the source (inflow), as a function of r = p_c/p_src
            let g = |r: f64| {
                let gains = port_gains(&p, &law, r * p_src, p.t, p.t);
                if supply {
                    gains.g_s
                } else {
                    gains.g_e
                }
            };
            let h = 1e-7;
            // value and slope continuous at the edge (one-sided differences each side)
            let (below, above) = (g(r_l - 1e-12), g(r_l + 1e-12));
            // (2e-12 in r moves g by up to σ/δ 2e-12 = 2e-9 of itself)
            assert!(rel(below, above) < 1e-8, "{name}: value {below} vs {above}");
            let slope_out = (g(r_l) - g(r_l - h)) / h;
            let slope_in = (g(r_l + h) - g(r_l)) / h;
            assert!(rel(slope_out, slope_in) < 1e-3, "{name}: slope {slope_out} vs {slope_in}");
            // linear at r -> 1: g(1 - e)/e is finite and the same for small e, both directions
            let k1 = g(1.0 - 1e-6) / 1e-6;
            let k2 = g(1.0 - 1e-8) / 1e-8;
            assert!(k1.is_finite() && k1 > 0.0 && rel(k1, k2) < 1e-4, "{name}: {k1} {k2}");
            let out = |e: f64| {
                let gains = port_gains(&p, &law, p_src * (1.0 + e), p.t, p.t);
                if supply {
                    gains.g_s
                } else {
                    gains.g_e
                }
            };
            assert!(rel(-out(1e-8) / 1e-8, k2) < 1e-4, "{name}: reverse slope");
            assert_eq!(g(1.0), 0.0);
            // monotone across the region
            let mut last = 0.0;
            for i in (0..=2000).rev() {
                let v = g(r_l + (1.0 - r_l) * f64::from(i) / 2000.0);
                assert!(v >= last, "{name}: not monotone at {i}");
                last = v;
            }
        }
    }
    // outside the region, Eq. (4) in the fidelity valve is the default plant's, bitwise
    for p_c in [1.2e5, 3e5, 6e5, p.p_s * (r_l - 1e-9)] {
        assert_eq!(port_gains(&p, &FlowLaw::Isentropic, p_c, p.t, p.t), PortGains::at(&p, p_c));
    }
}

#[test]
fn iso6358_converted_from_the_orifice_keeps_the_choked_flow() {
    let p = Params::default();
    let iso = Iso6358::from_orifice(&p, p.a_v_max).unwrap();
    // ~2.003e-8 m^3/(s Pa) = 2.0 dm^3/(s bar) for the paper's valve
    println!("paper valve: C = {:.4e} m^3/(s Pa), b = {:.4}, Qn = {:.0} l/min", iso.c, iso.b, iso.qn());
    assert!((iso.c - 2.0033e-8).abs() < 1e-12);
    assert_eq!(iso.b, p.c_r);
    let (mut worst, mut laminar) = ((0.0_f64, 0.0), (0.0_f64, 0.0));
    for i in 0..=20_000 {
        let r = f64::from(i) / 20_000.0;
        let (p1, p2) = (p.p_s, p.p_s * r);
        let ise = mass_flow(&p, p1, p2, p.a_v_max);
        let isf = iso.flow_forward(p1, p.t, p2);
        if r <= p.c_r {
            assert!(rel(ise, isf) < 1e-13, "choked r = {r}: {ise} vs {isf}");
        }
        let d = (isf - ise) / mass_flow(&p, p1, 0.0, p.a_v_max);
        // the laminar region (r > 1 - δ) is ISO's here, not the paper's Eq. (4): counted apart
        let w = if r > 1.0 - LAMINAR_WIDTH { &mut laminar } else { &mut worst };
        if d.abs() > w.0.abs() {
            *w = (d, r);
        }
        if r > 1.0 - LAMINAR_WIDTH && r < 1.0 {
            assert!(isf < ise, "the laminar region is below the law: r = {r}");
        }
    }
    println!(
        "ISO (b = C_r, m = 0.5) - Eq. (4): worst {:+.3} % of choked flow at r = {:.3}; in the laminar region \
         {:+.3} % at r = {:.5}",
        worst.0 * 100.0,
        worst.1,
        laminar.0 * 100.0,
        laminar.1
    );
    assert!(worst.0.abs() < 1.6e-3, "{worst:?}");
    assert!(laminar.0.abs() < 1.4e-2, "{laminar:?}");
    // also at another upstream temperature: both scale as 1/sqrt(T1)
    let hot = Params::with(&[("temperature", 350.0)]).unwrap();
    let iso_hot = Iso6358::from_orifice(&hot, hot.a_v_max).unwrap();
    assert!(rel(iso_hot.c, iso.c) < 1e-14);
    assert!(rel(iso.flow_forward(5e5, 350.0, 1e5), mass_flow(&hot, 5e5, 1e5, hot.a_v_max)) < 1e-13);
}

#[test]
fn iso6358_from_kv_cv_qn() {
    // Derived conversion (see Iso6358::from_kv): C = Kv/3600 sqrt(rho_w (1-b)/(2e5 R T0))/rho0.
    let kv = Iso6358::from_kv(1.0, 0.3).unwrap();
    assert!(rel(kv.c, 4.781_09e-8) < 1e-5, "{}", kv.c);
    let cv = Iso6358::from_cv(1.0, 0.3).unwrap();
    assert!(rel(cv.c, 0.865 * kv.c) < 1e-14);
    // The Kv match is the incompressible limit: flows agree as r -> 1. The
    // ratio of the two laws is 1 + O(1 - r); taken at two drops just outside
    // the laminar region and extrapolated to r = 1 (Richardson).
    let (p1, t1) = (5e5_f64, 293.15_f64);
    let ratio = |dp: f64| {
        let q_kv = 1.0 / 3600.0 * (dp / 1e5 * 1000.0 * p1 / (287.0 * t1)).sqrt();
        kv.flow_forward(p1, t1, p1 - dp) / q_kv
    };
    let dp = 2.0 * LAMINAR_WIDTH * p1;
    assert!((2.0 * ratio(dp) - ratio(2.0 * dp) - 1.0).abs() < 1e-4, "{} {}", ratio(dp), ratio(2.0 * dp));
    // Qn at its definition point
    let qn = Iso6358::from_qn(100.0, 0.3, 0.5).unwrap();
    let q = qn.flow_forward(7e5, T0_ANR, 6e5) / RHO0_ANR * 60_000.0;
    assert!((q - 100.0).abs() < 1e-10);
    println!("Qn 100 l/min (b 0.3): C = {:.3e}; Kv 1: C = {:.4e}; Cv 1: C = {:.4e}", qn.c, kv.c, cv.c);
}

#[test]
fn port_gains_feed_the_valve_inversion_with_either_law() {
    let p = Params::default();
    let iso_law = FlowLaw::iso_matching(&p).unwrap();
    for p_c in [0.9e5, 1.2e5, 3e5, 6e5, 6.53e5, 7e5] {
        // Eq. (4) at T = T of p: exactly the model's gains.
        let g = port_gains(&p, &FlowLaw::Isentropic, p_c, p.t, p.t);
        assert_eq!(g, PortGains::at(&p, p_c));
        // ISO: supply gain against the law itself
        let gi = port_gains(&p, &iso_law, p_c, 320.0, p.t);
        let FlowLaw::Iso6358(iso) = iso_law else { unreachable!() };
        let per_area = iso.scaled(1.0 / p.a_v_max);
        assert!(rel(gi.g_s, per_area.mass_flow(p.p_s, p.t, p_c, 320.0)) < 1e-14);
        assert!(rel(gi.g_e, -per_area.mass_flow(p_c, 320.0, p.p_atm, p.t)) < 1e-14 || gi.g_e == 0.0);
        // the inversion with the ISO gains gives back the flow asked for
        for a in [-1e-5, -2e-6, 3e-6, 1.2e-5] {
            let m = gi.flow(a);
            if m != 0.0 {
                let back = gi.area_for(m, p.a_v_max);
                assert!(rel(gi.flow(back), m) < 1e-14, "p_c {p_c} a {a}");
                // the same area when only one port can give that sign
                if (m * gi.g_s > 0.0) != (m * gi.g_e > 0.0) {
                    assert!((back - a).abs() < 1e-18, "p_c {p_c} a {a}");
                }
            }
        }
        // ISO and Eq. (4) agree within 0.16 % of the choked flow
        let gs_ise = PortGains::at(&p, p_c).g_s;
        let choked = p.choked_coef * p.p_s;
        let gi0 = port_gains(&p, &iso_law, p_c, p.t, p.t);
        assert!((gi0.g_s - gs_ise).abs() < 1.6e-3 * choked, "p_c {p_c}");
    }
    // upstream temperature: hot chamber air vents slower by sqrt(T/T_c)
    let g_hot = port_gains(&p, &FlowLaw::Isentropic, 4e5, 400.0, p.t);
    assert!(rel(g_hot.g_e, PortGains::at(&p, 4e5).g_e * (p.t / 400.0).sqrt()) < 1e-15);
    assert_eq!(g_hot.g_s, PortGains::at(&p, 4e5).g_s);
}

// --------------------------------------------------------- energy equation

fn closed(dt: f64, t_end: f64, fid: Fidelity, s0: ExtState, u: Input) -> (FidelityPlant, ExtState) {
    let p = Params::default();
    let mut plant = FidelityPlant::new(p, fid, dt, Some(s0)).unwrap();
    let s = plant.step(&u, (t_end / dt).round() as usize).unwrap();
    (plant, s)
}

#[test]
fn adiabatic_limit_keeps_p_v_to_the_k() {
    // h = 0, valves shut, piston launched: a gas spring, P V^k constant per chamber.
    let p = Params::default();
    let fid = Fidelity { heat: Some(HeatTransfer::adiabatic(&p)), ..Fidelity::default() };
    let s0 = ExtState { v: 0.8, ..ExtState::rest(&p) };
    let (plant, s) = closed(1e-5, 0.05, fid, s0, Input::default());
    let (va0, vb0) = chamber_volumes(&p, &fid, s0.x);
    let (va, vb) = chamber_volumes(&p, &fid, s.x);
    let ea = rel(s.p_a * va.powf(p.k), s0.p_a * va0.powf(p.k));
    let eb = rel(s.p_b * vb.powf(p.k), s0.p_b * vb0.powf(p.k));
    // and T V^(k-1) constant, the same process seen through the temperature
    let et = rel(s.t_a * va.powf(p.k - 1.0), s0.t_a * va0.powf(p.k - 1.0));
    println!(
        "adiabatic: x moved to {:.4} m, P_a {:.0} -> {:.0} Pa; P V^k drift {ea:.2e} / {eb:.2e}; T V^(k-1) {et:.2e}",
        s.x, s0.p_a, s.p_a
    );
    assert!((s.x - s0.x).abs() > 5e-3, "the piston must move");
    assert!(ea < 1e-9 && eb < 1e-9 && et < 1e-9);
    // closed chambers: no mass moved
    assert_eq!(plant.totals().mdot, [0.0, 0.0]);
    // and the same trajectory as the default plant with n = k (Eq. (3), adiabatic)
    let pk = Params::with(&[("polytropic_n", p.k)]).unwrap();
    let mut poly = Plant::new(pk, 1e-5, Some(s0.state())).unwrap();
    let r = poly.step(&Input::default(), 5000).unwrap();
    let d = rel(r.p_a, s.p_a).max(rel(r.p_b, s.p_b)).max((r.x - s.x).abs() / 0.05);
    println!(
        "adiabatic energy equation vs Eq. (3) with n = k: largest difference {d:.1e} (P_a {} vs {}, T_a {})",
        s.p_a, r.p_a, s.t_a
    );
    assert!(d < 1e-11);
}

#[test]
fn isothermal_limit_is_eq3_with_n_1() {
    // h -> infinity: the energy equation tends to Eq. (3), n = 1, T -> T_wall.
    let p = Params::default();
    let s0 = State::new(-0.02, 0.0, 2.0e5, 4.0e5);
    let u = Input { area_a: 6e-6, area_b: -4e-6, f_ext: 0.0 };
    let (dt, t_end) = (1e-5_f64, 0.03_f64);
    let steps = (t_end / dt).round() as usize;
    let mut iso = Plant::new(p.clone(), dt, Some(s0)).unwrap();
    let r = iso.step(&u, steps).unwrap();
    let mut errs = vec![];
    for h in [1e4, 1e5, 1e6] {
        let fid = Fidelity { heat: Some(HeatTransfer { h, ..HeatTransfer::new(&p) }), ..Fidelity::default() };
        let (_, s) = closed(dt, t_end, fid, ExtState::from_state(&p, &s0), u);
        let e = ((s.p_a - r.p_a).abs() + (s.p_b - r.p_b).abs()) / 1e5 + (s.x - r.x).abs() / 1e-3;
        let dtemp = (s.t_a - p.t).abs().max((s.t_b - p.t).abs());
        println!("h = {h:.0e}: |P - P_Eq.(3)| + |x - x_Eq.(3)| = {e:.3e} (scaled), max |T - T_wall| = {dtemp:.3e} K");
        errs.push((e, dtemp));
    }
    // converges like 1/h
    for w in errs.windows(2) {
        let ratio = w[0].0 / w[1].0;
        assert!((5.0..20.0).contains(&ratio), "error ratio per decade of h: {ratio}");
        assert!(w[1].1 < w[0].1 / 5.0);
    }
    assert!(errs[2].0 < 1e-2 && errs[2].1 < 0.1);
}

/// Chamber masses + air in transit - initial - valve inflow, relative; and
/// U1 - U0 - (H - W + Q), relative to the larger of |ΔU| and the flows.
fn balances(plant: &FidelityPlant, s0: &ExtState) -> ([f64; 2], [f64; 2]) {
    balances_from(plant, s0, [0.0; 2])
}

/// [`balances`] from a start with `transit0` (kg) in the tubes (a segmented line's air).
fn balances_from(plant: &FidelityPlant, s0: &ExtState, transit0: [f64; 2]) -> ([f64; 2], [f64; 2]) {
    let p = plant.params();
    let f = plant.fidelity();
    let s = plant.state();
    let tot = plant.totals();
    let (m0a, m0b) = chamber_masses(p, f, s0);
    let (m1a, m1b) = chamber_masses(p, f, &s);
    let transit = plant.mass_in_transit();
    let mass = |m0: f64, m1: f64, j: usize| rel(m1 + transit[j] - m0 - transit0[j], tot.valve[j]);
    let (u0a, u0b) = internal_energies(p, f, s0);
    let (u1a, u1b) = internal_energies(p, f, &s);
    let energy = |u0: f64, u1: f64, j: usize| {
        let flows = tot.enthalpy[j] - tot.work[j] + tot.heat[j];
        let scale = (u1 - u0).abs().max(tot.enthalpy[j].abs()).max(tot.work[j].abs()).max(tot.heat[j].abs());
        (u1 - u0 - flows).abs() / scale
    };
    ([mass(m0a, m1a, 0), mass(m0b, m1b, 1)], [energy(u0a, u1a, 0), energy(u0b, u1b, 1)])
}

#[test]
fn energy_equation_conserves_mass_and_energy() {
    let p = Params::default();
    let fid = Fidelity { heat: Some(HeatTransfer { h: 30.0, t_wall: 300.0, t_supply: 293.15 }), ..Fidelity::default() };
    let s0 = ExtState { t_a: 280.0, t_b: 310.0, ..ExtState::from_state(&p, &State::new(-0.02, 0.0, 2.0e5, 4.0e5)) };
    let u = Input { area_a: 6e-6, area_b: -4e-6, f_ext: 0.0 };
    let (plant, s) = closed(1e-5, 0.05, fid, s0, u);
    let (mass, energy) = balances(&plant, &s0);
    let tot = plant.totals();
    println!(
        "energy eq.: x {:.4} m, T_a {:.1} K, T_b {:.1} K; mass in {:.3e} / {:.3e} kg, heat {:.3e} / {:.3e} J; \
         mass balance {:.1e} / {:.1e}, energy balance {:.1e} / {:.1e}",
        s.x, s.t_a, s.t_b, tot.valve[0], tot.valve[1], tot.heat[0], tot.heat[1], mass[0], mass[1], energy[0], energy[1]
    );
    assert!(tot.valve[0] > 1e-5 && tot.valve[1] < -1e-5);
    assert!(mass.iter().chain(&energy).all(|&e| e < 1e-9), "{mass:?} {energy:?}");
}

#[test]
fn energy_equation_rk4_is_fourth_order() {
    let p = Params::default();
    let fid = Fidelity { heat: Some(HeatTransfer::new(&p)), ..Fidelity::default() };
    let s0 = ExtState::from_state(&p, &State::new(0.0, 0.0, 3.0e5, 3.0e5));
    let u = Input { area_a: 5e-7, area_b: -1.5e-6, f_ext: 0.0 };
    let t_end = 0.02;
    let (_, reference) = closed(1e-6, t_end, fid, s0, u);
    let err = |dt: f64| {
        let (_, s) = closed(dt, t_end, fid, s0, u);
        ((s.x - reference.x) / 1e-3).abs()
            + ((s.p_a - reference.p_a) / 1e5).abs()
            + ((s.p_b - reference.p_b) / 1e5).abs()
            + ((s.v - reference.v) / 1e-2).abs()
            + ((s.t_a - reference.t_a) / 1.0).abs()
            + ((s.t_b - reference.t_b) / 1.0).abs()
    };
    let (e1, e2) = (err(2e-3), err(1e-3));
    let ratio = e1 / e2;
    println!("energy eq. RK4: error {e1:.3e} at dt 2e-3, {e2:.3e} at 1e-3, ratio {ratio:.2}");
    assert!((13.0..19.0).contains(&ratio), "error ratio {ratio}");
}

// ----------------------------------------------------------------- friction

#[test]
fn stribeck_curve_at_steady_velocities() {
    let s = Stribeck::canudas_1995();
    for v in [1e-4, 5e-4, 1e-3, 2e-3, 5e-3, 0.01, 0.1, 1.0] {
        let g = s.f_c + (s.f_s - s.f_c) * (-(v / s.v_s) * (v / s.v_s)).exp();
        let want = g * (v / s.v_eps).tanh() + s.b * v;
        assert!(rel(s.force(v), want) < 1e-15);
        assert_eq!(s.force(-v), -s.force(v));
    }
    // the curve's landmarks: a peak just under F_s a few v_eps from zero, F_c past a few v_s, then viscous
    let peak = (1..1000).map(|i| s.force(f64::from(i) * 1e-5)).fold(0.0, f64::max);
    assert!(peak > 1.44 && peak < s.f_s, "{peak}");
    assert!((s.force(5e-3) - (1.0 + 0.4 * 5e-3)).abs() < 1e-9);
    assert!(s.force(3e-3) < s.force(2e-4), "velocity weakening");
    assert_eq!(s.force(0.0), 0.0);
}

#[test]
fn lugre_steady_state_is_the_stribeck_curve() {
    let l = LuGre::canudas_1995();
    let st = l.stribeck(1e-6);
    for v in [-0.2, -3e-3, -1e-3, -2e-4, 1e-4, 5e-4, 1e-3, 2e-3, 0.05, 0.3] {
        // integrate z at constant v until it settles (RK4, dt well inside the stability limit)
        let dt = 0.2 * l.max_step(v);
        let mut z = 0.0;
        let steps = (40.0 * l.level(v) / (l.sigma0 * f64::abs(v)) / dt) as usize + 10;
        for _ in 0..steps {
            let k1 = l.z_rate(v, z);
            let k2 = l.z_rate(v, z + 0.5 * dt * k1);
            let k3 = l.z_rate(v, z + 0.5 * dt * k2);
            let k4 = l.z_rate(v, z + dt * k3);
            z += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        let f = l.force(v, z, l.z_rate(v, z));
        assert!(rel(f, l.steady_force(v)) < 1e-9, "v {v}: {f} vs {}", l.steady_force(v));
        assert!(rel(f, st.force(v)) < 1e-9, "v {v}: LuGre {f} vs Stribeck {}", st.force(v));
    }
}

/// Classical stick-slip estimate (static F_s, kinetic F_c + σ2 ẋ, no
/// Stribeck transition, no bristles) for the mass-spring dragged at v_d:
/// slip is a damped oscillation about the moving equilibrium, solved in
/// closed form; its end (ẋ = 0) by bisection on the closed form.
/// Returns (period, spring force at re-stick, slip time).
fn classical_stick_slip(m: f64, k: f64, v_d: f64, f_s: f64, f_c: f64, c: f64) -> (f64, f64, f64) {
    let wn = (k / m).sqrt();
    let zeta = c / (2.0 * (k * m).sqrt());
    let wd = wn * (1.0 - zeta * zeta).sqrt();
    let u0 = (f_c + c * v_d - f_s) / k;
    let du0 = -v_d;
    let (a, b) = (u0, (du0 + zeta * wn * u0) / wd);
    let du = |t: f64| {
        let e = (-zeta * wn * t).exp();
        let (s, co) = (wd * t).sin_cos();
        e * ((b * wd - zeta * wn * a) * co - (a * wd + zeta * wn * b) * s)
    };
    let xdot = |t: f64| du(t) + v_d;
    // scan for the first return of xdot to 0 after it went positive
    let h = 1e-4;
    let mut t = h;
    while xdot(t) > 0.0 || t < 0.1 {
        t += h;
    }
    let (mut lo, mut hi) = (t - h, t);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if xdot(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let t_slip = 0.5 * (lo + hi);
    let e = (-zeta * wn * t_slip).exp();
    let (s, co) = (wd * t_slip).sin_cos();
    let u1 = e * (a * co + b * s);
    let f_end = f_c + c * v_d - k * u1;
    (t_slip + (f_s - f_end) / (k * v_d), f_end, t_slip)
}

#[test]
fn lugre_reproduces_stick_slip_of_canudas_de_wit_1995() {
    // Canudas de Wit et al. (1995), stick-slip example: unit mass, spring
    // k = 2 N/m whose end moves at 0.1 m/s, Table I friction parameters.
    let l = LuGre::canudas_1995();
    let (m, k, v_d) = (1.0, 2.0, 0.1);
    let dt = 2e-5;
    let t_end = 40.0;
    let rate = |t: f64, y: [f64; 3]| {
        let [x, v, z] = y;
        let dz = l.z_rate(v, z);
        let f = l.force(v, z, dz);
        [v, (k * (v_d * t - x) - f) / m, dz]
    };
    let mut y = [0.0_f64; 3];
    let mut t = 0.0;
    let (mut breakaways, mut sticks) = (vec![], vec![]);
    let (mut f_max, mut f_min) = (vec![], vec![]);
    let mut slipping = false;
    let mut f_peak = 0.0_f64;
    let mut f_low = f64::INFINITY;
    let steps = (t_end / dt) as usize;
    for i in 0..steps {
        let add = |a: [f64; 3], d: [f64; 3], h: f64| [a[0] + d[0] * h, a[1] + d[1] * h, a[2] + d[2] * h];
        let k1 = rate(t, y);
        let k2 = rate(t + 0.5 * dt, add(y, k1, 0.5 * dt));
        let k3 = rate(t + 0.5 * dt, add(y, k2, 0.5 * dt));
        let k4 = rate(t + dt, add(y, k3, dt));
        for j in 0..3 {
            y[j] += dt / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
        }
        t = (i + 1) as f64 * dt;
        let f_spring = k * (v_d * t - y[0]);
        f_peak = f_peak.max(f_spring);
        f_low = f_low.min(f_spring);
        // slip while the mass moves faster than 10 v_s
        let now = y[1].abs() > 10.0 * l.v_s;
        if now && !slipping {
            breakaways.push(t);
            f_max.push(f_peak);
            f_low = f64::INFINITY;
        }
        if !now && slipping {
            sticks.push(t);
            f_min.push(f_low);
            f_peak = 0.0;
        }
        slipping = now;
    }
    assert!(breakaways.len() >= 4, "expected sustained stick-slip, got {breakaways:?}");
    let periods: Vec<f64> = breakaways.windows(2).skip(1).map(|w| w[1] - w[0]).collect();
    let period = periods.iter().sum::<f64>() / periods.len() as f64;
    let spread = periods.iter().map(|p| (p - period).abs()).fold(0.0, f64::max);
    let slip_times: Vec<f64> = breakaways.iter().zip(&sticks).skip(1).map(|(b, s)| s - b).collect();
    let slip = slip_times.iter().sum::<f64>() / slip_times.len() as f64;
    let (est_period, est_f_end, est_slip) = classical_stick_slip(m, k, v_d, l.f_s, l.f_c, l.sigma2);
    let fmax = f_max[2..].iter().sum::<f64>() / (f_max.len() - 2) as f64;
    let fmin = f_min[1..].iter().sum::<f64>() / (f_min.len() - 1) as f64;
    println!(
        "stick-slip (LuGre, dt {dt}): {} cycles, period {period:.3} s (spread {spread:.1e}), slip {slip:.3} s, \
         spring force {fmin:.3} .. {fmax:.3} N; classical estimate: period {est_period:.3} s, slip {est_slip:.3} s, \
         {est_f_end:.3} .. {:.3} N",
        periods.len(),
        l.f_s
    );
    assert!(rel(period, est_period) < 0.03, "period {period} vs {est_period}");
    assert!(rel(slip, est_slip) < 0.05, "slip {slip} vs {est_slip}");
    assert!((fmax - l.f_s).abs() < 0.03, "break-away {fmax}");
    assert!((fmin - est_f_end).abs() < 0.05, "re-stick {fmin} vs {est_f_end}");
    assert!(spread < 1e-3 * period, "a limit cycle: periods {periods:?}");
}

// -------------------------------------------------------------------- tubes

#[test]
fn chamber_inflow_follows_a_valve_step_with_the_lag_l_over_c() {
    // The lumped tube's transport delay is a first-order lag of time
    // constant τ = L/c: after a valve step the chamber's inflow reaches
    // 1 - 1/e of the valve's flow at τ (within a step), and the air in
    // transit is τ q.
    let p = Params::default();
    for (len, dt) in [(1.0, 5e-5), (3.0, 1e-4), (2.0, 5e-5)] {
        let tube = Tube { resistance: false, ..Tube::new(len, 4e-3).unwrap() };
        let fid = Fidelity { tube: Some(tube), ..Fidelity::default() };
        // chamber a far below C_r P_s: the valve's flow is choked, a constant step
        let s0 = ExtState::from_state(&p, &State::new(0.0, 0.0, 1.2e5, 1.2e5));
        let mut plant = FidelityPlant::new(p.clone(), fid, dt, Some(s0)).unwrap();
        let u = Input { area_a: p.a_v_max, area_b: 0.0, f_ext: 0.0 };
        let tau = tube.delay_time(&p);
        let mut reached = None;
        for i in 1..20_000 {
            let before = *plant.totals();
            plant.step(&u, 1).unwrap();
            let after = plant.totals();
            let ratio = (after.mdot[0] - before.mdot[0]) / (after.valve[0] - before.valve[0]);
            if ratio >= 1.0 - (-1.0_f64).exp() {
                // the ratio is step i's mean: the lag's 1 - exp(-t/τ) at about mid-step
                reached = Some((f64::from(i) - 0.5) * dt);
                break;
            }
        }
        let t = reached.expect("the inflow must follow the valve");
        println!(
            "tube {len} m, dt {dt}: L/c = {:.4} ms, inflow at 1 - 1/e of the valve's at {:.4} ms",
            tau * 1e3,
            t * 1e3
        );
        // the first mid-step at or past τ
        assert!(t - tau >= -1e-3 * dt && t - tau < dt, "{t} vs {tau}");
        assert_eq!(plant.delay_steps(), (tau / dt).round() as usize);
        let tot = plant.totals();
        assert!(rel(plant.mass_in_transit()[0], tot.valve[0] - tot.mdot[0]) < 1e-9);
    }
    // no buffer to fill: a 100 m tube (L/c = 0.29 s) at dt = 1e-5 s builds
    let long = Fidelity { tube: Some(Tube::new(100.0, 4e-3).unwrap()), ..Fidelity::default() };
    assert!(FidelityPlant::new(p.clone(), long, 1e-5, None).is_ok());
    // and a tube whose L/c is under dt/2 has no lag at that step
    let short = Fidelity { tube: Some(Tube::new(0.01, 4e-3).unwrap()), ..Fidelity::default() };
    assert_eq!(FidelityPlant::new(p, short, 1e-4, None).unwrap().delay_steps(), 0);
}

#[test]
fn tube_resistance_throttles_and_conserves_mass() {
    let p = Params::default();
    let tube = Tube::new(2.0, 4e-3).unwrap();
    let free = Fidelity::default();
    let throttled = Fidelity { tube: Some(Tube { delay: false, ..tube }), ..Fidelity::default() };
    let s = ExtState::from_state(&p, &State::new(0.0, 0.0, 2e5, 3e5));
    let u = Input { area_a: p.a_v_max, area_b: -p.a_v_max, f_ext: 0.0 };
    let (_, f0) = extended::derivative(&p, &free, &s, &u, None, 0.0, None);
    let (_, f1) = extended::derivative(&p, &throttled, &s, &u, None, 0.0, None);
    println!(
        "2 m x 4 mm tube: inflow {:.3e} -> {:.3e} kg/s, outflow {:.3e} -> {:.3e} kg/s",
        f0.mdot[0], f1.mdot[0], f0.mdot[1], f1.mdot[1]
    );
    assert!(f1.mdot[0] > 0.0 && f1.mdot[0] < 0.9 * f0.mdot[0]);
    assert!(f1.mdot[1] < 0.0 && f1.mdot[1] > 0.9 * f0.mdot[1]);
    // the node balance holds: the valve flow equals the tube flow
    // (checked through the delayed, resisted plant: mass is conserved)
    let fid = Fidelity { tube: Some(tube), ..Fidelity::default() };
    let s0 = ExtState::from_state(&p, &State::new(0.0, 0.0, 2e5, 3e5));
    let (plant, _) = closed(5e-5, 0.05, fid, s0, u);
    let (mass, _) = balances(&plant, &s0);
    println!(
        "delayed + resisted tube: mass balance {:.1e} / {:.1e}, in transit {:?} kg",
        mass[0],
        mass[1],
        plant.mass_in_transit()
    );
    assert!(mass[0] < 1e-9 && mass[1] < 1e-9);
}

// ------------------------------------------------------- segmented lines

/// A tube of length `len` and bore `d` (m) as a line of `n` segments.
fn line_tube(len: f64, d: f64, n: usize) -> Tube {
    Tube::new(len, d).and_then(|t| t.segmented(n)).unwrap()
}

#[test]
fn segmented_line_conserves_mass_and_the_chambers_energy() {
    // Piecewise-constant valve commands, the piston moving, both lines
    // sloshing: chamber air + line air changes by exactly the valves' flows.
    let p = Params::default();
    let s0 = ExtState::from_state(&p, &State::new(-0.01, 0.0, 2.5e5, 3.5e5));
    for heat in [None, Some(HeatTransfer::new(&p))] {
        let fid = Fidelity { tube: Some(line_tube(0.5, 4e-3, 8)), heat, ..Fidelity::default() };
        let mut plant = FidelityPlant::new(p.clone(), fid, 2e-5, Some(s0)).unwrap();
        // a soft wall keeps the piston off the hard end stop (the chambers' RK4 error grows there)
        plant.set_wall(Some(Wall::new(0.035, 1e5, 200.0).unwrap()));
        let transit0 = plant.mass_in_transit();
        let (mut worst_m, mut worst_e) = (0.0_f64, 0.0_f64);
        for i in 1..=200 {
            let a = 1.2e-5 * (f64::from(i) * 0.09).sin();
            plant.step(&Input { area_a: a, area_b: -a, f_ext: 5.0 }, 25).unwrap();
            let (m, e) = balances_from(&plant, &s0, transit0);
            worst_m = worst_m.max(m[0]).max(m[1]);
            worst_e = worst_e.max(e[0]).max(e[1]);
        }
        let (l, ls) = plant.line().unwrap();
        // Without the energy equation (n = 1) the two states of a node agree: m_i = p_i V_i/(R T).
        let eos = (0..l.n).map(|i| rel(ls.m[0][i], ls.p[0][i] * l.v_seg * Line::share(i) / p.rt)).fold(0.0, f64::max);
        let moved = plant.totals().valve;
        let other = if heat.is_some() {
            format!("chamber energy balance {worst_e:.1e}")
        } else {
            format!("|m_i - p_i V_i/(R T)| {eos:.1e}")
        };
        println!(
            "segmented line (8 x 62.5 mm, energy equation {}): {:.2e} / {:.2e} kg through the valves in 0.1 s, \
             x {:.4} m; worst mass balance {worst_m:.1e}, {other}",
            heat.is_some(),
            moved[0],
            moved[1],
            plant.state().x
        );
        assert!(moved[0].abs() > 1e-5 && moved[1].abs() > 1e-5, "air must move");
        assert!(worst_m < 1e-9, "{worst_m}");
        if heat.is_some() {
            assert!(worst_e < 1e-9, "{worst_e}");
        } else {
            assert!(eos < 1e-12, "{eos}");
        }
    }
}

#[test]
fn segmented_line_in_steady_flow_is_the_lumped_law() {
    // The lumped model's node: valve (Eq. (4)) in series with the 2 m x 2 mm
    // friction law, into chamber a at P_c. The line's steady state at that
    // flow has its valve-end pressure at the node's p_m, and is a fixed
    // point of the line's equations.
    let p = Params::default();
    let tube = Tube::new(2.0, 2e-3).unwrap();
    let (p_c, area) = (2.0e5, 0.5 * p.a_v_max);
    let p_m = solve_node(|pm| valve_flow(&p, pm, area), &tube, p_c, p.rt, p.p_atm, p.p_s);
    let q = tube.flow(p_m, p_c, p.rt);
    for n in [2, 8, 32] {
        let fid = Fidelity { tube: Some(tube.segmented(n).unwrap()), ..Fidelity::default() };
        let l = Line::new(&p, &fid).unwrap();
        let seg = Tube { length: tube.length / n as f64, ..tube };
        let s = ExtState::from_state(&p, &State::new(0.0, 0.0, p_c, 3e5));
        let mut ls = LineState::rest(&l, &p, &s);
        // from the chamber back to the valve: p_i^2 = p_(i+1)^2 + delta(q) over each face
        let mut down = p_c;
        for i in (0..n).rev() {
            let up = seg.law(p.rt).upstream(q, down);
            ls.p[0][i] = up;
            ls.m[0][i] = up * l.v_seg * Line::share(i) / p.rt;
            ls.q[0][i] = q;
            down = up;
        }
        let u = Input { area_a: area, area_b: 0.0, f_ext: 0.0 };
        let (_, d, flux) = line::derivative(&p, &fid, &l, &s, &ls, &u, None, 0.0, 0.0);
        let worst_q = (0..n).map(|i| d.q[0][i].abs() / (l.v_seg / l.dx / l.dx * p_c)).fold(0.0, f64::max);
        let worst_m = (0..n).map(|i| d.m[0][i].abs() / q).fold(0.0, f64::max);
        println!(
            "steady 2 m x 2 mm, N {n}: q {q:.4e} kg/s, lumped p_m {p_m:.2} Pa, line p_1 {:.2} Pa; \
             worst face rate {worst_q:.1e}, worst node imbalance {worst_m:.1e}",
            ls.p[0][0]
        );
        assert!(p_m - p_c > 1e4, "a real friction drop: {}", p_m - p_c);
        assert!(rel(ls.p[0][0], p_m) < 1e-12);
        assert!(rel(flux.valve[0], q) < 1e-9 && rel(flux.mdot[0], q) < 1e-12);
        assert!(worst_q < 1e-12 && worst_m < 1e-9, "{worst_q} {worst_m}");
    }
    // And the plant gets there: a large, heavy actuator (5.7 l chambers), valve held open.
    let big = Params::with(&[("dead_length", 10.0), ("mass", 1.0e6)]).unwrap();
    let fid = Fidelity { tube: Some(tube.segmented(8).unwrap()), ..Fidelity::default() };
    let s0 = ExtState::from_state(&big, &State::new(0.0, 0.0, p_c, p_c));
    let mut plant = FidelityPlant::new(big.clone(), fid, 5e-5, Some(s0)).unwrap();
    plant.step(&Input { area_a: area, area_b: 0.0, f_ext: 0.0 }, 8000).unwrap();
    let (_, ls) = plant.line().unwrap();
    let pc_now = plant.state().p_a;
    let pm_now = solve_node(|pm| valve_flow(&big, pm, area), &tube, pc_now, big.rt, big.p_atm, big.p_s);
    let q_now = tube.flow(pm_now, pc_now, big.rt);
    println!(
        "plant after 0.4 s: P_c {pc_now:.0} Pa, line p_1 {:.1} vs lumped p_m {pm_now:.1} Pa, chamber inflow {:.5e} vs {q_now:.5e} kg/s",
        ls.p[0][0], ls.q[0][7]
    );
    assert!(rel(ls.p[0][0] - pc_now, pm_now - pc_now) < 5e-3);
    assert!(rel(ls.q[0][7], q_now) < 5e-3);
}

/// Fill chamber a through its line from rest, valve a wide open, for
/// `t_end` s at step `dt` with the valve node's horizon `tau_dt` dt (0:
/// the explicit valve): (chamber a pressure, valve-end pressure) every 0.1 ms.
fn fill(p: &Params, fid: &Fidelity, dt: f64, tau_dt: f64, t_end: f64) -> Vec<(f64, f64)> {
    let l = Line::new(p, fid).unwrap();
    let mut s = ExtState::rest(p);
    let mut ls = LineState::rest(&l, p, &s);
    let u = Input { area_a: p.a_v_max, area_b: 0.0, f_ext: 0.0 };
    let every = (1e-4 / dt).round() as usize;
    let mut out = vec![];
    for i in 0..(t_end / dt).round() as usize {
        (s, ls, _) = line::rk4_step(p, fid, &l, &s, &ls, &u, None, i as f64 * dt, dt, tau_dt * dt);
        assert!(ls.is_valid(l.n) && s.is_finite(), "dt {dt} tau {tau_dt}: diverged at step {i}");
        if (i + 1) % every == 0 {
            out.push((s.p_a, ls.p[0][0]));
        }
    }
    out
}

#[test]
fn the_valve_node_keeps_the_valve_end_right_where_an_explicit_valve_is_not() {
    // A valve open onto a line's small first volume, near its source's
    // pressure, is stiffer than any step (the flow laws' slope is infinite
    // at pressure ratio 1). Explicit RK4 then sits at a false equilibrium
    // below the supply pressure; the valve node (backward Euler over dt/2)
    // follows a reference run at a 50 times shorter step.
    let p = Params::default();
    for heat in [None, Some(HeatTransfer::new(&p))] {
        let fid = Fidelity { tube: Some(line_tube(0.3, 4e-3, 8)), heat, ..Fidelity::default() };
        let reference = fill(&p, &fid, 1e-6, 0.0, 0.1);
        let err = |run: &[(f64, f64)]| {
            // after the first 20 ms (the fill itself), the largest differences
            let pairs = run.iter().zip(&reference).skip(200);
            pairs.fold((0.0_f64, 0.0_f64), |(a, b), (r, q)| (a.max((r.0 - q.0).abs()), b.max((r.1 - q.1).abs())))
        };
        for dt in [5e-5, 1e-4] {
            let (node_c, node_v) = err(&fill(&p, &fid, dt, line::VALVE_NODE_TAU, 0.1));
            let (expl_c, expl_v) = err(&fill(&p, &fid, dt, 0.0, 0.1));
            println!(
                "fill through 0.3 m x 4 mm, N 8, energy equation {}, dt {dt}: |P_a - ref| / |p_1 - ref| \
                 {node_c:.0} / {node_v:.0} Pa with the valve node, {expl_c:.0} / {expl_v:.0} Pa explicit",
                heat.is_some()
            );
            assert!(node_c < 1e3 && node_v < 1e3, "{node_c} {node_v}");
            assert!(expl_v > 5.0 * node_v && expl_v > 5e3, "{expl_v} vs {node_v}");
        }
    }
}

/// A shut line, rung by a 1 ms valve pulse, stepped with RK4 at `dt` for
/// `steps` steps (the plant's check bypassed): the largest |face flow| over
/// the last 100 steps over that of the first 100 after the pulse, or
/// infinity when the line left the valid states.
fn ringing_growth(p: &Params, fid: &Fidelity, dt: f64, steps: usize) -> f64 {
    let l = Line::new(p, fid).unwrap();
    let mut s = ExtState::rest(p);
    let mut ls = LineState::rest(&l, p, &s);
    let pulse = (1e-3 / dt).round() as usize;
    let (mut first, mut last) = (0.0_f64, 0.0_f64);
    for i in 0..pulse + steps {
        let u = Input { area_a: if i < pulse { p.a_v_max } else { 0.0 }, area_b: 0.0, f_ext: 0.0 };
        let (s1, ls1, _) = line::rk4_step(p, fid, &l, &s, &ls, &u, None, 0.0, dt, 0.5 * dt);
        if !(ls1.is_valid(l.n) && s1.is_finite()) {
            return f64::INFINITY;
        }
        (s, ls) = (s1, ls1);
        let q = (0..l.n).map(|k| ls.q[0][k].abs()).fold(0.0, f64::max);
        if i >= pulse && i < pulse + 100 {
            first = first.max(q);
        }
        if i + 100 >= pulse + steps {
            last = last.max(q);
        }
    }
    last / first
}

#[test]
fn segmented_line_step_limit_is_where_rk4_says() {
    // 0.3 m x 4 mm, 8 segments, c = sqrt(n R T) = 290 m/s: the plant's
    // check allows dt <= 2.61/(2c/L_seg) = 1.3 L_seg/c; undamped waves are
    // stable up to 2 sqrt(2)/omega_max ~ sqrt(2) L_seg/c.
    let p = Params::default();
    let fid = Fidelity { tube: Some(line_tube(0.3, 4e-3, 8)), ..Fidelity::default() };
    let l = Line::new(&p, &fid).unwrap();
    let c = p.rt.sqrt();
    assert!(rel(l.c, c) < 1e-15);
    let limit = l.max_step(&p, &fid);
    assert!(rel(limit, line::RK4_DISK * l.dx / (2.0 * c)) < 1e-15, "waves dominate: {limit}");
    let sqrt2 = core::f64::consts::SQRT_2 * l.dx / c;
    let mut report = vec![];
    for (dt, stable) in [(limit, true), (0.97 * sqrt2, true), (1.03 * sqrt2, false), (1.2 * sqrt2, false)] {
        let g = ringing_growth(&p, &fid, dt, 4000);
        report.push(format!("dt {:.3e} s ({:.3} sqrt(2) L_seg/c): growth {g:.2e}", dt, dt / sqrt2));
        if stable {
            assert!(g < 1.0, "dt {dt}: {g}");
        } else {
            assert!(g > 1e3, "dt {dt}: {g}");
        }
    }
    println!("step limit {limit:.4e} s, sqrt(2) L_seg/c {sqrt2:.4e} s: {}", report.join("; "));
    // the plant takes the limit and refuses past it, naming tube_segments and what fits
    assert!(FidelityPlant::new(p.clone(), fid, limit, None).is_ok());
    let e = FidelityPlant::new(p.clone(), fid, 1.01 * limit, None).unwrap_err().to_string();
    assert!(e.contains("tube_segments = 8") && e.contains("<= 7 at dt"), "{e}");
    let e = FidelityPlant::new(p.clone(), Fidelity { tube: Some(line_tube(0.3, 4e-3, 32)), ..fid }, 1e-4, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("tube_segments = 32") && e.contains("<= 13 at dt = 0.0001 s"), "{e}");
    // a capillary: the wall friction's rate decides, whatever the segments
    let capillary = Fidelity { tube: Some(line_tube(0.3, 1e-4, 2)), ..fid };
    let cap = Line::new(&p, &capillary).unwrap();
    let (wave, friction, _) = cap.rates(&p, &capillary);
    assert!(friction > wave);
    let e = FidelityPlant::new(p.clone(), capillary, 1e-4, None).unwrap_err().to_string();
    assert!(e.contains("wall friction"), "{e}");
    println!("0.1 mm capillary: friction rate {friction:.3e} 1/s > wave rate {wave:.3e} 1/s; {e}");
}

#[test]
fn segmented_line_answers_a_valve_step_after_l_over_c() {
    // polytropic_n = kappa: the line's waves travel at sqrt(k R T), the
    // speed of the lumped tube's delay. The chamber's inflow reaches half
    // the valve's flow when the front arrives: at L/c, within the front's
    // numerical spread.
    let p = Params::with(&[("polytropic_n", 1.4)]).unwrap();
    for (len, n, dt) in [(1.0, 32, 5e-5), (2.0, 32, 5e-5), (3.0, 32, 1e-4), (0.3, 16, 5e-5)] {
        let fid = Fidelity { tube: Some(line_tube(len, 4e-3, n)), ..Fidelity::default() };
        let mut plant = FidelityPlant::new(p.clone(), fid, dt, None).unwrap();
        let u = Input { area_a: p.a_v_max, area_b: 0.0, f_ext: 0.0 };
        let (mut before, mut arrival) = (*plant.totals(), None);
        for i in 0..4000 {
            plant.step(&u, 1).unwrap();
            let now = *plant.totals();
            if now.mdot[0] - before.mdot[0] >= 0.5 * (now.valve[0] - before.valve[0]) {
                arrival = Some((f64::from(i) + 0.5) * dt);
                break;
            }
            before = now;
        }
        let tau = Tube::new(len, 4e-3).unwrap().delay_time(&p);
        let t = arrival.expect("the front must arrive");
        println!(
            "segmented {len} m, N {n}, dt {dt}: L/c = {:.3} ms, half the valve's flow at {:.3} ms",
            tau * 1e3,
            t * 1e3
        );
        assert!((t - tau).abs() <= 0.03 * tau + dt, "{t} vs {tau}");
    }
}

/// The gain |Q_N / Q_0| at `f` (Hz) of chamber a's tube, the piston at
/// `x0` (m): valve a opened as `amp` A_v,max sin(2 pi f t), flows from the
/// plant's per-step ledgers, their Fourier coefficients over 20 periods
/// after 0.15 s.
fn tube_gain(p: &Params, fid: Fidelity, x0: f64, f: f64, amp: f64) -> f64 {
    let dt = 5e-5;
    let s0 = ExtState { x: x0, ..ExtState::rest(p) };
    let mut plant = FidelityPlant::new(p.clone(), fid, dt, Some(s0)).unwrap();
    let w = 2.0 * core::f64::consts::PI * f;
    let settle = (0.15 / dt).round() as usize;
    let measure = (20.0 / (f * dt)).round() as usize;
    let (mut v0, mut m0) = (0.0, 0.0);
    let (mut q0, mut qn) = ([0.0; 2], [0.0; 2]);
    for i in 0..settle + measure {
        let t = plant.t() + 0.5 * dt;
        plant.step(&Input { area_a: amp * p.a_v_max * (w * t).sin(), area_b: 0.0, f_ext: 0.0 }, 1).unwrap();
        let tot = plant.totals();
        let (dv, dm) = (tot.valve[0] - v0, tot.mdot[0] - m0);
        (v0, m0) = (tot.valve[0], tot.mdot[0]);
        if i >= settle {
            let (sn, cs) = (w * t).sin_cos();
            q0 = [q0[0] + dv * cs, q0[1] + dv * sn];
            qn = [qn[0] + dm * cs, qn[1] + dm * sn];
        }
    }
    qn[0].hypot(qn[1]) / q0[0].hypot(q0[1])
}

/// The frequency (Hz) of the largest [`tube_gain`] over `f0 (1 + 0.02 k)`,
/// k = -10..=10, refined by a parabola through the three best; and that gain.
fn gain_peak(p: &Params, fid: Fidelity, x0: f64, f0: f64) -> (f64, f64) {
    let fs: Vec<f64> = (-10..=10).map(|k| f0 * (1.0 + 0.02 * f64::from(k))).collect();
    let gs: Vec<f64> = fs.iter().map(|&f| tube_gain(p, fid, x0, f, 0.003)).collect();
    let k = (1..fs.len() - 1).max_by(|&a, &b| gs[a].total_cmp(&gs[b])).unwrap();
    let (g0, g1, g2) = (gs[k - 1], gs[k], gs[k + 1]);
    let shift = 0.5 * (g0 - g2) / (g0 - 2.0 * g1 + g2);
    (fs[k] + shift * 0.02 * f0, g1)
}

#[test]
fn segmented_line_rings_at_its_quarter_wave_and_the_lumped_tube_does_not() {
    // Piston held (M = 1e6 kg) at x0: the line into the chamber's
    // compliance V_c resonates where cos y + (V_t/V_c) sin(y)/y = 0,
    // y = omega L/c (just above the quarter wave c/(4L) of a line into an
    // infinite volume; by 1 % at V_t/V_c = 0.027). The lumped tube only
    // delays: |Q_N/Q_0| = 1.
    let p = Params::with(&[("mass", 1.0e6)]).unwrap();
    let c = p.rt.sqrt();
    for (len, d, n, x0) in [(0.5, 4e-3, 8, 0.0), (0.5, 4e-3, 4, 0.0), (1.0, 2e-3, 16, 0.0), (0.5, 2e-3, 8, 0.045)] {
        let tube = line_tube(len, d, n);
        let fid = Fidelity { tube: Some(tube), ..Fidelity::default() };
        // the chamber's volume, with the last half segment it counts
        let ratio = tube.volume() / (p.a_a * (p.x_mid_a + x0) + 0.5 * tube.volume() / n as f64);
        let (mut lo, mut hi) = (core::f64::consts::FRAC_PI_2, core::f64::consts::PI);
        for _ in 0..100 {
            let y = 0.5 * (lo + hi);
            if y.cos() + ratio * y.sin() / y > 0.0 {
                lo = y;
            } else {
                hi = y;
            }
        }
        let f_exact = lo * c / (2.0 * core::f64::consts::PI * len);
        let quarter = c / (4.0 * len);
        let (f_peak, g_peak) = gain_peak(&p, fid, x0, f_exact);
        println!(
            "{len} m x {} mm, N {n}: c/(4L) {quarter:.1} Hz, line into V_c (V_t/V_c {ratio:.3}) {f_exact:.1} Hz, \
             measured peak {f_peak:.1} Hz ({:+.2} %, {:+.2} % from c/(4L)), gain {g_peak:.1}",
            d * 1e3,
            (f_peak / f_exact - 1.0) * 100.0,
            (f_peak / quarter - 1.0) * 100.0
        );
        assert!(g_peak > 3.0, "a resonance: {g_peak}");
        assert!((f_peak / f_exact - 1.0).abs() < 0.015, "{f_peak} vs {f_exact}");
        if ratio < 0.03 {
            assert!((f_peak / quarter - 1.0).abs() < 0.02, "{f_peak} vs c/(4L) = {quarter}");
        }
    }
    let lumped = Fidelity { tube: Some(Tube::new(0.5, 4e-3).unwrap()), ..Fidelity::default() };
    let quarter = c / 2.0;
    let gains: Vec<f64> =
        [0.5, 1.0, 1.07, 1.5].iter().map(|&k| tube_gain(&p, lumped, 0.0, k * quarter, 0.003)).collect();
    // the lumped tube's lag: |1/(1 + j ω τ)|, τ = L/sqrt(k R T), no resonance
    let tau = 0.5 / (p.k * p.rt).sqrt();
    let want: Vec<f64> = [0.5, 1.0, 1.07, 1.5]
        .iter()
        .map(|&k| 1.0 / (1.0 + (2.0 * core::f64::consts::PI * k * quarter * tau).powi(2)).sqrt())
        .collect();
    println!("lumped 0.5 m x 4 mm: |Q_N/Q_0| at 0.5, 1, 1.07, 1.5 c/(4L): {gains:?} (lag: {want:?})");
    assert!(gains.iter().zip(&want).all(|(g, w)| (g - w).abs() < 0.02 && *g < 1.0), "{gains:?} vs {want:?}");
}

#[test]
fn segmented_line_options_are_checked() {
    let p = Params::default();
    let tube = Tube::new(0.3, 4e-3).unwrap();
    for n in [0, 1, MAX_SEGMENTS + 1] {
        let e = tube.segmented(n).unwrap_err().to_string();
        assert!(e.contains("tube.segments"), "{e}");
    }
    assert!(Tube { delay: false, ..tube }.segmented(4).unwrap_err().to_string().contains("tube.delay"));
    assert_eq!(Tube::SEGMENTS_MIN, 2);
    assert!(tube.segmented(2).is_ok() && tube.segmented(MAX_SEGMENTS).is_ok());
    // a frictionless line is allowed (pure waves)
    let f = Fidelity { tube: Some(Tube { resistance: false, ..tube }.segmented(4).unwrap()), ..Fidelity::default() };
    assert!(FidelityPlant::new(p.clone(), f, 1e-4, None).is_ok());
    // a line state from outside is checked
    let fid = Fidelity { tube: Some(tube.segmented(4).unwrap()), ..Fidelity::default() };
    let l = Line::new(&p, &fid).unwrap();
    let good = LineState::rest(&l, &p, &ExtState::rest(&p));
    assert!(good.check(4).is_ok());
    let mut past = good;
    past.p[1][4] = 1.0;
    assert!(past.check(4).is_err());
    let mut negative = good;
    negative.m[0][2] = -1e-9;
    assert!(negative.check(4).is_err());
    assert!(Line::new(&p, &Fidelity { tube: Some(tube), ..Fidelity::default() }).is_none());
}

// --------------------------------------------------------- valve options

#[test]
fn deadband_shuts_the_valve_near_centre() {
    let p = Params::default();
    let fid = Fidelity {
        valve: Valve { deadband: Some(Deadband { fraction: 0.1 }), ..Valve::default() },
        ..Fidelity::default()
    };
    let s = ExtState::from_state(&p, &State::new(0.0, 0.0, 3e5, 3e5));
    let inside = Input { area_a: 0.09 * p.a_v_max, area_b: -0.09 * p.a_v_max, f_ext: 0.0 };
    let (d, fl) = extended::derivative(&p, &fid, &s, &inside, None, 0.0, None);
    assert_eq!(fl.mdot, [0.0, 0.0]);
    assert_eq!((d.p_a, d.p_b), (0.0, 0.0));
    // outside: the flow of the effective area (|a|/A - 0.1)/0.9 A
    let a = 0.55 * p.a_v_max;
    let (_, fl) = extended::derivative(&p, &fid, &s, &Input { area_a: a, area_b: -a, f_ext: 0.0 }, None, 0.0, None);
    let a_eff = 0.5 * p.a_v_max;
    assert!(rel(fl.mdot[0], a_eff * PortGains::at(&p, 3e5).g_s) < 1e-14);
    assert!(rel(fl.mdot[1], a_eff * PortGains::at(&p, 3e5).g_e) < 1e-14);
    // full command still full area
    let (_, fl) =
        extended::derivative(&p, &fid, &s, &Input { area_a: p.a_v_max, area_b: 0.0, f_ext: 0.0 }, None, 0.0, None);
    assert!(rel(fl.mdot[0], p.a_v_max * PortGains::at(&p, 3e5).g_s) < 1e-14);
}

#[test]
fn leakage_drifts_a_closed_chamber_to_the_leak_balance() {
    let p = Params::default();
    let leak = Leakage::symmetric(0.02).unwrap();
    let fid = Fidelity { valve: Valve { leakage: Some(leak), ..Valve::default() }, ..Fidelity::default() };
    // the balance pressure: supply leak in = exhaust leak out, by bisection on Eq. (4)
    let (a_s, a_e) = (leak.supply * p.a_v_max, leak.exhaust * p.a_v_max);
    let net = |pc: f64| mass_flow(&p, p.p_s, pc, a_s) - mass_flow(&p, pc, p.p_atm, a_e);
    let (mut lo, mut hi) = (p.p_atm, p.p_s);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if net(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p_star = 0.5 * (lo + hi);
    // closed valves, the piston held on its -x stop by a load: both chambers drift to p*
    let s0 = ExtState { x: -p.half_stroke(), ..ExtState::rest(&p) };
    let mut plant = FidelityPlant::new(p.clone(), fid, 1e-4, Some(s0)).unwrap();
    let s = plant.step(&Input { f_ext: 500.0, ..Input::default() }, 100_000).unwrap();
    println!(
        "leakage 2 % A_v,max both ports: p* = {p_star:.1} Pa; after 10 s P_a = {:.1}, P_b = {:.1} Pa, x = {:.4}",
        s.p_a, s.p_b, s.x
    );
    assert!(rel(s.p_a, p_star) < 1e-6 && rel(s.p_b, p_star) < 1e-6);
    // with no leakage nothing moves
    let mut tight = FidelityPlant::new(p.clone(), Fidelity::default(), 1e-4, None).unwrap();
    let s = tight.step(&Input::default(), 1000).unwrap();
    assert_eq!((s.p_a, s.p_b), (ExtState::rest(&p).p_a, ExtState::rest(&p).p_b));
}

// ----------------------------------------------------------- the whole plant

#[test]
fn all_off_equals_the_default_plant_bit_for_bit() {
    let cases = [
        Params::default(),
        Params::with(&[("polytropic_n", 1.3), ("coulomb_friction", 5.0)]).unwrap(),
        Params::with(&[("polytropic_n", 1.4), ("damping", 0.0)]).unwrap(),
    ];
    let off = Fidelity::default();
    assert!(off.is_off());
    let wall = Wall::new(0.03, 1e6, 500.0).unwrap();
    // a moving wall: the time argument matters
    let moving = Wall::new(0.03, 1e6, 500.0).unwrap().moving(2e-3, 7.0).unwrap();
    for p in &cases {
        let mut n = 0;
        for x in [-0.0515, -0.03, 0.0, 0.0299, 0.030_01, 0.0512] {
            for v in [-0.7, 0.0, 0.4] {
                for (pa, pb) in [(1.0e5, 6.6e5), (3.3e5, 2.9e5), (6.53e5, 1.01325e5)] {
                    for (aa, ab) in [(0.0, 0.0), (1.2e-5, -3e-6), (-1e-6, 4e-6)] {
                        for (w, t) in [(None, 0.0), (Some(&wall), 0.0), (Some(&moving), 0.013)] {
                            let s = State::new(x, v, pa, pb);
                            let u = Input { area_a: aa, area_b: ab, f_ext: 7.5 };
                            let (d, m) = derivative(p, &s, &u, w, t);
                            let (e, fl) = extended::derivative(p, &off, &ExtState::from_state(p, &s), &u, w, t, None);
                            let ours = [e.x, e.v, e.p_a, e.p_b];
                            for j in 0..4 {
                                assert_eq!(ours[j].to_bits(), d[j].to_bits(), "component {j} at {s:?} {u:?}");
                            }
                            assert_eq!(fl.mdot[0].to_bits(), m[0].to_bits());
                            assert_eq!(fl.mdot[1].to_bits(), m[1].to_bits());
                            assert_eq!((e.t_a, e.t_b, e.z), (0.0, 0.0, 0.0));
                            let (s1, dm) = pneuctl_core::plant::rk4_step(p, &s, &u, w, t, 1e-4);
                            let (e1, fl1) = rk4_step(p, &off, &ExtState::from_state(p, &s), &u, w, t, None, 1e-4);
                            assert_eq!(e1.state().to_array().map(f64::to_bits), s1.to_array().map(f64::to_bits));
                            assert_eq!(fl1.mdot.map(f64::to_bits), [dm[0].to_bits(), dm[1].to_bits()]);
                            n += 1;
                        }
                    }
                }
            }
        }
        assert_eq!(n, 6 * 3 * 3 * 3 * 3);
    }
    // trajectories: the stepping objects, with and without a valve lag, with a moving wall
    for (lag, w) in [(None, None), (Some(1.6e-3), None), (Some(1.6e-3), Some(moving))] {
        let p = Params::default();
        let mut plant = Plant::new(p.clone(), 1e-4, None).unwrap();
        plant.set_valve_lag(lag).unwrap();
        plant.set_wall(w);
        let mut ours = FidelityPlant::new(p.clone(), off, 1e-4, None).unwrap();
        ours.set_valve_lag(lag).unwrap();
        ours.set_wall(w);
        for i in 0..300 {
            let a = 1.1e-5 * (f64::from(i) * 0.05).sin();
            let u = Input { area_a: a, area_b: -0.7 * a, f_ext: 3.0 };
            let s = plant.step(&u, 7).unwrap();
            let e = ours.step(&u, 7).unwrap();
            assert_eq!(e.state().to_array().map(f64::to_bits), s.to_array().map(f64::to_bits), "step {i}");
            assert_eq!(ours.valve_area().map(f64::to_bits), plant.valve_area().map(f64::to_bits));
            assert_eq!(
                ours.totals().valve.map(f64::to_bits),
                [plant.mass_in()[0].to_bits(), plant.mass_in()[1].to_bits()]
            );
            assert_eq!(ours.t().to_bits(), plant.t().to_bits());
        }
    }
}

#[test]
fn the_full_plant_conserves_mass_and_energy() {
    let p = Params::default();
    let fid = everything(&p);
    fid.validate().unwrap();
    let s0 = ExtState { t_a: 300.0, ..ExtState::from_state(&p, &State::new(-0.01, 0.0, 2.5e5, 3.5e5)) };
    let mut plant = FidelityPlant::new(p.clone(), fid, 2e-5, Some(s0)).unwrap();
    plant.set_valve_lag(Some(1.6e-3)).unwrap();
    plant.set_wall(Some(Wall::new(0.035, 1e5, 200.0).unwrap()));
    let (mut worst_m, mut worst_e) = (0.0_f64, 0.0_f64);
    for i in 0..200 {
        let a = 1.2e-5 * (f64::from(i) * 0.09).sin();
        let u = Input { area_a: a, area_b: -a, f_ext: 5.0 };
        plant.step(&u, 25).unwrap();
        let (m, e) = balances(&plant, &s0);
        worst_m = worst_m.max(m[0]).max(m[1]);
        worst_e = worst_e.max(e[0]).max(e[1]);
    }
    let s = plant.state();
    println!(
        "full plant, 0.1 s, every option on: x {:.4} m, T {:.1}/{:.1} K, z {:.2e} m, delay {} steps; \
         worst mass balance {worst_m:.1e}, worst energy balance {worst_e:.1e}",
        s.x,
        s.t_a,
        s.t_b,
        s.z,
        plant.delay_steps()
    );
    // The chambers' RK4 error in m = P V/(R T), relative to the net valve
    // mass: 1.1e-9 since the tube's delay became a lag (it was below 1e-9
    // with the ring buffer); the air in transit itself is exact.
    assert!(worst_m < 2e-9 && worst_e < 1e-9);
    // (no allocation in a step, all options on: tests/no_alloc.rs)
}

#[test]
fn bad_options_are_errors() {
    let p = Params::default();
    let bad = [
        Fidelity { heat: Some(HeatTransfer { h: -1.0, ..HeatTransfer::new(&p) }), ..Fidelity::default() },
        Fidelity { tube: Some(Tube { length: f64::NAN, ..Tube::new(1.0, 4e-3).unwrap() }), ..Fidelity::default() },
        Fidelity {
            friction: Some(Friction::LuGre(LuGre { sigma0: 0.0, ..LuGre::canudas_1995() })),
            ..Fidelity::default()
        },
        Fidelity {
            valve: Valve { leakage: Some(Leakage { supply: 1.5, exhaust: 0.0 }), ..Valve::default() },
            ..Fidelity::default()
        },
    ];
    for f in bad {
        assert!(f.validate().is_err(), "{f:?}");
        assert!(FidelityPlant::new(p.clone(), f, 1e-4, None).is_err());
    }
    let mut plant = FidelityPlant::new(p.clone(), Fidelity::default(), 1e-4, None).unwrap();
    assert!(plant.step(&Input { area_a: 1.0, ..Input::default() }, 1).is_err());
    assert!(plant.reset(Some(ExtState { t_a: -1.0, ..ExtState::rest(&p) })).is_err());
    // options save and load (the snapshot format), and a bad one is refused on load
    let f = everything(&p);
    let back: Fidelity = snapshot::load(&snapshot::save(&f).unwrap()).unwrap();
    assert_eq!(back, f);
    let off: Fidelity = snapshot::load(&snapshot::save(&Fidelity::default()).unwrap()).unwrap();
    assert!(off.is_off());
    let bad = Fidelity { heat: Some(HeatTransfer { h: -1.0, ..HeatTransfer::new(&p) }), ..Fidelity::default() };
    assert!(snapshot::load::<Fidelity>(&snapshot::save(&bad).unwrap()).is_err());
}

// ---------------------------------------------------------------- stiffness

#[test]
fn stiffness_of_the_true_plant() {
    let p = Params::default();
    let off = Fidelity::default();
    let s = ExtState { t_a: 330.0, t_b: 270.0, ..ExtState::from_state(&p, &State::new(0.012, 0.0, 4.1e5, 2.2e5)) };
    let k_t = extended::stiffness(&p, &off, &s, Process::Isothermal);
    let k_s = extended::stiffness(&p, &off, &s, Process::Adiabatic);
    // Eq. (18) with n = 1 and n = k
    let eq18 = stiffness(&p, &s.state());
    let p14 = Params::with(&[("polytropic_n", 1.4)]).unwrap();
    assert!(rel(k_t, eq18) < 1e-14, "{k_t} vs {eq18}");
    assert!(rel(k_s, stiffness(&p14, &s.state())) < 1e-14);
    assert!(rel(k_s / k_t, p.k) < 1e-14);
    // finite differences at fixed masses and entropies / temperatures
    let force = |pa: f64, pb: f64| pa * p.a_a - pb * p.a_b - p.p_atm * p.a_r;
    let fd = |n: f64, f: &Fidelity| {
        let h = 1e-7;
        let (va, vb) = chamber_volumes(&p, f, s.x);
        let at = |dx: f64| {
            let (va1, vb1) = chamber_volumes(&p, f, s.x + dx);
            force(s.p_a * (va / va1).powf(n), s.p_b * (vb / vb1).powf(n))
        };
        -(at(h) - at(-h)) / (2.0 * h)
    };
    assert!(rel(fd(p.k, &off), k_s) < 1e-6);
    assert!(rel(fd(1.0, &off), k_t) < 1e-6);
    // with a tube's dead volume the stiffness drops, and the formula still holds
    let tubed = Fidelity { tube: Some(Tube::new(1.0, 4e-3).unwrap()), ..off };
    let k_tube = extended::stiffness(&p, &tubed, &s, Process::Adiabatic);
    assert!(rel(fd(p.k, &tubed), k_tube) < 1e-6);
    assert!(k_tube < 0.8 * k_s);
    // the thermal time constant and the frequency-dependent index
    let (va, _) = chamber_volumes(&p, &off, s.x);
    let (aw, _) = thermal::wall_areas(&p, p.x_mid_a + s.x, p.x_mid_b - s.x);
    let tau = thermal::thermal_time_constant(s.p_a, s.t_a, va, aw, HeatTransfer::H_DEFAULT, p.k);
    let (n_re, n_im) = thermal::polytropic_index(1.0 / tau, tau, p.k);
    println!(
        "stiffness at x = 12 mm: isothermal {k_t:.0} N/m (Eq. (18)), adiabatic {k_s:.0} N/m, with 1 m x 4 mm tubes {k_tube:.0} N/m; \
         chamber a thermal time constant {tau:.3} s (h = 30), n(j/tau) = {n_re:.3} + {n_im:.3} j"
    );
    assert!((n_re - 1.2).abs() < 1e-12 && (n_im - 0.2).abs() < 1e-12);
    // with the energy equation on, the rest state's stiffness is the adiabatic one of its pressures
    let hot = Fidelity { heat: Some(HeatTransfer::new(&p)), ..off };
    assert_eq!(extended::stiffness(&p, &hot, &s, Process::Adiabatic), k_s);
}

// ---------------------------------------------------------------- snapshots

#[test]
fn a_restored_full_plant_continues_bitwise() {
    // Every option on, mid-run (tube lines full of flow in transit, or the
    // segmented lines sloshing; LuGre bristles deflected, temperatures off
    // the wall's): the snapshot holds the whole changing state, so the copy
    // and the original step alike.
    let p = Params::default();
    let lumped = everything(&p);
    let segmented = Fidelity { tube: Some(line_tube(0.5, 4e-3, 8)), ..lumped };
    for fid in [lumped, segmented] {
        let mut plant = FidelityPlant::new(p.clone(), fid, 2e-5, None).unwrap();
        plant.set_valve_lag(Some(1.6e-3)).unwrap();
        plant.set_wall(Some(Wall::new(0.02, 1e5, 200.0).unwrap().moving(1e-3, 3.0).unwrap()));
        let drive = |pl: &mut FidelityPlant, i: i32| {
            let a = 1.2e-5 * (f64::from(i) * 0.11).sin();
            pl.step(&Input { area_a: a, area_b: -a, f_ext: 1.0 }, 9).unwrap()
        };
        for i in 0..50 {
            drive(&mut plant, i);
        }
        assert!(plant.mass_in_transit()[0] != 0.0 && plant.state().z != 0.0 && plant.state().t_a != p.t);
        assert_eq!(
            plant.line().is_some_and(|(_, ls)| ls.q[0][3] != 0.0),
            fid.tube.is_some_and(|t| t.segments.is_some())
        );
        let mut copy: FidelityPlant = snapshot::load(&snapshot::save(&plant).unwrap()).unwrap();
        assert_eq!(copy, plant);
        for i in 50..120 {
            let a = drive(&mut plant, i);
            let b = drive(&mut copy, i);
            assert_eq!(a.to_array().map(f64::to_bits), b.to_array().map(f64::to_bits), "step {i}");
        }
        assert_eq!(copy.totals(), plant.totals());
        assert_eq!(copy.line(), plant.line());
        assert_eq!(copy.t().to_bits(), plant.t().to_bits());
        // truncated bytes are refused, not misread
        let bytes = snapshot::save(&plant).unwrap();
        assert!(snapshot::load::<FidelityPlant>(&bytes[..bytes.len() - 1]).is_err());
        // reset empties the lumped tubes and puts the lines at rest at the chambers' pressures
        plant.reset(None).unwrap();
        if let Some((l, ls)) = plant.line() {
            assert!((0..l.n).all(|i| ls.p[0][i] == plant.state().p_a && ls.q[1][i] == 0.0));
        } else {
            assert_eq!(plant.mass_in_transit(), [0.0; 2]);
        }
    }
}

#[test]
fn true_stiffness_is_eq18_on_the_default_plant_and_adiabatic_with_the_energy_equation() {
    let p = Params::default();
    let s = ExtState::from_state(&p, &State::new(0.01, 0.0, 4e5, 2.5e5));
    let off = Fidelity::default();
    assert_eq!(extended::true_stiffness(&p, &off, &s).to_bits(), stiffness(&p, &s.state()).to_bits());
    let hot = Fidelity { heat: Some(HeatTransfer::new(&p)), ..off };
    assert!(rel(extended::true_stiffness(&p, &hot, &s), p.k * stiffness(&p, &s.state())) < 1e-14);
    let tubed = Fidelity { tube: Some(Tube::new(1.0, 4e-3).unwrap()), ..off };
    let kt = extended::true_stiffness(&p, &tubed, &s);
    assert!(
        kt < stiffness(&p, &s.state()) && rel(kt, extended::stiffness(&p, &tubed, &s, Process::Isothermal)) < 1e-14
    );
}

// ------------------------------------------ open ports at their sources (review)

/// p_a's peak-to-peak (Pa), its mean and T_a's mean (K) over the last 0.1 s
/// of 4 s with valve a held open to supply and b to exhaust, from rest.
fn held_open(fid: Fidelity, dt: f64) -> (f64, f64, f64) {
    let p = Params::default();
    let mut plant = FidelityPlant::new(p.clone(), fid, dt, None).unwrap();
    let u = Input { area_a: p.a_v_max, area_b: -p.a_v_max, f_ext: 0.0 };
    let (n, m) = ((4.0 / dt).round() as usize, (0.1 / dt).round() as usize);
    plant.step(&u, n - m).unwrap();
    let (mut lo, mut hi, mut sum_p, mut sum_t) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0.0);
    for _ in 0..m {
        let s = plant.step(&u, 1).unwrap();
        lo = lo.min(s.p_a);
        hi = hi.max(s.p_a);
        sum_p += s.p_a;
        sum_t += s.t_a;
    }
    (hi - lo, sum_p / m as f64, sum_t / m as f64)
}

#[test]
fn a_steady_open_valve_settles_through_the_lumped_tube() {
    // Review: with the tube's delay as a pure delay, p_a held a 790-890 Pa
    // limit cycle at 280 Hz (1.5 kPa on the full plant), pumping warm air in.
    let p = Params::default();
    let tube = Fidelity { tube: Some(Tube::new(0.3, 4e-3).unwrap()), ..Fidelity::default() };
    let full = Fidelity::full(&p).unwrap();
    // 1 m without resistance, with the energy equation: a 36 kPa limit cycle at 90 Hz before
    let free = Fidelity {
        tube: Some(Tube { resistance: false, ..Tube::new(1.0, 4e-3).unwrap() }),
        heat: Some(HeatTransfer::new(&p)),
        ..Fidelity::default()
    };
    for (name, fid, dt) in [
        ("tube", tube, 1e-4),
        ("tube", tube, 2e-5),
        ("full plant", full, 1e-4),
        ("full plant", full, 2e-5),
        ("1 m free tube", free, 1e-4),
    ] {
        let (ptp, mean, t_a) = held_open(fid, dt);
        let undelayed = Fidelity { tube: fid.tube.map(|t| Tube { delay: false, ..t }), ..fid };
        let (_, _, t_ref) = held_open(undelayed, dt);
        println!(
            "{name}, dt {dt}: p_a peak to peak {ptp:.3e} Pa over the last 0.1 s of 4 s, mean {mean:.2} Pa, \
             T_a {t_a:.3} K ({t_ref:.3} K without the delay)"
        );
        assert!(ptp < 1.0, "{name} at dt {dt}: {ptp} Pa");
        assert!((mean - p.p_s).abs() < 10.0, "{mean}");
        // no warm air pumped in: the chamber as warm as without the delay
        assert!((t_a - t_ref).abs() < 0.05, "{t_a} vs {t_ref}");
    }
}

#[test]
fn an_open_port_at_its_source_keeps_the_first_law() {
    // Review: a rigid adiabatic chamber 1 kPa below supply at 400 K, valve
    // open: T_a fell to 349.7 K in 1 s at dt = 1e-4 (400.02 K by the first
    // law); vented from 1 kPa above P_atm at 250 K, it warmed to 262.7 K.
    let p = Params::with(&[("mass", 1.0e6)]).unwrap();
    for law in [FlowLaw::Isentropic, FlowLaw::iso_matching(&p).unwrap()] {
        let fid = Fidelity {
            valve: Valve { law, ..Valve::default() },
            heat: Some(HeatTransfer { h: 0.0, ..HeatTransfer::new(&p) }),
            ..Fidelity::default()
        };
        for (fill, t0) in [(true, 400.0), (false, 250.0)] {
            let (p_a, area) = if fill { (p.p_s - 1e3, p.a_v_max) } else { (p.p_atm + 1e3, -p.a_v_max) };
            // the piston balanced (and 1e6 kg): a rigid chamber a
            let p_b = (p_a * p.a_a - p.p_atm * p.a_r) / p.a_b;
            let s0 = ExtState { t_a: t0, ..ExtState::from_state(&p, &State::new(0.0, 0.0, p_a, p_b)) };
            let mut plant = FidelityPlant::new(p.clone(), fid, 1e-4, Some(s0)).unwrap();
            plant.step(&Input { area_a: area, area_b: 0.0, f_ext: 0.0 }, 10_000).unwrap();
            let s = plant.state();
            let (v, _) = chamber_volumes(&p, &fid, s.x);
            // first law of the rigid adiabatic chamber: U = P V/(k-1) changes by the enthalpy
            // carried in (at T_s) or out (isentropic: the chamber's air expands in place)
            let t_first = if fill {
                let dm = v * (s.p_a - p_a) / (p.k * p.r * p.t);
                s.p_a * v / ((p_a * v / (p.r * t0) + dm) * p.r)
            } else {
                t0 * (s.p_a / p_a).powf((p.k - 1.0) / p.k)
            };
            let moved = plant.totals().valve[0];
            let needed = chamber_masses(&p, &fid, &s).0 - chamber_masses(&p, &fid, &s0).0;
            println!(
                "{law:?} {}: T_a {:.3} K, first law {t_first:.3} K; valve {moved:.4e} kg, chamber {needed:.4e} kg",
                if fill { "filling" } else { "venting" },
                s.t_a
            );
            assert!((s.t_a - t_first).abs() < 0.1, "{} vs {t_first}", s.t_a);
            assert!(rel(moved, needed) < 1e-3, "{moved} vs {needed}");
        }
    }
}

#[test]
fn the_documented_datasheet_figures() {
    // Issue 20, item 11: the figures the docs state, from the code's own laws.
    // A Qn referenced to 101.3 kPa gauge (p_1 = 701.325 kPa, p_2 = 601.325 kPa) against 100 kPa:
    for b in [0.2, 0.3, 0.4, 0.5] {
        let unit = Iso6358::new(1e-8, b, 0.5).unwrap();
        let c_anr = 1.0 / (700e3 * unit.ratio_factor(600.0 / 700.0));
        let c_gauge = 1.0 / (701.325e3 * unit.ratio_factor(601.325 / 701.325));
        let d = c_gauge / c_anr - 1.0;
        println!("b {b}: C from a 101.3 kPa-referenced Qn {:+.4} %", d * 100.0);
        assert!(d < -1.0e-3 && d > -1.11e-3, "{d}");
    }
    // Leakage 1e-3 of the paper's valve, l/min ANR: 0.785 from supply (choked), 0.36 to
    // exhaust from 3 bar absolute, 0.785 from supply pressure.
    let p = Params::default();
    let valve = Valve { leakage: Some(Leakage::symmetric(1e-3).unwrap()), ..Valve::default() };
    let (a_s, a_e) = valve.openings(&p, 0.0);
    let lpm = |q: f64| q / RHO0_ANR * 60_000.0;
    let g3 = port_gains(&p, &valve.law, 3e5, p.t, p.t);
    let gs = port_gains(&p, &valve.law, p.p_s, p.t, p.t);
    let (supply, exhaust, at_supply) = (lpm(a_s * g3.g_s), lpm(-a_e * g3.g_e), lpm(-a_e * gs.g_e));
    println!(
        "leakage 1e-3: {supply:.4} l/min ANR from supply, {exhaust:.4} to exhaust at 3 bar, {at_supply:.4} at P_s"
    );
    assert!((supply - 0.785).abs() < 5e-4 && (exhaust - 0.361).abs() < 5e-4 && (at_supply - 0.785).abs() < 5e-4);
    // a Qn in Nl/min (DIN 1343, 1.2922 kg/m^3) read as ANR: 9.1 % too little mass
    assert!((1.2922 / RHO0_ANR - 1.0905).abs() < 5e-5);
}
