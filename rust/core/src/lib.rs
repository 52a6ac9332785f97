//! # pneuctl-core
//!
//! Physics, control and integration of a double-acting pneumatic cylinder
//! driven by two 3-way proportional valves, after "Independent Stiffness and
//! Force Control of Pneumatic Actuators for Contact Stability during Robot
//! Manipulation". Equation numbers `(N)` are the paper's; the project's
//! documentation (`docs/model.md`) states the model, with the paper's
//! typesetting corrected.
//!
//! Layers: [`params`] (validated, immutable constants), [`model`] (pure
//! algebra on a `Copy` [`model::State`]), [`plant`] (derivative and RK4),
//! [`control`] (sliding-mode and position controllers), [`reference`]
//! (signals with derivatives), [`sim`] (one closed loop), [`lanes`] (runs
//! side by side in SIMD lanes), [`batch`] (many closed loops, above `sim`
//! and `lanes`). No Python here.
//!
//! Features: `std` (default) builds everything. Without it
//! (`--no-default-features`) the crate is `#![no_std]`: the control path
//! ([`params`], [`flow_table`], [`model`], [`control`], [`reference`],
//! [`sensors`], [`plant`], [`rk4`], the valve model of [`fidelity`]) with
//! `alloc` for constructors and error text only (the step calls allocate
//! nothing), its math through [`math`] (libm). The closed loop, the batch,
//! the lanes, the vector env, the pool and snapshots need `std`.

#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

extern crate alloc;

/// What `std`'s prelude gives and `core`'s lacks, for the modules that build
/// without `std` (constructors and error text only; no step call allocates).
#[allow(unused_imports)]
mod prelude {
    pub use alloc::borrow::ToOwned;
    pub use alloc::boxed::Box;
    pub use alloc::string::{String, ToString};
    pub use alloc::vec::Vec;
    pub use alloc::{format, vec};
}

#[cfg(feature = "std")]
pub mod batch;
#[cfg(feature = "std")]
pub mod chambers;
pub mod control;
pub mod error;
pub mod fidelity;
pub mod flow_table;
#[cfg(feature = "std")]
pub mod lanes;
pub mod math;
pub mod model;
pub mod params;
pub mod plant;
#[cfg(feature = "std")]
pub mod pool;
pub mod reference;
#[cfg(feature = "std")]
pub mod replay;
pub mod rk4;
pub mod sensors;
#[cfg(feature = "std")]
pub mod sim;
#[cfg(feature = "std")]
pub mod snapshot;
#[cfg(feature = "std")]
pub mod vecenv;

#[cfg(feature = "std")]
pub use batch::{
    simulate_batch, simulate_batch_here, simulate_batch_into, simulate_batch_into_with, simulate_batch_record,
};
pub use control::{
    ContactLatch, ContactLaw, Diagnostics, FourWayController, ImpedanceLaw, Mode, PositionController,
    SlidingModeController,
};
pub use error::{CoreError, Result};
#[cfg(feature = "std")]
pub use lanes::SimdPath;
pub use model::State;
pub use params::{ParamValues, Params};
pub use plant::{FullState, Input, Plant, Wall};
pub use reference::Reference;
pub use sensors::{SensorSpec, Sensors};
#[cfg(feature = "std")]
pub use sim::{simulate, simulate_polled, ForceDemand, Record, Row, Setup, Trace, ValveController};
#[cfg(feature = "std")]
pub use snapshot::Snapshot;
