//! The outer force laws in contact: the proposed contact law (F_c plus
//! passive damping) and the baseline's impedance law.

use std::ffi::c_void;

use pneuctl_core::control::check_demand_args;
use pneuctl_core::{ContactLaw, ImpedanceLaw, State};

use crate::error::{guard, Failure, PneuctlStatus};
use crate::handle::{self, handle, input, output};
use crate::params::PneuctlParams;
use crate::reference::PneuctlReference;
use crate::PneuctlState;

/// The proposed contact law: F_d = F_c(t) - w B_d v̂ + c (k_p e + k_i ∫e),
/// with its contact latch and integrator.
///
/// Thread safety: `_demand` and `_reset` change it: one thread at a time
/// per handle (it may move between threads).
pub struct PneuctlContactLaw {
    tag: u64,
    heap: bool,
    inner: ContactLaw,
}
handle!(PneuctlContactLaw, ContactLaw, b"PNEUCLAW");

/// A contact law: contact force `f_c` (a reference, copied), damping `b_d`
/// (N s/m), contact latch `release` (N; 0: no detection) and `hold` (s),
/// optional force feedback `k_p` (1), `k_i` (1/s) (0, 0: none, the
/// proposed law), `keep_damping` nonzero to keep the damping in contact.
/// `storage`: NULL for the heap, else `size` bytes aligned to
/// `pneuctl_align()` (`pneuctl_contact_size()` suffice).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_contact_new(
    f_c: *const PneuctlReference,
    b_d: f64,
    release: f64,
    hold: f64,
    k_p: f64,
    k_i: f64,
    keep_damping: u8,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlContactLaw,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let f_c = unsafe { handle::get(f_c, "f_c") }?;
        let law = ContactLaw::new(f_c.clone(), b_d, release, hold)?.with_feedback(k_p, k_i, keep_damping != 0)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(law, storage, size, out) }
    })
}

/// The checked (state, out, out) of a law's demand call.
unsafe fn demand_args<'a>(
    state: *const PneuctlState,
    f_d: *mut f64,
    df_d: *mut f64,
) -> Result<(State, &'a mut f64, &'a mut f64), Failure> {
    // SAFETY: forwarded contract.
    let (s, f, df) = unsafe { (input(state, "state")?, output(f_d, "f_d")?, output(df_d, "df_d")?) };
    Ok(((*s).into(), f, df))
}

/// `(*f_d N, *df_d N/s)` at time `t` (s) for the measured `state` and
/// load-cell reading `f_meas` (N), `dt` (s) after the previous call;
/// advances the latch and the integrator. No allocation.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_contact_demand(
    law: *mut PneuctlContactLaw,
    t: f64,
    state: *const PneuctlState,
    f_meas: f64,
    dt: f64,
    f_d: *mut f64,
    df_d: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (law, (s, f, df)) = unsafe { (handle::get_mut(law, "law")?, demand_args(state, f_d, df_d)?) };
        check_demand_args(None, t, &s, f_meas, dt)?;
        (*f, *df) = law.demand(t, &s, f_meas, dt);
        Ok(())
    })
}

/// Back to the state before any contact (latch and integrator cleared).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_contact_reset(law: *mut PneuctlContactLaw) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        unsafe { handle::get_mut(law, "law") }?.reset();
        Ok(())
    })
}

/// The baseline's impedance law with explicit force feedback, on its own
/// copy of a parameter set.
///
/// Thread safety: `_demand` and `_reset` change it: one thread at a time
/// per handle (it may move between threads).
pub struct PneuctlImpedanceLaw {
    tag: u64,
    heap: bool,
    inner: ImpedanceLaw,
}
handle!(PneuctlImpedanceLaw, ImpedanceLaw, b"PNEUILAW");

/// An impedance law on the model `params` (copied): virtual point `x0` (a
/// reference, m, copied), stiffness `k_d` (N/m), damping `b_d` (N s/m),
/// force gain `k_f` (1) toward the contact force `f_c` (N).
/// `storage` as for `pneuctl_contact_new` (`pneuctl_impedance_size()`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_impedance_new(
    params: *const PneuctlParams,
    x0: *const PneuctlReference,
    k_d: f64,
    b_d: f64,
    k_f: f64,
    f_c: f64,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlImpedanceLaw,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (p, x0) = unsafe { (handle::get(params, "params")?, handle::get(x0, "x0")?) };
        let law = ImpedanceLaw::new(p.clone(), x0.clone(), k_d, b_d, k_f, f_c)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(law, storage, size, out) }
    })
}

/// As `pneuctl_contact_demand`, for the impedance law (the state is judged
/// on the law's model).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_impedance_demand(
    law: *mut PneuctlImpedanceLaw,
    t: f64,
    state: *const PneuctlState,
    f_meas: f64,
    dt: f64,
    f_d: *mut f64,
    df_d: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (law, (s, f, df)) = unsafe { (handle::get_mut(law, "law")?, demand_args(state, f_d, df_d)?) };
        check_demand_args(Some(law.model()), t, &s, f_meas, dt)?;
        (*f, *df) = law.demand(t, &s, f_meas, dt);
        Ok(())
    })
}

/// Back to the state before any contact.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_impedance_reset(law: *mut PneuctlImpedanceLaw) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        unsafe { handle::get_mut(law, "law") }?.reset();
        Ok(())
    })
}

/// Bytes of caller storage a `PneuctlContactLaw` needs.
#[no_mangle]
pub extern "C" fn pneuctl_contact_size() -> usize {
    size_of::<PneuctlContactLaw>()
}

/// Destroy a `PneuctlContactLaw` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_contact_destroy(law: *mut PneuctlContactLaw) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(law) })
}

/// The snapshot bytes of `law` (those of Python's pickle of the same
/// `ContactForceLaw`) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_contact_save(
    law: *const PneuctlContactLaw,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(law, buf, cap, len) })
}

/// A `PneuctlContactLaw` from snapshot bytes (`pneuctl_contact_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_contact_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_contact_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlContactLaw,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}

/// Bytes of caller storage a `PneuctlImpedanceLaw` needs.
#[no_mangle]
pub extern "C" fn pneuctl_impedance_size() -> usize {
    size_of::<PneuctlImpedanceLaw>()
}

/// Destroy a `PneuctlImpedanceLaw` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_impedance_destroy(law: *mut PneuctlImpedanceLaw) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(law) })
}

/// The snapshot bytes of `law` (those of Python's pickle of the same
/// `ImpedanceLaw`) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_impedance_save(
    law: *const PneuctlImpedanceLaw,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(law, buf, cap, len) })
}

/// A `PneuctlImpedanceLaw` from snapshot bytes (`pneuctl_impedance_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_impedance_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_impedance_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlImpedanceLaw,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}
