//! The two-lane vector type of the hand-vectorized hot loops, and how they evaluate a * b + c.
//!
//! - [`F2`]: two f64 lanes (SSE2 on x86_64), IEEE operation by operation, and [`MulAdd`]: how
//!   the hot loops evaluate a * b + c (two roundings everywhere, or fused where the integrator
//!   runs its FMA build).
//! - [`has_avx2_fma`]: whether this CPU runs those builds (AVX2 and FMA).

/// True if this CPU runs the builds compiled for AVX2 and FMA (the integrator's fused build, and
/// the env step's wider vectors). Cached by std after the first call: one load and a test.
#[inline(always)]
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// How the hot loops evaluate a * b + c. [`Separate`] rounds the product and then the sum, the
/// same bits on every machine; `Fused` (x86_64, crate-internal) rounds once with the FMA
/// instructions: fewer instructions, shorter dependency chains and at least as accurate, but
/// the last bits differ from [`Separate`]'s. `Fused` may only run in code compiled with the
/// `fma` target feature, behind a runtime check.
pub trait MulAdd: Copy {
    fn mul_add(a: f64, b: f64, c: f64) -> f64;
    fn mul_add2(a: F2, b: F2, c: F2) -> F2;
}

/// a * b + c with two roundings.
#[derive(Debug, Clone, Copy)]
pub struct Separate;

impl MulAdd for Separate {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
    #[inline(always)]
    fn mul_add2(a: F2, b: F2, c: F2) -> F2 {
        a * b + c
    }
}

/// a * b + c with one rounding (FMA); only for code compiled with the `fma` feature.
#[cfg(target_arch = "x86_64")]
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fused;

#[cfg(target_arch = "x86_64")]
impl MulAdd for Fused {
    #[inline(always)]
    fn mul_add(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
    #[inline(always)]
    fn mul_add2(a: F2, b: F2, c: F2) -> F2 {
        // SAFETY: only reached from functions compiled with the `fma` target feature, which run
        // after a runtime check that the CPU has it; no pointer is read.
        F2(unsafe { core::arch::x86_64::_mm_fmadd_pd(a.0, b.0, c.0) })
    }
}

/// Two f64 lanes for the hand-vectorized hot loops: SSE2 on x86_64 (always available there),
/// plain arrays elsewhere. Every operation is the IEEE operation lane by lane, so both give the
/// same bits.
#[derive(Debug, Clone, Copy)]
pub struct F2(imp::Repr);

#[cfg(target_arch = "x86_64")]
#[allow(unused_unsafe)]
mod imp {
    use core::arch::x86_64::*;
    pub type Repr = __m128d;
    // SAFETY (every block below): SSE2 is part of the x86_64 baseline, and no pointer is read.
    #[inline(always)]
    pub fn new(lo: f64, hi: f64) -> Repr {
        unsafe { _mm_set_pd(hi, lo) }
    }
    #[inline(always)]
    pub fn splat(x: f64) -> Repr {
        unsafe { _mm_set1_pd(x) }
    }
    #[inline(always)]
    pub fn lo(x: Repr) -> f64 {
        unsafe { _mm_cvtsd_f64(x) }
    }
    #[inline(always)]
    pub fn hi(x: Repr) -> f64 {
        unsafe { _mm_cvtsd_f64(_mm_unpackhi_pd(x, x)) }
    }
    #[inline(always)]
    pub fn add(x: Repr, y: Repr) -> Repr {
        unsafe { _mm_add_pd(x, y) }
    }
    #[inline(always)]
    pub fn sub(x: Repr, y: Repr) -> Repr {
        unsafe { _mm_sub_pd(x, y) }
    }
    #[inline(always)]
    pub fn mul(x: Repr, y: Repr) -> Repr {
        unsafe { _mm_mul_pd(x, y) }
    }
    #[inline(always)]
    pub fn unpack_lo(x: Repr, y: Repr) -> Repr {
        unsafe { _mm_unpacklo_pd(x, y) }
    }
    #[inline(always)]
    pub fn unpack_hi(x: Repr, y: Repr) -> Repr {
        unsafe { _mm_unpackhi_pd(x, y) }
    }
    #[inline(always)]
    pub fn swap(x: Repr) -> Repr {
        unsafe { _mm_shuffle_pd::<1>(x, x) }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod imp {
    pub type Repr = [f64; 2];
    #[inline(always)]
    pub fn new(lo: f64, hi: f64) -> Repr {
        [lo, hi]
    }
    #[inline(always)]
    pub fn splat(x: f64) -> Repr {
        [x, x]
    }
    #[inline(always)]
    pub fn lo(x: Repr) -> f64 {
        x[0]
    }
    #[inline(always)]
    pub fn hi(x: Repr) -> f64 {
        x[1]
    }
    #[inline(always)]
    pub fn add(x: Repr, y: Repr) -> Repr {
        [x[0] + y[0], x[1] + y[1]]
    }
    #[inline(always)]
    pub fn sub(x: Repr, y: Repr) -> Repr {
        [x[0] - y[0], x[1] - y[1]]
    }
    #[inline(always)]
    pub fn mul(x: Repr, y: Repr) -> Repr {
        [x[0] * y[0], x[1] * y[1]]
    }
    #[inline(always)]
    pub fn unpack_lo(x: Repr, y: Repr) -> Repr {
        [x[0], y[0]]
    }
    #[inline(always)]
    pub fn unpack_hi(x: Repr, y: Repr) -> Repr {
        [x[1], y[1]]
    }
    #[inline(always)]
    pub fn swap(x: Repr) -> Repr {
        [x[1], x[0]]
    }
}

impl F2 {
    #[inline(always)]
    pub fn new(lo: f64, hi: f64) -> Self {
        Self(imp::new(lo, hi))
    }
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        Self(imp::splat(x))
    }
    #[inline(always)]
    pub fn from_array(a: [f64; 2]) -> Self {
        Self::new(a[0], a[1])
    }
    #[inline(always)]
    pub fn to_array(self) -> [f64; 2] {
        [self.lo(), self.hi()]
    }
    #[inline(always)]
    pub fn lo(self) -> f64 {
        imp::lo(self.0)
    }
    #[inline(always)]
    pub fn hi(self) -> f64 {
        imp::hi(self.0)
    }
    /// (self.lo, other.lo).
    #[inline(always)]
    pub fn unpack_lo(self, other: Self) -> Self {
        Self(imp::unpack_lo(self.0, other.0))
    }
    /// (self.hi, other.hi).
    #[inline(always)]
    pub fn unpack_hi(self, other: Self) -> Self {
        Self(imp::unpack_hi(self.0, other.0))
    }
    /// (hi, lo).
    #[inline(always)]
    pub fn swap(self) -> Self {
        Self(imp::swap(self.0))
    }
    /// (lo, lo).
    #[inline(always)]
    pub fn dup_lo(self) -> Self {
        self.unpack_lo(self)
    }
    /// (hi, hi).
    #[inline(always)]
    pub fn dup_hi(self) -> Self {
        self.unpack_hi(self)
    }
}

impl core::ops::Add for F2 {
    type Output = Self;
    #[inline(always)]
    fn add(self, y: Self) -> Self {
        Self(imp::add(self.0, y.0))
    }
}

impl core::ops::Sub for F2 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, y: Self) -> Self {
        Self(imp::sub(self.0, y.0))
    }
}

impl core::ops::Mul for F2 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, y: Self) -> Self {
        Self(imp::mul(self.0, y.0))
    }
}
