//! The work of benches/capi_step.c on the Rust crate called directly
//! (`SlidingModeController::step`, `Plant::step`): benches/capi_cost.py
//! compares the two. Prints the same line as the C program; the checks are
//! equal when the work is.

use std::time::Instant;

use pneuctl_core::{Input, Mode, Params, Plant, SlidingModeController, State};

const N: usize = 2000;

fn main() {
    let mut args = std::env::args().skip(1);
    let rounds: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(50);
    let plant_steps: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(200_000);
    let p = Params::default();
    let mut c = SlidingModeController::new(
        p.clone(),
        SlidingModeController::DEFAULT_KAPPA,
        SlidingModeController::DEFAULT_PHI,
        Mode::Track,
    )
    .expect("defaults are valid");
    let mut plant = Plant::new(p, 1e-4, None).expect("defaults are valid");
    // The C program's inputs, computed alike (libm's sin and cos, unfused).
    let w = std::f64::consts::PI * 0.5 * 2.0;
    let (m, dem): (Vec<State>, Vec<[f64; 4]>) = (0..N)
        .map(|i| {
            let t = i as f64 * 1e-3;
            let (x, v) = (0.04 * (w * t).sin(), 0.04 * w * (w * t).cos());
            let s = State::new(0.9 * x, 0.9 * v, 3.8e5 + 5e5 * x, 3.4e5 - 5e5 * x);
            let d = [
                50.0 * (w * t).sin(),
                50.0 * w * (w * t).cos(),
                8000.0 + 3000.0 * (w * t).sin(),
                3000.0 * w * (w * t).cos(),
            ];
            (s, d)
        })
        .unzip();
    let mut check = 0.0;
    let t0 = Instant::now();
    for _ in 0..rounds {
        for (s, d) in m.iter().zip(&dem) {
            let a = c.step(s, d[0], d[1], d[2], d[3]).expect("valid inputs");
            check += a[0] - a[1];
        }
    }
    let smc_ns = t0.elapsed().as_secs_f64() / (rounds * N) as f64 * 1e9;
    // The same calls through the extern "C" entry, from Rust: the wrapper's own cost, in this process.
    let abi_ns = abi_smc(&m, &dem, rounds);
    let t1 = Instant::now();
    for i in 0..plant_steps {
        let a = if (i / 500) % 2 == 0 { 2e-7 } else { -2e-7 };
        plant.step(&Input { area_a: a, area_b: -a, f_ext: 0.0 }, 1).expect("a bounded run");
    }
    let plant_ns = t1.elapsed().as_secs_f64() / plant_steps as f64 * 1e9;
    println!(
        "smc_ns {smc_ns:.2} plant_ns {plant_ns:.2} check {} {} abi_smc_ns {abi_ns:.2}",
        hex(check),
        hex(plant.state().x)
    );
}

/// ns per `pneuctl_smc_step` called from Rust on the inputs `m`, `dem`.
fn abi_smc(m: &[State], dem: &[[f64; 4]], rounds: usize) -> f64 {
    use std::ptr::{null, null_mut};
    let (mut p, mut h) = (null_mut(), null_mut());
    let mut area = [0.0; 2];
    // SAFETY: valid pointers, as a C caller passes them; the handles are destroyed once.
    unsafe {
        pneuctl::pneuctl_params_new(null(), null(), 0, null_mut(), 0, &raw mut p);
        pneuctl::pneuctl_smc_new(p, null(), null(), 0, null_mut(), 0, &raw mut h);
        let t = Instant::now();
        for _ in 0..rounds {
            for (s, d) in m.iter().zip(dem) {
                let st = pneuctl::PneuctlState { x: s.x, v: s.v, p_a: s.p_a, p_b: s.p_b };
                pneuctl::pneuctl_smc_step(h, &raw const st, d[0], d[1], d[2], d[3], area.as_mut_ptr());
            }
        }
        let ns = t.elapsed().as_secs_f64() / (rounds * m.len()) as f64 * 1e9;
        pneuctl::pneuctl_smc_destroy(h);
        pneuctl::pneuctl_params_destroy(p);
        ns
    }
}

/// `v` as C's `%a` prints it (normal numbers; 0 as "0x0p+0").
fn hex(v: f64) -> String {
    if v == 0.0 {
        return if v.is_sign_negative() { "-0x0p+0".into() } else { "0x0p+0".into() };
    }
    let bits = v.to_bits();
    let sign = if bits >> 63 == 1 { "-" } else { "" };
    let exp = i64::try_from((bits >> 52) & 0x7ff).unwrap_or(0) - 1023;
    let mut mant = format!("{:013x}", bits & ((1 << 52) - 1));
    while mant.ends_with('0') {
        mant.pop();
    }
    let dot = if mant.is_empty() { String::new() } else { format!(".{mant}") };
    format!("{sign}0x1{dot}p{exp:+}")
}
