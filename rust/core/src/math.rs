//! The one door to the floating-point functions that `core` lacks.
//!
//! **The control path's functions are the `libm` crate's in both builds**
//! (a pure-Rust port of musl's libm: the same bits on every platform and
//! with or without `std`). They are the ones params construction (the flow
//! table's fit, Eq. (4)'s critical ratio), the references, the sensors, the
//! controllers and the valve models they invert reach: [`exp`], [`exp_m1`],
//! [`ln`], [`ln_1p`], [`cos`], [`sin_cos`], [`powf`]. So the controller's outputs are bitwise equal with and
//! without `std` (checked by the `control_bits` example, built both ways,
//! in `.ci/capi`). `sqrt` and `round` are exact in IEEE 754 (correctly
//! rounded / exact), so the platform's and libm's agree: [`sqrt`] and
//! [`round`] take the platform's with `std` (one instruction).
//!
//! Measured before this choice (the Fig. 4 samples, `control_bits`, x86-64,
//! glibc): with glibc's functions in the std build, 33 of the 2000
//! controller outputs differed from the no_std build's (through `exp` in the
//! flow table's fit) and 108 of 2000 with the library's references
//! (`sin_cos` in `Reference::sine`).
//!
//! [`platform`]: the functions only the plant uses (the Coulomb friction's
//! `tanh`, the moving wall's `sin_cos`, the valve lag's `exp`). With `std`
//! they stay the platform's (glibc on Linux), without it libm's: the issue
//! lets the plant differ between the builds in the last bits, the
//! controller not; and the lanes (`crate::lanes`, std only) compute the
//! same three with std's methods, bitwise with the scalar plant.

/// Square root (correctly rounded in both builds, so the same bits).
#[inline]
pub fn sqrt(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrt(x)
    }
}

/// Round half away from zero (exact in both builds).
#[inline]
pub fn round(x: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.round()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::round(x)
    }
}

/// e^x (libm's in both builds).
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// e^x - 1, accurate near 0 (libm's in both builds).
#[inline]
pub fn exp_m1(x: f64) -> f64 {
    libm::expm1(x)
}

/// Natural logarithm (libm's in both builds).
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// ln(1 + x), accurate near 0 (libm's in both builds).
#[inline]
pub fn ln_1p(x: f64) -> f64 {
    libm::log1p(x)
}

/// Cosine, radians (libm's in both builds).
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

/// (sin x, cos x), radians (libm's in both builds).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// The plant's own functions: the platform's with `std`, libm's without.
/// The plant may differ between the builds in the last bits (the controller
/// may not). The SIMD lanes (std only) call the same three as std's
/// methods, so keeping the platform's here keeps the scalar plant and the
/// lanes bitwise equal.
pub mod platform {
    /// Hyperbolic tangent.
    #[inline]
    pub fn tanh(x: f64) -> f64 {
        #[cfg(feature = "std")]
        {
            x.tanh()
        }
        #[cfg(not(feature = "std"))]
        {
            libm::tanh(x)
        }
    }

    /// e^x.
    #[inline]
    pub fn exp(x: f64) -> f64 {
        #[cfg(feature = "std")]
        {
            x.exp()
        }
        #[cfg(not(feature = "std"))]
        {
            libm::exp(x)
        }
    }

    /// (sin x, cos x), radians.
    #[inline]
    pub fn sin_cos(x: f64) -> (f64, f64) {
        #[cfg(feature = "std")]
        {
            x.sin_cos()
        }
        #[cfg(not(feature = "std"))]
        {
            libm::sincos(x)
        }
    }
}

/// x^y (libm's in both builds: the valve models the controllers invert,
/// ISO 6358 and the laminar region of Eq. (4), take it).
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}
