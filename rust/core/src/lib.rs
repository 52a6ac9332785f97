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

#![warn(missing_docs)]

pub mod batch;
pub mod chambers;
pub mod control;
pub mod error;
pub mod fidelity;
pub mod flow_table;
pub mod lanes;
pub mod model;
pub mod params;
pub mod plant;
pub mod pool;
pub mod reference;
pub mod replay;
pub mod rk4;
pub mod sensors;
pub mod sim;
pub mod snapshot;
pub mod vecenv;

pub use batch::{
    simulate_batch, simulate_batch_here, simulate_batch_into, simulate_batch_into_with, simulate_batch_record,
};
pub use control::{
    ContactLatch, ContactLaw, Diagnostics, FourWayController, ImpedanceLaw, Mode, PositionController,
    SlidingModeController,
};
pub use error::{CoreError, Result};
pub use lanes::SimdPath;
pub use model::State;
pub use params::{ParamValues, Params};
pub use plant::{FullState, Input, Plant, Wall};
pub use reference::Reference;
pub use sensors::{SensorSpec, Sensors};
pub use sim::{simulate, simulate_polled, ForceDemand, Record, Row, Setup, Trace, ValveController};
pub use snapshot::Snapshot;
