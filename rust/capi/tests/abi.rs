//! The C ABI's status and error paths, called as C calls them (through
//! the exported functions, raw pointers and all).

// Tests call the ABI as C does: `&mut x` where C writes `&x`.
#![allow(clippy::borrow_as_ptr)]

use std::ffi::{c_void, CStr};
use std::ptr;

use pneuctl::*;

fn last() -> String {
    // SAFETY: a valid NUL-terminated thread-local string, read at once.
    unsafe { CStr::from_ptr(pneuctl_last_error_message()) }.to_string_lossy().into_owned()
}

fn params() -> *mut PneuctlParams {
    let mut p = ptr::null_mut();
    // SAFETY: n = 0 (no names or values read), `p` is writable.
    let st = unsafe { pneuctl_params_new(ptr::null(), ptr::null(), 0, ptr::null_mut(), 0, &mut p) };
    assert_eq!(st, PneuctlStatus::Ok);
    p
}

fn state() -> PneuctlState {
    PneuctlState { x: 0.01, v: 0.02, p_a: 3.1e5, p_b: 2.9e5 }
}

#[test]
fn bad_arguments_get_the_cores_message_and_status() {
    let p = params();
    let mut c = ptr::null_mut();
    // SAFETY: valid handle and out pointer; kappa/phi NULL are the defaults.
    let st = unsafe { pneuctl_position_new(p, -1.0, ptr::null_mut(), 0, &mut c) };
    assert_eq!(st, PneuctlStatus::InvalidArgument);
    let want = pneuctl_core::PositionController::new(pneuctl_core::Params::default(), -1.0).unwrap_err().to_string();
    assert_eq!(last(), want);
    assert!(c.is_null());
    // An unknown or out-of-bounds parameter: the ParameterError texts.
    let name = c"mass";
    let mut q = ptr::null_mut();
    // SAFETY: one name and one value, valid.
    let st = unsafe { pneuctl_params_new(&name.as_ptr(), &-3.0, 1, ptr::null_mut(), 0, &mut q) };
    assert_eq!(st, PneuctlStatus::InvalidParameter);
    assert_eq!(last(), pneuctl_core::Params::with(&[("mass", -3.0)]).unwrap_err().to_string());
    let mut v = 0.0;
    // SAFETY: valid handle, name and output.
    let st = unsafe { pneuctl_params_get(p, c"massy".as_ptr(), &mut v) };
    assert_eq!(st, PneuctlStatus::InvalidParameter);
    assert!(last().starts_with("unknown parameter \"massy\""), "{}", last());
    // SAFETY: valid handle, name and output.
    assert_eq!(unsafe { pneuctl_params_get(p, c"x_mid_a".as_ptr(), &mut v) }, PneuctlStatus::Ok);
    assert_eq!(v, 0.055);
    // An implausible state: the text Python's force() raises.
    let bad = PneuctlState { p_a: 3.1, ..state() };
    let mut f = 0.0;
    // SAFETY: valid pointers.
    assert_eq!(unsafe { pneuctl_force(p, &bad, &mut f) }, PneuctlStatus::InvalidArgument);
    let core = pneuctl_core::model::check_state(&pneuctl_core::Params::default(), &bad.into()).unwrap_err();
    assert_eq!(last(), core.to_string());
    // An infeasible force.
    let (mut lo, mut hi) = (0.0, 0.0);
    // SAFETY: valid pointers.
    assert_eq!(unsafe { pneuctl_stiffness_band(p, 0.0, 1e6, &mut lo, &mut hi) }, PneuctlStatus::Infeasible);
    // SAFETY: `p` is a live heap handle, destroyed once.
    assert_eq!(unsafe { pneuctl_params_destroy(p) }, PneuctlStatus::Ok);
}

#[test]
fn null_foreign_and_destroyed_handles_are_refused() {
    let p = params();
    let mut f = 0.0;
    // SAFETY: NULL params is what is tested; the others are valid.
    assert_eq!(unsafe { pneuctl_force(ptr::null(), &state(), &mut f) }, PneuctlStatus::NullPointer);
    assert!(last().contains("params is NULL"), "{}", last());
    // SAFETY: NULL state and NULL output.
    assert_eq!(unsafe { pneuctl_force(p, ptr::null(), &mut f) }, PneuctlStatus::NullPointer);
    // SAFETY: as above.
    assert_eq!(unsafe { pneuctl_force(p, &state(), ptr::null_mut()) }, PneuctlStatus::NullPointer);
    // A reference handle where params are expected.
    let mut r = ptr::null_mut();
    // SAFETY: valid out pointer.
    assert_eq!(unsafe { pneuctl_reference_constant(1.0, ptr::null_mut(), 0, &mut r) }, PneuctlStatus::Ok);
    // SAFETY: a live handle of another type: only its tag is read.
    let st = unsafe { pneuctl_force(r.cast::<PneuctlParams>(), &state(), &mut f) };
    assert_eq!(st, PneuctlStatus::WrongHandle);
    assert!(last().contains("not a live PneuctlParams"), "{}", last());
    // Memory that is no handle at all (zeros, and garbage).
    let junk = [0u64; 64];
    // SAFETY: readable, aligned memory holding no handle.
    let st = unsafe { pneuctl_force(junk.as_ptr().cast::<PneuctlParams>(), &state(), &mut f) };
    assert_eq!(st, PneuctlStatus::WrongHandle);
    // A handle destroyed in caller storage keeps its cleared tag: refused.
    let mut storage = Storage([0; 512]);
    let mut q = ptr::null_mut();
    let size = pneuctl_params_size();
    assert!(size <= 512 * 8, "{size}");
    // SAFETY: `storage` is 512 u64s, aligned to 16.
    let st = unsafe { pneuctl_params_new(ptr::null(), ptr::null(), 0, storage.ptr(), 512 * 8, &mut q) };
    assert_eq!(st, PneuctlStatus::Ok);
    assert_eq!(q.cast::<c_void>(), storage.ptr());
    // SAFETY: valid pointers.
    assert_eq!(unsafe { pneuctl_force(q, &state(), &mut f) }, PneuctlStatus::Ok);
    // SAFETY: a live handle in caller storage, destroyed once.
    assert_eq!(unsafe { pneuctl_params_destroy(q) }, PneuctlStatus::Ok);
    // SAFETY: the storage is still the caller's: reading the tag is sound.
    assert_eq!(unsafe { pneuctl_force(q, &state(), &mut f) }, PneuctlStatus::WrongHandle);
    // SAFETY: the same: a second destroy is refused, not a double free.
    assert_eq!(unsafe { pneuctl_params_destroy(q) }, PneuctlStatus::WrongHandle);
    // SAFETY: NULL is a no-op.
    assert_eq!(unsafe { pneuctl_params_destroy(ptr::null_mut()) }, PneuctlStatus::Ok);
    // SAFETY: live handles, destroyed once.
    unsafe {
        pneuctl_reference_destroy(r);
        pneuctl_params_destroy(p);
    }
}

#[repr(C, align(16))]
struct Storage([u64; 512]);

impl Storage {
    fn ptr(&mut self) -> *mut c_void {
        self.0.as_mut_ptr().cast()
    }
}

#[test]
fn caller_storage_too_small_or_misaligned_is_refused() {
    let mut storage = Storage([0; 512]);
    let mut q = ptr::null_mut();
    let need = pneuctl_smc_size();
    let p = params();
    // SAFETY: `storage` holds 4096 bytes; the size given is one short of need.
    let st = unsafe { pneuctl_smc_new(p, ptr::null(), ptr::null(), 0, storage.ptr(), need - 1, &mut q) };
    assert_eq!(st, PneuctlStatus::BufferTooSmall);
    assert!(last().contains(&format!("needs {need} bytes")), "{}", last());
    // SAFETY: misaligned by 8 within the 4096 bytes.
    let st = unsafe { pneuctl_smc_new(p, ptr::null(), ptr::null(), 0, storage.ptr().byte_add(8), need, &mut q) };
    assert_eq!(st, PneuctlStatus::BufferTooSmall);
    assert_eq!(pneuctl_align() % std::mem::align_of::<PneuctlState>(), 0);
    // An invalid mode: the choices named.
    // SAFETY: valid pointers.
    let st = unsafe { pneuctl_smc_new(p, ptr::null(), ptr::null(), 7, ptr::null_mut(), 0, &mut q) };
    assert_eq!(st, PneuctlStatus::InvalidArgument);
    assert!(last().contains("mode = \"7\"") && last().contains("PNEUCTL_MODE_TRACK"), "{}", last());
    // SAFETY: a live heap handle.
    unsafe { pneuctl_params_destroy(p) };
}

#[test]
fn a_saved_controller_loads_and_continues_bitwise() {
    let p = params();
    let mut c = ptr::null_mut();
    let mut area = [0.0; 2];
    // SAFETY: valid pointers throughout; buffers sized as stated.
    unsafe {
        assert_eq!(pneuctl_smc_new(p, ptr::null(), ptr::null(), 0, ptr::null_mut(), 0, &mut c), PneuctlStatus::Ok);
        assert_eq!(pneuctl_smc_step(c, &state(), 10.0, 1.0, 7000.0, 0.0, area.as_mut_ptr()), PneuctlStatus::Ok);
        let mut len = 0;
        assert_eq!(pneuctl_smc_save(c, ptr::null_mut(), 0, &mut len), PneuctlStatus::BufferTooSmall);
        let mut buf = vec![0u8; len];
        assert_eq!(pneuctl_smc_save(c, buf.as_mut_ptr(), len, &mut len), PneuctlStatus::Ok);
        let mut d = ptr::null_mut();
        assert_eq!(pneuctl_smc_load(buf.as_ptr(), len, ptr::null_mut(), 0, &mut d), PneuctlStatus::Ok);
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        let s = PneuctlState { x: 0.011, ..state() };
        assert_eq!(pneuctl_smc_step(c, &s, 11.0, 2.0, 7100.0, 3.0, a.as_mut_ptr()), PneuctlStatus::Ok);
        assert_eq!(pneuctl_smc_step(d, &s, 11.0, 2.0, 7100.0, 3.0, b.as_mut_ptr()), PneuctlStatus::Ok);
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
        // Another type's bytes: refused with the snapshot's message.
        let mut e = ptr::null_mut();
        assert_eq!(pneuctl_plant_load(buf.as_ptr(), len, ptr::null_mut(), 0, &mut e), PneuctlStatus::BadSnapshot);
        assert!(last().contains("cannot restore Plant: the bytes hold a SlidingModeController"), "{}", last());
        buf[4] = 99;
        let mut e2 = ptr::null_mut();
        assert_eq!(pneuctl_smc_load(buf.as_ptr(), len, ptr::null_mut(), 0, &mut e2), PneuctlStatus::BadSnapshot);
        assert!(last().contains("newer pneuctl"), "{}", last());
        pneuctl_smc_destroy(c);
        pneuctl_smc_destroy(d);
        pneuctl_params_destroy(p);
    }
}

#[test]
fn versions() {
    assert_eq!(pneuctl_abi_version(), PNEUCTL_ABI_VERSION);
    assert_eq!(pneuctl_snapshot_version(), pneuctl_core::snapshot::FORMAT_VERSION);
}
