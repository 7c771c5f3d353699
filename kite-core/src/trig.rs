//! The elementary functions of kite-core's model, plant, controller and geometry, from
//! the `libm` crate (a Rust port of musl's): glibc's `sincos`, `atan2` and the like save
//! and restore the floating-point rounding mode on every call, which made them a third of
//! a sweep's time; these cost about 0.6x glibc's here (`harness bench` prices them).
//! Their values are within 1 unit in the last place of glibc's for `sin`, `cos` and
//! `sin_cos` (about 3 % of arguments differ), within 2 for `atan2` (musl's is about 1.5
//! ulp from the true value, glibc's 0.5); `exp`, `ln`, `tanh`, `powf` and `hypot` within
//! a few ulp of the true value.
//! One library for all of them, so that values that must agree (a position and its
//! angles) come from the same functions, and an FMU computes the same numbers whatever
//! C library the machine that loads it has.

/// `(sin x, cos x)`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// `sin x`.
#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}

/// `cos x`.
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

/// `tan x`.
#[inline]
pub fn tan(x: f64) -> f64 {
    libm::tan(x)
}

/// `asin x`, in `[-π/2, π/2]`.
#[inline]
pub fn asin(x: f64) -> f64 {
    libm::asin(x)
}

/// `acos x`, in `[0, π]`.
#[inline]
pub fn acos(x: f64) -> f64 {
    libm::acos(x)
}

/// `atan2(y, x)`, the angle of `(x, y)` in `(-π, π]`.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// `exp x`.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// `ln x`.
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// `tanh x`.
#[inline]
pub fn tanh(x: f64) -> f64 {
    libm::tanh(x)
}

/// `x^y`.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}

/// `√(x² + y²)` without overflow or underflow on the way.
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}
