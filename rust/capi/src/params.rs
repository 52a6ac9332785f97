//! The parameter set: created once, read by everything else (copied into
//! each plant and controller at its creation).

use std::ffi::{c_char, c_void, CStr};

use pneuctl_core::Params;

use crate::error::{guard, Failure, PneuctlStatus};
use crate::handle::{self, handle, output, slice};

/// A validated parameter set (Table 1's defaults with overrides).
///
/// Thread safety: immutable after creation; any number of threads may use
/// one at once (its destruction excepted).
pub struct PneuctlParams {
    tag: u64,
    heap: bool,
    inner: Params,
}
handle!(PneuctlParams, Params, b"PNEUPARM");

/// A C string argument.
unsafe fn text<'a>(p: *const c_char, name: &str) -> Result<&'a str, Failure> {
    if p.is_null() {
        return Err(Failure::null(name));
    }
    // SAFETY: non-NULL; the caller promised a NUL-terminated string.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str().map_err(|_| Failure::new(PneuctlStatus::InvalidArgument, format!("argument {name} is not UTF-8")))
}

/// A parameter set: the defaults with `n` overrides `names[i] = values[i]`
/// (Python's keyword names, e.g. "mass", "supply_pressure"; `n` = 0 for the
/// defaults, when `names` and `values` may be NULL). Each value is checked
/// against its bound, as `ActuatorParams(**kw)` checks it. `storage` NULL:
/// on the heap; else `size` bytes of caller storage aligned to
/// `pneuctl_align()` (`pneuctl_params_size()` bytes suffice).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_params_new(
    names: *const *const c_char,
    values: *const f64,
    n: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlParams,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: the caller promised `n` names and values there.
        let (names, values) = unsafe { (slice(names, n, "names")?, slice(values, n, "values")?) };
        let mut overrides = Vec::with_capacity(n);
        for (i, (&name, &value)) in names.iter().zip(values).enumerate() {
            // SAFETY: each name is a NUL-terminated string (the caller's promise).
            overrides.push((unsafe { text(name, &format!("names[{i}]")) }?, value));
        }
        let p = Params::with(&overrides)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(p, storage, size, out) }
    })
}

/// `*value` = the parameter `name` of `params`: a keyword name (e.g.
/// "mass"), or one of the derived constants Python's `ActuatorParams` also
/// shows: "x_mid_a", "x_mid_b" (chamber lengths at x = 0, m, Eqs. (9),
/// (14)), "critical_ratio" (C_r, 1).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_params_get(
    params: *const PneuctlParams,
    name: *const c_char,
    value: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract (each pointer valid or NULL, NULL refused).
        let (p, name, value) =
            unsafe { (handle::get(params, "params")?, text(name, "name")?, output(value, "value")?) };
        *value = match name {
            "x_mid_a" => p.x_mid_a,
            "x_mid_b" => p.x_mid_b,
            "critical_ratio" => p.c_r,
            _ => p.values().get(name)?,
        };
        Ok(())
    })
}

/// The likely unit slips of `params` (valid values outside their plausible
/// range; Python warns a `PneuctlWarning` for each), one per line, into
/// `buf` (`cap` bytes, NUL-terminated); `*len` gets the length without the
/// NUL, 0 when there are none. `buf` NULL or too small: a size query
/// (`PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_params_warnings(
    params: *const PneuctlParams,
    buf: *mut c_char,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (p, len) = unsafe { (handle::get(params, "params")?, output(len, "len")?) };
        let text = p.values().warnings().join("\n");
        *len = text.len();
        if buf.is_null() || cap <= text.len() {
            return Err(Failure::new(
                PneuctlStatus::BufferTooSmall,
                format!("argument buf holds {cap} bytes: the text needs {} and a NUL", text.len()),
            ));
        }
        // SAFETY: `buf` holds `cap > text.len()` writable bytes.
        unsafe {
            std::ptr::copy_nonoverlapping(text.as_ptr(), buf.cast::<u8>(), text.len());
            buf.add(text.len()).write(0);
        }
        Ok(())
    })
}

/// Bytes of caller storage a `PneuctlParams` needs.
#[no_mangle]
pub extern "C" fn pneuctl_params_size() -> usize {
    size_of::<PneuctlParams>()
}

/// Destroy a parameter set (NULL: nothing). Handles created from it keep
/// their own copy.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_params_destroy(params: *mut PneuctlParams) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(params) })
}

/// The snapshot bytes of `params` (those of Python's pickle of the same
/// `ActuatorParams`) into `buf` (`cap` bytes); `*len` gets their length,
/// also when `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_params_save(
    params: *const PneuctlParams,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(params, buf, cap, len) })
}

/// A parameter set from snapshot bytes (`pneuctl_params_save`'s, or a
/// Python pickle's); `storage` as for `pneuctl_params_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_params_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlParams,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}
