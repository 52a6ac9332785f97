//! Status codes, the thread-local error text, and the guard every entry
//! runs under (`catch_unwind`: no panic reaches C).

use std::cell::RefCell;
use std::ffi::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};

use pneuctl_core::CoreError;

/// What a call did. Every function of the C API returns one; on anything
/// but `PNEUCTL_STATUS_OK`, `pneuctl_last_error_message()` says what and
/// which bound, in the words Python's exception uses.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PneuctlStatus {
    /// Success.
    Ok = 0,
    /// A pointer argument was NULL (or misaligned) where a value is required.
    NullPointer = 1,
    /// A handle argument is not a live handle of the type the function takes
    /// (another type's, destroyed, or not a pneuctl handle at all).
    WrongHandle = 2,
    /// A physical parameter broke its bound, or no parameter has that name
    /// (Python: `ParameterError`).
    InvalidParameter = 3,
    /// A call argument broke its bound (Python: `InputError`).
    InvalidArgument = 4,
    /// A demand no pair of chamber pressures in [p_atm, p_supply] meets
    /// (Python: `InfeasibleError`).
    Infeasible = 5,
    /// Snapshot bytes of another type or version, or corrupted (Python:
    /// `InputError` from `pickle.loads`).
    BadSnapshot = 6,
    /// The caller's buffer or storage is too small (or misaligned); the
    /// size needed is reported where the function has a length output.
    BufferTooSmall = 7,
    /// A bug in pneuctl: a panic was caught at the boundary. The handle it
    /// happened on should be destroyed; the process is unharmed.
    Panic = 8,
}

/// A failed call: its status and the text for `pneuctl_last_error_message`.
#[derive(Debug)]
pub(crate) struct Failure {
    pub(crate) status: PneuctlStatus,
    pub(crate) message: String,
}

impl Failure {
    pub(crate) fn new(status: PneuctlStatus, message: impl Into<String>) -> Self {
        Self { status, message: message.into() }
    }

    /// A required pointer `name` was NULL or misaligned. Cold and out of
    /// line, as every failure's construction: the entries' success path
    /// then holds no formatting code (fewer spills around the core call).
    #[cold]
    #[inline(never)]
    pub(crate) fn null(name: &str) -> Self {
        Self::new(
            PneuctlStatus::NullPointer,
            format!("argument {name} is NULL (or misaligned): it must point to a value"),
        )
    }
}

impl From<CoreError> for Failure {
    #[cold]
    #[inline(never)]
    fn from(e: CoreError) -> Self {
        let status = match &e {
            CoreError::InvalidParameter { .. } | CoreError::UnknownParameter { .. } => PneuctlStatus::InvalidParameter,
            CoreError::Infeasible(_) => PneuctlStatus::Infeasible,
            CoreError::BadSnapshot { .. } => PneuctlStatus::BadSnapshot,
            _ => PneuctlStatus::InvalidArgument,
        };
        Self { status, message: e.to_string() }
    }
}

/// The result of a body of an entry.
pub(crate) type Outcome = Result<(), Failure>;

/// Bytes of the thread's error text buffer (a longer text is cut at a
/// character boundary; the longest message of the core, the list of known
/// parameter names, is under 600 bytes).
const ERROR_CAPACITY: usize = 4096;

thread_local! {
    /// The text of this thread's last failure, NUL-terminated (empty
    /// before any). A fixed buffer: the pointer `pneuctl_last_error_message`
    /// returns stays valid for the thread's life, whatever the order in
    /// which a C caller evaluates it and the failing call.
    static LAST_ERROR: RefCell<[u8; ERROR_CAPACITY]> = const { RefCell::new([0; ERROR_CAPACITY]) };
}

fn set_last_error(message: &str) {
    let mut n = message.len().min(ERROR_CAPACITY - 1);
    while !message.is_char_boundary(n) {
        n -= 1;
    }
    LAST_ERROR.with(|e| {
        let mut buf = e.borrow_mut();
        buf[..n].copy_from_slice(&message.as_bytes()[..n]);
        // An interior NUL would cut the C string short: it becomes a space.
        for b in &mut buf[..n] {
            if *b == 0 {
                *b = b' ';
            }
        }
        buf[n] = 0;
    });
}

/// Run the body of an entry: its `Err` and any panic become a status and
/// the thread's error text; success leaves the text as it was (no
/// allocation on the success path).
pub(crate) fn guard(body: impl FnOnce() -> Outcome) -> PneuctlStatus {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => PneuctlStatus::Ok,
        Ok(Err(f)) => failed(&f),
        Err(payload) => panicked(&*payload),
    }
}

/// [`guard`]'s failure path, out of line (cold): the text, then the status.
#[cold]
#[inline(never)]
fn failed(f: &Failure) -> PneuctlStatus {
    set_last_error(&f.message);
    f.status
}

/// [`guard`]'s panic path, out of line (cold).
#[cold]
#[inline(never)]
fn panicked(payload: &(dyn std::any::Any + Send)) -> PneuctlStatus {
    let what = payload
        .downcast_ref::<&str>()
        .map(ToString::to_string)
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".to_string());
    set_last_error(&format!("internal error in pneuctl (a bug: please report it): {what}"));
    PneuctlStatus::Panic
}

/// The text of the calling thread's last failure, as Python's exception
/// shows it (e.g. "argument lam = -1 is invalid: must be finite and within
/// (0, 1e+06] 1/s"); "" before any. Never NULL; the pointer is the
/// thread's own buffer, valid for the thread's life: the next failing call
/// on the thread overwrites the text (copy it to keep it).
#[no_mangle]
pub extern "C" fn pneuctl_last_error_message() -> *const c_char {
    // The buffer lives in this thread's slot for the thread's life.
    LAST_ERROR.with(|e| e.borrow().as_ptr().cast::<c_char>())
}

#[cfg(test)]
mod tests {
    use std::ffi::CStr;

    use super::*;

    fn last() -> String {
        // SAFETY: pneuctl_last_error_message returns a valid NUL-terminated
        // string owned by this thread, read before any other call.
        unsafe { CStr::from_ptr(pneuctl_last_error_message()) }.to_string_lossy().into_owned()
    }

    #[test]
    fn core_errors_map_to_statuses_and_keep_their_text() {
        let e = CoreError::arg("lam", -1.0, "finite and within (0, 1e+06] 1/s");
        let text = e.to_string();
        assert_eq!(guard(|| Err(e.into())), PneuctlStatus::InvalidArgument);
        assert_eq!(last(), text);
        let p = CoreError::InvalidParameter { name: "mass", value: -1.0, bound: "> 0".into() };
        assert_eq!(guard(|| Err(p.into())), PneuctlStatus::InvalidParameter);
        assert_eq!(guard(|| Err(CoreError::Infeasible("no".into()).into())), PneuctlStatus::Infeasible);
        assert_eq!(last(), "no");
        // success leaves the text of the last failure
        assert_eq!(guard(|| Ok(())), PneuctlStatus::Ok);
        assert_eq!(last(), "no");
    }

    #[test]
    fn a_panic_is_a_status_not_an_abort() {
        let st = guard(|| panic!("boom {}", 7));
        assert_eq!(st, PneuctlStatus::Panic);
        assert!(last().contains("boom 7"), "{}", last());
    }

    #[test]
    fn the_error_text_is_per_thread() {
        let _ = guard(|| Err(Failure::new(PneuctlStatus::InvalidArgument, "here")));
        let there = std::thread::spawn(last).join().unwrap();
        assert_eq!(there, "");
        assert_eq!(last(), "here");
    }

    #[test]
    fn the_pointer_stays_valid_and_long_texts_are_cut_at_a_character() {
        let before = pneuctl_last_error_message();
        let long = "é".repeat(ERROR_CAPACITY);
        let _ = guard(|| Err(Failure::new(PneuctlStatus::InvalidArgument, long.clone())));
        assert_eq!(pneuctl_last_error_message(), before);
        let text = last();
        assert!(text.len() < ERROR_CAPACITY && long.starts_with(&text) && text.len() > ERROR_CAPACITY - 3);
    }

    #[test]
    fn interior_nul_does_not_cut_the_text() {
        let _ = guard(|| Err(Failure::new(PneuctlStatus::InvalidArgument, "a\0b")));
        assert_eq!(last(), "a b");
    }
}
