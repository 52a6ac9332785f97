//! Issue 27's measurement without Python, for `perf stat` / `perf record`:
//! one process runs one workload `--reps` times and prints its cost per step.
//!
//! - `simulate`: the Fig. 4 run (`benches/run.py`'s loop: 2 s, 1 kHz
//!   controller, 10 RK4 substeps), no trace, 20 calls a rep; ns per control
//!   step.
//! - `scalar`, `sse2`, `avx2`, `avx512`: the batch of `benches/run.py`
//!   (`--runs` runs of 0.2 s from x0 evenly spaced in ±0.03 m, else at rest),
//!   on the calling thread, final states only, on that SIMD path; ns per instance-step.
//!
//! ```text
//! cargo build --profile bench -p pneuctl-bench --example issue27
//! perf stat -e instructions,cycles target/release/examples/issue27 avx2 --reps 5
//! ```
//!
//! Prints the best of the reps, wall time and the process's CPU time (the
//! latter robust to other jobs on the machine; `perf stat`'s counts cover
//! all reps: divide by `reps x steps`, which it prints too).

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use pneuctl_core::batch::simulate_batch_here;
use pneuctl_core::lanes::isa::{Avx2, Avx2x2, Avx512x2, Sse2x2, Tables, F};
use pneuctl_core::lanes::kernel::Kernel;
use pneuctl_core::lanes::plant::{Clock, Consts, Group, Inputs, Lags, State as Lanes, Walls};
use pneuctl_core::model::State;
use pneuctl_core::reference::Reference;
use pneuctl_core::sim::{simulate, ForceDemand, Record, Row, Setup, ValveController};
use pneuctl_core::{Mode, Params, PositionController, SimdPath, SlidingModeController};

/// The Fig. 4 scenario of `benches/peers.py`, `duration` s, no trace.
fn fig4(p: &Params, duration: f64) -> Setup {
    let ctrl = SlidingModeController::new(p.clone(), [5e3, 5e5], [10.0, 1000.0], Mode::Track).expect("valid gains");
    Setup {
        plant: p.clone(),
        initial: None,
        ctrl: ValveController::Independent(ctrl),
        demand: ForceDemand::Position {
            outer: PositionController::new(p.clone(), 20.0).expect("valid lambda"),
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
        duration,
        record_every: 0,
    }
}

/// CPU time of this thread so far, s (`/proc/thread-self/schedstat`, ns):
/// unlike wall time, not inflated by other jobs taking the core away.
fn cpu_time() -> f64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap_or_default();
    s.split_whitespace().next().and_then(|v| v.parse::<u64>().ok()).unwrap_or(0) as f64 * 1e-9
}

/// A run's recorder that keeps nothing but its end.
struct End(Option<State>);

impl Record for End {
    fn record(&mut self, _: &[Row]) {}
    fn restart(&mut self) {}
    fn finish(&mut self, end: pneuctl_core::Result<State>) -> pneuctl_core::Result<()> {
        self.0 = Some(end?);
        Ok(())
    }
}

/// Wall and CPU time of `f`, s.
fn timed(f: impl FnOnce()) -> (f64, f64) {
    let (t, c) = (Instant::now(), cpu_time());
    f();
    (t.elapsed().as_secs_f64(), cpu_time() - c)
}

/// One controller period of 16 runs from moving states, valves open either
/// way (as the `lanes` criterion bench), `W` runs at a time on `isa`,
/// `periods` times; s of wall and CPU time.
fn kernel<const W: usize, I: Kernel<W>>(isa: I, periods: usize) -> (f64, f64) {
    const RUNS: usize = 16;
    let p = Params::default();
    let a = p.a_v_max;
    let at = |i: usize| i as f64 / RUNS as f64;
    let group = Group {
        consts: Consts::new(isa, [&p; W]),
        walls: Walls::new(isa, [None; W]),
        lags: Lags::new(isa, [None; W], 1e-4),
        dt: 1e-4,
        substeps: 10,
        tables: Tables::new(&[&*p.flow; W]),
    };
    timed(|| {
        for _ in 0..periods {
            for first in (0..RUNS).step_by(W) {
                let f = |g: &dyn Fn(f64) -> f64| F::from_fn(isa, |i| g(at(first + i)));
                let mut st = Lanes {
                    x: f(&|f| -0.03 + 0.06 * f),
                    v: f(&|f| 0.1 - 0.2 * f),
                    p_a: f(&|f| 2.0e5 + 3.0e5 * f),
                    p_b: f(&|f| 5.0e5 - 3.0e5 * f),
                    area_a: F::splat(isa, 0.0),
                    area_b: F::splat(isa, 0.0),
                    mass_a: F::splat(isa, 0.0),
                    mass_b: F::splat(isa, 0.0),
                };
                let u = Inputs {
                    area_a: f(&|f| a * (0.8 - 1.6 * f)),
                    area_b: f(&|f| a * (-0.6 + 1.2 * f)),
                    f_ext: F::splat(isa, 0.0),
                    f_env: F::splat(isa, 0.0),
                };
                std::hint::black_box(isa.period::<false>(std::hint::black_box(&group), &mut st, &u, &Clock::at(0)));
                std::hint::black_box(st);
            }
        }
    })
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let what = args.first().map_or("simulate", String::as_str).to_string();
    let opt = |name: &str, default: usize| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map_or(default, |v| v.parse().expect("a count"))
    };
    let (reps, runs) = (opt("--reps", 5), opt("--runs", 2000));
    let p = Params::default();
    let mut times = Vec::new();
    let steps;
    if let Some(k) = what.strip_prefix("kernel-") {
        let periods = 10_000;
        steps = periods * 16 * 10;
        for _ in 0..reps {
            times.push(match k {
                "sse2x2" => kernel(Sse2x2::new().expect("SSE2"), periods),
                "avx2" => kernel(Avx2::new().expect("AVX2 on this CPU"), periods),
                "avx2x2" => kernel(Avx2x2::new().expect("AVX2 on this CPU"), periods),
                "avx512x2" => kernel(Avx512x2::new().expect("AVX-512 on this CPU"), periods),
                _ => panic!("no kernel {k}"),
            });
        }
    } else if what == "simulate" {
        // 20 calls a rep: a rep long enough for the CPU clock's resolution
        let s = fig4(&p, 2.0);
        steps = 20 * 2000;
        for _ in 0..reps {
            times.push(timed(|| {
                for _ in 0..20 {
                    std::hint::black_box(simulate(std::hint::black_box(&s)).expect("runs"));
                }
            }));
        }
    } else {
        let path = SimdPath::parse(&what).expect("a SIMD path").checked().expect("on this CPU");
        let setups: Vec<Setup> = (0..runs)
            .map(|i| {
                let mut s = fig4(&p, 0.2);
                let mut s0 = State::rest(&p);
                s0.x = if runs > 1 { -0.03 + 0.06 * i as f64 / (runs - 1) as f64 } else { 0.0 };
                s.initial = Some(s0);
                s
            })
            .collect();
        steps = runs * 200;
        let go = AtomicBool::new(true);
        let mut out: Vec<End> = (0..runs).map(|_| End(None)).collect();
        for _ in 0..reps {
            times.push(timed(|| {
                // on this thread (its CPU time is the batch's)
                for r in simulate_batch_here(&setups, &mut out, &go, path).expect("a valid batch") {
                    r.expect("the run ends");
                }
            }));
        }
    }
    let ns = |t: f64| t / steps as f64 * 1e9;
    let best = |f: fn(&(f64, f64)) -> f64| ns(times.iter().map(f).fold(f64::INFINITY, f64::min));
    println!(
        "{what}: {:.1} ns/step wall, {:.1} CPU (best of {reps} reps x {steps} steps)",
        best(|t| t.0),
        best(|t| t.1)
    );
}
