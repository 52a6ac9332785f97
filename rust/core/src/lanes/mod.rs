//! Runs side by side in SIMD lanes, for batches.
//!
//! A batch steps groups of runs in lockstep: each run's controller samples
//! in scalar code as it would alone, and the plant's RK4 substeps, where a
//! run spends most of its time, go through a lane kernel ([`plant`]) that
//! steps a group of runs at once, two vectors' worth so that two dependency
//! chains are in flight: 4 runs on SSE2 (the x86-64 baseline), 8 on AVX2, 16
//! on AVX-512, chosen at run time for the CPU at hand ([`SimdPath`]; [`isa`]
//! holds the dispatch, one file per instruction set). Each lane makes its
//! run's IEEE operations in the scalar code's order, so every run's trace is
//! bitwise the one it gets alone (tested for every path against the scalar
//! one).
//!
//! Runs go in lanes when they share a clock (`dt_control`, `substeps`,
//! `duration`, `record_every`) with at least one other run; a run whose
//! parameters have no tabulated flow (kappa far above any gas's, see
//! `flow_table`), that runs on the full plant (a fidelity option on), or
//! that is alone with its clock, runs on the scalar path.

// The lane kernels are x86-64's (SSE2, AVX2, AVX-512); elsewhere a batch
// takes the scalar path.
#[cfg(target_arch = "x86_64")]
pub mod isa;
#[cfg(target_arch = "x86_64")]
pub mod kernel;
#[cfg(target_arch = "x86_64")]
pub mod plant;
#[cfg(target_arch = "x86_64")]
mod run;

use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::error::{CoreError, Result};
use crate::sim::{Record, Setup};
#[cfg(target_arch = "x86_64")]
use kernel::Kernel;

/// A batch's SIMD path: how it steps its runs (the instruction set of its
/// lane kernel, or none).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SimdPath {
    /// one run at a time (the scalar loop of `simulate`)
    Scalar,
    /// 4 runs side by side, two SSE2 vectors of 2 (every x86-64 CPU)
    Sse2,
    /// 8 runs side by side, two AVX2 vectors of 4
    Avx2,
    /// 16 runs side by side, two AVX-512 F vectors of 8
    Avx512,
}

/// The environment variable that chooses a batch's default path
/// (`scalar`, `sse2`, `avx2`, `avx512` or `auto`).
pub const ENV: &str = "PNEUCTL_SIMD";

impl SimdPath {
    /// Every path, narrowest first.
    pub const ALL: [SimdPath; 4] = [SimdPath::Scalar, SimdPath::Sse2, SimdPath::Avx2, SimdPath::Avx512];

    /// The path's name: `scalar`, `sse2`, `avx2`, `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            SimdPath::Scalar => "scalar",
            SimdPath::Sse2 => "sse2",
            SimdPath::Avx2 => "avx2",
            SimdPath::Avx512 => "avx512",
        }
    }

    /// The path named `name` (see [`SimdPath::name`]), or the best one this CPU
    /// has for `auto`.
    pub fn parse(name: &str) -> Result<Self> {
        if name == "auto" {
            return Ok(Self::best());
        }
        Self::ALL.into_iter().find(|p| p.name() == name).ok_or_else(|| CoreError::InvalidChoice {
            name: "simd",
            given: name.to_string(),
            choices: "\"auto\", \"scalar\", \"sse2\", \"avx2\", \"avx512\"",
        })
    }

    /// Doubles in one vector: 1, 2, 4, 8.
    pub fn lanes(self) -> usize {
        match self {
            SimdPath::Scalar => 1,
            SimdPath::Sse2 => 2,
            SimdPath::Avx2 => 4,
            SimdPath::Avx512 => 8,
        }
    }

    /// Runs stepped side by side: two vectors' worth (two dependency
    /// chains in flight; one run alone on the scalar path).
    pub fn group(self) -> usize {
        match self {
            SimdPath::Scalar => 1,
            p => 2 * p.lanes(),
        }
    }

    /// This CPU has the path's instructions.
    pub fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        return match self {
            SimdPath::Scalar | SimdPath::Sse2 => true,
            SimdPath::Avx2 => isa::Avx2::new().is_some(),
            SimdPath::Avx512 => isa::Avx512::new().is_some(),
        };
        #[cfg(not(target_arch = "x86_64"))]
        return self == SimdPath::Scalar;
    }

    /// The fastest path this CPU has.
    pub fn best() -> Self {
        Self::ALL.into_iter().rev().find(|p| p.available()).unwrap_or(SimdPath::Scalar)
    }

    /// The path a batch takes unless told: [`ENV`] if set (an error if it
    /// names no path, or one this CPU lacks), else [`SimdPath::best`].
    pub fn from_env() -> Result<Self> {
        match std::env::var(ENV) {
            Ok(name) => Self::parse(name.trim())?.checked(),
            Err(_) => Ok(Self::best()),
        }
    }

    /// This path, or an error if this CPU lacks it.
    pub fn checked(self) -> Result<Self> {
        if self.available() {
            Ok(self)
        } else {
            Err(CoreError::InvalidChoice {
                name: "simd",
                given: self.name().to_string(),
                choices: "a path this CPU has (pneuctl.simd_paths())",
            })
        }
    }
}

/// Where a batch's runs go.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Workers {
    /// rayon's global pool (`None`) or a pool of that many threads made for the call
    Pool(Option<usize>),
    /// the calling thread, one unit after the other
    Here,
}

/// Run `setups` (checked: run i has `ns[i]` controller samples), run i
/// recording into `recs[i]`, on `workers` (as
/// [`crate::batch::simulate_batch_into`]) and `path`; each run's result.
pub(crate) fn batch<R: Record + Send>(
    setups: &[Setup],
    ns: &[usize],
    recs: &mut [R],
    workers: Workers,
    go: &AtomicBool,
    path: SimdPath,
) -> Result<Vec<Result<()>>> {
    let path = path.checked()?;
    let go_on = || go.load(Ordering::Relaxed);
    let par = !matches!(workers, Workers::Here);
    let mut work = || -> Vec<Result<()>> {
        #[cfg(target_arch = "x86_64")]
        {
            let lanes = match path {
                SimdPath::Scalar => None,
                SimdPath::Sse2 => isa::Sse2x2::new().map(|i| units::<4, _, R>(i, setups, ns, recs, &go_on, par)),
                SimdPath::Avx2 => isa::Avx2x2::new().map(|i| units::<8, _, R>(i, setups, ns, recs, &go_on, par)),
                SimdPath::Avx512 => isa::Avx512x2::new().map(|i| units::<16, _, R>(i, setups, ns, recs, &go_on, par)),
            };
            if let Some(done) = lanes {
                return done;
            }
        }
        alone(setups, ns, recs, &go_on, par)
    };
    match workers {
        Workers::Here => Ok(work()),
        Workers::Pool(threads) => crate::pool::install(threads, work),
    }
}

/// Each run alone (the scalar loop), in parallel (`par`) or one after the
/// other; each run's result in run order.
fn alone<R: Record + Send>(
    setups: &[Setup],
    ns: &[usize],
    recs: &mut [R],
    go: &(dyn Fn() -> bool + Sync),
    par: bool,
) -> Vec<Result<()>> {
    let one = |(i, rec): (usize, &mut R)| {
        let mut poll = || go();
        if !poll() {
            return rec.finish(Err(CoreError::Interrupted));
        }
        let end = crate::sim::run(&setups[i], ns[i], &mut poll, rec);
        rec.finish(end)
    };
    if par {
        recs.par_iter_mut().enumerate().map(one).collect()
    } else {
        recs.iter_mut().enumerate().map(one).collect()
    }
}

/// The batch cut into units of work (groups of up to `W` runs of one clock
/// in lanes of `isa`; single runs where a run cannot go in lanes or has no
/// other run of its clock), run in parallel (`par`) or one after the other;
/// each run's result in run order.
#[cfg(target_arch = "x86_64")]
fn units<const W: usize, I: Kernel<W>, R: Record + Send>(
    isa: I,
    setups: &[Setup],
    ns: &[usize],
    recs: &mut [R],
    go: &(dyn Fn() -> bool + Sync),
    par: bool,
) -> Vec<Result<()>> {
    // The runs that can go in lanes first, in order of clock (stable: a
    // batch of one clock keeps its order), cut into groups of up to W runs
    // of one clock; the others one by one.
    // A run on the full plant (any fidelity option on) runs alone, on its own plant.
    let lane = |i: usize| plant::supports(&setups[i].plant) && setups[i].fidelity.is_off();
    let mut order: Vec<(usize, &mut R)> = recs.iter_mut().enumerate().collect();
    order.sort_by_key(|(i, _)| (!lane(*i), clock_key(&setups[*i])));
    let mut groups: Vec<&mut [(usize, &mut R)]> = Vec::new();
    let mut rest = order.as_mut_slice();
    while let Some(&(first, _)) = rest.first() {
        let mut len = 1;
        while lane(first)
            && len < W.min(rest.len())
            && lane(rest[len].0)
            && run::same_clock(&setups[first], &setups[rest[len].0])
        {
            len += 1;
        }
        let (group, tail) = rest.split_at_mut(len);
        groups.push(group);
        rest = tail;
    }
    let unit = |group: &mut [(usize, &mut R)]| -> Vec<(usize, Result<()>)> {
        let mut poll = || go();
        if !poll() {
            return group.iter_mut().map(|(i, rec)| (*i, rec.finish(Err(CoreError::Interrupted)))).collect();
        }
        if group.len() > 1 {
            let n = ns[group[0].0];
            let mut runs: Vec<(&Setup, &mut R)> = group.iter_mut().map(|(i, r)| (&setups[*i], &mut **r)).collect();
            let mut out: Vec<Result<()>> = (0..runs.len()).map(|_| Ok(())).collect();
            run::run_group(isa, &mut runs, n, &mut poll, &mut out);
            group.iter().map(|(i, _)| *i).zip(out).collect()
        } else {
            group
                .iter_mut()
                .map(|(i, rec)| {
                    let end = crate::sim::run(&setups[*i], ns[*i], &mut poll, &mut **rec);
                    (*i, rec.finish(end))
                })
                .collect()
        }
    };
    let done: Vec<Vec<(usize, Result<()>)>> =
        if par { groups.into_par_iter().map(unit).collect() } else { groups.into_iter().map(unit).collect() };
    let mut results: Vec<Option<Result<()>>> = (0..setups.len()).map(|_| None).collect();
    for (i, r) in done.into_iter().flatten() {
        results[i] = Some(r);
    }
    results.into_iter().map(|r| r.unwrap_or(Err(CoreError::Interrupted))).collect()
}

/// A sort key that puts runs of one clock ([`run::same_clock`]) together.
#[cfg(target_arch = "x86_64")]
fn clock_key(s: &Setup) -> (u64, usize, u64, usize) {
    (s.dt_control.to_bits(), s.substeps, s.duration.to_bits(), s.record_every)
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    //! The lane kernel against the scalar plant, one controller period from
    //! random states and inputs: every case of the valve flow (supply and
    //! exhaust, either way, choked or not, equal pressures, closed), end
    //! stops, walls (fixed, moving), valve lag, Coulomb friction, kappa per
    //! lane, and steps that diverge.

    use super::isa::{Avx2, Avx2x2, Avx512, Avx512x2, Sse2, Sse2x2, Tables, F};
    use super::kernel::Kernel;
    use super::plant::{Clock, Consts, Group, Inputs, Lags, State as Lanes, Walls};
    use crate::model::State;
    use crate::plant::{Input, Plant, Wall};
    use crate::Params;

    struct Case {
        p: Params,
        s: State,
        area: [f64; 2],
        u: Input,
        wall: Option<Wall>,
        tau: Option<f64>,
        /// the clock at the period's start, s
        t0: f64,
    }

    /// (state, wall-force peak, contact losses, air mass let in) after the
    /// period, or None if the plant diverged.
    type End = Option<([u64; 4], u64, u64, [u64; 2])>;

    fn cases(n: usize) -> Vec<Case> {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut unit = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let kappas = [Params::default(), Params::with(&[("kappa", 1.3), ("polytropic_n", 1.2)]).expect("valid")];
        (0..n)
            .map(|i| {
                let mut r = |lo: f64, hi: f64| lo + (hi - lo) * unit();
                let base = &kappas[i % 3 % 2];
                let p = if i % 5 == 0 {
                    let mut v = *base.values();
                    v.m = r(5.0, 15.0);
                    v.f_coulomb = r(0.0, 5.0);
                    // end stops too stiff for the step: diverges on contact
                    if i % 35 == 0 {
                        v.k_stop = 1e12;
                    }
                    Params::new(v).expect("valid")
                } else {
                    base.clone()
                };
                let a = p.a_v_max;
                let area = |r: &mut dyn FnMut(f64, f64) -> f64| match (r(0.0, 1.0) * 8.0) as u32 {
                    0 => 0.0,
                    1 => a,
                    2 => -a,
                    _ => r(-a, a),
                };
                // now and then a load that pushes the piston out of the cylinder
                let f_ext = if i % 41 == 0 { 1e7 } else { r(-30.0, 30.0) };
                let u = Input { area_a: area(&mut r), area_b: area(&mut r), f_ext };
                let lagged = [area(&mut r), area(&mut r)];
                // pressures from below P_atm to above P_s, and exactly at either
                let pressure = |r: &mut dyn FnMut(f64, f64) -> f64| match (r(0.0, 1.0) * 10.0) as u32 {
                    0 => p.p_s,
                    1 => p.p_atm,
                    2 => r(0.6e5, p.p_atm),
                    3 => r(p.p_s, 7.5e5),
                    _ => r(1.1e5, 6.4e5),
                };
                let s = State::new(r(-0.0505, 0.0505), r(-0.4, 0.4), pressure(&mut r), pressure(&mut r));
                let wall = (i % 3 == 0).then(|| {
                    let w = Wall::new(s.x + r(-0.002, 0.002), r(1e4, 1e7), r(0.0, 2e3)).expect("valid");
                    if i % 2 == 0 {
                        w.moving(r(0.0, 1e-3), r(1.0, 50.0)).expect("valid")
                    } else {
                        w
                    }
                });
                let tau = (i % 4 == 1).then(|| r(1e-4, 3e-3));
                // each lane on a clock of its own (a moving wall reads it)
                let t0 = if i % 7 == 0 { 0.0 } else { r(0.0, 3.0) };
                Case { p, s, area: if tau.is_some() { lagged } else { [0.0; 2] }, u, wall, tau, t0 }
            })
            .collect()
    }

    /// One period of `substeps` steps of `dt` from the case's clock, as
    /// `sim::advance` takes it.
    fn scalar(c: &Case, dt: f64, substeps: usize) -> End {
        let mut pl = Plant::new(c.p.clone(), dt, None).expect("valid");
        pl.set_wall(c.wall);
        pl.set_valve_lag(c.tau).expect("valid");
        let start = crate::plant::FullState { state: c.s, valve_area: c.area, mass_in: [1e-4, -2e-4], t: c.t0 };
        pl.set_full_state(&start).expect("valid");
        let f_env = c.wall.map_or(0.0, |w| w.force(c.s.x, c.s.v, c.t0));
        let (mut peak, mut losses, mut touching) = (f_env, 0.0_f64, f_env > 0.0);
        for _ in 0..substeps {
            let s = pl.step_unchecked(&c.u, 1).ok()?;
            if let Some(w) = c.wall {
                let f = w.force(s.x, s.v, pl.t());
                peak = peak.max(f);
                if touching && f <= 0.0 {
                    losses += 1.0;
                }
                touching = f > 0.0;
            }
        }
        let s = pl.state();
        let m = pl.mass_in();
        Some((s.to_array().map(f64::to_bits), peak.to_bits(), losses.to_bits(), [m[0].to_bits(), m[1].to_bits()]))
    }

    /// The cases' periods in lanes of `isa`; with `mass` the kernel
    /// integrates the air mass let in (else it reads back as it went in).
    fn lanes<const W: usize, I: Kernel<W>>(isa: I, cs: &[Case], dt: f64, substeps: usize, mass: bool) -> Vec<End> {
        let mut out = Vec::new();
        for ch in cs.chunks(W) {
            let c = |i: usize| &ch[i.min(ch.len() - 1)];
            let g = Group {
                consts: Consts::new(isa, core::array::from_fn(|i| &c(i).p)),
                walls: Walls::new(isa, core::array::from_fn(|i| c(i).wall.as_ref())),
                lags: Lags::new(isa, core::array::from_fn(|i| c(i).tau), dt),
                dt,
                substeps,
                tables: Tables::new(&core::array::from_fn::<_, W, _>(|i| &*c(i).p.flow)),
            };
            let f = |g: &dyn Fn(&Case) -> f64| F::from_fn(isa, |i| g(c(i)));
            let mut s = Lanes {
                x: f(&|c| c.s.x),
                v: f(&|c| c.s.v),
                p_a: f(&|c| c.s.p_a),
                p_b: f(&|c| c.s.p_b),
                area_a: f(&|c| c.area[0]),
                area_b: f(&|c| c.area[1]),
                mass_a: f(&|_| 1e-4),
                mass_b: f(&|_| -2e-4),
            };
            let u = Inputs {
                area_a: f(&|c| c.u.area_a),
                area_b: f(&|c| c.u.area_b),
                f_ext: f(&|c| c.u.f_ext),
                f_env: f(&|c| c.wall.map_or(0.0, |w| w.force(c.s.x, c.s.v, c.t0))),
            };
            let clock = Clock { t0: core::array::from_fn(|i| c(i).t0), steps: [0; W] };
            let r = if mass {
                isa.period::<true>(&g, &mut s, &u, &clock)
            } else {
                isa.period::<false>(&g, &mut s, &u, &clock)
            };
            let (x, v, pa, pb) = (s.x.to_array(), s.v.to_array(), s.p_a.to_array(), s.p_b.to_array());
            let (peak, losses) = (r.peak.to_array(), r.losses.to_array());
            let (ma, mb) = (s.mass_a.to_array(), s.mass_b.to_array());
            for i in 0..ch.len() {
                out.push((!r.failed.get(i)).then(|| {
                    let m = [ma[i].to_bits(), mb[i].to_bits()];
                    ([x[i], v[i], pa[i], pb[i]].map(f64::to_bits), peak[i].to_bits(), losses[i].to_bits(), m)
                }));
            }
        }
        out
    }

    fn check<const W: usize, I: Kernel<W>>(name: &str, isa: Option<I>) {
        let Some(isa) = isa else { return };
        let cs = cases(1001);
        for (dt, substeps) in [(1e-4, 10), (5e-4, 3)] {
            let want: Vec<End> = cs.iter().map(|c| scalar(c, dt, substeps)).collect();
            let diverged = want.iter().filter(|w| w.is_none()).count();
            assert!(diverged > 0 && diverged < 300, "{diverged} of {} diverged", want.len());
            let got = lanes(isa, &cs, dt, substeps, true);
            for (i, (a, b)) in want.iter().zip(&got).enumerate() {
                assert_eq!(a, b, "{name}, case {i} (dt {dt}, {substeps} steps)");
            }
            // Without the mass (a batch's runs): the same state, the mass untouched.
            let start = [1e-4_f64.to_bits(), (-2e-4_f64).to_bits()];
            let want: Vec<End> = want.into_iter().map(|w| w.map(|(s, p, l, _)| (s, p, l, start))).collect();
            assert_eq!(want, lanes(isa, &cs, dt, substeps, false), "{name} without the mass");
        }
    }

    #[test]
    fn every_kernel_steps_a_period_bitwise_as_the_scalar_plant() {
        check("sse2", Some(Sse2));
        check("sse2 x2", Sse2x2::new());
        check("avx2", Avx2::new());
        check("avx2 x2", Avx2x2::new());
        check("avx512", Avx512::new());
        check("avx512 x2", Avx512x2::new());
    }
}
