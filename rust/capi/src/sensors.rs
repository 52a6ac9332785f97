//! Sampled, noisy sensors (pressure transducers, encoder with a velocity
//! filter, load cell) and the one-sample command delay, as `pneuctl.Sensors`.

use std::ffi::c_void;

use pneuctl_core::{SensorSpec, Sensors};

use crate::error::{guard, PneuctlStatus};
use crate::handle::{self, handle, input, input_n, output, output_n};
use crate::PneuctlState;

/// What the sensors are (`pneuctl.Sensors`' keywords).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PneuctlSensorSpec {
    /// pressure noise standard deviation, Pa
    pub pressure_noise: f64,
    /// pressure quantization step, Pa (0: none)
    pub pressure_resolution: f64,
    /// encoder resolution, m (0: exact position)
    pub encoder_resolution: f64,
    /// cutoff of the velocity low-pass, Hz
    pub velocity_cutoff: f64,
    /// load-cell noise standard deviation, N
    pub force_noise: f64,
    /// load-cell quantization step, N (0: none)
    pub force_resolution: f64,
    /// nonzero: apply each command one controller sample late
    pub delay: u8,
    /// noise seed
    pub seed: u64,
}

impl From<PneuctlSensorSpec> for SensorSpec {
    fn from(s: PneuctlSensorSpec) -> Self {
        Self {
            pressure_noise: s.pressure_noise,
            pressure_resolution: s.pressure_resolution,
            encoder_resolution: s.encoder_resolution,
            velocity_cutoff: s.velocity_cutoff,
            force_noise: s.force_noise,
            force_resolution: s.force_resolution,
            delay: s.delay != 0,
            seed: s.seed,
        }
    }
}

/// `*spec` = the defaults (ideal converters, 1 µm encoder, 200 Hz velocity
/// filter, no delay, seed 0), as `pneuctl.Sensors()`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_sensor_spec_default(spec: *mut PneuctlSensorSpec) -> PneuctlStatus {
    guard(|| {
        let d = SensorSpec::default();
        // SAFETY: forwarded contract.
        *unsafe { output(spec, "spec") }? = PneuctlSensorSpec {
            pressure_noise: d.pressure_noise,
            pressure_resolution: d.pressure_resolution,
            encoder_resolution: d.encoder_resolution,
            velocity_cutoff: d.velocity_cutoff,
            force_noise: d.force_noise,
            force_resolution: d.force_resolution,
            delay: d.delay.into(),
            seed: d.seed,
        };
        Ok(())
    })
}

/// Running sensors: their noise generator, velocity filter and pending
/// command, sampled every `period` s.
///
/// Thread safety: `_measure` and `_delay_command` change them: one thread
/// at a time per handle (it may move between threads).
pub struct PneuctlSensors {
    tag: u64,
    heap: bool,
    inner: Sensors,
}
handle!(PneuctlSensors, Sensors, b"PNEUSENS");

/// Sensors of `spec` sampled every `period` s (the controller period),
/// starting from the seed's first draw. `storage`: NULL for the heap, else
/// `size` bytes aligned to `pneuctl_align()` (`pneuctl_sensors_size()` suffice).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_sensors_new(
    spec: *const PneuctlSensorSpec,
    period: f64,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlSensors,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let spec = unsafe { input(spec, "spec") }?;
        let s = Sensors::new((*spec).into(), period)?;
        // SAFETY: forwarded contract.
        unsafe { handle::place(s, storage, size, out) }
    })
}

/// One sample: the true `state` and wall force `f_env` (N, |.| <= 1e9) in,
/// the measured state (x, v̂, p_a, p_b) into `*measured` and the load-cell
/// reading (N) into `*f_meas`. No allocation.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_sensors_measure(
    sensors: *mut PneuctlSensors,
    state: *const PneuctlState,
    f_env: f64,
    measured: *mut PneuctlState,
    f_meas: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (sn, s, m_out, f_out) = unsafe {
            (
                handle::get_mut(sensors, "sensors")?,
                input(state, "state")?,
                output(measured, "measured")?,
                output(f_meas, "f_meas")?,
            )
        };
        let s = pneuctl_core::State::from(*s);
        pneuctl_core::control::check_state_loosely(&s)?;
        pneuctl_core::error::bounded("f_env", f_env, pneuctl_core::control::F_MEAS_MAX, "N")?;
        let m = sn.measure(&s, f_env);
        *m_out = m.state.into();
        *f_out = m.f_env;
        Ok(())
    })
}

/// The command to apply now: with the spec's delay, the one given at the
/// previous call (valves closed at the first), and `cmd` waits for the
/// next; without, `cmd` itself. Signed valve areas (|.| <= 1 m^2) in
/// `cmd[2]`, out in `applied[2]`. No allocation.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_sensors_delay_command(
    sensors: *mut PneuctlSensors,
    cmd: *const f64,
    applied: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (sn, cmd, out) =
            unsafe { (handle::get_mut(sensors, "sensors")?, input_n(cmd, "cmd")?, output_n(applied, "applied")?) };
        for (name, a) in [("area_a", cmd[0]), ("area_b", cmd[1])] {
            pneuctl_core::error::bounded(name, a, 1.0, "m^2")?;
        }
        *out = sn.delay_command(*cmd);
        Ok(())
    })
}

/// Bytes of caller storage a `PneuctlSensors` needs.
#[no_mangle]
pub extern "C" fn pneuctl_sensors_size() -> usize {
    size_of::<PneuctlSensors>()
}

/// Destroy a `PneuctlSensors` (NULL: nothing): frees its heap box, or leaves the
/// caller's storage free for reuse.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_sensors_destroy(sensors: *mut PneuctlSensors) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::destroy(sensors) })
}

/// The snapshot bytes of `sensors` (those of Python's pickle of the same
/// core `Sensors` (Python pickles a `Sensors` with its spec: other bytes)) into `buf` (`cap` bytes); `*len` gets their length, also when
/// `buf` is NULL or too small (then `PNEUCTL_STATUS_BUFFER_TOO_SMALL`).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_sensors_save(
    sensors: *const PneuctlSensors,
    buf: *mut u8,
    cap: usize,
    len: *mut usize,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::save(sensors, buf, cap, len) })
}

/// A `PneuctlSensors` from snapshot bytes (`pneuctl_sensors_save`'s, or a Python
/// pickle's): it continues bitwise like the one saved. `storage` as for
/// `pneuctl_sensors_new`.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_sensors_load(
    bytes: *const u8,
    len: usize,
    storage: *mut c_void,
    size: usize,
    out: *mut *mut PneuctlSensors,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    guard(|| unsafe { handle::load(bytes, len, storage, size, out) })
}
