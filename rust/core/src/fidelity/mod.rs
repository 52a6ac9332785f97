//! Model fidelity beyond the paper: plant options, all off by default.
//!
//! The default plant ([`crate::plant`]) is the paper's: isentropic orifice
//! flow (4), isothermal or polytropic chambers (3), viscous (and optionally
//! smoothed Coulomb) friction. This module adds, each as an option of
//! [`Fidelity`]:
//!
//! - [`iso6358`]: ISO 6358 flow (sonic conductance C, critical ratio b,
//!   subsonic index m), with conversions from Eq. (4)'s orifice, Kv/Cv, Qn;
//! - [`valve`]: either flow law in a 3-way valve, its port gains (the
//!   interface of [`crate::model::PortGains`], for the controller's valve
//!   inversion), a deadband (spool overlap) and leakage;
//! - [`thermal`]: the chamber energy equation with wall heat transfer
//!   (pressure AND temperature as states), and the stiffness of the true
//!   plant (adiabatic vs isothermal);
//! - [`friction`]: Stribeck and LuGre seal friction;
//! - [`tube`]: connecting tubes (dead volume, transport delay L/c,
//!   friction pressure drop);
//! - [`line`]: the same tubes as segmented lines (finite volumes with
//!   inertance and friction: waves at the speed of sound, reflections,
//!   the quarter-wave resonance), their RK4 step and step limit;
//! - [`extended`]: the right-hand side of the extended state
//!   (x, v, P_a, P_b, T_a, T_b, z), its RK4 step, and [`FidelityPlant`],
//!   the stepping object that owns the tubes' transport lags (the closed loop
//!   drives it through [`crate::plant::Actuator`] when any option is on).
//!
//! A valve spool lag is not an option here: it is the plant's own
//! ([`crate::plant::Plant::set_valve_lag`], `Setup::valve_tau`), and both
//! plants take it the same way.
//!
//! With every option off ([`Fidelity::default`]) [`extended::derivative`]
//! equals [`crate::plant::derivative`] to the last bit (tested).
//!
//! Sources are named in each submodule: ISO 6358-1:2013 and ISO 6358-2:2019
//! (flow), Richer & Hurmuzlu, ASME JDSMC 122 (2000) (energy equation,
//! tubes), Canudas de Wit, Olsson, Åström, Lischinsky, IEEE TAC 40(3) 1995
//! (LuGre), Armstrong-Hélouvry (Stribeck).

#[cfg(feature = "std")]
pub mod dynamics;
#[cfg(feature = "std")]
pub mod extended;
#[cfg(feature = "std")]
pub mod friction;
pub mod iso6358;
#[cfg(feature = "std")]
pub mod line;
#[cfg(feature = "std")]
pub mod thermal;
#[cfg(feature = "std")]
pub mod tube;
pub mod valve;

#[cfg(feature = "std")]
use serde::{Deserialize, Serialize};

#[cfg(feature = "std")]
pub use extended::{ExtFull, ExtState, FidelityPlant, Fluxes};
#[cfg(feature = "std")]
pub use friction::{Friction, LuGre, Stribeck};
pub use iso6358::Iso6358;
#[cfg(feature = "std")]
pub use thermal::{HeatTransfer, Process};
#[cfg(feature = "std")]
pub use tube::Tube;
pub use valve::{Deadband, FlowLaw, Leakage, Valve, ValveModel};

#[cfg(feature = "std")]
use crate::error::Result;
#[cfg(feature = "std")]
use crate::params::Params;

/// Every fidelity option of the plant. `Default`: all off (the default plant).
#[cfg(feature = "std")]
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Fidelity {
    /// valve flow law, deadband, leakage (default: Eq. (4), ideal)
    pub valve: Valve,
    /// chamber energy equation with wall heat transfer (default: off, Eq. (3))
    pub heat: Option<HeatTransfer>,
    /// seal friction replacing `damping` and `coulomb_friction` (default: off)
    pub friction: Option<Friction>,
    /// connecting tube valve → chamber, the same on both sides (default: none)
    pub tube: Option<Tube>,
}

#[cfg(feature = "std")]
impl Fidelity {
    /// Check every option that is on (bounds as documented on each type).
    pub fn validate(&self) -> Result<()> {
        self.valve.validate()?;
        if let Some(h) = &self.heat {
            h.validate()?;
        }
        if let Some(f) = &self.friction {
            f.validate()?;
        }
        if let Some(t) = &self.tube {
            t.validate()?;
        }
        Ok(())
    }

    /// The tube if it is the lumped one (`None` without a tube or with a
    /// segmented line, whose volume, delay and friction are its own states).
    pub fn lumped_tube(&self) -> Option<Tube> {
        self.tube.and_then(|t| t.lumped())
    }

    /// Every option off.
    pub fn is_off(&self) -> bool {
        *self == Self::default()
    }

    /// The "full plant" of the project's fidelity study, on parameters `p`
    /// (each value an assumption for the paper's bench, to be identified on
    /// a real one):
    ///
    /// - valve: ISO 6358 with the sonic conductance of the paper's orifice
    ///   ([`Iso6358::from_orifice`] at A_v,max: the same choked flow,
    ///   C = 2.0e-8 m³/(s·Pa) on the defaults) but the critical ratio and
    ///   subsonic index of a typical spool valve, b = 0.3, m = 0.5, in place
    ///   of the orifice's own C_r = 0.528; no deadband, no leakage (the
    ///   MPYE is critically lapped);
    /// - chambers: the energy equation with h = 30 W/(m² K), walls and
    ///   supply at the T of `p` ([`HeatTransfer::new`]);
    /// - friction: Stribeck, F_s = 15 N, F_c = 10 N (about 3 to 5 % of the
    ///   actuator's 315 N), v_s = 10 mm/s, v_ε = 1 mm/s, and the viscous
    ///   B of `p` (Table 1's 13.1 N s/m);
    /// - tubes: 0.3 m of 4 mm bore between each valve and its chamber,
    ///   with dead volume, transport delay (0.87 ms) and resistance.
    pub fn full(p: &Params) -> Result<Self> {
        let orifice = Iso6358::from_orifice(p, p.a_v_max)?;
        Ok(Self {
            valve: Valve { law: FlowLaw::Iso6358(Iso6358::new(orifice.c, 0.3, 0.5)?), deadband: None, leakage: None },
            heat: Some(HeatTransfer::new(p)),
            friction: Some(Friction::Stribeck(Stribeck { b: p.b, ..Stribeck::default() })),
            tube: Some(Tube::new(0.3, 4e-3)?),
        })
    }
}
