//! # pneuctl-capi: the C ABI of pneuctl-core
//!
//! `libpneuctl` (shared and static) and `include/pneuctl.h` (cbindgen's
//! output, checked in; `tests/header.rs` fails when the two differ). The
//! crate is a thin layer over the core's public API: the controllers, the
//! plant, the sensors and the references run the core's own code, so a C
//! caller gets the numbers Python gets, bit for bit.
//!
//! Conventions of every function (the header's preamble says them to C):
//!
//! - it returns a [`PneuctlStatus`]; on failure `pneuctl_last_error_message()`
//!   (thread-local) holds the text Python's exception shows (the core's
//!   error message: which argument, which bound);
//! - no panic crosses the boundary (each entry runs under `catch_unwind`;
//!   a panic is [`PneuctlStatus::Panic`], the process goes on);
//! - a handle argument that is NULL, misaligned or not a live handle of
//!   that type (its tag is checked before anything else is read) is
//!   refused, never used;
//! - nothing is global and mutable here but the thread-local error text;
//!   the step functions do not allocate (tests/no_alloc.rs counts).
//!
//! Handles live on the heap (`storage` NULL) or in storage the caller
//! provides (`pneuctl_*_size()` bytes aligned to `pneuctl_align()`), for
//! targets without malloc in the loop. The no_std build of the core is to
//! come; until then creating a handle allocates inside Rust (the parameter
//! set's flow table), stepping never does.

mod error;
mod handle;
mod laws;
mod model;
mod params;
mod plant;
mod reference;
mod sensors;
mod smc;

pub use error::{pneuctl_last_error_message, PneuctlStatus};
pub use handle::pneuctl_align;
pub use laws::*;
pub use model::*;
pub use params::*;
pub use plant::*;
pub use reference::*;
pub use sensors::*;
pub use smc::*;

/// The version of this C ABI: bumped on any change a C caller compiled
/// against an older header would get wrong (a signature, a struct's
/// layout, a status's meaning).
pub const PNEUCTL_ABI_VERSION: u32 = 1;

/// The version of the ABI this library exports ([`PNEUCTL_ABI_VERSION`] of
/// its build): compare it with the header's `PNEUCTL_ABI_VERSION` at start-up.
#[no_mangle]
pub extern "C" fn pneuctl_abi_version() -> u32 {
    PNEUCTL_ABI_VERSION
}

/// The snapshot format version this library writes (the one Python's
/// pickles carry); `*_load` reads it and the older ones the core still reads.
#[no_mangle]
pub extern "C" fn pneuctl_snapshot_version() -> u32 {
    pneuctl_core::snapshot::FORMAT_VERSION
}

/// A plant or controller state (x, v, p_a, p_b): piston position m (0 at
/// mid-stroke), velocity m/s, chamber pressures Pa absolute.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PneuctlState {
    /// piston position, m
    pub x: f64,
    /// piston velocity, m/s
    pub v: f64,
    /// chamber A pressure, Pa absolute
    pub p_a: f64,
    /// chamber B pressure, Pa absolute
    pub p_b: f64,
}

impl From<PneuctlState> for pneuctl_core::State {
    fn from(s: PneuctlState) -> Self {
        Self::new(s.x, s.v, s.p_a, s.p_b)
    }
}

impl From<pneuctl_core::State> for PneuctlState {
    fn from(s: pneuctl_core::State) -> Self {
        Self { x: s.x, v: s.v, p_a: s.p_a, p_b: s.p_b }
    }
}
