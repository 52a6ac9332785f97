//! References: signals with their first three time derivatives, as
//! `pneuctl.Reference` (sine, constant, steps, piecewise-linear).

use std::ffi::c_void;

use pneuctl_core::Reference;

use crate::error::{guard, Outcome, PneuctlStatus};
use crate::handle::{self, handle, output_n, slice};

/// A reference r(t) with ṙ, r̈, r⃛.
///
/// Thread safety: immutable after creation: any number of threads at once.
pub struct PneuctlReference {
    tag: u64,
    heap: bool,
    inner: Reference,
}
handle!(PneuctlReference, Reference, b"PNEUREF\0");

unsafe fn make(
    r: Result<Reference, pneuctl_core::CoreError>,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlReference,
) -> Outcome {
    // SAFETY: forwarded contract.
    unsafe { handle::place(r?, storage, size, out) }
}

/// `offset + amplitude sin(2π freq t + phase)`: |amplitude|, |offset| <=
/// 1e15, freq in [0, 1e6] Hz, |phase| <= 1e6 rad. `storage`: NULL for the
/// heap, else `size` bytes aligned to `pneuctl_align()`
/// (`pneuctl_reference_size()` suffice).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_sine(
    amplitude: f64,
    freq: f64,
    offset: f64,
    phase: f64,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlReference,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { make(Reference::sine(amplitude, freq, offset, phase), storage, size, out) })
}

/// A constant `value` (|value| <= 1e15).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_constant(
    value: f64,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlReference,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { make(Reference::constant(value), storage, size, out) })
}

/// A staircase: `initial` until times[0], then values[i] from times[i]
/// (`n` of each, times increasing), each transition a C³ septic smoothstep
/// lasting `rise` s (0: a true step).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_steps(
    initial: f64,
    times: *const f64,
    values: *const f64,
    n: usize,
    rise: f64,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlReference,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: the caller promised `n` values at each.
        let (t, v) = unsafe { (slice(times, n, "times")?, slice(values, n, "values")?) };
        // SAFETY: forwarded contract.
        unsafe { make(Reference::steps(initial, t.to_vec(), v.to_vec(), rise), storage, size, out) }
    })
}

/// Piecewise-linear through `n` samples (t[i], y[i]) (t increasing), held
/// outside them.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_linear(
    t: *const f64,
    y: *const f64,
    n: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlReference,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: the caller promised `n` values at each.
        let (t, y) = unsafe { (slice(t, n, "t")?, slice(y, n, "y")?) };
        // SAFETY: forwarded contract.
        unsafe { make(Reference::linear(t.to_vec(), y.to_vec()), storage, size, out) }
    })
}

/// `r[4]` = (r, ṙ, r̈, r⃛) at time `t` (s, |t| <= 1e12). No allocation.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_eval(
    reference: *const PneuctlReference,
    t: f64,
    r: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (re, out) = unsafe { (handle::get(reference, "reference")?, output_n(r, "r")?) };
        pneuctl_core::error::bounded("t", t, pneuctl_core::plant::T_MAX, "s")?;
        *out = re.eval(t);
        Ok(())
    })
}

/// Bytes of caller storage a `PneuctlReference` needs.
#[no_mangle]
pub extern "C" fn pneuctl_reference_size() -> usize {
    size_of::<PneuctlReference>()
}

/// Destroy a `PneuctlReference` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_destroy(reference: *mut PneuctlReference) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(reference) })
}

/// The snapshot bytes of `reference` (those of Python's pickle of the same
/// `Reference`) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_save(
    reference: *const PneuctlReference,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(reference, buf, cap, len) })
}

/// A `PneuctlReference` from snapshot bytes (`pneuctl_reference_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_reference_sine`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_reference_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlReference,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}
