//! The control path's outputs on the Fig. 4 samples as bits, one sample a
//! line, for comparing the std build with the no_std one (`.ci/capi` runs it
//! built both ways and compares the bytes):
//!
//!     cargo run -q -p pneuctl-core --example control_bits -- controller > std.txt
//!     cargo run -q -p pneuctl-core --example control_bits --no-default-features -- controller > nostd.txt
//!     cmp std.txt nostd.txt
//!
//! `controller`: the parameters' derived constants, then at 1 kHz for 2 s
//! the position loop's F_d, dF_d and the sliding-mode controller's two
//! valve areas on the Fig. 4 samples (x_d = 0.04 sin(πt) m, K_d = 8000 +
//! 3000 sin(πt) N/m, computed here, by this program's std), fed measured
//! states a little behind the reference (the states of
//! `examples/c/no_malloc.c`): the controller alone, no plant. Bitwise equal
//! in both builds (the guarantee).
//! `reference`: the same, with the samples from the library's
//! `Reference::sine` (its sin_cos is the build's: glibc's or libm's, which
//! differ in the last bit on some arguments: not bitwise in both builds).
//! `loop`: the same controllers closing the loop on the plant (RK4, 10
//! substeps of 0.1 ms), the plant's state and the areas each sample; here
//! the plant's own math (tanh of the Coulomb friction, if on) may differ
//! between the builds, the controller's may not.
//!
//! The library is built without `std` when asked; this program uses `std`
//! only to print.

use pneuctl_core::control::{Mode, PositionController, SlidingModeController};
use pneuctl_core::model::State;
use pneuctl_core::params::Params;
use pneuctl_core::plant::{Input, Plant};
use pneuctl_core::reference::Reference;

fn bits(v: &[f64]) -> String {
    v.iter().map(|x| format!("{:016x}", x.to_bits())).collect::<Vec<_>>().join(" ")
}

/// The Fig. 4 references and their derivatives at `t`, by std's sin_cos.
fn fig4_samples(t: f64) -> ([f64; 4], [f64; 4]) {
    let w = std::f64::consts::PI;
    let (s, c) = (w * t).sin_cos();
    let sine = |a: f64, offset: f64| [offset + a * s, a * w * c, -a * w * w * s, -a * w * w * w * c];
    (sine(0.04, 0.0), sine(3000.0, 8000.0))
}

fn main() -> Result<(), pneuctl_core::CoreError> {
    let what = std::env::args().nth(1).unwrap_or_else(|| "controller".into());
    let p = Params::default();
    println!("params {}", bits(&[p.c_r, p.choked_coef, p.unchoked_coef]));
    let mut smc = SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1e3], Mode::Track)?;
    let outer = PositionController::new(p.clone(), 20.0)?;
    let x_ref = Reference::sine(0.04, 0.5, 0.0, 0.0)?;
    let k_ref = Reference::sine(3000.0, 0.5, 8000.0, 0.0)?;
    let mut plant = Plant::new(p.clone(), 1e-4, Some(State::rest(&p)))?;
    for i in 0..2000_u32 {
        let t = f64::from(i) * 1e-3;
        let (r, kr) = if what == "controller" { fig4_samples(t) } else { (x_ref.eval(t), k_ref.eval(t)) };
        let s = if what == "loop" {
            plant.state()
        } else {
            State { x: 0.9 * r[0], v: 0.9 * r[1], p_a: 3.8e5 + 2e4 * r[0] / 0.04, p_b: 3.4e5 - 2e4 * r[0] / 0.04 }
        };
        let (f_d, df_d) = outer.step(&s, &r);
        let area = smc.step(&s, f_d, df_d, kr[0], kr[1])?;
        if what == "loop" {
            plant.step(&Input { area_a: area[0], area_b: area[1], f_ext: 0.0 }, 10)?;
            println!("{} {}", bits(&[t, s.x, s.v, s.p_a, s.p_b]), bits(&area));
        } else {
            println!("{} {}", bits(&[t, f_d, df_d]), bits(&area));
        }
    }
    Ok(())
}
