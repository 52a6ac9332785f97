//! Saving an object whole and restoring it (the Python classes' pickles and
//! copies go through here), after numpy's versioned `__reduce__` and
//! MuJoCo's `mj_getState`/`mj_setState`: one serde derive per type names
//! exactly what is kept, and a restored object continues bitwise like the
//! original.
//!
//! Format: the magic `PNEU`, the format version (u32, little endian), the
//! type's name (one length byte, then UTF-8), then the value in the
//! `postcard` format (floats as their 8 IEEE bytes, so every bit survives).
//! Loading checks all three, then the value's own invariants (the same
//! bounds its constructor checks): bytes from another type, another
//! version or a corrupted file are an error ([`CoreError::BadSnapshot`]),
//! never a crash or an invalid object.
//!
//! Versions. `postcard` is not self-describing: a type whose fields change
//! cannot read its older bytes, so the version goes up and each type says
//! from which version on its layout is the present one ([`Snapshot::SINCE`]);
//! a type whose layout did not change keeps reading the older bytes.
//!
//! - 2: the fidelity options and the full plant (`Fidelity`, `FidelityPlant`);
//! - 3: tubes may be segmented lines (`Tube::segments`, the lines' state in
//!   `FidelityPlant`): `Fidelity`, `FidelityPlant` and `Setup` (which holds
//!   a `Fidelity`) read version 3 only; every other type reads 2 and 3;
//! - 4: the vector environment keeps its SIMD path (`VecEnv`, read from
//!   version 4 on);
//! - 5: a lumped tube's transport delay is a lag with the chambers' inflows
//!   as states, no more a ring buffer of flows (`FidelityPlant`, read from
//!   version 5 on).

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::control::{ContactLaw, FourWayController, ImpedanceLaw, PositionController, SlidingModeController};
use crate::error::{CoreError, Result};
use crate::fidelity::{Fidelity, FidelityPlant};
use crate::params::Params;
use crate::plant::{Plant, Wall};
use crate::reference::Reference;
use crate::sensors::{SensorSpec, Sensors};
use crate::sim::Setup;

/// The version of the byte format written by [`save`]; [`load`] reads it
/// and, for a type whose layout has not changed since, older ones down to
/// [`Snapshot::SINCE`].
pub const FORMAT_VERSION: u32 = 5;
const MAGIC: &[u8; 4] = b"PNEU";

/// A type that can be saved whole and restored.
pub trait Snapshot: Serialize + DeserializeOwned {
    /// The name written into (and checked in) the bytes.
    const NAME: &'static str;
    /// The oldest format version whose bytes of this type have its present layout.
    const SINCE: u32 = 2;
    /// Invariants beyond those checked while deserializing.
    fn validate(&self) -> Result<()> {
        Ok(())
    }
}

/// The bytes of `value` (see the module doc).
pub fn save<T: Snapshot>(value: &T) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(64);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    let name = T::NAME.as_bytes();
    out.push(u8::try_from(name.len()).map_err(|_| bad::<T>("type name too long"))?);
    out.extend_from_slice(name);
    postcard::to_extend(value, out).map_err(|e| bad::<T>(&e.to_string()))
}

/// Restore a `T` from bytes [`save`] wrote.
pub fn load<T: Snapshot>(bytes: &[u8]) -> Result<T> {
    let rest = bytes.strip_prefix(MAGIC).ok_or_else(|| bad::<T>("not a pneuctl snapshot (no PNEU header)"))?;
    let (version, rest) = rest.split_at_checked(4).ok_or_else(|| bad::<T>("truncated header"))?;
    let version = u32::from_le_bytes(version.try_into().map_err(|_| bad::<T>("truncated header"))?);
    if version > FORMAT_VERSION {
        return Err(bad::<T>(&format!(
            "saved in format version {version}, by a newer pneuctl; this one reads up to version {FORMAT_VERSION}"
        )));
    }
    if version < T::SINCE {
        return Err(bad::<T>(&format!(
            "saved in format version {version}; this pneuctl reads a {} from version {} on (its layout changed \
             then, see the versions in pneuctl_core::snapshot): build it again from its options",
            T::NAME,
            T::SINCE
        )));
    }
    let (&len, rest) = rest.split_first().ok_or_else(|| bad::<T>("truncated header"))?;
    let (name, body) = rest.split_at_checked(usize::from(len)).ok_or_else(|| bad::<T>("truncated header"))?;
    if name != T::NAME.as_bytes() {
        return Err(bad::<T>(&format!("the bytes hold a {}", String::from_utf8_lossy(name))));
    }
    let (value, left): (T, &[u8]) = postcard::take_from_bytes(body).map_err(|e| match invalid(&e) {
        Some(msg) => bad::<T>(&msg),
        None => bad::<T>(&format!("corrupted ({e})")),
    })?;
    if !left.is_empty() {
        return Err(bad::<T>(&format!("corrupted ({} bytes left over)", left.len())));
    }
    value.validate().map_err(|e| match e {
        CoreError::BadSnapshot { .. } => e,
        other => bad::<T>(&format!("it holds an invalid value: {other}")),
    })?;
    Ok(value)
}

/// The message of a validation error raised while deserializing (a
/// `try_from` conversion), if that is what `e` is.
fn invalid(e: &postcard::Error) -> Option<String> {
    match e {
        postcard::Error::SerdeDeCustom => Some("it holds an invalid value".to_string()),
        _ => None,
    }
}

fn bad<T: Snapshot>(why: &str) -> CoreError {
    CoreError::BadSnapshot { what: T::NAME, why: why.to_string() }
}

macro_rules! snapshot {
    ($($t:ty => $name:literal $(since $since:literal)? $(, $check:expr)?;)*) => {
        $(
            impl Snapshot for $t {
                const NAME: &'static str = $name;
                $(const SINCE: u32 = $since;)?
                $(
                    fn validate(&self) -> Result<()> {
                        let check: fn(&Self) -> Result<()> = $check;
                        check(self)
                    }
                )?
            }
        )*
    };
}

snapshot! {
    Params => "ActuatorParams";
    Plant => "Plant";
    SlidingModeController => "SlidingModeController", SlidingModeController::validate;
    PositionController => "PositionController", PositionController::validate;
    FourWayController => "FourWayForceController", FourWayController::validate;
    ContactLaw => "ContactForceLaw", ContactLaw::validate;
    ImpedanceLaw => "ImpedanceLaw", ImpedanceLaw::validate;
    Reference => "Reference";
    SensorSpec => "SensorSpec", SensorSpec::check;
    Sensors => "RunningSensors";
    Wall => "Wall";
    Setup => "Setup" since 3, |s: &Setup| s.validate();
    Fidelity => "Fidelity" since 3, Fidelity::validate;
    FidelityPlant => "FidelityPlant" since 5;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Mode;
    use crate::model::State;

    #[test]
    fn round_trips_and_refusals() {
        let p = Params::with(&[("mass", 12.5)]).unwrap();
        let bytes = save(&p).unwrap();
        assert_eq!(load::<Params>(&bytes).unwrap(), p);
        // Another type, another version, truncated, trailing bytes, garbage.
        assert!(matches!(load::<Plant>(&bytes), Err(CoreError::BadSnapshot { what: "Plant", .. })));
        let mut v9 = bytes.clone();
        v9[4] = 9;
        assert!(load::<Params>(&v9).unwrap_err().to_string().contains("format version 9, by a newer pneuctl"));
        // version 2: the same layout for Params (it loads), not for Fidelity (refused, saying why)
        let mut v2 = bytes.clone();
        v2[4] = 2;
        assert_eq!(load::<Params>(&v2).unwrap(), p);
        let mut f2 = save(&Fidelity::default()).unwrap();
        f2[4] = 2;
        let e = load::<Fidelity>(&f2).unwrap_err().to_string();
        assert!(e.contains("format version 2") && e.contains("from version 3 on"), "{e}");
        let mut v1 = bytes.clone();
        v1[4] = 1;
        assert!(load::<Params>(&v1).is_err());
        assert!(load::<Params>(&bytes[..bytes.len() - 3]).is_err());
        let mut long = bytes.clone();
        long.push(0);
        assert!(load::<Params>(&long).is_err());
        assert!(load::<Params>(b"hello").is_err());
        assert!(load::<Params>(&[]).is_err());
    }

    #[test]
    fn an_invalid_value_is_refused_not_built() {
        // A mass of -1 kg written by hand: the bytes decode, the bound refuses it.
        let mut v = *Params::default().values();
        v.m = -1.0;
        let mut bytes = save(&Params::default()).unwrap();
        let body = postcard::to_allocvec(&v).unwrap();
        let header = bytes.len() - postcard::to_allocvec(Params::default().values()).unwrap().len();
        bytes.truncate(header);
        bytes.extend_from_slice(&body);
        let e = load::<Params>(&bytes).unwrap_err().to_string();
        assert!(e.contains("invalid value"), "{e}");
    }

    #[test]
    fn a_restored_controller_continues_bitwise() {
        let p = Params::default();
        let mut c = SlidingModeController::new(p, [5e3, 5e5], [10.0, 1e3], Mode::Track).unwrap();
        let s = State::new(0.01, 0.02, 3.1e5, 2.9e5);
        c.step(&s, 10.0, 1.0, 7000.0, 0.0).unwrap();
        let mut d: SlidingModeController = load(&save(&c).unwrap()).unwrap();
        assert_eq!(d, c);
        let (a, b) = (c.step(&s, 11.0, 2.0, 7100.0, 3.0).unwrap(), d.step(&s, 11.0, 2.0, 7100.0, 3.0).unwrap());
        assert_eq!(a, b);
    }
}
