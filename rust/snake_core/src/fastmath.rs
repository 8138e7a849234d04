//! Fast, accurate sines and cosines for the hot path (the dynamics needs sin and cos of every
//! link angle at every RK4 stage). The two-lane vectors and the multiply-add policy of the
//! hand-vectorized loops are in [`crate::lanes`].
//!
//! - [`sin_cos`]: fdlibm's algorithm (as in musl). Cody-Waite reduction by pi/2 with pi/2 split
//!   in 33-bit pieces, refined by a second or third piece only when the reduced argument has
//!   cancelled (`x` close to a multiple of pi/2), which gives the reduced argument as a
//!   double-double y0 + y1; then fdlibm's minimax polynomials on [-pi/4, pi/4] with the y1
//!   correction. Error below 1 ulp for |x| < [`FAST_RANGE`] (a test checks <= 2 ulp against
//!   std over random inputs); beyond it, and for NaN and infinities, it falls back to
//!   `f64::sin_cos`. Unlike the platform's `sincos` it is inlined and shares one reduction
//!   between sin and cos.
//! - [`sin_cos_into`], [`sin_cos_into_and`]: the same, bit for bit, for a slice (plus one more
//!   argument), in branch-free chunks of four lanes that vectorize.
//! - [`sin_cos_near_into_and`]: sines and cosines of angles within [`NEAR_RANGE`] of reference
//!   angles whose sines and cosines are known, by the angle sum: a few times cheaper, with an
//!   absolute error below 3e-16 plus that of the references. The integrator uses it for the
//!   later RK4 stages.

// fdlibm's constants are kept digit for digit.
#![allow(clippy::excessive_precision)]

use crate::lanes::{MulAdd, Separate};

/// |x| below which the fast path is used (k = round(2x / pi) < 2^20 keeps k * PIO2_1 exact).
pub const FAST_RANGE: f64 = 1_048_576.0;

/// 1.5 * 2^52: adding and subtracting it rounds to an integer (round to nearest even).
const TOINT: f64 = 1.5 / f64::EPSILON;
/// 2 / pi (0x3FE45F306DC9C883).
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// pi/2 = PIO2_1 + PIO2_1T, PIO2_1 the first 33 bits; likewise PIO2_2 (+ PIO2_2T) the next 33
/// bits and PIO2_3 (+ PIO2_3T) the next 33 (fdlibm's constants; their bits are checked by a
/// test).
const PIO2_1: f64 = 1.57079632673412561417e+00;
const PIO2_1T: f64 = 6.07710050650619224932e-11;
const PIO2_2: f64 = 6.07710050630396597660e-11;
const PIO2_2T: f64 = 2.02226624879595063154e-21;
const PIO2_3: f64 = 2.02226624871116645580e-21;
const PIO2_3T: f64 = 8.47842766036889956997e-32;

// The polynomial coefficients are fdlibm's, digit for digit.
// sin(x) ~ x + S1 x^3 + ... + S6 x^13 on [-pi/4, pi/4] (fdlibm __kernel_sin).
const S1: f64 = -1.666_666_666_666_663_243_48e-01;
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
const S6: f64 = 1.589_690_995_211_550_102_21e-10;
// cos(x) ~ 1 - x^2/2 + C1 x^4 + ... + C6 x^14 on [-pi/4, pi/4] (fdlibm __kernel_cos).
const C1: f64 = 4.166_666_666_666_660_190_37e-02;
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// sin(x + y) for |x| <= ~pi/4, |y| <= ~ulp(x)/2 (the tail of the reduced argument).
#[inline(always)]
fn kernel_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// cos(x + y) for |x| <= ~pi/4, |y| <= ~ulp(x)/2.
#[inline(always)]
fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// Biased exponent of x.
#[inline(always)]
fn exponent(x: f64) -> i64 {
    ((x.to_bits() >> 52) & 0x7ff) as i64
}

/// (s, c) = (sin, cos) of the reduced argument rotated back by quadrant `q` (mod 4).
#[inline(always)]
fn rotate(s: f64, c: f64, q: u64) -> (f64, f64) {
    // q = 0: (s, c); 1: (c, -s); 2: (-s, -c); 3: (-c, s). Branch-free: swap on odd q, then
    // flip the sine's sign for q = 2, 3 and the cosine's for q = 1, 2.
    let swap = (q & 1).wrapping_neg();
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let a = (sb & !swap) | (cb & swap);
    let b = (cb & !swap) | (sb & swap);
    let sin_sign = (q & 2) << 62;
    let cos_sign = ((q + 1) & 2) << 62;
    (f64::from_bits(a ^ sin_sign), f64::from_bits(b ^ cos_sign))
}

/// First Cody-Waite round: (quadrant bits, k, r, w, y0) with x = k pi/2 + (r - w), y0 = r - w.
#[inline(always)]
fn reduce_first(x: f64) -> (u64, f64, f64, f64, f64) {
    let shifted = x * INV_PIO2 + TOINT;
    // The low mantissa bits of `shifted` hold k in two's complement.
    let q = shifted.to_bits();
    let k = shifted - TOINT;
    let r = x - k * PIO2_1; // exact for |k| < 2^20
    let w = k * PIO2_1T;
    (q, k, r, w, r - w)
}

/// Further rounds when the first one cancelled; returns (y0, y1).
#[inline(always)]
fn reduce_more(x: f64, k: f64, mut r: f64, mut w: f64, mut y0: f64) -> (f64, f64) {
    let ex = exponent(x);
    if ex - exponent(y0) > 16 {
        // Second round, good to 118 bits.
        let t = r;
        w = k * PIO2_2;
        r = t - w;
        w = k * PIO2_2T - ((t - r) - w);
        y0 = r - w;
        if ex - exponent(y0) > 49 {
            // Third round, good to 151 bits: enough for every double below 2^20 pi/2.
            let t = r;
            w = k * PIO2_3;
            r = t - w;
            w = k * PIO2_3T - ((t - r) - w);
            y0 = r - w;
        }
    }
    (y0, (r - y0) - w)
}

/// (sin x, cos x), within 1 ulp of the exact values (falls back to `f64::sin_cos` for
/// |x| >= [`FAST_RANGE`], NaN and infinities).
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() < FAST_RANGE {
        let (q, k, r, w, y0) = reduce_first(x);
        let (y0, y1) = reduce_more(x, k, r, w, y0);
        rotate(kernel_sin(y0, y1), kernel_cos(y0, y1), q)
    } else {
        std_sin_cos(x)
    }
}

/// sin x, as [`sin_cos`].
#[inline]
pub fn sin(x: f64) -> f64 {
    sin_cos(x).0
}

/// cos x, as [`sin_cos`].
#[inline]
pub fn cos(x: f64) -> f64 {
    sin_cos(x).1
}

/// `sin[i], cos[i] = sin_cos(x[i])` for every i, bit-identical to [`sin_cos`]. Runs in
/// branch-free chunks of four lanes (vectorized); inputs that need the refined reduction or the
/// fallback (detected conservatively) are redone one by one afterwards.
#[inline(always)]
pub fn sin_cos_into(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    sin_cos_into_and(x, 0.0, sin, cos);
}

/// [`sin_cos_into`], and `sin_cos(extra)` returned: the extra argument rides in the padding of
/// the last chunk, so it is nearly free.
#[inline(always)]
pub fn sin_cos_into_and(x: &[f64], extra: f64, sin: &mut [f64], cos: &mut [f64]) -> (f64, f64) {
    let n = x.len();
    let (sin, cos) = (&mut sin[..n], &mut cos[..n]);
    let full = n / 4 * 4;
    let mut redo = false;
    let chunks = x[..full].chunks_exact(4).zip(sin[..full].chunks_exact_mut(4)).zip(cos[..full].chunks_exact_mut(4));
    for ((xc, sc), cc) in chunks {
        let (mut s4, mut c4) = ([0.0; 4], [0.0; 4]);
        redo |= sin_cos4(&[xc[0], xc[1], xc[2], xc[3]], &mut s4, &mut c4);
        sc.copy_from_slice(&s4);
        cc.copy_from_slice(&c4);
    }
    // The last 0..=3 arguments and `extra`, padded with zeros.
    let rest = n - full;
    let mut x4 = [0.0; 4];
    for (k, xk) in x4.iter_mut().enumerate() {
        *xk = match k.cmp(&rest) {
            std::cmp::Ordering::Less => x[full + k],
            std::cmp::Ordering::Equal => extra,
            std::cmp::Ordering::Greater => 0.0,
        };
    }
    let (mut s4, mut c4) = ([0.0; 4], [0.0; 4]);
    redo |= sin_cos4(&x4, &mut s4, &mut c4);
    for k in 0..3 {
        if k < rest {
            sin[full + k] = s4[k];
            cos[full + k] = c4[k];
        }
    }
    if redo {
        redo_slow(x, sin, cos);
        return sin_cos(extra);
    }
    (s4[rest], c4[rest])
}

/// Four lanes of [`sin_cos`] without the refinement and the fallback; true if some lane needs
/// them (|y0| 2^15 < |x| is implied by the refinement test ex - ey > 16; NaN and out-of-range
/// x fail the range test).
#[inline(always)]
fn sin_cos4(x: &[f64; 4], sin: &mut [f64; 4], cos: &mut [f64; 4]) -> bool {
    let mut redo = false;
    for k in 0..4 {
        let xk = x[k];
        let (q, _, r, w, y0) = reduce_first(xk);
        let in_range = xk.abs() < FAST_RANGE; // false for NaN
        redo |= !in_range | (y0.abs() * 32768.0 < xk.abs());
        let y1 = (r - y0) - w;
        (sin[k], cos[k]) = rotate(kernel_sin(y0, y1), kernel_cos(y0, y1), q);
    }
    redo
}

/// Largest |x - x0| for [`sin_cos_near_into_and`].
pub const NEAR_RANGE: f64 = 0.125;

// sin d = d + d z (N1 + z (N2 + z (N3 + z N4))), cos d - 1 = z (M1 + z (M2 + ... + z M5)),
// z = d^2 (Taylor; for |d| <= 1/8 the first omitted terms are below 6e-18).
const N1: f64 = -1.0 / 6.0;
const N2: f64 = 1.0 / 120.0;
const N3: f64 = -1.0 / 5040.0;
const N4: f64 = 1.0 / 362_880.0;
const M1: f64 = -0.5;
const M2: f64 = 1.0 / 24.0;
const M3: f64 = -1.0 / 720.0;
const M4: f64 = 1.0 / 40320.0;
const M5: f64 = -1.0 / 3_628_800.0;

/// sin x and cos x from (s0, c0) = sin_cos(x0) for |x - x0| <= [`NEAR_RANGE`], by the angle
/// sum: sin x = s0 + (s0 (cos d - 1) + c0 sin d), d = x - x0. The second flag is false if
/// |d| is out of range or not finite.
#[inline(always)]
fn near<M: MulAdd>(x: f64, x0: f64, s0: f64, c0: f64) -> (f64, f64, bool) {
    let d = x - x0;
    let z = d * d;
    let z2 = z * z;
    // Estrin's scheme: shorter dependency chains than Horner's.
    let ps = M::mul_add(z2, M::mul_add(z, N4, N3), M::mul_add(z, N2, N1));
    let sd = M::mul_add(d * z, ps, d);
    let pc = M::mul_add(z2, M::mul_add(z2, M5, M::mul_add(z, M4, M3)), M::mul_add(z, M2, M1));
    let cm = z * pc;
    (s0 + M::mul_add(s0, cm, c0 * sd), c0 + M::mul_add(c0, cm, -(s0 * sd)), d.abs() <= NEAR_RANGE)
}

/// Four lanes of [`near`]; true if all are in range.
#[inline(always)]
fn near4<M: MulAdd>(
    x: &[f64; 4],
    x0: &[f64; 4],
    s0: &[f64; 4],
    c0: &[f64; 4],
    sin: &mut [f64; 4],
    cos: &mut [f64; 4],
) -> bool {
    let mut ok = true;
    for k in 0..4 {
        let (sk, ck, okk) = near::<M>(x[k], x0[k], s0[k], c0[k]);
        (sin[k], cos[k]) = (sk, ck);
        ok &= okk;
    }
    ok
}

/// Reference angles with their sines and cosines, for [`sin_cos_near_into_and`]: `x[i]` with
/// `sin[i]`, `cos[i]`, and one more, `extra` with `extra_sin_cos`.
#[derive(Debug, Clone, Copy)]
pub struct NearRef<'a> {
    pub x: &'a [f64],
    pub sin: &'a [f64],
    pub cos: &'a [f64],
    pub extra: f64,
    pub extra_sin_cos: (f64, f64),
}

/// sin and cos of `x[i]` and of `extra` from those of the nearby reference angles `r` (see
/// [`near`]). Much cheaper than [`sin_cos_into_and`]; the absolute error is below 3e-16 plus that
/// of the reference values (when they come from [`sin_cos`], about 2 ulp of 1 at worst), but near
/// a zero of sin or cos that can be many ulp of the result. None if some |x - r.x| or
/// |extra - r.extra| exceeds [`NEAR_RANGE`] (or is NaN); `sin` and `cos` are then partly written.
#[inline(always)]
pub fn sin_cos_near_into_and(
    x: &[f64],
    extra: f64,
    r: NearRef<'_>,
    sin: &mut [f64],
    cos: &mut [f64],
) -> Option<(f64, f64)> {
    sin_cos_near_into_and_with::<Separate>(x, extra, r, sin, cos)
}

/// [`sin_cos_near_into_and`] with the multiply-adds evaluated by `M`.
#[inline(always)]
pub(crate) fn sin_cos_near_into_and_with<M: MulAdd>(
    x: &[f64],
    extra: f64,
    r: NearRef<'_>,
    sin: &mut [f64],
    cos: &mut [f64],
) -> Option<(f64, f64)> {
    let n = x.len();
    let (x0, s0, c0) = (&r.x[..n], &r.sin[..n], &r.cos[..n]);
    let (sin, cos) = (&mut sin[..n], &mut cos[..n]);
    let full = n / 4 * 4;
    let mut ok = true;
    let args = x[..full].chunks_exact(4).zip(x0[..full].chunks_exact(4));
    let refs = s0[..full].chunks_exact(4).zip(c0[..full].chunks_exact(4));
    let outs = sin[..full].chunks_exact_mut(4).zip(cos[..full].chunks_exact_mut(4));
    for (((xc, rc), (sc0, cc0)), (sc, cc)) in args.zip(refs).zip(outs) {
        let arr = |v: &[f64]| [v[0], v[1], v[2], v[3]];
        let (mut s4, mut c4) = ([0.0; 4], [0.0; 4]);
        ok &= near4::<M>(&arr(xc), &arr(rc), &arr(sc0), &arr(cc0), &mut s4, &mut c4);
        sc.copy_from_slice(&s4);
        cc.copy_from_slice(&c4);
    }
    let rest = n - full;
    if n >= 4 {
        // The last 1..=3 angles in one chunk overlapping the previous one (recomputing a few
        // values, bit for bit the same), and `extra` alone.
        if rest > 0 {
            let k = n - 4;
            let arr = |v: &[f64]| [v[k], v[k + 1], v[k + 2], v[k + 3]];
            let (mut s4, mut c4) = ([0.0; 4], [0.0; 4]);
            ok &= near4::<M>(&arr(x), &arr(x0), &arr(s0), &arr(c0), &mut s4, &mut c4);
            sin[k..].copy_from_slice(&s4);
            cos[k..].copy_from_slice(&c4);
        }
        let (se, ce, oke) = near::<M>(extra, r.extra, r.extra_sin_cos.0, r.extra_sin_cos.1);
        return (ok & oke).then_some((se, ce));
    }
    // Fewer than four angles: them and `extra` in one padded chunk.
    let (mut x4, mut r4, mut s4, mut c4) = ([0.0; 4], [0.0; 4], [0.0; 4], [1.0; 4]);
    for k in 0..4 {
        let i = full + k;
        match k.cmp(&rest) {
            std::cmp::Ordering::Less => (x4[k], r4[k], s4[k], c4[k]) = (x[i], x0[i], s0[i], c0[i]),
            std::cmp::Ordering::Equal => {
                (x4[k], r4[k], s4[k], c4[k]) = (extra, r.extra, r.extra_sin_cos.0, r.extra_sin_cos.1)
            }
            std::cmp::Ordering::Greater => {}
        }
    }
    let (mut so, mut co) = ([0.0; 4], [0.0; 4]);
    ok &= near4::<M>(&x4, &r4, &s4, &c4, &mut so, &mut co);
    for k in 0..3 {
        if k < rest {
            (sin[full + k], cos[full + k]) = (so[k], co[k]);
        }
    }
    ok.then_some((so[rest], co[rest]))
}

#[cold]
#[inline(never)]
fn std_sin_cos(x: f64) -> (f64, f64) {
    x.sin_cos()
}

#[cold]
#[inline(never)]
fn redo_slow(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    for ((&xi, s), c) in x.iter().zip(sin.iter_mut()).zip(cos.iter_mut()) {
        (*s, *c) = sin_cos(xi);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// Distance in units in the last place (adjacent doubles are 1 apart; +0 and -0 are 0).
    fn ulps(a: f64, b: f64) -> u64 {
        let key = |x: f64| {
            let bits = x.to_bits() as i64;
            if bits < 0 {
                i64::MIN - bits
            } else {
                bits
            }
        };
        key(a).abs_diff(key(b))
    }

    /// A small deterministic generator (splitmix64).
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in [0, 1).
        fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.unit()
        }
    }

    fn check(x: f64, worst: &mut u64) {
        let (s, c) = sin_cos(x);
        let (s_ref, c_ref) = x.sin_cos();
        let e = ulps(s, s_ref).max(ulps(c, c_ref));
        assert!(e <= 2, "x = {x:e} ({:#x}): sin {s:e} vs {s_ref:e}, cos {c:e} vs {c_ref:e}", x.to_bits());
        *worst = (*worst).max(e);
    }

    #[test]
    fn within_two_ulp_of_std_over_random_inputs() {
        let mut rng = Rng(0x5eed);
        let mut worst = 0;
        for _ in 0..400_000 {
            check(rng.uniform(-PI, PI), &mut worst);
            check(rng.uniform(-100.0, 100.0), &mut worst);
            check(rng.uniform(-2.0 * FAST_RANGE, 2.0 * FAST_RANGE), &mut worst);
            // Log-uniform magnitudes from 1e-300 to 1e7, either sign.
            let mag = 10f64.powf(rng.uniform(-300.0, 7.0));
            check(if rng.next() & 1 == 0 { mag } else { -mag }, &mut worst);
            // Near multiples of pi/2, where the reduction cancels.
            let k = (rng.next() % 1_000_000) as f64 - 500_000.0;
            let near = k * FRAC_PI_2;
            let off = (rng.next() % 64) as i64 - 32;
            check(f64::from_bits((near.to_bits() as i64 + off) as u64), &mut worst);
        }
        // Against glibc (correctly rounded in practice) the largest difference seen is 1 ulp.
        assert!(worst <= 2, "worst error {worst} ulp");
    }

    #[test]
    fn constants_have_fdlibms_bits() {
        let bits = [
            (INV_PIO2, 0x3FE4_5F30_6DC9_C883u64),
            (PIO2_1, 0x3FF9_21FB_5440_0000),
            (PIO2_1T, 0x3DD0_B461_1A62_6331),
            (PIO2_2, 0x3DD0_B461_1A60_0000),
            (PIO2_2T, 0x3BA3_198A_2E03_7073),
            (PIO2_3, 0x3BA3_198A_2E00_0000),
            (PIO2_3T, 0x397B_839A_2520_49C1),
            (S1, 0xBFC5_5555_5555_5549),
            (S6, 0x3DE5_D93A_5ACF_D57C),
            (C1, 0x3FA5_5555_5555_554C),
            (C6, 0xBDA8_FAE9_BE88_38D4),
        ];
        for (value, want) in bits {
            assert_eq!(value.to_bits(), want, "{value:e}");
        }
        assert_eq!(TOINT, 6755399441055744.0);
    }

    #[test]
    fn exact_cases_and_special_values() {
        for x in [0.0f64, -0.0] {
            let (s, c) = sin_cos(x);
            assert_eq!(s.to_bits(), x.to_bits());
            assert_eq!(c, 1.0);
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan());
        }
        let mut worst = 0;
        for x in [
            f64::MIN_POSITIVE,
            5e-324,
            1e-8,
            FRAC_PI_2,
            PI,
            2.0 * PI,
            1e5 * PI,
            f64::from_bits(FAST_RANGE.to_bits() - 1),
            FAST_RANGE,
            1e22,
            f64::MAX,
        ] {
            check(x, &mut worst);
            check(-x, &mut worst);
        }
    }

    /// The fused multiply-add build of the near-angle sines and cosines, if the CPU has FMA.
    #[allow(clippy::type_complexity)]
    fn near_fused(x: &[f64], extra: f64, r: NearRef<'_>, s: &mut [f64], c: &mut [f64]) -> Option<Option<(f64, f64)>> {
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "fma")]
            unsafe fn run(x: &[f64], extra: f64, r: NearRef<'_>, s: &mut [f64], c: &mut [f64]) -> Option<(f64, f64)> {
                sin_cos_near_into_and_with::<crate::lanes::Fused>(x, extra, r, s, c)
            }
            if std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU has FMA, checked just above.
                return Some(unsafe { run(x, extra, r, s, c) });
            }
        }
        None
    }

    #[test]
    fn nearby_angles_are_accurate_in_absolute_terms() {
        let mut rng = Rng(11);
        let mut worst: f64 = 0.0;
        for n in [0usize, 1, 2, 3, 4, 5, 9, 10, 17] {
            for _ in 0..20_000 {
                let x0: Vec<f64> = (0..=n).map(|_| rng.uniform(-20.0, 20.0)).collect();
                let d = |rng: &mut Rng| {
                    let mag = if rng.next() & 1 == 0 {
                        rng.uniform(0.0, 0.999 * NEAR_RANGE)
                    } else {
                        10f64.powf(rng.uniform(-20.0, -1.0))
                    };
                    if rng.next() & 1 == 0 {
                        mag
                    } else {
                        -mag
                    }
                };
                let x: Vec<f64> = x0.iter().map(|&a| a + d(&mut rng)).collect();
                let (s0, c0): (Vec<f64>, Vec<f64>) = x0.iter().map(|&a| sin_cos(a)).unzip();
                let r =
                    NearRef { x: &x0[..n], sin: &s0[..n], cos: &c0[..n], extra: x0[n], extra_sin_cos: (s0[n], c0[n]) };
                for fused in [false, true] {
                    let (mut s, mut c) = (vec![0.0; n], vec![0.0; n]);
                    let e = if fused {
                        match near_fused(&x[..n], x[n], r, &mut s, &mut c) {
                            Some(e) => e,
                            None => continue, // no FMA on this CPU
                        }
                    } else {
                        sin_cos_near_into_and(&x[..n], x[n], r, &mut s, &mut c)
                    };
                    let e = e.expect("in range");
                    s.push(e.0);
                    c.push(e.1);
                    for i in 0..=n {
                        let (ws, wc) = x[i].sin_cos();
                        worst = worst.max((s[i] - ws).abs()).max((c[i] - wc).abs());
                    }
                }
            }
        }
        assert!(worst <= 3.5e-16, "worst absolute error {worst:e}");
        // Out of range or NaN: None.
        let r =
            NearRef { x: &[0.0, 0.0], sin: &[0.0, 0.0], cos: &[1.0, 1.0], extra: 1.0, extra_sin_cos: 1f64.sin_cos() };
        let (mut s, mut c) = ([0.0; 2], [0.0; 2]);
        assert!(sin_cos_near_into_and(&[0.1, -0.1], 1.1, r, &mut s, &mut c).is_some());
        assert!(sin_cos_near_into_and(&[0.1, -0.1], 1.2, r, &mut s, &mut c).is_none());
        assert!(sin_cos_near_into_and(&[0.1, -0.2], 1.1, r, &mut s, &mut c).is_none());
        assert!(sin_cos_near_into_and(&[f64::NAN, 0.0], 1.0, r, &mut s, &mut c).is_none());
    }

    #[test]
    fn slice_version_is_bit_identical() {
        let mut rng = Rng(7);
        let mut x: Vec<f64> = (0..4096).map(|_| rng.uniform(-10.0, 10.0)).collect();
        // Sprinkle in inputs that need the slow path.
        x[17] = 1e7;
        x[100] = f64::NAN;
        x[1000] = 1e5 * FRAC_PI_2;
        x[2001] = PI;
        for chunk in [&x[..0], &x[..1], &x[..2], &x[..3], &x[..4], &x[..7], &x[20..30], &x[1000..1009], &x[..]] {
            for extra in [0.3, 1e7, f64::NAN] {
                let (mut s, mut c) = (vec![0.0; chunk.len()], vec![0.0; chunk.len()]);
                let e = sin_cos_into_and(chunk, extra, &mut s, &mut c);
                let we = sin_cos(extra);
                assert!(e.0.to_bits() == we.0.to_bits() || (e.0.is_nan() && we.0.is_nan()), "{extra}");
                assert!(e.1.to_bits() == we.1.to_bits() || (e.1.is_nan() && we.1.is_nan()), "{extra}");
            }
            let (mut s, mut c) = (vec![0.0; chunk.len()], vec![0.0; chunk.len()]);
            sin_cos_into(chunk, &mut s, &mut c);
            for (i, &xi) in chunk.iter().enumerate() {
                let (ws, wc) = sin_cos(xi);
                assert!(s[i].to_bits() == ws.to_bits() || (s[i].is_nan() && ws.is_nan()), "{xi}");
                assert!(c[i].to_bits() == wc.to_bits() || (c[i].is_nan() && wc.is_nan()), "{xi}");
            }
        }
    }
}
