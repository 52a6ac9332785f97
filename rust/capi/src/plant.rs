//! The plant: the paper's cylinder and valves (Eqs. (1)-(18)) integrated
//! with RK4 at a fixed step, as `pneuctl.Plant` and `pneuctl.simulate` do.

use std::ffi::c_void;

use pneuctl_core::{Input, Plant, State, Wall};

use crate::error::{guard, PneuctlStatus};
use crate::handle::{self, handle, input, output};
use crate::params::PneuctlParams;
use crate::PneuctlState;

/// The simulated actuator: state, clock, valve lag, optional wall.
///
/// Thread safety: `pneuctl_plant_step`, `_reset`, `_set_*` change it: one
/// thread at a time per handle (it may move between threads).
pub struct PneuctlPlant {
    tag: u64,
    heap: bool,
    inner: Plant,
}
handle!(PneuctlPlant, Plant, b"PNEUPLNT");

/// A plant on `params` (copied) stepping `dt` s per RK4 step (within
/// [1e-9, 1]) from `initial` (NULL: at rest at x = 0, F = 0). `storage`:
/// NULL for the heap, else `size` bytes aligned to `pneuctl_align()`
/// (`pneuctl_plant_size()` suffice).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_new(
    params: *const PneuctlParams,
    dt: f64,
    initial: *const PneuctlState,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlPlant,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract (NULL initial: at rest).
        let p = unsafe { handle::get(params, "params") }?;
        // SAFETY: as above.
        let s0 = if initial.is_null() { None } else { Some(State::from(*unsafe { input(initial, "initial") }?)) };
        let plant = Plant::new(p.clone(), dt, s0)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(plant, storage, size, out) }
    })
}

/// A unilateral wall at `x_w` (m) of stiffness `k_env` (N/m) and damping
/// `b_env` (N s/m), as `Plant.wall = (x_w, k_env, b_env)`; `k_env` = 0 and
/// `b_env` = 0: no wall.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_set_wall(
    plant: *mut PneuctlPlant,
    x_w: f64,
    k_env: f64,
    b_env: f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let plant = unsafe { handle::get_mut(plant, "plant") }?;
        let wall = if k_env == 0.0 && b_env == 0.0 { None } else { Some(Wall::new(x_w, k_env, b_env)?) };
        plant.set_wall(wall);
        Ok(())
    })
}

/// The valves' spool lag τ (s, within [1e-6, 1e3]); 0: ideal valves.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_set_valve_lag(plant: *mut PneuctlPlant, tau: f64) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let plant = unsafe { handle::get_mut(plant, "plant") }?;
        plant.set_valve_lag(if tau == 0.0 { None } else { Some(tau) })?;
        Ok(())
    })
}

/// Advance `n` RK4 steps (1 ..= 1e10) with the signed valve areas
/// `area_a`, `area_b` (m^2, within ±valve_area_max) and the external load
/// `f_ext` (N, opposing +x) held; `out` (NULL: not wanted) gets the new
/// state. On divergence the plant keeps its last good state and the error
/// says what most likely caused it. No allocation (but for an error's text).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_step(
    plant: *mut PneuctlPlant,
    area_a: f64,
    area_b: f64,
    f_ext: f64,
    n: u64,
    out: *mut PneuctlState,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let plant = unsafe { handle::get_mut(plant, "plant") }?;
        let n = Plant::check_steps(n)?;
        let s = plant.step(&Input { area_a, area_b, f_ext }, n)?;
        if !out.is_null() {
            // SAFETY: non-NULL: the caller promised a writable state.
            *unsafe { output(out, "out") }? = s.into();
        }
        Ok(())
    })
}

/// `*out` = the plant's state, `*t` (NULL: not wanted) its clock, s.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_state(
    plant: *const PneuctlPlant,
    out: *mut PneuctlState,
    t: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (plant, out) = unsafe { (handle::get(plant, "plant")?, output(out, "out")?) };
        *out = plant.state().into();
        if !t.is_null() {
            // SAFETY: non-NULL: the caller promised a writable double.
            *unsafe { output(t, "t") }? = plant.t();
        }
        Ok(())
    })
}

/// Back to t = 0 at `state` (NULL: at rest), valves closed.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_reset(plant: *mut PneuctlPlant, state: *const PneuctlState) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let plant = unsafe { handle::get_mut(plant, "plant") }?;
        // SAFETY: as above (NULL: at rest).
        let s0 = if state.is_null() { None } else { Some(State::from(*unsafe { input(state, "state") }?)) };
        plant.reset(s0)?;
        Ok(())
    })
}

/// Bytes of caller storage a `PneuctlPlant` needs.
#[no_mangle]
pub extern "C" fn pneuctl_plant_size() -> usize {
    size_of::<PneuctlPlant>()
}

/// Destroy a `PneuctlPlant` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_destroy(plant: *mut PneuctlPlant) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(plant) })
}

/// The snapshot bytes of `plant` (those of Python's pickle of the same
/// `pneuctl.Plant`) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_save(
    plant: *const PneuctlPlant,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(plant, buf, cap, len) })
}

/// A `PneuctlPlant` from snapshot bytes (`pneuctl_plant_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_plant_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_plant_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlPlant,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}
