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
//! `Reference::sine` (its sin_cos is libm's in both builds: bitwise too).
//! `sensors`: noisy, quantized sensors (their filter's `exp` at
//! construction, the noise's normal draws) measuring those states, then a
//! hash of the bits of 10^6 further measurements (the normal's rare tail).
//! `loop`: the same controllers closing the loop on the plant (RK4, 10
//! substeps of 0.1 ms), the plant's state and the areas each sample; here
//! the plant's own math (`math::platform`: tanh of the Coulomb friction, if
//! on) may differ between the builds, the controller's may not.
//!
//! The library is built without `std` when asked; this program uses `std`
//! only to print.

use pneuctl_core::control::{Mode, PositionController, SlidingModeController};
use pneuctl_core::model::State;
use pneuctl_core::params::Params;
use pneuctl_core::plant::{Input, Plant};
use pneuctl_core::reference::Reference;
use pneuctl_core::sensors::{SensorSpec, Sensors};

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

/// The states the controller is fed: a little behind the reference `r`.
fn measured(r: &[f64; 4]) -> State {
    State { x: 0.9 * r[0], v: 0.9 * r[1], p_a: 3.8e5 + 2e4 * r[0] / 0.04, p_b: 3.4e5 - 2e4 * r[0] / 0.04 }
}

/// Noisy sensors measuring the Fig. 4 states: 2000 samples, then a hash.
fn sensors() -> Result<(), pneuctl_core::CoreError> {
    let spec = SensorSpec {
        pressure_noise: 2e3,
        pressure_resolution: 50.0,
        force_noise: 0.5,
        force_resolution: 0.01,
        velocity_cutoff: 150.0,
        seed: 7,
        ..SensorSpec::default()
    };
    let mut sensors = Sensors::new(spec, 1e-3)?;
    let mut hash = 0xcbf2_9ce4_8422_2325_u64;
    for i in 0..1_002_000_u32 {
        let t = f64::from(i % 2000) * 1e-3;
        let m = sensors.measure(&measured(&fig4_samples(t).0), 10.0 * t);
        let out = [m.state.x, m.state.v, m.state.p_a, m.state.p_b, m.f_env];
        if i < 2000 {
            println!("{}", bits(&out));
        } else {
            for x in out {
                hash = (hash ^ x.to_bits()).wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    println!("hash of 10^6 more {hash:016x}");
    Ok(())
}

fn main() -> Result<(), pneuctl_core::CoreError> {
    let what = std::env::args().nth(1).unwrap_or_else(|| "controller".into());
    if what == "sensors" {
        return sensors();
    }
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
        let s = if what == "loop" { plant.state() } else { measured(&r) };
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
