//! Opaque handles: a tag naming the type (checked before a handle is
//! used), whether the handle owns its heap box, and the core value.
//! The generic helpers here do every pointer check once.

use std::ffi::c_void;
use std::mem::{align_of, size_of};
use std::ptr;

use pneuctl_core::snapshot::{self, Snapshot};

use crate::error::{Failure, Outcome, PneuctlStatus};

/// A handle type of the C API (see [`handle!`]).
pub(crate) trait Tagged: Sized {
    /// The core value held.
    type Inner;
    /// The live tag of this type (nonzero; 0 marks a destroyed handle).
    const TAG: u64;
    /// The handle's C name, for messages.
    const NAME: &'static str;
    fn make(inner: Self::Inner, heap: bool) -> Self;
    fn tag_ptr(h: *const Self) -> *const u64;
    fn heap(&self) -> bool;
    fn inner(&self) -> &Self::Inner;
    fn inner_mut(&mut self) -> &mut Self::Inner;
}

/// Implements [`Tagged`] for a handle struct `{ tag: u64, heap: bool, inner: T }`.
macro_rules! handle {
    ($h:ident, $inner:ty, $tag:literal) => {
        impl $crate::handle::Tagged for $h {
            type Inner = $inner;
            const TAG: u64 = u64::from_le_bytes(*$tag);
            const NAME: &'static str = stringify!($h);
            fn make(inner: $inner, heap: bool) -> Self {
                Self { tag: Self::TAG, heap, inner }
            }
            fn tag_ptr(h: *const Self) -> *const u64 {
                // SAFETY: only the address of the field is taken (no read):
                // the caller checked `h` for NULL and alignment.
                unsafe { ::std::ptr::addr_of!((*h).tag) }
            }
            fn heap(&self) -> bool {
                self.heap
            }
            fn inner(&self) -> &$inner {
                &self.inner
            }
            fn inner_mut(&mut self) -> &mut $inner {
                &mut self.inner
            }
        }
    };
}
pub(crate) use handle;

/// The alignment (bytes) caller-provided storage must have for any handle
/// (the largest alignment of the handle types).
#[no_mangle]
pub extern "C" fn pneuctl_align() -> usize {
    ALIGN
}

/// [`pneuctl_align`]'s value (the handles hold f64, u64 and pointers).
pub(crate) const ALIGN: usize = 16;

/// Check `h` is a live handle of type `H`: not NULL, aligned, its tag `H`'s.
fn check<H: Tagged>(h: *const H, name: &str) -> Outcome {
    if h.is_null() || !h.is_aligned() {
        return Err(Failure::null(name));
    }
    // SAFETY: `h` is non-NULL and aligned; the caller promised it points to
    // memory it may read (a handle it holds). Only the tag is read, through
    // a raw pointer, before anything else of the handle is trusted.
    let tag = unsafe { H::tag_ptr(h).read() };
    if tag == H::TAG {
        Ok(())
    } else {
        Err(wrong_handle(name, H::NAME))
    }
}

/// The failure of a handle argument `name` that is not a live `what`
/// (cold, out of line: see [`Failure::null`]).
#[cold]
#[inline(never)]
fn wrong_handle(name: &str, what: &str) -> Failure {
    Failure::new(
        PneuctlStatus::WrongHandle,
        format!("argument {name} is not a live {what} (another type's handle, destroyed, or not a handle)"),
    )
}

/// The value of a live handle.
pub(crate) unsafe fn get<'a, H: Tagged + 'a>(h: *const H, name: &str) -> Result<&'a H::Inner, Failure> {
    check(h, name)?;
    // SAFETY: `check` found a live handle of type H at `h`.
    Ok(unsafe { &*h }.inner())
}

/// The value of a live handle, for a call that changes it (the caller
/// promised no other call runs on it meanwhile: the header's thread rules).
pub(crate) unsafe fn get_mut<'a, H: Tagged + 'a>(h: *mut H, name: &str) -> Result<&'a mut H::Inner, Failure> {
    check(h, name)?;
    // SAFETY: as in `get`; exclusivity is the caller's promise.
    Ok(unsafe { &mut *h }.inner_mut())
}

/// A required input value.
pub(crate) unsafe fn input<'a, T>(p: *const T, name: &str) -> Result<&'a T, Failure> {
    if p.is_null() || !p.is_aligned() {
        return Err(Failure::null(name));
    }
    // SAFETY: non-NULL, aligned; the caller promised it points to a T.
    Ok(unsafe { &*p })
}

/// A required output slot.
pub(crate) unsafe fn output<'a, T>(p: *mut T, name: &str) -> Result<&'a mut T, Failure> {
    if p.is_null() || !p.is_aligned() {
        return Err(Failure::null(name));
    }
    // SAFETY: non-NULL, aligned; the caller promised it may write a T there.
    Ok(unsafe { &mut *p })
}

/// `n` inputs from `p` (any `p` when `n` is 0).
pub(crate) unsafe fn slice<'a, T>(p: *const T, n: usize, name: &str) -> Result<&'a [T], Failure> {
    if n == 0 {
        return Ok(&[]);
    }
    if p.is_null() || !p.is_aligned() {
        return Err(Failure::null(name));
    }
    // SAFETY: non-NULL, aligned; the caller promised `n` values there.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// Put a new handle holding `inner` into `*out`: boxed when `storage` is
/// NULL, else built in the caller's `size` bytes at `storage`.
pub(crate) unsafe fn place<H: Tagged>(inner: H::Inner, storage: *mut c_void, size: usize, out: *mut *mut H) -> Outcome {
    // SAFETY: forwarded contract: `out` may be written.
    let out = unsafe { output(out, "out") }?;
    if storage.is_null() {
        *out = Box::into_raw(Box::new(H::make(inner, true)));
        return Ok(());
    }
    if size < size_of::<H>() || storage.cast::<u8>().align_offset(align_of::<H>().max(ALIGN)) != 0 {
        return Err(Failure::new(
            PneuctlStatus::BufferTooSmall,
            format!(
                "argument storage is too small or misaligned: a {} needs {} bytes aligned to {} (got {size} bytes at {storage:p})",
                H::NAME,
                size_of::<H>(),
                ALIGN
            ),
        ));
    }
    let h = storage.cast::<H>();
    // SAFETY: `storage` is aligned for H and holds at least size_of::<H>()
    // bytes the caller gave for this handle.
    unsafe { h.write(H::make(inner, false)) };
    *out = h;
    Ok(())
}

/// Destroy a handle: drop its value, clear its tag, free its box if it has
/// one (storage the caller gave stays the caller's). NULL: nothing.
pub(crate) unsafe fn destroy<H: Tagged>(h: *mut H) -> Outcome {
    if h.is_null() {
        return Ok(());
    }
    check(h, "handle")?;
    // SAFETY: a live handle of type H (checked), owned by the caller who
    // gives it up here.
    unsafe {
        if (*h).heap() {
            let mut b = Box::from_raw(h);
            clear_tag(&mut *b);
            drop(b);
        } else {
            clear_tag(&mut *h);
            ptr::drop_in_place(h);
        }
    }
    Ok(())
}

/// Mark a handle dead before its memory goes (a later use is refused while
/// the memory keeps the 0).
fn clear_tag<H: Tagged>(h: &mut H) {
    // SAFETY: `h` is a valid, exclusive reference: the tag field may be written.
    unsafe { H::tag_ptr(h).cast_mut().write(0) };
}

/// `pneuctl_*_save`: the snapshot bytes of `h` (the bytes Python's pickle
/// of the same object carries) into `buf` (`cap` bytes); `*len` gets the
/// length, also when `buf` is too small (or NULL: a size query).
pub(crate) unsafe fn save<H: Tagged>(h: *const H, buf: *mut u8, cap: usize, len: *mut usize) -> Outcome
where
    H::Inner: Snapshot,
{
    // SAFETY: forwarded contract.
    let value = unsafe { get(h, "handle") }?;
    // SAFETY: forwarded contract.
    let len = unsafe { output(len, "len") }?;
    let bytes = snapshot::save(value)?;
    *len = bytes.len();
    if buf.is_null() || cap < bytes.len() {
        return Err(Failure::new(
            PneuctlStatus::BufferTooSmall,
            format!("argument buf holds {cap} bytes: the snapshot needs {} (written to *len)", bytes.len()),
        ));
    }
    // SAFETY: `buf` holds `cap >= bytes.len()` writable bytes (the caller's
    // promise), and cannot overlap the fresh Vec.
    unsafe { ptr::copy_nonoverlapping(bytes.as_ptr(), buf, bytes.len()) };
    Ok(())
}

/// `pneuctl_*_load`: a new handle from snapshot bytes.
pub(crate) unsafe fn load<H: Tagged>(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut H,
) -> Outcome
where
    H::Inner: Snapshot,
{
    // SAFETY: forwarded contract: `len` readable bytes at `bytes`.
    let b = unsafe { slice(bytes, len, "bytes") }?;
    let value = snapshot::load::<H::Inner>(b)?;
    // SAFETY: forwarded contract.
    unsafe { place(value, storage, size, out) }
}

/// `N` required inputs at `p` (a C `const double[N]`).
pub(crate) unsafe fn input_n<'a, const N: usize>(p: *const f64, name: &str) -> Result<&'a [f64; N], Failure> {
    // SAFETY: forwarded contract: `N` doubles at `p` ([f64; N] has f64's alignment).
    unsafe { input(p.cast::<[f64; N]>(), name) }
}

/// `N` required output slots at `p` (a C `double[N]`).
pub(crate) unsafe fn output_n<'a, const N: usize>(p: *mut f64, name: &str) -> Result<&'a mut [f64; N], Failure> {
    // SAFETY: forwarded contract: `N` writable doubles at `p`.
    unsafe { output(p.cast::<[f64; N]>(), name) }
}
