//! What a run records: one row per controller sample, handed to a [`Record`].

use crate::error::Result;
use crate::model::State;

/// The sampled trajectory, one entry per controller sample, taken at the
/// sample instant (before the command it produced is applied).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// time, s
    pub t: Vec<f64>,
    /// position x, m
    pub x: Vec<f64>,
    /// velocity v, m/s
    pub v: Vec<f64>,
    /// chamber a pressure, Pa absolute
    pub p_a: Vec<f64>,
    /// chamber b pressure, Pa absolute
    pub p_b: Vec<f64>,
    /// position demand x_d, m (NaN in direct force control)
    pub x_d: Vec<f64>,
    /// force F (1), N
    pub f: Vec<f64>,
    /// force demand F_d, N
    pub f_d: Vec<f64>,
    /// stiffness K (18), N/m (from the plant's parameters)
    pub k: Vec<f64>,
    /// stiffness demand K_d, N/m
    pub k_d: Vec<f64>,
    /// feasible band lower edge K_min(x, F_d), N/m (controller's model)
    pub k_min: Vec<f64>,
    /// feasible band upper edge K_max(x, F_d), N/m
    pub k_max: Vec<f64>,
    /// commanded signed valve area of chamber a, m^2
    pub area_a: Vec<f64>,
    /// commanded signed valve area of chamber b, m^2
    pub area_b: Vec<f64>,
    /// allocated net inflow of chamber a, kg/s
    pub mdot_a: Vec<f64>,
    /// allocated net inflow of chamber b, kg/s
    pub mdot_b: Vec<f64>,
    /// environment (wall) force, N
    pub f_env: Vec<f64>,
    /// measured position (encoder), m
    pub x_meas: Vec<f64>,
    /// estimated velocity the controller used, m/s
    pub v_meas: Vec<f64>,
    /// load-cell reading of F_env, N
    pub f_meas: Vec<f64>,
    /// largest wall force over the plant steps from this sample to the next
    /// (the fine steps resolve an impact the samples miss), N
    pub f_env_peak: Vec<f64>,
    /// losses of contact with the wall (the force dropping to 0) over the
    /// plant steps from this sample to the next, counted at the fine steps
    pub contact_losses: Vec<f64>,
    /// the valves saturated (exact solution outside the box)
    pub saturated: Vec<bool>,
    /// K_d (or F_d) was infeasible
    pub infeasible: Vec<bool>,
    /// chamber a temperature T_a, K (fidelity runs only; empty otherwise)
    pub t_a: Vec<f64>,
    /// chamber b temperature T_b, K (fidelity runs only)
    pub t_b: Vec<f64>,
    /// LuGre bristle deflection z, m (fidelity runs only; 0 without LuGre)
    pub z: Vec<f64>,
    /// the true plant's instantaneous stiffness -∂F/∂x at fixed chamber
    /// masses (and entropies, with the energy equation), N/m (fidelity runs
    /// only; on the default plant it is `k`)
    pub k_true: Vec<f64>,
    /// state after the last sample's command was applied
    pub final_state: State,
}

impl Trace {
    /// A trace with room for `n` samples, and for the fidelity columns when
    /// `extended` (else those stay empty: no allocation).
    pub(crate) fn with_capacity(n: usize, extended: bool) -> Self {
        let v = || Vec::with_capacity(n);
        let e = || Vec::with_capacity(if extended { n } else { 0 });
        Self {
            t: v(),
            x: v(),
            v: v(),
            p_a: v(),
            p_b: v(),
            x_d: v(),
            f: v(),
            f_d: v(),
            k: v(),
            k_d: v(),
            k_min: v(),
            k_max: v(),
            area_a: v(),
            area_b: v(),
            mdot_a: v(),
            mdot_b: v(),
            f_env: v(),
            x_meas: v(),
            v_meas: v(),
            f_meas: v(),
            f_env_peak: v(),
            contact_losses: v(),
            saturated: Vec::with_capacity(n),
            infeasible: Vec::with_capacity(n),
            t_a: e(),
            t_b: e(),
            z: e(),
            k_true: e(),
            final_state: State::default(),
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// No samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// Most trace samples one call may keep (runs of a batch together), about
/// 3.6 GB: past that, allocating the trace would abort the process.
pub const MAX_RECORDED: usize = 20_000_000;

/// One recorded sample of a run: every channel of [`Trace`] at one
/// controller sample.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Row {
    /// time, s
    pub t: f64,
    /// position x, m
    pub x: f64,
    /// velocity v, m/s
    pub v: f64,
    /// chamber a pressure, Pa absolute
    pub p_a: f64,
    /// chamber b pressure, Pa absolute
    pub p_b: f64,
    /// position demand x_d, m
    pub x_d: f64,
    /// force F (1), N
    pub f: f64,
    /// force demand F_d, N
    pub f_d: f64,
    /// stiffness K (18), N/m
    pub k: f64,
    /// stiffness demand K_d, N/m
    pub k_d: f64,
    /// feasible band lower edge, N/m
    pub k_min: f64,
    /// feasible band upper edge, N/m
    pub k_max: f64,
    /// commanded signed valve area a, m^2
    pub area_a: f64,
    /// commanded signed valve area b, m^2
    pub area_b: f64,
    /// allocated net inflow a, kg/s
    pub mdot_a: f64,
    /// allocated net inflow b, kg/s
    pub mdot_b: f64,
    /// wall force, N
    pub f_env: f64,
    /// measured position, m
    pub x_meas: f64,
    /// estimated velocity, m/s
    pub v_meas: f64,
    /// load-cell reading, N
    pub f_meas: f64,
    /// largest wall force until the next sample, N
    pub f_env_peak: f64,
    /// contact losses until the next sample
    pub contact_losses: f64,
    /// the valves saturated
    pub saturated: bool,
    /// K_d (or F_d) was infeasible
    pub infeasible: bool,
    /// a fidelity run's `[T_a K, T_b K, z m, K_true N/m]` at the sample
    /// (`None` on the default plant)
    pub ext: Option<[f64; 4]>,
}

/// Where a run's recorded samples go: a [`Trace`], or rows of a caller's
/// arrays (a batch writes each run straight into its rows of the output).
/// The loops hand samples over in blocks ([`Rows`]), so that each channel
/// is written a block of consecutive samples at a time.
pub trait Record {
    /// Take the next recorded samples, in order.
    fn record(&mut self, rows: &[Row]);
    /// Forget every sample taken (the run starts again).
    fn restart(&mut self);
    /// The run ended, with its final state or its error; what this returns
    /// is the run's result.
    fn finish(&mut self, end: Result<State>) -> Result<()>;
}

impl Record for Trace {
    fn record(&mut self, rows: &[Row]) {
        macro_rules! put {
            ($($c:ident),*) => {
                $( self.$c.extend(rows.iter().map(|r| r.$c)); )*
            };
        }
        put!(
            t,
            x,
            v,
            p_a,
            p_b,
            x_d,
            f,
            f_d,
            k,
            k_d,
            k_min,
            k_max,
            area_a,
            area_b,
            mdot_a,
            mdot_b,
            f_env,
            x_meas,
            v_meas,
            f_meas,
            f_env_peak,
            contact_losses,
            saturated,
            infeasible
        );
        for r in rows {
            if let Some([t_a, t_b, z, k_true]) = r.ext {
                self.t_a.push(t_a);
                self.t_b.push(t_b);
                self.z.push(z);
                self.k_true.push(k_true);
            }
        }
    }

    fn restart(&mut self) {
        let (n, extended) = (self.t.capacity(), self.k_true.capacity() > 0);
        *self = Trace::with_capacity(n, extended);
    }

    fn finish(&mut self, end: Result<State>) -> Result<()> {
        self.final_state = end?;
        Ok(())
    }
}

/// Samples held back and handed to a [`Record`] a block at a time: one
/// row written per sample, each channel written a block at a time.
pub(crate) struct Rows {
    rows: [Row; Rows::BLOCK],
    len: usize,
}

impl Rows {
    /// Samples in a block (32: each channel written 256 bytes at a time; a
    /// batch with the trace took 7 % less than with 16, `simulate` 1.5 %,
    /// BENCHMARKS.md).
    pub(crate) const BLOCK: usize = 32;

    pub(crate) fn new() -> Self {
        Self { rows: [Row::default(); Self::BLOCK], len: 0 }
    }

    /// Take one sample; hand a full block to `rec`.
    #[inline]
    pub(crate) fn push<R: Record + ?Sized>(&mut self, row: Row, rec: &mut R) {
        self.rows[self.len] = row;
        self.len += 1;
        if self.len == Self::BLOCK {
            rec.record(&self.rows);
            self.len = 0;
        }
    }

    /// The next sample's row, to be filled in place and then taken by
    /// [`Rows::commit`] (or left to be overwritten).
    #[inline]
    pub(crate) fn slot(&mut self) -> &mut Row {
        &mut self.rows[self.len]
    }

    /// Take the row [`Rows::slot`] holds, with the period's wall-force peak
    /// and contact losses; hand a full block to `rec`.
    #[inline]
    pub(crate) fn commit<R: Record + ?Sized>(&mut self, peak: f64, losses: f64, rec: &mut R) {
        let row = &mut self.rows[self.len];
        (row.f_env_peak, row.contact_losses) = (peak, losses);
        self.len += 1;
        if self.len == Self::BLOCK {
            rec.record(&self.rows);
            self.len = 0;
        }
    }

    /// Hand what is held to `rec`.
    pub(crate) fn flush<R: Record + ?Sized>(&mut self, rec: &mut R) {
        rec.record(&self.rows[..self.len]);
        self.len = 0;
    }
}
