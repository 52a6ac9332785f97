//! The plant of [`crate::plant`] for `W` runs side by side: the right-hand
//! side (`plant::rates`), classical RK4 (`plant::rk4`) and a controller
//! period of steps with valve lag, divergence check and the wall force's
//! peak (`Plant::step_unchecked` and `sim::advance`), one lane per run.
//!
//! Each lane makes the scalar code's IEEE operations in the scalar code's
//! order, so a lane's state is bitwise the state its run reaches alone
//! (tested against the scalar plant in `lanes::tests`); each lane keeps its
//! own clock. Branches are masks:
//! both sides are computed, or a side is skipped when no lane takes it, and
//! each lane keeps its own. The flow table's polynomial rows are gathered
//! per lane, each lane from its own table (runs may differ in kappa). The
//! air mass let in, which the closed loop never reads, is integrated only
//! when asked (`MASS`, a constant so that a batch's kernel carries none of
//! it: the vector environment's plants keep it).

// The kernel must be inlined whole into each instruction set's
// `#[target_feature]` entry point (`kernel::Kernel::period`).
#![allow(clippy::inline_always)]

use super::isa::{Isa, Tables, F, M};
use crate::params::Params;
use crate::plant::{ValveLag, Wall};

/// 1.5 * 2^52, as in `flow_table::Segments::eval`.
const MAGIC: f64 = 6_755_399_441_055_744.0;

/// Whether a run on `p` can go in a lane: its flow table is tabulated (the
/// lanes have no version of the `ln`/`exp` fallback a table takes for kappa
/// far above any gas's).
pub fn supports(p: &Params) -> bool {
    p.flow.is_tabulated()
}

/// The constants the plant step reads, one lane per run, and the runs'
/// flow tables (borrowed from their parameters).
#[derive(Debug, Clone, Copy)]
pub struct Consts<const W: usize, I: Isa<W>> {
    p_s: F<W, I>,
    inv_p_s: F<W, I>,
    c_r: F<W, I>,
    choked: F<W, I>,
    unchoked: F<W, I>,
    p_atm: F<W, I>,
    inv_p_atm: F<W, I>,
    p_choke_exhaust: F<W, I>,
    x_mid_a: F<W, I>,
    x_mid_b: F<W, I>,
    n: F<W, I>,
    nrt_a: F<W, I>,
    nrt_b: F<W, I>,
    a_a: F<W, I>,
    a_b: F<W, I>,
    /// P_atm A_r, N (the last term of Eq. (1))
    f_atm: F<W, I>,
    b: F<W, I>,
    inv_m: F<W, I>,
    half: F<W, I>,
    k_stop: F<W, I>,
    c_stop: F<W, I>,
    f_coulomb: [f64; W],
    v_coulomb: [f64; W],
    /// some lane has Coulomb friction
    coulomb: bool,
    lo_r: F<W, I>,
    inv_h_r: F<W, I>,
    lo_i: F<W, I>,
    inv_h_i: F<W, I>,
}

impl<const W: usize, I: Isa<W>> Consts<W, I> {
    /// The constants of `params[i]` in lane i; every table must be
    /// tabulated ([`supports`]).
    pub fn new(isa: I, params: [&Params; W]) -> Self {
        let f = |g: &dyn Fn(&Params) -> f64| F::from_fn(isa, |i| g(params[i]));
        Self {
            p_s: f(&|p| p.p_s),
            inv_p_s: f(&|p| p.inv_p_s),
            c_r: f(&|p| p.c_r),
            choked: f(&|p| p.choked_coef),
            unchoked: f(&|p| p.unchoked_coef),
            p_atm: f(&|p| p.p_atm),
            inv_p_atm: f(&|p| p.inv_p_atm),
            p_choke_exhaust: f(&|p| p.p_choke_exhaust),
            x_mid_a: f(&|p| p.x_mid_a),
            x_mid_b: f(&|p| p.x_mid_b),
            n: f(&|p| p.n),
            nrt_a: f(&|p| p.nrt_a),
            nrt_b: f(&|p| p.nrt_b),
            a_a: f(&|p| p.a_a),
            a_b: f(&|p| p.a_b),
            f_atm: f(&|p| p.p_atm * p.a_r),
            b: f(&|p| p.b),
            inv_m: f(&|p| p.inv_m),
            half: f(&Params::half_stroke),
            k_stop: f(&|p| p.k_stop),
            c_stop: f(&|p| p.c_stop),
            f_coulomb: params.map(|p| p.f_coulomb),
            v_coulomb: params.map(|p| p.v_coulomb),
            coulomb: params.iter().any(|p| p.f_coulomb > 0.0),
            lo_r: f(&|p| p.flow.ratio_segments().0),
            inv_h_r: f(&|p| p.flow.ratio_segments().1),
            lo_i: f(&|p| p.flow.inverse_segments().0),
            inv_h_i: f(&|p| p.flow.inverse_segments().1),
        }
    }
}

/// Each lane's wall, if any.
#[derive(Debug, Clone, Copy)]
pub struct Walls<const W: usize, I: Isa<W>> {
    /// the lane has a wall
    on: M<W, I>,
    /// the lane's wall moves
    moving: [bool; W],
    x_w: F<W, I>,
    k_env: F<W, I>,
    b_env: F<W, I>,
    ramp: F<W, I>,
    amplitude: [f64; W],
    omega: [f64; W],
    /// some lane has a wall
    any: bool,
    /// some lane's wall moves
    any_moving: bool,
}

/// Each lane's wall position and velocity at one time (`Wall::motion`).
#[derive(Debug, Clone, Copy)]
pub struct Motion<const W: usize, I: Isa<W>> {
    x_w: F<W, I>,
    v_w: F<W, I>,
}

impl<const W: usize, I: Isa<W>> Walls<W, I> {
    /// The lanes' walls (`None`: no wall in that lane).
    pub fn new(isa: I, walls: [Option<&Wall>; W]) -> Self {
        let f = |g: &dyn Fn(&Wall) -> f64| walls.map(|w| w.map_or(0.0, g));
        let on = walls.map(|w| w.is_some());
        let moving = walls.map(|w| w.is_some_and(|w| w.amplitude != 0.0));
        Self {
            on: M::from_array(isa, on),
            moving,
            x_w: F::from_array(isa, f(&|w| w.x_w)),
            k_env: F::from_array(isa, f(&|w| w.k_env)),
            b_env: F::from_array(isa, f(&|w| w.b_env)),
            ramp: F::from_array(isa, f(&|w| w.ramp)),
            amplitude: f(&|w| w.amplitude),
            // ω as `Wall::moving` computes it
            omega: f(&|w| 2.0 * core::f64::consts::PI * w.freq),
            any: on.contains(&true),
            any_moving: moving.contains(&true),
        }
    }

    /// `Wall::motion(t(i))` in lane i: `(x_w, 0)` for a fixed wall, else
    /// `(x_w + a sin(ω t), a ω cos(ω t))` (one `sin_cos` per moving lane;
    /// `t` is asked only for those).
    #[inline(always)]
    fn motion(&self, t: impl Fn(usize) -> f64) -> Motion<W, I> {
        let zero = self.x_w.with(0.0);
        if !self.any_moving {
            return Motion { x_w: self.x_w, v_w: zero };
        }
        let mut times = [0.0; W];
        for (i, ti) in times.iter_mut().enumerate() {
            if self.moving[i] {
                *ti = t(i);
            }
        }
        let (x_w, v_w) = moving_walls(self.x_w.to_array(), &self.moving, &self.amplitude, &self.omega, &times);
        let isa = zero.isa();
        Motion { x_w: F::from_array(isa, x_w), v_w: F::from_array(isa, v_w) }
    }

    /// `Wall::force` per lane: `max(K δ + B (v - ẋ_w) min(δ/ramp, 1), 0)`
    /// for δ = x - x_w > 0, else 0 (and 0 in lanes without a wall).
    #[inline(always)]
    fn force(&self, x: F<W, I>, v: F<W, I>, m: &Motion<W, I>) -> F<W, I> {
        let zero = x.with(0.0);
        let d = x - m.x_w;
        let touch = d.gt(zero) & self.on;
        if !touch.any() {
            return zero;
        }
        let f = (self.k_env * d + self.b_env * (v - m.v_w) * (d / self.ramp).min(x.with(1.0))).max(zero);
        touch.select(f, zero)
    }
}

/// The moving lanes' wall positions x_w (m) and velocities ẋ_w (m/s) at
/// times `t` (s) (`Wall::motion`), out of line: scalar `sin_cos` calls that the kernel's hot loop is better
/// without (they would clobber every vector register in its body).
#[inline(never)]
fn moving_walls<const W: usize>(
    mut x_w: [f64; W],
    moving: &[bool; W],
    amplitude: &[f64; W],
    omega: &[f64; W],
    t: &[f64; W],
) -> ([f64; W], [f64; W]) {
    let mut v_w = [0.0; W];
    for i in 0..W {
        if moving[i] {
            let (s, c) = (omega[i] * t[i]).sin_cos();
            x_w[i] += amplitude[i] * s;
            v_w[i] = amplitude[i] * omega[i] * c;
        }
    }
    (x_w, v_w)
}

/// The smoothed Coulomb friction `F_coul tanh(v/v_c)` per lane, N (0 where
/// F_coul = 0; v in m/s), out of line like [`moving_walls`].
#[inline(never)]
fn coulomb<const W: usize>(f_coulomb: &[f64; W], v_coulomb: &[f64; W], v: &[f64; W]) -> [f64; W] {
    let mut f = [0.0; W];
    for i in 0..W {
        if f_coulomb[i] > 0.0 {
            f[i] = f_coulomb[i] * (v[i] / v_coulomb[i]).tanh();
        }
    }
    f
}

/// Each lane's valve lag (`plant::ValveLag`), if any.
#[derive(Debug, Clone, Copy)]
pub struct Lags<const W: usize, I: Isa<W>> {
    on: M<W, I>,
    decay: F<W, I>,
    mean: F<W, I>,
    any: bool,
}

impl<const W: usize, I: Isa<W>> Lags<W, I> {
    /// Lanes with valve time constants `tau` (s; `None`: ideal valves) and
    /// plant step `dt` (s), the lags made as a plant makes them
    /// (`ValveLag::new`; a τ a plant refuses, which no run reaching the
    /// lanes has, counts as none).
    pub fn new(isa: I, tau: [Option<f64>; W], dt: f64) -> Self {
        let lags = tau.map(|t| t.and_then(|t| ValveLag::new(t, dt).ok()));
        Self::of(isa, lags.each_ref().map(Option::as_ref))
    }

    /// Lanes with the plants' valve lags `lags` (`None`: ideal valves), their
    /// factors as made for the plants' step.
    pub fn of(isa: I, lags: [Option<&ValveLag>; W]) -> Self {
        let factors = lags.map(|l| l.map_or((0.0, 0.0), ValveLag::factors));
        let on = lags.map(|l| l.is_some());
        Self {
            on: M::from_array(isa, on),
            decay: F::from_array(isa, factors.map(|f| f.0)),
            mean: F::from_array(isa, factors.map(|f| f.1)),
            any: on.contains(&true),
        }
    }
}

/// What one controller period of the plant needs, for `W` lanes.
pub struct Group<const W: usize, I: Isa<W>> {
    /// the lanes' plant constants and flow tables
    pub consts: Consts<W, I>,
    /// the lanes' walls
    pub walls: Walls<W, I>,
    /// the lanes' valve lags
    pub lags: Lags<W, I>,
    /// plant step, s
    pub dt: f64,
    /// plant steps per controller period
    pub substeps: usize,
    /// the lanes' flow tables (gathered with the instruction set's gather)
    pub tables: Tables,
}

/// Each lane's clock: `t0 + steps dt` at the period's start, as a
/// [`crate::plant::Plant`] keeps it (it matters only for a moving wall).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clock<const W: usize> {
    /// the clock at the lane's last reset, s
    pub t0: [f64; W],
    /// plant steps since then
    pub steps: [u64; W],
}

impl<const W: usize> Clock<W> {
    /// Every lane at plant step `steps` of a clock started at 0.
    pub fn at(steps: u64) -> Self {
        Self { t0: [0.0; W], steps: [steps; W] }
    }

    /// Lane i's time `k` plant steps into the period, s.
    #[inline(always)]
    fn t(&self, i: usize, k: u64, dt: f64) -> f64 {
        self.t0[i] + (self.steps[i] + k) as f64 * dt
    }
}

/// The plant's state in every lane, and the lag's state (the actual areas).
#[derive(Debug, Clone, Copy)]
pub struct State<const W: usize, I: Isa<W>> {
    /// position, m
    pub x: F<W, I>,
    /// velocity, m/s
    pub v: F<W, I>,
    /// chamber a pressure, Pa
    pub p_a: F<W, I>,
    /// chamber b pressure, Pa
    pub p_b: F<W, I>,
    /// actual valve area a, m^2
    pub area_a: F<W, I>,
    /// actual valve area b, m^2
    pub area_b: F<W, I>,
    /// net air mass let into chamber a, kg (kept only by [`period`] with `MASS`)
    pub mass_a: F<W, I>,
    /// net air mass let into chamber b, kg
    pub mass_b: F<W, I>,
}

/// Inputs held over a controller period, per lane (`plant::Input`), and
/// the wall force at the sample.
#[derive(Debug, Clone, Copy)]
pub struct Inputs<const W: usize, I: Isa<W>> {
    /// commanded signed valve area a, m^2
    pub area_a: F<W, I>,
    /// commanded signed valve area b, m^2
    pub area_b: F<W, I>,
    /// external load, N
    pub f_ext: F<W, I>,
    /// the wall force at the sample (where the peak starts), N
    pub f_env: F<W, I>,
}

/// What a controller period gives back per lane.
#[derive(Debug, Clone, Copy)]
pub struct Period<const W: usize, I: Isa<W>> {
    /// largest wall force over the period, from the force at the sample, N
    pub peak: F<W, I>,
    /// contact losses over the period
    pub losses: F<W, I>,
    /// the lane's plant left the valid states in this period (diverged)
    pub failed: M<W, I>,
}

/// `FlowTable::psi(z)` (ratio table) or `psi_inverse(z)` (where `inverse`)
/// per lane: `sqrt(max(1 - z, 0)) g(z)` or `sqrt(max(z - 1, 0)) G(z)`, the
/// polynomial's row gathered per lane (`Segments::eval`).
#[inline(always)]
fn psi<const W: usize, I: Isa<W>>(g: &Group<W, I>, z: F<W, I>, inverse: M<W, I>) -> F<W, I> {
    let c = &g.consts;
    let one = z.with(1.0);
    let root = inverse.select(z - one, one - z).max(z.with(0.0)).sqrt();
    let lo = inverse.select(c.lo_i, c.lo_r);
    let inv_h = inverse.select(c.inv_h_i, c.inv_h_r);
    let t = (z - lo) * inv_h + z.with(MAGIC);
    let isa = z.isa();
    // Destructured, not `<[_; 7]>::map`: a call the optimiser may leave
    // out of line (it did without LTO), moving every vector through memory.
    let [c0, b0, b1, b2, b3, b4, b5] = isa.gather_rows(&g.tables, 0, t.raw(), inverse.raw());
    let f = |v| F::from_raw(isa, v);
    let (c0, b0, b1, b2, b3, b4, b5) = (f(c0), f(b0), f(b1), f(b2), f(b3), f(b4), f(b5));
    let d = z - c0;
    let d2 = d * d;
    let d4 = d2 * d2;
    root * (((b0 + b1 * d) + d2 * (b2 + b3 * d)) + d4 * (b4 + b5 * d))
}

/// A 3-way valve held open over a plant step, per lane: which port is open
/// and the constants of its side (what `valve_flow` reads of the area).
#[derive(Debug, Clone, Copy)]
struct Port<const W: usize, I: Isa<W>> {
    /// open to supply (area > 0)
    supply: M<W, I>,
    /// open to exhaust (area < 0)
    exhaust: M<W, I>,
    /// open at all
    open: M<W, I>,
    /// |area|, m^2, as `valve_flow` multiplies: a_v to supply, -a_v to exhaust
    area: F<W, I>,
    /// the port's fixed pressure, P_s or P_atm, Pa
    p: F<W, I>,
    /// its reciprocal, 1/Pa
    inv_p: F<W, I>,
}

impl<const W: usize, I: Isa<W>> Port<W, I> {
    #[inline(always)]
    fn new(c: &Consts<W, I>, a_v: F<W, I>) -> Self {
        let zero = a_v.with(0.0);
        let supply = a_v.gt(zero);
        let exhaust = a_v.lt(zero);
        Self {
            supply,
            exhaust,
            open: supply | exhaust,
            area: supply.select(a_v, -a_v),
            p: supply.select(c.p_s, c.p_atm),
            inv_p: supply.select(c.inv_p_s, c.inv_p_atm),
        }
    }
}

/// `model::valve_flow` per lane: net inflow into a chamber at `p_c` (Pa)
/// through the open port `v`, kg/s. Each lane takes one of the six cases of
/// `supply_gain`/`exhaust_gain`:
///
/// - into the chamber (p_c below the port's pressure): from supply,
///   r = p_c (1/P_s), from P_s; suction through the exhaust, r = p_c/P_atm
///   (a division), from P_atm;
/// - out of it (above): back through the supply port, r = P_s/p_c (a
///   division), from p_c; venting, w = p_c (1/P_atm) on the inverse table,
///   from p_c, choked for p_c >= P_atm/C_r;
/// - none at equal pressures (0 p_c).
///
/// The unchoked lanes share one table evaluation; the divisions are made
/// only when some lane needs one.
#[inline(always)]
fn valve_flow<const W: usize, I: Isa<W>>(g: &Group<W, I>, p_c: F<W, I>, v: &Port<W, I>) -> F<W, I> {
    let c = &g.consts;
    let zero = p_c.with(0.0);
    if !v.open.any() {
        return zero;
    }
    let into = p_c.lt(v.p);
    let out = p_c.gt(v.p);
    let mut z = p_c * v.inv_p;
    let divides = (v.supply & out) | (v.exhaust & into);
    if divides.any() {
        z = divides.select(v.supply.select(v.p, p_c) / v.supply.select(p_c, v.p), z);
    }
    // the upstream pressure
    let p_u = into.select(v.p, p_c);
    let vent = v.exhaust & out;
    let choked = (vent & p_c.ge(c.p_choke_exhaust)) | z.le(c.c_r).and_not(vent);
    let mut gain = c.choked * p_u;
    if v.open.and_not(choked).any() {
        gain = choked.select(gain, c.unchoked * p_u * psi(g, z, vent));
    }
    gain = out.select(-gain, gain);
    let equal = p_c.eq(v.p);
    if equal.any() {
        gain = equal.select(zero * p_c, gain);
    }
    v.open.select(v.area * gain, zero)
}

/// The rates of one RK4 stage (ẋ = v is the caller's).
#[derive(Clone, Copy)]
struct Rates<const W: usize, I: Isa<W>> {
    dv: F<W, I>,
    dp_a: F<W, I>,
    dp_b: F<W, I>,
    mdot_a: F<W, I>,
    mdot_b: F<W, I>,
}

/// `plant::rates` per lane at state `[x, v, p_a, p_b]`, wall motion `m`,
/// held areas and load `u`.
#[inline(always)]
fn rates<const W: usize, I: Isa<W>>(
    g: &Group<W, I>,
    y: [F<W, I>; 4],
    m: &Motion<W, I>,
    ports: &(Port<W, I>, Port<W, I>),
    f_ext: F<W, I>,
) -> Rates<W, I> {
    let c = &g.consts;
    let [x, v, p_a, p_b] = y;
    let zero = x.with(0.0);
    let mdot_a = valve_flow(g, p_a, &ports.0);
    let mdot_b = valve_flow(g, p_b, &ports.1);
    let one = x.with(1.0);
    let (ia, ib) = (one / (c.x_mid_a + x), one / (c.x_mid_b - x));
    let nv = c.n * v;
    let dp_a = (c.nrt_a * mdot_a - nv * p_a) * ia;
    let dp_b = (c.nrt_b * mdot_b + nv * p_b) * ib;
    let f = p_a * c.a_a - p_b * c.a_b - c.f_atm;
    // resisting_force: B v + F_coul + F_ext + F_wall + F_stop, in that order
    let f_coul =
        if c.coulomb { F::from_array(x.isa(), coulomb(&c.f_coulomb, &c.v_coulomb, &v.to_array())) } else { zero };
    let f_wall = if g.walls.any { g.walls.force(x, v, m) } else { zero };
    let above = x.gt(c.half);
    let below = x.lt(-c.half);
    let f_stop = if (above | below).any() {
        let up = (c.k_stop * (x - c.half) + c.c_stop * v).max(zero);
        let down = (c.k_stop * (x + c.half) + c.c_stop * v).min(zero);
        above.select(up, below.select(down, zero))
    } else {
        zero
    };
    let resist = c.b * v + f_coul + f_ext + f_wall + f_stop;
    Rates { dv: (f - resist) * c.inv_m, dp_a, dp_b, mdot_a, mdot_b }
}

/// One classical RK4 step of length `dt` (`plant::rk4`), areas and load
/// held, the wall's motion at t, t + dt/2 and t + dt; the new state and,
/// with `MASS`, the mass let into each chamber over the step.
#[inline(always)]
fn rk4<const W: usize, I: Isa<W>, const MASS: bool>(
    g: &Group<W, I>,
    y: [F<W, I>; 4],
    m: [&Motion<W, I>; 3],
    area: (F<W, I>, F<W, I>),
    f_ext: F<W, I>,
) -> ([F<W, I>; 4], [F<W, I>; 2]) {
    let ports = (Port::new(&g.consts, area.0), Port::new(&g.consts, area.1));
    let area = &ports;
    let [x, v, p_a, p_b] = y;
    let dt = x.with(g.dt);
    let h = x.with(0.5 * g.dt);
    let k1 = rates(g, y, m[0], area, f_ext);
    let y2 = [x + v * h, v + k1.dv * h, p_a + k1.dp_a * h, p_b + k1.dp_b * h];
    let k2 = rates(g, y2, m[1], area, f_ext);
    let y3 = [x + y2[1] * h, v + k2.dv * h, p_a + k2.dp_a * h, p_b + k2.dp_b * h];
    let k3 = rates(g, y3, m[1], area, f_ext);
    let y4 = [x + y3[1] * dt, v + k3.dv * dt, p_a + k3.dp_a * dt, p_b + k3.dp_b * dt];
    let k4 = rates(g, y4, m[2], area, f_ext);
    let w = x.with(g.dt / 6.0);
    let two = x.with(2.0);
    let comb = |a: F<W, I>, b: F<W, I>, c: F<W, I>, d: F<W, I>| (a + (b + c) * two + d) * w;
    let dm = if MASS {
        [comb(k1.mdot_a, k2.mdot_a, k3.mdot_a, k4.mdot_a), comb(k1.mdot_b, k2.mdot_b, k3.mdot_b, k4.mdot_b)]
    } else {
        [x.with(0.0); 2]
    };
    let y1 = [
        x + comb(v, y2[1], y3[1], y4[1]),
        v + comb(k1.dv, k2.dv, k3.dv, k4.dv),
        p_a + comb(k1.dp_a, k2.dp_a, k3.dp_a, k4.dp_a),
        p_b + comb(k1.dp_b, k2.dp_b, k3.dp_b, k4.dp_b),
    ];
    (y1, dm)
}

/// One controller period in every lane: `substeps` RK4 steps from each
/// lane's `clock`, the inputs held, the valve lag integrated as
/// `Plant::step_unchecked` does, the divergence check after each step, and
/// with walls the force after each step, its peak and the contact losses
/// (`sim::advance`). With `MASS` the air mass let in is integrated too
/// (`State::mass_a`, `mass_b`; without, they are left as they are). A lane
/// that fails keeps its last good state; its results from then on mean
/// nothing.
#[inline(always)]
pub fn period<const W: usize, I: Isa<W>, const MASS: bool>(
    g: &Group<W, I>,
    s: &mut State<W, I>,
    u: &Inputs<W, I>,
    clock: &Clock<W>,
) -> Period<W, I> {
    let (c, walls, lags) = (&g.consts, &g.walls, &g.lags);
    let zero = s.x.with(0.0);
    let mut failed = M::splat(zero.isa(), false);
    let mut peak = u.f_env;
    let mut losses = zero;
    let mut touching = u.f_env.gt(zero);
    let mut y = [s.x, s.v, s.p_a, s.p_b];
    let (mut area_a, mut area_b) = (s.area_a, s.area_b);
    // Without MASS the masses are not touched at all: nothing held live
    // across the loop (two vectors more would spill in the paired kernels).
    let (mut mass_a, mut mass_b) = if MASS { (s.mass_a, s.mass_b) } else { (zero, zero) };
    let dt = g.dt;
    let mut m_now = walls.motion(|i| clock.t(i, 0, dt));
    for k in 0..g.substeps as u64 {
        // The lag: the step integrates with the mean area over it, then the
        // actual area decays toward the command (ideal valves: the command).
        let held = if lags.any {
            let mean_a = u.area_a + (area_a - u.area_a) * lags.mean;
            let mean_b = u.area_b + (area_b - u.area_b) * lags.mean;
            area_a = lags.on.select(u.area_a + (area_a - u.area_a) * lags.decay, u.area_a);
            area_b = lags.on.select(u.area_b + (area_b - u.area_b) * lags.decay, u.area_b);
            (lags.on.select(mean_a, u.area_a), lags.on.select(mean_b, u.area_b))
        } else {
            (area_a, area_b) = (u.area_a, u.area_b);
            (u.area_a, u.area_b)
        };
        let m_mid = walls.motion(|i| clock.t(i, k, dt) + 0.5 * dt);
        let m_end = walls.motion(|i| clock.t(i, k, dt) + dt);
        let (y1, dm) = rk4::<W, I, MASS>(g, y, [&m_now, &m_mid, &m_end], held, u.f_ext);
        let finite = y1[0].finite() & y1[1].finite() & y1[2].finite() & y1[3].finite();
        let inside = y1[0].gt(-c.x_mid_a) & y1[0].lt(c.x_mid_b);
        let ok = (finite & y1[2].gt(zero) & y1[3].gt(zero) & inside).and_not(failed);
        failed = failed | !ok;
        for (a, a1) in y.iter_mut().zip(y1) {
            *a = ok.select(a1, *a);
        }
        if MASS {
            mass_a = ok.select(mass_a + dm[0], mass_a);
            mass_b = ok.select(mass_b + dm[1], mass_b);
        }
        m_now = walls.motion(|i| clock.t(i, k + 1, dt));
        if walls.any {
            let f = walls.force(y[0], y[1], &m_now);
            peak = peak.max(f);
            losses = (touching & f.le(zero)).select(losses + zero.with(1.0), losses);
            touching = f.gt(zero);
        }
    }
    (s.x, s.v, s.p_a, s.p_b, s.area_a, s.area_b) = (y[0], y[1], y[2], y[3], area_a, area_b);
    if MASS {
        (s.mass_a, s.mass_b) = (mass_a, mass_b);
    }
    Period { peak, losses, failed }
}
