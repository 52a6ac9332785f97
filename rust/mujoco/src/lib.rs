//! `pneuctl.cylinder`: a MuJoCo actuator plugin whose chambers are the
//! core's chamber-only component ([`pneuctl_core::chambers`]), driven by
//! MuJoCo's rigid-body dynamics.
//!
//! Two halves: `src/plugin.c` is the glue MuJoCo calls (compiled against the
//! vendored MuJoCo 3.3.7 headers, it alone reads mjModel/mjData fields), and
//! this file is the physics it calls with plain numbers: parsing and
//! validating the config (the core's own checks and messages), the chamber
//! rates Eq. (3) through [`Chambers::derivative`], the piston force Eq. (1)
//! through [`Chambers::force`], and the sliding-mode controller at its own
//! period in `force_stiffness` mode. Every entry point catches panics: none
//! crosses into MuJoCo.
//!
//! # State
//! - Actuator activation `act` (MuJoCo integrates it with its own
//!   integrator): `[p_a, p_b]` (Pa absolute), then, with a valve time
//!   constant, the actual signed valve areas `[A_v,a, A_v,b]` (m^2) of the
//!   first-order spool lag dA/dt = (A_cmd - A)/τ. An all-zero `act` (what
//!   `mj_resetData` leaves) means "unset" and is read as the initial state
//!   (the plant's rest state: P_a halfway between P_atm and P_s, F = 0).
//! - Plugin state ([`NSTATE`] numbers): the step-start time, the next
//!   controller sample index, the held valve areas, the previous demands
//!   and the count of chamber-state resets (see the `S_*` indices).
//!
//! # Load-time registration
//! The library registers the plugin from an ELF `.init_array` entry
//! ([`REGISTER`]), which is what the `ctor` crate expands to on Linux:
//! MuJoCo's `mj_loadPluginLibrary` dlopens the library and expects the
//! constructor to have called `mjp_registerPlugin`. The entry is in Rust,
//! not a C `__attribute__((constructor))`, so that the linker keeps the C
//! glue's object (a static archive's member is linked only when referenced).

use std::ffi::{c_char, c_int, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::OnceLock;

use pneuctl_core::chambers::{clamp_motion, Chambers};
use pneuctl_core::control::{Mode as SmcMode, SlidingModeController};
use pneuctl_core::error::{fmt_g, within};
use pneuctl_core::model::{State, V_MAX};
use pneuctl_core::params::{ParamValues, Params};
use pneuctl_core::plant::{Input, ValveLag};

/// The MuJoCo version the glue is compiled against, as `mj_version()`
/// returns it (3.3.7); any other runtime is refused.
pub const MUJOCO_VERSION: c_int = 337;

/// Plugin state size, numbers per instance.
pub const NSTATE: usize = 8;
/// state: the time of the next step's start (set by `advance`; NaN after a
/// reset: the next evaluation is a step's first), s
pub const S_STEP_START: usize = 0;
/// state: index k of the next controller sample (at t = k T_c)
pub const S_NEXT_SAMPLE: usize = 1;
/// state: held valve area of chamber a, m^2 (force_stiffness mode)
pub const S_AREA_A: usize = 2;
/// state: held valve area of chamber b, m^2
pub const S_AREA_B: usize = 3;
/// state: F_d at the previous sample, N
pub const S_FD_PREV: usize = 4;
/// state: K_d at the previous sample, N/m
pub const S_KD_PREV: usize = 5;
/// state: 1 when a previous sample exists
pub const S_HAS_PREV: usize = 6;
/// state: chamber-state resets so far (a NaN or diverged `act`)
pub const S_RESETS: usize = 7;

/// Flag returned by [`pneuctl_mj_act_dot`]: the chamber state was invalid
/// and was reset to its initial value (the glue warns).
pub const FLAG_RESET: c_int = 1;
/// Flag: the controller refused a sample (the glue warns; the held command stays).
pub const FLAG_CONTROL: c_int = 2;
/// Returned on a caught panic or a bad argument (the glue warns).
pub const FLAG_FAILED: c_int = -1;

/// The config keys other than the [`ParamValues`] fields.
pub const OTHER_KEYS: &[&str] =
    &["mode", "companion", "valve_time_constant", "control_period", "k", "phi", "controller_mode", "demand_rates"];

/// What the two `ctrl`s mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// valve commands in [-1, 1] (signed area over A_v,max)
    Valves,
    /// F_d (N) and K_d (N/m) to the sliding-mode controller in the plugin
    ForceStiffness,
}

/// How the controller gets the demands' rates dF_d/dt, dK_d/dt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rates {
    /// backward difference of the samples over the period (0 at the first)
    Difference,
    /// zero (piecewise-constant demands)
    Zero,
}

/// One instance's configuration, validated.
#[derive(Debug, Clone)]
pub struct Config {
    /// the chambers' (and the controller model's) parameters
    pub params: Params,
    /// valve spool lag τ, s (None: ideal valves)
    pub tau: Option<f64>,
    /// input mode
    pub mode: Mode,
    /// controller period T_c, s
    pub period: f64,
    /// sliding-mode controller (force_stiffness mode)
    pub smc: Option<SlidingModeController>,
    /// demand rates
    pub rates: Rates,
    /// the companion actuator's name (None: `<actuator>_b`)
    pub companion: Option<String>,
}

fn number(key: &str, value: &str) -> Result<f64, String> {
    value.trim().parse::<f64>().map_err(|_| format!("config key '{key}' = '{value}' is not a number"))
}

fn pair(key: &str, value: &str) -> Result<[f64; 2], String> {
    let v: Vec<&str> = value.split_whitespace().collect();
    if v.len() != 2 {
        return Err(format!("config key '{key}' = '{value}': two numbers separated by a space"));
    }
    Ok([number(key, v[0])?, number(key, v[1])?])
}

impl Config {
    /// Parse the config `(key, value)` pairs (empty values: not given).
    /// Errors name the key and its bound, with the core's own messages.
    pub fn parse(pairs: &[(&str, &str)]) -> Result<Self, String> {
        let mut overrides: Vec<(&str, f64)> = Vec::new();
        let mut tau = None;
        let mut mode = Mode::Valves;
        let mut period = 1e-3;
        let (mut kappa, mut phi) = (SlidingModeController::DEFAULT_KAPPA, SlidingModeController::DEFAULT_PHI);
        let mut smc_mode = SmcMode::Track;
        let mut rates = Rates::Difference;
        let mut companion = None;
        let err = |e: pneuctl_core::CoreError| e.to_string();
        for &(key, value) in pairs {
            if value.trim().is_empty() {
                continue;
            }
            match key {
                "mode" => {
                    mode = match value.trim() {
                        "valves" => Mode::Valves,
                        "force_stiffness" => Mode::ForceStiffness,
                        v => return Err(format!("config key 'mode' = '{v}': one of \"valves\", \"force_stiffness\"")),
                    }
                }
                "companion" => companion = Some(value.trim().to_string()),
                "valve_time_constant" => tau = Some(ValveLag::check_tau(number(key, value)?).map_err(err)?),
                "control_period" => {
                    period = within("control_period", number(key, value)?, 1e-6, 1.0, "s").map_err(err)?;
                }
                "k" => kappa = pair(key, value)?,
                "phi" => phi = pair(key, value)?,
                "controller_mode" => smc_mode = SmcMode::parse(value.trim()).map_err(err)?,
                "demand_rates" => {
                    rates = match value.trim() {
                        "difference" => Rates::Difference,
                        "zero" => Rates::Zero,
                        v => return Err(format!("config key 'demand_rates' = '{v}': one of \"difference\", \"zero\"")),
                    }
                }
                _ if ParamValues::FIELDS.iter().any(|f| f.name == key) => overrides.push((key, number(key, value)?)),
                _ => {
                    return Err(format!("unknown config key '{key}'; known: {}", attribute_names().join(", ")));
                }
            }
        }
        let params = Params::with(&overrides).map_err(err)?;
        let smc = match mode {
            Mode::ForceStiffness => {
                Some(SlidingModeController::new(params.clone(), kappa, phi, smc_mode).map_err(err)?)
            }
            Mode::Valves => None,
        };
        Ok(Self { params, tau, mode, period, smc, rates, companion })
    }

    /// Activation size: 2 pressures, plus 2 valve areas with a valve lag.
    pub fn actdim(&self) -> usize {
        if self.tau.is_some() {
            4
        } else {
            2
        }
    }

    /// The initial activation: the rest pressures, the valves closed.
    pub fn initial_act(&self) -> [f64; 4] {
        let s = State::rest(&self.params);
        [s.p_a, s.p_b, 0.0, 0.0]
    }
}

/// Every config key, parameters first.
pub fn attribute_names() -> Vec<&'static str> {
    ParamValues::FIELDS.iter().map(|f| f.name).chain(OTHER_KEYS.iter().copied()).collect()
}

/// One instance of the plugin on one mjData: its configuration and scratch
/// chambers (the simulation state is all in `act` and the plugin state).
#[derive(Debug)]
pub struct Cylinder {
    cfg: Config,
    chambers: Chambers,
    smc: Option<SlidingModeController>,
    last_error: CString,
}

/// What MuJoCo gives one evaluation.
#[derive(Debug, Clone, Copy)]
pub struct Inputs {
    /// d->time, s
    pub time: f64,
    /// piston position through the transmission (actuator_length), m
    pub x: f64,
    /// piston velocity (actuator_velocity), m/s
    pub v: f64,
    /// the plugin actuator's ctrl (valve a, or F_d N)
    pub ctrl_a: f64,
    /// the companion's ctrl (valve b, or K_d N/m)
    pub ctrl_b: f64,
}

impl Cylinder {
    /// A new instance on a validated config.
    ///
    /// # Panics
    /// Never: the rest state is valid for any valid [`Params`].
    pub fn new(cfg: Config) -> Self {
        let a = cfg.initial_act();
        // The rest state is a valid state of any valid Params (a plant starts there).
        let chambers = Chambers::new(cfg.params.clone(), 1e-4, a[0], a[1]).expect("rest state is valid");
        let smc = cfg.smc.clone();
        Self { cfg, chambers, smc, last_error: CString::default() }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.cfg
    }

    /// The plugin state after a reset.
    pub fn reset_state(state: &mut [f64]) {
        state.fill(0.0);
        state[S_STEP_START] = f64::NAN;
    }

    /// Load `act` into the scratch chambers; `false` when it is not a valid
    /// chamber state (non-finite, a pressure out of the plausible range, a
    /// non-finite valve area). An all-zero `act` is replaced by the initial one.
    fn load(&mut self, act: &mut [f64]) -> bool {
        if act.iter().all(|&a| a == 0.0) {
            let init = self.cfg.initial_act();
            act.copy_from_slice(&init[..act.len()]);
        }
        act.iter().all(|a| a.is_finite()) && self.chambers.set_pressures(act[0], act[1]).is_ok()
    }

    /// The valve areas the chambers see now (m^2): the command, or the
    /// lagged areas from `act`.
    fn areas(&self, act: &[f64], cmd: [f64; 2]) -> [f64; 2] {
        let m = self.cfg.params.a_v_max;
        if self.cfg.tau.is_some() {
            [act[2].clamp(-m, m), act[3].clamp(-m, m)]
        } else {
            cmd
        }
    }

    /// The commanded valve areas, m^2: from the ctrls (valves) or the held
    /// controller output, sampling the controller first when a sample is due
    /// at a step's first evaluation.
    fn command(&mut self, inp: &Inputs, first: bool, state: &mut [f64]) -> ([f64; 2], c_int) {
        let p = &self.cfg.params;
        let m = p.a_v_max;
        let valve = |c: f64| if c.is_finite() { c.clamp(-1.0, 1.0) * m } else { 0.0 };
        let Some(smc) = self.smc.as_mut() else {
            return ([valve(inp.ctrl_a), valve(inp.ctrl_b)], 0);
        };
        let period = self.cfg.period;
        let tol = 1e-6 * period;
        let mut flags = 0;
        if first && inp.time + tol >= state[S_NEXT_SAMPLE] * period {
            let (f_d, k_d) = (inp.ctrl_a, inp.ctrl_b);
            let (df, dk) = if self.cfg.rates == Rates::Difference && state[S_HAS_PREV] != 0.0 {
                ((f_d - state[S_FD_PREV]) / period, (k_d - state[S_KD_PREV]) / period)
            } else {
                (0.0, 0.0)
            };
            let (x, v) = clamp_motion(p, inp.x, inp.v.clamp(-V_MAX, V_MAX));
            let (p_a, p_b) = self.chambers.pressures();
            match smc.step(&State::new(x, v, p_a, p_b), f_d, df, k_d, dk) {
                Ok(area) => {
                    state[S_AREA_A] = area[0];
                    state[S_AREA_B] = area[1];
                }
                Err(e) => {
                    self.last_error =
                        CString::new(format!("controller sample refused ({e}); command held")).unwrap_or_default();
                    flags |= FLAG_CONTROL;
                }
            }
            state[S_FD_PREV] = f_d;
            state[S_KD_PREV] = k_d;
            state[S_HAS_PREV] = 1.0;
            state[S_NEXT_SAMPLE] = ((inp.time + tol) / period).floor() + 1.0;
        }
        ([state[S_AREA_A].clamp(-m, m), state[S_AREA_B].clamp(-m, m)], flags)
    }

    /// `act_dot` for one evaluation. `first`: the evaluation is a step's
    /// first (its state is the step's start, not an integrator stage): only
    /// then is an invalid `act` reset (and counted) and a controller sample
    /// taken; at a stage an invalid `act` gets zero rates (the step's result
    /// is checked at the next step's start). Returns the `FLAG_*` bits.
    pub fn act_dot(&mut self, inp: &Inputs, act: &mut [f64], act_dot: &mut [f64], state: &mut [f64]) -> c_int {
        let mut flags = 0;
        if !self.load(act) {
            if !first_or(inp, state) {
                act_dot.fill(0.0);
                return 0;
            }
            let init = self.cfg.initial_act();
            act.copy_from_slice(&init[..act.len()]);
            state[S_RESETS] += 1.0;
            self.last_error = CString::new(format!(
                "chamber state invalid (NaN or diverged) at t = {} s: reset to its initial value",
                fmt_g(inp.time)
            ))
            .unwrap_or_default();
            flags |= FLAG_RESET;
            self.load(act);
        }
        let first = first_or(inp, state);
        let (cmd, f) = self.command(inp, first, state);
        flags |= f;
        let area = self.areas(act, cmd);
        let p = &self.cfg.params;
        let (x, v) = clamp_motion(p, inp.x, inp.v.clamp(-V_MAX, V_MAX));
        match self.chambers.derivative(x, v, &Input { area_a: area[0], area_b: area[1], f_ext: 0.0 }) {
            Ok(d) => {
                act_dot[0] = d[0];
                act_dot[1] = d[1];
            }
            Err(_) => act_dot[..2].fill(0.0),
        }
        if let Some(tau) = self.cfg.tau {
            act_dot[2] = (cmd[0] - act[2]) / tau;
            act_dot[3] = (cmd[1] - act[3]) / tau;
        }
        flags
    }

    /// The piston force F of Eq. (1), N, at the pressures in `act` (the
    /// initial state's when `act` is not valid).
    pub fn force(&mut self, act: &[f64]) -> f64 {
        let mut a = [0.0; 4];
        a[..act.len()].copy_from_slice(act);
        let a = &mut a[..act.len()];
        if !self.load(a) {
            let init = self.cfg.initial_act();
            // The initial state is valid (see `new`).
            let _ = self.chambers.set_pressures(init[0], init[1]);
        }
        self.chambers.force()
    }
}

/// A step's first evaluation: the time the last `advance` recorded, or any
/// time after a reset.
fn first_or(inp: &Inputs, state: &[f64]) -> bool {
    state[S_STEP_START].is_nan() || inp.time == state[S_STEP_START]
}

// ---------------------------------------------------------------------------
// The C ABI the glue (src/plugin.c) calls. Every function catches panics.

/// # Safety
/// `p` is NULL or a `len`-long array the caller owns for the call.
unsafe fn slice<'a>(p: *mut f64, len: c_int) -> Option<&'a mut [f64]> {
    if p.is_null() || len < 0 {
        return None;
    }
    // SAFETY: non-null, `len` elements owned by the caller for the call (the contract).
    Some(unsafe { std::slice::from_raw_parts_mut(p, len as usize) })
}

/// Copy `msg` into `buf` (`cap` bytes, NUL-terminated, truncated).
///
/// # Safety
/// `buf` is NULL or `cap` writable bytes.
unsafe fn write_msg(buf: *mut c_char, cap: usize, msg: &str) {
    if buf.is_null() || cap == 0 {
        return;
    }
    let n = msg.len().min(cap - 1);
    // SAFETY: `buf` has `cap` bytes and n < cap.
    unsafe {
        std::ptr::copy_nonoverlapping(msg.as_ptr().cast::<c_char>(), buf, n);
        *buf.add(n) = 0;
    }
}

static NAMES: OnceLock<Vec<CString>> = OnceLock::new();

fn c_names() -> &'static [CString] {
    NAMES.get_or_init(|| attribute_names().into_iter().map(|n| CString::new(n).unwrap_or_default()).collect())
}

/// Number of config keys.
#[no_mangle]
pub extern "C" fn pneuctl_mj_attribute_count() -> c_int {
    catch_unwind(|| c_names().len() as c_int).unwrap_or(0)
}

/// Config key `i` (static, NUL-terminated), NULL out of range.
#[no_mangle]
pub extern "C" fn pneuctl_mj_attribute_name(i: c_int) -> *const c_char {
    catch_unwind(|| usize::try_from(i).ok().and_then(|i| c_names().get(i)).map_or(std::ptr::null(), |s| s.as_ptr()))
        .unwrap_or(std::ptr::null())
}

/// The MuJoCo version the glue was compiled against (for `load_plugin`).
#[no_mangle]
pub extern "C" fn pneuctl_mj_header_version() -> c_int {
    MUJOCO_VERSION
}

/// Plugin state size.
#[no_mangle]
pub extern "C" fn pneuctl_mj_nstate() -> c_int {
    NSTATE as c_int
}

/// Parse a config: `values[i]` is the value of key `pneuctl_mj_attribute_name(i)`
/// (NULL or empty: not given), `n` of them. Returns a new instance, or NULL
/// with the message in `err` (`cap` bytes).
///
/// # Safety
/// `values` holds `n` pointers, each NULL or NUL-terminated; `err` has `cap` bytes.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_new(
    values: *const *const c_char,
    n: c_int,
    err: *mut c_char,
    cap: usize,
) -> *mut Cylinder {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let names = c_names();
        if values.is_null() || n as usize != names.len() {
            return Err("internal: config arrays do not match".to_string());
        }
        let mut owned = Vec::new();
        for (i, name) in names.iter().enumerate() {
            // SAFETY: `values` has `n` = names.len() entries (checked above).
            let v = unsafe { *values.add(i) };
            if !v.is_null() {
                // SAFETY: non-null entries are NUL-terminated (the contract).
                let s = unsafe { CStr::from_ptr(v) }.to_string_lossy().into_owned();
                owned.push((name.to_str().unwrap_or_default(), s));
            }
        }
        let pairs: Vec<(&str, &str)> = owned.iter().map(|(k, v)| (*k, v.as_str())).collect();
        Config::parse(&pairs).map(|c| Box::into_raw(Box::new(Cylinder::new(c))))
    }));
    match r {
        Ok(Ok(p)) => p,
        Ok(Err(msg)) => {
            // SAFETY: `err` has `cap` bytes (the contract).
            unsafe { write_msg(err, cap, &msg) };
            std::ptr::null_mut()
        }
        Err(_) => {
            // SAFETY: as above.
            unsafe { write_msg(err, cap, "internal error (a panic) while reading the config") };
            std::ptr::null_mut()
        }
    }
}

/// Free an instance (NULL: nothing).
///
/// # Safety
/// `c` is NULL or from [`pneuctl_mj_new`], freed once.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_free(c: *mut Cylinder) {
    if !c.is_null() {
        // SAFETY: from Box::into_raw in pneuctl_mj_new, freed once (the contract).
        let b = unsafe { Box::from_raw(c) };
        let _ = catch_unwind(AssertUnwindSafe(move || drop(b)));
    }
}

/// Activation size the config needs (2 or 4); 0 for NULL.
///
/// # Safety
/// `c` is NULL or a live instance.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_actdim(c: *const Cylinder) -> c_int {
    // SAFETY: NULL or live (the contract).
    unsafe { c.as_ref() }.map_or(0, |c| c.cfg.actdim() as c_int)
}

/// 1 in force_stiffness mode, 0 in valves mode.
///
/// # Safety
/// `c` is NULL or a live instance.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_is_force_mode(c: *const Cylinder) -> c_int {
    // SAFETY: NULL or live (the contract).
    c_int::from(unsafe { c.as_ref() }.is_some_and(|c| c.cfg.mode == Mode::ForceStiffness))
}

/// The companion actuator's name from the config, NULL when not given
/// (valid while the instance lives).
///
/// # Safety
/// `c` is NULL or a live instance.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_companion(c: *mut Cylinder) -> *const c_char {
    // SAFETY: NULL or live (the contract).
    let Some(c) = (unsafe { c.as_mut() }) else { return std::ptr::null() };
    match &c.cfg.companion {
        Some(name) => {
            c.last_error = CString::new(name.as_str()).unwrap_or_default();
            c.last_error.as_ptr()
        }
        None => std::ptr::null(),
    }
}

/// The last warning's text (valid until the next call on the instance).
///
/// # Safety
/// `c` is NULL or a live instance.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_last_error(c: *const Cylinder) -> *const c_char {
    // SAFETY: NULL or live (the contract).
    unsafe { c.as_ref() }.map_or(std::ptr::null(), |c| c.last_error.as_ptr())
}

/// Reset the plugin state (`n` = [`NSTATE`] numbers).
///
/// # Safety
/// `state` has `n` numbers.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_reset(state: *mut f64, n: c_int) {
    // SAFETY: `n` numbers (the contract).
    if let Some(s) = unsafe { slice(state, n) } {
        if s.len() == NSTATE {
            Cylinder::reset_state(s);
        }
    }
}

/// The step that just ended: the next evaluation at `time` (s) is a step's first.
///
/// # Safety
/// `state` has `n` numbers.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_advance(state: *mut f64, n: c_int, time: f64) {
    // SAFETY: `n` numbers (the contract).
    if let Some(s) = unsafe { slice(state, n) } {
        if s.len() == NSTATE {
            s[S_STEP_START] = time;
        }
    }
}

/// Write the chambers' rates into `act_dot` (`nact` numbers) from `act`
/// (may be reset), the motion and ctrls; returns the `FLAG_*` bits.
///
/// # Safety
/// `c` is NULL or a live instance used by one thread; `act`, `act_dot` have
/// `nact` numbers, `state` has `nstate`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_act_dot(
    c: *mut Cylinder,
    time: f64,
    x: f64,
    v: f64,
    ctrl_a: f64,
    ctrl_b: f64,
    act: *mut f64,
    act_dot: *mut f64,
    nact: c_int,
    state: *mut f64,
    nstate: c_int,
) -> c_int {
    // SAFETY: each pointer per the contract.
    let (Some(c), Some(a), Some(ad), Some(s)) =
        (unsafe { c.as_mut() }, unsafe { slice(act, nact) }, unsafe { slice(act_dot, nact) }, unsafe {
            slice(state, nstate)
        })
    else {
        return FLAG_FAILED;
    };
    if a.len() != c.cfg.actdim() || s.len() != NSTATE {
        return FLAG_FAILED;
    }
    let inp = Inputs { time, x, v, ctrl_a, ctrl_b };
    catch_unwind(AssertUnwindSafe(|| c.act_dot(&inp, a, ad, s))).unwrap_or(FLAG_FAILED)
}

/// The piston force (1), N, at `act` (`nact` numbers); NaN on a bad argument.
///
/// # Safety
/// `c` is NULL or a live instance used by one thread; `act` has `nact` numbers.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mj_force(c: *mut Cylinder, act: *mut f64, nact: c_int) -> f64 {
    // SAFETY: per the contract.
    let (Some(c), Some(a)) = (unsafe { c.as_mut() }, unsafe { slice(act, nact) }) else {
        return 0.0;
    };
    if a.len() != c.cfg.actdim() {
        return 0.0;
    }
    catch_unwind(AssertUnwindSafe(|| c.force(a))).unwrap_or(0.0)
}

extern "C" {
    /// The glue's registration (src/plugin.c): finds the running MuJoCo,
    /// checks its version and calls `mjp_registerPlugin`.
    fn pneuctl_mj_register();
    /// The glue's status: "" once registered, else why not (static text).
    fn pneuctl_mj_status() -> *const c_char;
}

/// Why the plugin is not registered ("" once it is): for `load_plugin`'s
/// error message (the C glue's symbols are not exported from the cdylib).
#[no_mangle]
pub extern "C" fn pneuctl_mujoco_status() -> *const c_char {
    // SAFETY: returns a pointer to the glue's static NUL-terminated buffer.
    unsafe { pneuctl_mj_status() }
}

extern "C" fn register() {
    // SAFETY: the glue's registration takes no arguments and touches only
    // its own statics and the MuJoCo it finds; it never unwinds.
    unsafe { pneuctl_mj_register() }
}

/// The load-time constructor: an `.init_array` entry (see the module docs).
#[used]
#[link_section = ".init_array"]
pub static REGISTER: extern "C" fn() = register;

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(p: &[(&str, &str)]) -> Result<Config, String> {
        Config::parse(p)
    }

    #[test]
    fn config_errors_name_the_key_and_bound_with_the_cores_text() {
        let e = parse(&[("stroke", "-1")]).unwrap_err();
        let core = Params::with(&[("stroke", -1.0)]).unwrap_err().to_string();
        assert_eq!(e, core);
        assert!(e.contains("stroke"), "{e}");
        assert!(parse(&[("stroke", "abc")]).unwrap_err().contains("'stroke'"));
        assert!(parse(&[("bogus", "1")]).unwrap_err().contains("'bogus'"));
        assert!(parse(&[("mode", "pid")]).unwrap_err().contains("mode"));
        assert!(parse(&[("valve_time_constant", "0")]).unwrap_err().contains("valve_time_constant"));
        assert!(parse(&[("k", "1")]).unwrap_err().contains("'k'"));
        let c = parse(&[("stroke", "0.2"), ("valve_time_constant", "2e-3"), ("mode", "force_stiffness")]).unwrap();
        assert_eq!(c.actdim(), 4);
        assert!(c.smc.is_some());
    }

    #[test]
    fn rates_are_the_chambers_and_a_nan_state_resets() {
        let cfg = parse(&[]).unwrap();
        let p = cfg.params.clone();
        let mut cyl = Cylinder::new(cfg);
        let mut st = [0.0; NSTATE];
        Cylinder::reset_state(&mut st);
        let mut act = [3.1e5, 2.7e5];
        let mut ad = [0.0; 2];
        let inp = Inputs { time: 0.0, x: 0.01, v: 0.2, ctrl_a: 0.4, ctrl_b: -0.25 };
        assert_eq!(cyl.act_dot(&inp, &mut act, &mut ad, &mut st), 0);
        let ch = Chambers::new(p.clone(), 1e-4, 3.1e5, 2.7e5).unwrap();
        let u = Input { area_a: 0.4 * p.a_v_max, area_b: -0.25 * p.a_v_max, f_ext: 0.0 };
        assert_eq!(ad, ch.derivative(0.01, 0.2, &u).unwrap());
        assert_eq!(cyl.force(&act).to_bits(), ch.force().to_bits());
        let mut bad = [f64::NAN, 2e5];
        assert_eq!(cyl.act_dot(&inp, &mut bad, &mut ad, &mut st), FLAG_RESET);
        assert_eq!(bad[..], cyl.config().initial_act()[..2]);
        assert_eq!(st[S_RESETS], 1.0);
    }
}
