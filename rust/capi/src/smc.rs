//! The controllers: the sliding-mode force/stiffness controller (the
//! proposed one, two 3-way valves), the outer position loop, and the
//! baseline's four-way force controller.

use std::ffi::c_void;

use pneuctl_core::control::{check_demands, Mode};
use pneuctl_core::{CoreError, FourWayController, PositionController, SlidingModeController};

use crate::error::{guard, Failure, PneuctlStatus};
use crate::handle::{self, handle, input, input_n, output, output_n};
use crate::params::PneuctlParams;
use crate::PneuctlState;

/// Allocation mode of the sliding-mode controller: track K_d.
pub const PNEUCTL_MODE_TRACK: i32 = 0;
/// Allocation mode: force control with the highest stiffness (Eqs. (38)-(39)).
pub const PNEUCTL_MODE_MAX_STIFFNESS: i32 = 1;
/// Allocation mode: force control with the lowest stiffness (Eqs. (40)-(41)).
pub const PNEUCTL_MODE_MIN_STIFFNESS: i32 = 2;

/// The sliding-mode force/stiffness controller (Eqs. (30)-(41)), on its own
/// copy of a parameter set (its model, which may differ from the plant's).
///
/// Thread safety: `pneuctl_smc_step` changes it (its diagnostics): one
/// thread at a time per handle; it may move between threads. Distinct
/// handles are independent.
pub struct PneuctlSmc {
    tag: u64,
    heap: bool,
    inner: SlidingModeController,
}
handle!(PneuctlSmc, SlidingModeController, b"PNEUSMC\0");

/// What the last `pneuctl_smc_step` saw and decided.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PneuctlDiagnostics {
    /// force F on the model at the measured state, N (Eq. (1))
    pub f: f64,
    /// stiffness K on the model, N/m (Eq. (18))
    pub k: f64,
    /// sliding variables (s1 N, s2 N/m) of Eq. (30)
    pub s: [f64; 2],
    /// allocated net inflows (mdot_a, mdot_b), kg/s
    pub mdot: [f64; 2],
    /// the valve areas returned, m^2
    pub area: [f64; 2],
    /// stiffness band (K_min, K_max) at the measured position and force, N/m
    pub band: [f64; 2],
    /// 1: the exact solution of (31) lay outside the valve box
    pub saturated: u8,
    /// 1: even the force row could not be met
    pub force_saturated: u8,
    /// 1: K_d lay outside the band
    pub infeasible: u8,
}

fn mode(m: i32) -> Result<Mode, Failure> {
    match m {
        PNEUCTL_MODE_TRACK => Ok(Mode::Track),
        PNEUCTL_MODE_MAX_STIFFNESS => Ok(Mode::MaxStiffness),
        PNEUCTL_MODE_MIN_STIFFNESS => Ok(Mode::MinStiffness),
        _ => Err(CoreError::InvalidChoice {
            name: "mode",
            given: m.to_string(),
            choices: "PNEUCTL_MODE_TRACK (0), PNEUCTL_MODE_MAX_STIFFNESS (1), PNEUCTL_MODE_MIN_STIFFNESS (2)",
        }
        .into()),
    }
}

/// An optional `double[2]` argument (NULL: `None`).
unsafe fn pair_or(p: *const f64, name: &str) -> Result<Option<[f64; 2]>, Failure> {
    if p.is_null() {
        return Ok(None);
    }
    // SAFETY: non-NULL: the caller promised two doubles there.
    Ok(Some(*unsafe { input_n(p, name) }?))
}

/// A sliding-mode controller on the model `params` (copied) with
/// robustness gains `kappa` = (k1 N/s, k2 N/(m s)) and boundary layers
/// `phi` = (φ1 N, φ2 N/m), each within [0, 1e12] (NULL: the defaults,
/// (5e3, 5e5) and (10, 1e3)), and allocation `mode` (`PNEUCTL_MODE_*`).
/// `storage`: NULL for the heap, else `size` bytes aligned to
/// `pneuctl_align()` (`pneuctl_smc_size()` suffice).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_smc_new(
    params: *const PneuctlParams,
    kappa: *const f64,
    phi: *const f64,
    mode_: i32,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlSmc,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract (NULL kappa/phi: the defaults).
        let (p, kappa, phi) =
            unsafe { (handle::get(params, "params")?, pair_or(kappa, "kappa")?, pair_or(phi, "phi")?) };
        let kappa = kappa.unwrap_or(SlidingModeController::DEFAULT_KAPPA);
        let phi = phi.unwrap_or(SlidingModeController::DEFAULT_PHI);
        let c = SlidingModeController::new(p.clone(), kappa, phi, mode(mode_)?)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(c, storage, size, out) }
    })
}

/// One controller sample: measured `state`, force demand `f_d` (N) and
/// its rate `df_d` (N/s), stiffness demand `k_d` (N/m) and its rate `dk_d`
/// (N/(m s); both ignored in the min/max modes). `area[2]` gets the signed
/// valve areas (A_v,a, A_v,b), m^2, within ±valve_area_max. No allocation.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_smc_step(
    ctrl: *mut PneuctlSmc,
    state: *const PneuctlState,
    f_d: f64,
    df_d: f64,
    k_d: f64,
    dk_d: f64,
    area: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (c, s, area) = unsafe { (handle::get_mut(ctrl, "ctrl")?, input(state, "state")?, output_n(area, "area")?) };
        *area = c.step(&(*s).into(), f_d, df_d, k_d, dk_d)?;
        Ok(())
    })
}

/// `*out` = the diagnostics of the last `pneuctl_smc_step` (zeros before any).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_smc_diagnostics(
    ctrl: *const PneuctlSmc,
    out: *mut PneuctlDiagnostics,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (c, out) = unsafe { (handle::get(ctrl, "ctrl")?, output(out, "out")?) };
        let d = c.last();
        *out = PneuctlDiagnostics {
            f: d.f,
            k: d.k,
            s: [d.s[0], d.s[1]],
            mdot: [d.mdot[0], d.mdot[1]],
            area: [d.area[0], d.area[1]],
            band: [d.band.0, d.band.1],
            saturated: d.saturated.into(),
            force_saturated: d.force_saturated.into(),
            infeasible: d.infeasible.into(),
        };
        Ok(())
    })
}

/// The outer PD position loop of Sec. VII (bandwidth λ), on its own copy
/// of a parameter set: turns a position reference into (F_d, Ḟ_d).
///
/// Thread safety: immutable after creation (stepping does not change it):
/// any number of threads at once.
pub struct PneuctlPosition {
    tag: u64,
    heap: bool,
    inner: PositionController,
}
handle!(PneuctlPosition, PositionController, b"PNEUPOSC");

/// A position loop on the model `params` (copied) with bandwidth `lam`
/// (λ in (0, 1e6] 1/s; Table 1: 20). `storage` as for `pneuctl_smc_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_position_new(
    params: *const PneuctlParams,
    lam: f64,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlPosition,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let p = unsafe { handle::get(params, "params") }?;
        let c = PositionController::new(p.clone(), lam)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(c, storage, size, out) }
    })
}

/// `(*f_d N, *df_d N/s)` from the measured `state` and the position
/// reference `x_ref[4]` = (x_d, ẋ_d, ẍ_d, x_d''') in m, m/s, m/s², m/s³
/// (each |.| <= 1e15), as `pneuctl_reference_eval` gives it. No allocation.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_position_step(
    ctrl: *const PneuctlPosition,
    state: *const PneuctlState,
    x_ref: *const f64,
    f_d: *mut f64,
    df_d: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (c, r, f_out, df_out) = unsafe {
            (handle::get(ctrl, "ctrl")?, input_n(x_ref, "x_ref")?, output(f_d, "f_d")?, output(df_d, "df_d")?)
        };
        // SAFETY: forwarded contract.
        let s = pneuctl_core::State::from(*unsafe { input(state, "state") }?);
        pneuctl_core::model::check_state(c.model(), &s)?;
        for (name, v) in ["x_d", "dx_d", "ddx_d", "dddx_d"].into_iter().zip(r) {
            pneuctl_core::error::bounded(name, *v, pneuctl_core::reference::VALUE_MAX, "")?;
        }
        let (f, df) = c.step(&s, r);
        check_demands(f, df, 0.0, 0.0).map_err(|_| {
            Failure::new(
                PneuctlStatus::InvalidArgument,
                "argument x_d (or a derivative) is so far off that the force demand would pass 1e12 N",
            )
        })?;
        (*f_out, *df_out) = (f, df);
        Ok(())
    })
}

/// The baseline's single-DOF force loop on a four-way valve (Sec. VIII),
/// on its own copy of a parameter set.
///
/// Thread safety: immutable after creation: any number of threads at once.
pub struct PneuctlFourWay {
    tag: u64,
    heap: bool,
    inner: FourWayController,
}
handle!(PneuctlFourWay, FourWayController, b"PNEU4WAY");

/// A four-way force controller on the model `params` (copied) with gain
/// `k1` (N/s) and boundary layer `phi1` (N), both within [0, 1e12].
/// `storage` as for `pneuctl_smc_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_fourway_new(
    params: *const PneuctlParams,
    k1: f64,
    phi1: f64,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlFourWay,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let p = unsafe { handle::get(params, "params") }?;
        let c = FourWayController::new(p.clone(), k1, phi1)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(c, storage, size, out) }
    })
}

/// One sample of the four-way loop: measured `state`, force demand `f_d`
/// (N) and rate `df_d` (N/s); `area[2]` gets the signed areas of the two
/// ports (A_v,a = -A_v,b: one spool), m^2. No allocation.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_fourway_step(
    ctrl: *const PneuctlFourWay,
    state: *const PneuctlState,
    f_d: f64,
    df_d: f64,
    area: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (c, s, area) = unsafe { (handle::get(ctrl, "ctrl")?, input(state, "state")?, output_n(area, "area")?) };
        let s = pneuctl_core::State::from(*s);
        pneuctl_core::model::check_state(c.model(), &s)?;
        check_demands(f_d, df_d, 0.0, 0.0)?;
        *area = c.step(&s, f_d, df_d);
        Ok(())
    })
}

/// Bytes of caller storage a `PneuctlSmc` needs.
#[no_mangle]
pub extern "C" fn pneuctl_smc_size() -> usize {
    size_of::<PneuctlSmc>()
}

/// Destroy a `PneuctlSmc` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_smc_destroy(ctrl: *mut PneuctlSmc) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(ctrl) })
}

/// The snapshot bytes of `ctrl` (those of Python's pickle of the same
/// `SlidingModeController`) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_smc_save(
    ctrl: *const PneuctlSmc,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(ctrl, buf, cap, len) })
}

/// A `PneuctlSmc` from snapshot bytes (`pneuctl_smc_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_smc_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_smc_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlSmc,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}

/// Bytes of caller storage a `PneuctlPosition` needs.
#[no_mangle]
pub extern "C" fn pneuctl_position_size() -> usize {
    size_of::<PneuctlPosition>()
}

/// Destroy a `PneuctlPosition` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_position_destroy(ctrl: *mut PneuctlPosition) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(ctrl) })
}

/// The snapshot bytes of `ctrl` (those of Python's pickle of the same
/// `PositionController`) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_position_save(
    ctrl: *const PneuctlPosition,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(ctrl, buf, cap, len) })
}

/// A `PneuctlPosition` from snapshot bytes (`pneuctl_position_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_position_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_position_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlPosition,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}

/// Bytes of caller storage a `PneuctlFourWay` needs.
#[no_mangle]
pub extern "C" fn pneuctl_fourway_size() -> usize {
    size_of::<PneuctlFourWay>()
}

/// Destroy a `PneuctlFourWay` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_fourway_destroy(ctrl: *mut PneuctlFourWay) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(ctrl) })
}

/// The snapshot bytes of `ctrl` (those of Python's pickle of the same
/// `FourWayForceController`) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_fourway_save(
    ctrl: *const PneuctlFourWay,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(ctrl, buf, cap, len) })
}

/// A `PneuctlFourWay` from snapshot bytes (`pneuctl_fourway_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_fourway_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_fourway_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlFourWay,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}
