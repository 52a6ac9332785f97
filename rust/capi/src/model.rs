//! The algebraic functions of the model on a parameter set and a state:
//! force, stiffness, control matrices, stiffness band, flows, valve
//! inversion. Pure: any thread, any time. Each checks its arguments as the
//! Python function of the same name does, with the same messages.

use pneuctl_core::model::{self, PortGains};
use pneuctl_core::{Params, State};

use crate::error::{guard, Failure, PneuctlStatus};
use crate::handle::{self, input, output, output_n};
use crate::params::PneuctlParams;
use crate::PneuctlState;

/// Largest pressure a free function takes, Pa absolute (as in Python).
const P_MAX: f64 = 1.0e10;
/// Largest orifice area a free function takes, m^2 (as in Python).
const AREA_MAX: f64 = 1.0e3;

fn check_pressure(name: &str, v: f64) -> Result<f64, Failure> {
    if v.is_finite() && v > 0.0 && v <= P_MAX {
        Ok(v)
    } else {
        Err(Failure::new(
            PneuctlStatus::InvalidArgument,
            format!(
                "argument {name} = {} is invalid: must be finite and within (0, 1e+10] Pa (absolute)",
                pneuctl_core::error::fmt_g(v)
            ),
        ))
    }
}

/// The parameter set and the checked state of a call.
pub(crate) unsafe fn params_state<'a>(
    params: *const PneuctlParams,
    state: *const PneuctlState,
) -> Result<(&'a Params, State), Failure> {
    // SAFETY: forwarded contract.
    let (p, s) = unsafe { (handle::get(params, "params")?, input(state, "state")?) };
    let s = State::from(*s);
    model::check_state(p, &s)?;
    Ok((p, s))
}

/// Run `f` on the checked parameter set and state, writing through `out`.
unsafe fn on_state<T>(
    params: *const PneuctlParams,
    state: *const PneuctlState,
    out: *mut T,
    f: impl FnOnce(&Params, &State) -> T,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let ((p, s), out) = unsafe { (params_state(params, state)?, output(out, "out")?) };
        *out = f(p, &s);
        Ok(())
    })
}

/// Eq. (1): `*force` = F = p_a A_a - p_b A_b - p_atm A_r, N.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_force(
    params: *const PneuctlParams,
    state: *const PneuctlState,
    force: *mut f64,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    unsafe { on_state(params, state, force, model::force) }
}

/// Eq. (18), general n: `*stiffness` = K = n (p_a A_a / l_a + p_b A_b / l_b), N/m.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_stiffness(
    params: *const PneuctlParams,
    state: *const PneuctlState,
    stiffness: *mut f64,
) -> PneuctlStatus {
    // SAFETY: forwarded contract.
    unsafe { on_state(params, state, stiffness, model::stiffness) }
}

/// Eqs. (24)-(29): the drift `t[2]` = T (N/s, N/(m s)) and the input
/// matrix `b[4]` = B, row-major (b[0] = B11, b[1] = B12, b[2] = B21,
/// b[3] = B22), of Ẋ = T + B U for X = (F, K), U = (ṁ_a, ṁ_b) kg/s.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_control_matrices(
    params: *const PneuctlParams,
    state: *const PneuctlState,
    t: *mut f64,
    b: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let ((p, s), t, b) = unsafe { (params_state(params, state)?, output_n(t, "t")?, output_n(b, "b")?) };
        let (tv, bm) = model::control_matrices(p, &s);
        *t = [tv[0], tv[1]];
        *b = [bm[(0, 0)], bm[(0, 1)], bm[(1, 0)], bm[(1, 1)]];
        Ok(())
    })
}

/// Eqs. (36)-(37): the net inflow each valve can give at the state's
/// pressures, `lo[j]` fully open to exhaust, `hi[j]` fully open to supply,
/// kg/s (j = 0: chamber A, 1: B).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_flow_bounds(
    params: *const PneuctlParams,
    state: *const PneuctlState,
    lo: *mut f64,
    hi: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let ((p, s), lo, hi) = unsafe { (params_state(params, state)?, output_n(lo, "lo")?, output_n(hi, "hi")?) };
        let (l, h) = model::flow_bounds(p, &s);
        *lo = [l[0], l[1]];
        *hi = [h[0], h[1]];
        Ok(())
    })
}

/// The feasible stiffness band at position `x` (m) and force `f` (N):
/// `[*k_min, *k_max]` N/m over chamber pressures in [p_atm, p_supply]
/// giving F = f. `PNEUCTL_STATUS_INFEASIBLE` when f itself is out of reach.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_stiffness_band(
    params: *const PneuctlParams,
    x: f64,
    f: f64,
    k_min: *mut f64,
    k_max: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (p, lo, hi) = unsafe { (handle::get(params, "params")?, output(k_min, "k_min")?, output(k_max, "k_max")?) };
        model::check_state(p, &State::new(x, 0.0, p.p_atm, p.p_atm))?;
        pneuctl_core::error::finite("f", f)?;
        (*lo, *hi) = model::stiffness_band(p, x, f)?;
        Ok(())
    })
}

/// The force reachable with both pressures in [p_atm, p_supply]: `[*f_min, *f_max]`, N.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_force_range(
    params: *const PneuctlParams,
    f_min: *mut f64,
    f_max: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (p, lo, hi) = unsafe { (handle::get(params, "params")?, output(f_min, "f_min")?, output(f_max, "f_max")?) };
        (*lo, *hi) = model::force_range(p);
        Ok(())
    })
}

/// Eq. (4): `*mdot` = the mass flow (kg/s) through an orifice of `area`
/// (m^2, within [0, 1e3]) from `p_up` to `p_down` (Pa absolute, within
/// (0, 1e10]); negative when the flow runs backwards.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_mass_flow(
    params: *const PneuctlParams,
    p_up: f64,
    p_down: f64,
    area: f64,
    mdot: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (p, out) = unsafe { (handle::get(params, "params")?, output(mdot, "mdot")?) };
        let (u, d) = (check_pressure("p_up", p_up)?, check_pressure("p_down", p_down)?);
        let a = pneuctl_core::error::at_most("area", area, AREA_MAX, "m^2")?;
        *out = model::mass_flow(p, u, d, a);
        Ok(())
    })
}

/// `*mdot` = the net inflow (kg/s) into a chamber at `p_chamber` (Pa
/// absolute) through a valve of signed area `area_signed` (m^2, within
/// ±valve_area_max; > 0 to supply, < 0 to exhaust).
#[no_mangle]
pub unsafe extern "C" fn pneuctl_valve_flow(
    params: *const PneuctlParams,
    p_chamber: f64,
    area_signed: f64,
    mdot: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (p, out) = unsafe { (handle::get(params, "params")?, output(mdot, "mdot")?) };
        check_pressure("p_chamber", p_chamber)?;
        pneuctl_core::plant::check_area(p, "area_signed", area_signed)?;
        *out = model::valve_flow(p, p_chamber, area_signed);
        Ok(())
    })
}

/// Valve inversion: `*area` = the signed valve area (m^2) giving net
/// inflow `mdot` (kg/s, |mdot| <= 1e6) into a chamber at `p_chamber` (Pa
/// absolute), clipped to ±valve_area_max.
#[no_mangle]
pub unsafe extern "C" fn pneuctl_valve_area_for(
    params: *const PneuctlParams,
    p_chamber: f64,
    mdot: f64,
    area: *mut f64,
) -> PneuctlStatus {
    guard(|| {
        // SAFETY: forwarded contract.
        let (p, out) = unsafe { (handle::get(params, "params")?, output(area, "area")?) };
        check_pressure("p_chamber", p_chamber)?;
        pneuctl_core::error::bounded("mdot", mdot, 1.0e6, "kg/s")?;
        *out = PortGains::at(p, p_chamber).area_for(mdot, p.a_v_max);
        Ok(())
    })
}
