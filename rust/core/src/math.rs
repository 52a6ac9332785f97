//! The one door to the floating-point functions that `core` lacks, for the
//! control path in both builds: with `std` each function is the platform's
//! (the `f64` method: glibc's libm on Linux, as on main, so the std build's
//! results are unchanged bit for bit); without `std` it is the `libm`
//! crate's (a port of musl's).
//!
//! Which ones differ (measured on the Fig. 4 samples with the example
//! `control_bits`, built with and without `std`, x86-64, glibc): `sqrt` is
//! correctly rounded in both (IEEE 754), so never. `exp`, `exp_m1`, `ln`,
//! `ln_1p`, `powf`, `sin`, `cos`, `sin_cos`, `tanh` need not be correctly
//! rounded and glibc's and musl's differ in the last bit on some arguments.
//! Two reach the controller: `exp` (in the flow table's fit, built when the
//! parameters are: with libm the table's bits change and 33 of the 2000
//! controller outputs of `control_bits controller` differ in the last bits)
//! and `sin_cos` (in `Reference::sine`: 108 of 2000 with the library's
//! references). `cos`, `exp_m1`, `ln`, `ln_1p` alone change nothing there.
//! So the no_std build is NOT yet bitwise equal to the std build; making it
//! so means one implementation of `exp` and `sin_cos` in both builds, which
//! changes the std build's bits (a decision left open: the std build stays
//! as on main here).

macro_rules! unary {
    ($($(#[$doc:meta])* $name:ident => $libm:ident;)*) => {
        $(
            $(#[$doc])*
            #[inline]
            pub fn $name(x: f64) -> f64 {
                #[cfg(feature = "std")]
                {
                    x.$name()
                }
                #[cfg(not(feature = "std"))]
                {
                    libm::$libm(x)
                }
            }
        )*
    };
}

unary! {
    /// Square root (correctly rounded in both builds).
    sqrt => sqrt;
    /// e^x.
    exp => exp;
    /// e^x - 1, accurate near 0.
    exp_m1 => expm1;
    /// Natural logarithm.
    ln => log;
    /// ln(1 + x), accurate near 0.
    ln_1p => log1p;
    /// Sine (radians).
    sin => sin;
    /// Cosine (radians).
    cos => cos;
    /// Hyperbolic tangent.
    tanh => tanh;
    /// Round half away from zero (exact in both builds).
    round => round;
}

/// x^y.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    #[cfg(feature = "std")]
    {
        x.powf(y)
    }
    #[cfg(not(feature = "std"))]
    {
        libm::pow(x, y)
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
