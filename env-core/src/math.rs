//! The crate's elementary functions: the same bits on every machine.
//!
//! `f64::sin`, `exp`, `atan2`… call the C library, and on x86-64 glibc picks each function's
//! variant when it loads (`__sincos_fma` on a CPU with FMA, `__sincos_sse2` without); the
//! variants, like other C libraries and other glibc versions, differ in the last bit of some
//! results, and a simulation's trajectories with them (`bench/libm_variant_bits.py`). Every
//! transcendental function on a step's path comes from here instead, so that a rollout is
//! bit for bit the same in-process, over gRPC on another machine, on any x86-64 CPU and C
//! library. `clippy.toml` forbids the `std` ones in the workspace; nalgebra's constructors
//! from angles (`UnitQuaternion::from_euler_angles`, `Rotation3::new`, `scaled_axis`), which
//! call them too, the lint cannot name, so the crate's code outside tests does not use them:
//!
//! - [`sin_cos`] (and [`sin`], [`cos`]): fdlibm's (musl's) argument reduction and kernels,
//!   written branch-free so that [`sin_cos_lanes`] evaluates several angles in one pass and
//!   [`sin_cos_lanes_avx2`] a group's four lanes in AVX2 instructions, each lane bit for bit
//!   [`sin_cos`] of it;
//! - the rest ([`exp`], [`exp_m1`], [`ln`], [`atan2`], [`asin`], [`acos`], [`hypot`],
//!   [`tanh`]): the `libm` crate, Rust's port of musl's, in plain IEEE operations (no fused
//!   multiply-add where the CPU has one, no table of the C library's).
//!
//! Accuracy: [`sin_cos`] is musl's `sincos` bit for bit for |x| ≤ π/4 and for
//! 9π/4 < |x| < 2²⁰·π/2, and within one ulp of it between (where musl skips the reduction's
//! second round on a shortcut that this branch-free form does not take); the others are
//! musl's, under one ulp of the true value.

/// The reduction's range: beyond it (and for non-finite x) [`sin_cos`] is `libm::sincos`.
const REDUCE_MAX: f64 = 1_647_099.0; // just under 2^20 · π/2, where musl's medium path ends
/// 1.5 · 2⁵²: adding it rounds to an integer, kept in the low mantissa bits.
const TO_INT: f64 = 6_755_399_441_055_744.0;
/// 53 bits of 2/π.
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
/// π/2 in 33-bit parts and their tails (fdlibm's `pio2_1`, `pio2_1t`, …).
const PIO2_1: f64 = 1.570_796_326_734_125_6;
const PIO2_1T: f64 = 6.077_100_506_506_192e-11;
const PIO2_2: f64 = 6.077_100_506_303_966e-11;
const PIO2_2T: f64 = 2.022_266_248_795_950_6e-21;
const PIO2_3: f64 = 2.022_266_248_711_166_5e-21;
const PIO2_3T: f64 = 8.478_427_660_368_9e-32;
/// `__kernel_sin`'s and `__kernel_cos`'s coefficients.
const S: [f64; 6] = [
    -1.666_666_666_666_663_2e-1,
    8.333_333_333_322_49e-3,
    -1.984_126_982_985_795e-4,
    2.755_731_370_707_006_8e-6,
    -2.505_076_025_340_686_3e-8,
    1.589_690_995_211_55e-10,
];
const C: [f64; 6] = [
    4.166_666_666_666_66e-2,
    -1.388_888_888_887_411e-3,
    2.480_158_728_947_673e-5,
    -2.755_731_435_139_066_3e-7,
    2.087_572_321_298_175e-9,
    -1.135_964_755_778_819_5e-11,
];

/// The biased exponent of `v` (its bits 52–62).
#[inline(always)]
fn exponent(v: f64) -> i64 {
    ((v.to_bits() >> 52) & 0x7ff) as i64
}

/// `(sin x, cos x)` for |x| < [`REDUCE_MAX`], without a branch: musl's medium-size reduction
/// `x = n·π/2 + (y0 + tail)` with all three rounds computed and the one its cancellation test
/// picks kept (the second and third matter only within about 2⁻¹⁶ of a multiple of π/2),
/// then `__kernel_sin` / `__kernel_cos` of `y0 + tail` and the quadrant `n mod 4` by swapping
/// and negating bit patterns. For |x| ≲ π/4 (musl's test on the high word) no reduction
/// (`n = 0`) and musl's sine kernel without the tail term; below 2⁻²⁷·√2 musl's `(x, 1)`.
#[inline(always)]
fn sin_cos_reduced(x: f64) -> (f64, f64) {
    let hi = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
    let (unreduced, tiny) = (hi <= 0x3fe9_21fb, hi < 0x3e46_a09e);
    let tmp = x * INV_PIO2 + TO_INT;
    let f_n = if unreduced { 0.0 } else { tmp - TO_INT };
    // n sits in the low mantissa bits of `tmp`: (2⁵¹ + n) mod 4 = n mod 4.
    let quadrant = if unreduced { 0 } else { tmp.to_bits() & 3 };
    let ex = exponent(x);
    // First round, good to 85 bits.
    let r1 = x - f_n * PIO2_1;
    let w1 = f_n * PIO2_1T;
    let y1 = r1 - w1;
    // Second round, good to 118 bits.
    let w = f_n * PIO2_2;
    let r2 = r1 - w;
    let w2 = f_n * PIO2_2T - ((r1 - r2) - w);
    let y2 = r2 - w2;
    // Third round, good to 151 bits.
    let w = f_n * PIO2_3;
    let r3 = r2 - w;
    let w3 = f_n * PIO2_3T - ((r2 - r3) - w);
    let y3 = r3 - w3;
    let second = ex - exponent(y1) > 16;
    let third = second && ex - exponent(y2) > 49;
    let (r, w, y0) = if third {
        (r3, w3, y3)
    } else if second {
        (r2, w2, y2)
    } else {
        (r1, w1, y1)
    };
    let tail = (r - y0) - w;

    let z = y0 * y0;
    let zz = z * z;
    let rs = S[1] + z * (S[2] + z * S[3]) + z * zz * (S[4] + z * S[5]);
    let v = z * y0;
    let sin_tail = y0 - ((z * (0.5 * tail - v * rs) - tail) - v * S[0]);
    let sin_plain = y0 + v * (S[0] + z * rs);
    let s = if tiny {
        x
    } else if unreduced {
        sin_plain
    } else {
        sin_tail
    };
    let rc = z * (C[0] + z * (C[1] + z * C[2])) + zz * zz * (C[3] + z * (C[4] + z * C[5]));
    let hz = 0.5 * z;
    let one_hz = 1.0 - hz;
    let c = if tiny {
        1.0
    } else {
        one_hz + (((1.0 - one_hz) - hz) + (z * rc - y0 * tail))
    };
    // Quadrant n mod 4: (sin, cos) = (s, c), (c, −s), (−s, −c), (−c, s).
    let swap = (quadrant & 1).wrapping_neg();
    let (sb, cb) = (s.to_bits(), c.to_bits());
    let sin_bits = (sb & !swap) | (cb & swap);
    let cos_bits = (cb & !swap) | ((sb ^ (1 << 63)) & swap);
    let flip = (quadrant & 2) << 62;
    (
        f64::from_bits(sin_bits ^ flip),
        f64::from_bits(cos_bits ^ flip),
    )
}

/// Whether `x` is in the reduction's range (false for NaN).
#[inline(always)]
fn reducible(x: f64) -> bool {
    x.abs() < REDUCE_MAX
}

/// `(sin x, cos x)`; the same bits as each lane of [`sin_cos_lanes`].
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if reducible(x) {
        sin_cos_reduced(x)
    } else {
        libm::sincos(x)
    }
}

/// `(sin, cos)` of each lane, every lane bit for bit [`sin_cos`]: the branch-free reduction
/// and kernels over the lanes, and `libm::sincos` for the lanes out of its range (none in a
/// simulation that has not diverged).
#[inline(always)]
pub fn sin_cos_lanes<const N: usize>(x: [f64; N]) -> ([f64; N], [f64; N]) {
    let mut s = [0.0; N];
    let mut c = [0.0; N];
    for i in 0..N {
        (s[i], c[i]) = sin_cos_reduced(x[i]);
    }
    out_of_range(x, s, c)
}

/// [`sin_cos_lanes`] for code compiled for AVX2 (the group RK4, through
/// [`crate::lanes::Lanes`]): four lanes on a CPU with AVX2 take `avx2::sin_cos_reduced4`, the
/// same operations in AVX2 instructions. The compiler vectorised [`sin_cos_lanes`]' loop
/// only in part (two lanes in SSE registers, two scalar), and the group's sines and cosines
/// were 14 % of a batch step's instructions. From code compiled for the baseline the AVX2
/// function stays a call, slower than the loop (the DOB's three angles: 28 → 45 ns), hence
/// the two entry points.
#[allow(unsafe_code)]
#[inline(always)]
pub fn sin_cos_lanes_avx2<const N: usize>(x: [f64; N]) -> ([f64; N], [f64; N]) {
    #[cfg(target_arch = "x86_64")]
    {
        if N == 4 && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            let (s, c) = unsafe { avx2::sin_cos_reduced4(std::array::from_fn(|i| x[i])) };
            return out_of_range(
                x,
                std::array::from_fn(|i| s[i]),
                std::array::from_fn(|i| c[i]),
            );
        }
    }
    sin_cos_lanes(x)
}

/// `(s, c)` with the lanes of `x` outside the reduction's range replaced by `libm::sincos`.
#[inline(always)]
fn out_of_range<const N: usize>(
    x: [f64; N],
    mut s: [f64; N],
    mut c: [f64; N],
) -> ([f64; N], [f64; N]) {
    if !x.iter().all(|v| reducible(*v)) {
        for i in 0..N {
            if !reducible(x[i]) {
                (s[i], c[i]) = libm::sincos(x[i]);
            }
        }
    }
    (s, c)
}

/// [`sin_cos_reduced`] of four lanes in AVX2 instructions.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::{
        __m256d, __m256i, _mm_cvtsd_f64, _mm_unpackhi_pd, _mm256_add_epi64, _mm256_add_pd,
        _mm256_and_pd, _mm256_and_si256, _mm256_andnot_si256, _mm256_blendv_pd,
        _mm256_castpd_si256, _mm256_castpd256_pd128, _mm256_castsi256_pd, _mm256_cmpgt_epi64,
        _mm256_extractf128_pd, _mm256_mul_pd, _mm256_set1_epi64x, _mm256_set1_pd, _mm256_setr_pd,
        _mm256_setzero_si256, _mm256_slli_epi64, _mm256_srli_epi64, _mm256_sub_epi64,
        _mm256_sub_pd, _mm256_xor_pd,
    };

    use super::{C, INV_PIO2, PIO2_1, PIO2_1T, PIO2_2, PIO2_2T, PIO2_3, PIO2_3T, S, TO_INT};

    /// The biased exponents (bits 52–62) of four values.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn exponent(v: __m256d) -> __m256i {
        _mm256_and_si256(
            _mm256_srli_epi64::<52>(_mm256_castpd_si256(v)),
            _mm256_set1_epi64x(0x7ff),
        )
    }

    /// `a > k` per lane (signed 64-bit), as an all-ones mask.
    #[target_feature(enable = "avx2")]
    #[inline]
    fn above(a: __m256i, k: i64) -> __m256i {
        _mm256_cmpgt_epi64(a, _mm256_set1_epi64x(k))
    }

    /// `a` where the lane's mask is all ones, else `b` (exactly one of the two, bit for bit).
    #[target_feature(enable = "avx2")]
    #[inline]
    fn pick(m: __m256i, a: __m256d, b: __m256d) -> __m256d {
        _mm256_blendv_pd(b, a, _mm256_castsi256_pd(m))
    }

    #[target_feature(enable = "avx2")]
    #[inline]
    fn to_array(v: __m256d) -> [f64; 4] {
        let (lo, hi) = (_mm256_castpd256_pd128(v), _mm256_extractf128_pd::<1>(v));
        [
            _mm_cvtsd_f64(lo),
            _mm_cvtsd_f64(_mm_unpackhi_pd(lo, lo)),
            _mm_cvtsd_f64(hi),
            _mm_cvtsd_f64(_mm_unpackhi_pd(hi, hi)),
        ]
    }

    /// [`super::sin_cos_reduced`] of each lane: its operations one for one (multiplications and
    /// additions apart, never fused), its `if`s as blends on masks.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub(super) fn sin_cos_reduced4(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
        let k = _mm256_set1_pd;
        let (add, sub, mul) = (_mm256_add_pd, _mm256_sub_pd, _mm256_mul_pd);
        let xv = _mm256_setr_pd(x[0], x[1], x[2], x[3]);
        let hi = _mm256_and_si256(
            _mm256_srli_epi64::<32>(_mm256_castpd_si256(xv)),
            _mm256_set1_epi64x(0x7fff_ffff),
        );
        // hi ≤ 0x3fe921fb is not (hi > 0x3fe921fb); hi < 0x3e46a09e is hi ≤ 0x3e46a09d.
        let reduced = above(hi, 0x3fe9_21fb);
        let tiny = _mm256_andnot_si256(above(hi, 0x3e46_a09d), _mm256_set1_epi64x(-1));
        let tmp = add(mul(xv, k(INV_PIO2)), k(TO_INT));
        // f_n is +0.0 where unreduced, n otherwise; the quadrant 0 where unreduced.
        let f_n = _mm256_and_pd(_mm256_castsi256_pd(reduced), sub(tmp, k(TO_INT)));
        let quadrant = _mm256_and_si256(
            _mm256_and_si256(_mm256_castpd_si256(tmp), _mm256_set1_epi64x(3)),
            reduced,
        );
        let ex = exponent(xv);
        let r1 = sub(xv, mul(f_n, k(PIO2_1)));
        let w1 = mul(f_n, k(PIO2_1T));
        let y1 = sub(r1, w1);
        let wa = mul(f_n, k(PIO2_2));
        let r2 = sub(r1, wa);
        let w2 = sub(mul(f_n, k(PIO2_2T)), sub(sub(r1, r2), wa));
        let y2 = sub(r2, w2);
        let wb = mul(f_n, k(PIO2_3));
        let r3 = sub(r2, wb);
        let w3 = sub(mul(f_n, k(PIO2_3T)), sub(sub(r2, r3), wb));
        let y3 = sub(r3, w3);
        let second = above(_mm256_sub_epi64(ex, exponent(y1)), 16);
        let third = _mm256_and_si256(second, above(_mm256_sub_epi64(ex, exponent(y2)), 49));
        let pick3 = |a, b, c| pick(third, c, pick(second, b, a));
        let (r, w, y0) = (pick3(r1, r2, r3), pick3(w1, w2, w3), pick3(y1, y2, y3));
        let tail = sub(sub(r, y0), w);

        let z = mul(y0, y0);
        let zz = mul(z, z);
        let rs = add(
            add(k(S[1]), mul(z, add(k(S[2]), mul(z, k(S[3]))))),
            mul(mul(z, zz), add(k(S[4]), mul(z, k(S[5])))),
        );
        let v = mul(z, y0);
        let sin_tail = sub(
            y0,
            sub(
                sub(mul(z, sub(mul(k(0.5), tail), mul(v, rs))), tail),
                mul(v, k(S[0])),
            ),
        );
        let sin_plain = add(y0, mul(v, add(k(S[0]), mul(z, rs))));
        let s = pick(tiny, xv, pick(reduced, sin_tail, sin_plain));
        let rc = add(
            mul(z, add(k(C[0]), mul(z, add(k(C[1]), mul(z, k(C[2])))))),
            mul(
                mul(zz, zz),
                add(k(C[3]), mul(z, add(k(C[4]), mul(z, k(C[5]))))),
            ),
        );
        let hz = mul(k(0.5), z);
        let one_hz = sub(k(1.0), hz);
        let c_full = add(
            one_hz,
            add(sub(sub(k(1.0), one_hz), hz), sub(mul(z, rc), mul(y0, tail))),
        );
        let c = pick(tiny, k(1.0), c_full);
        // Quadrant n mod 4: (sin, cos) = (s, c), (c, −s), (−s, −c), (−c, s).
        let one = _mm256_set1_epi64x(1);
        let swap = _mm256_sub_epi64(_mm256_setzero_si256(), _mm256_and_si256(quadrant, one));
        let flip = _mm256_castsi256_pd(_mm256_slli_epi64::<62>(_mm256_and_si256(
            quadrant,
            _mm256_add_epi64(one, one),
        )));
        let neg_s = _mm256_xor_pd(s, k(-0.0));
        let sin = _mm256_xor_pd(pick(swap, c, s), flip);
        let cos = _mm256_xor_pd(pick(swap, neg_s, c), flip);
        (to_array(sin), to_array(cos))
    }
}

/// `sin x` ([`sin_cos`]'s).
#[inline]
pub fn sin(x: f64) -> f64 {
    sin_cos(x).0
}

/// `cos x` ([`sin_cos`]'s).
#[inline]
pub fn cos(x: f64) -> f64 {
    sin_cos(x).1
}

/// `eˣ` (musl's).
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// `eˣ − 1`, exact near 0 (musl's).
#[inline]
pub fn exp_m1(x: f64) -> f64 {
    libm::expm1(x)
}

/// Natural logarithm (musl's).
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// Four-quadrant arctangent of `y / x` (musl's).
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// Arcsine (musl's).
#[inline]
pub fn asin(x: f64) -> f64 {
    libm::asin(x)
}

/// Arccosine (musl's).
#[inline]
pub fn acos(x: f64) -> f64 {
    libm::acos(x)
}

/// `√(x² + y²)` without overflow (musl's).
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}

/// Hyperbolic tangent (musl's).
#[inline]
pub fn tanh(x: f64) -> f64 {
    libm::tanh(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    /// The distance in units in the last place between two finite values.
    fn ulps(a: f64, b: f64) -> u64 {
        let key = |v: f64| {
            let i = v.to_bits() as i64;
            if i < 0 { i64::MIN - i } else { i }
        };
        key(a).abs_diff(key(b))
    }

    /// A reproducible stream of doubles in `[lo, hi)`.
    fn samples(n: usize, lo: f64, hi: f64, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                lo + (hi - lo) * ((s >> 11) as f64 / (1u64 << 53) as f64)
            })
            .collect()
    }

    /// Points within a few ulps to ~1e-4 of the multiples of π/2, where the reduction
    /// cancels most bits and its second and third rounds decide the result.
    fn near_multiples() -> Vec<f64> {
        let mut xs = Vec::new();
        for k in -64i32..=64 {
            let m = f64::from(k) * FRAC_PI_2;
            for e in [0.0, 1e-16, 3e-15, 1e-12, 1e-9, 1e-6, 3e-5, 1e-4] {
                for d in [-e, e] {
                    let x = m + d;
                    xs.extend([x, f64::from_bits(x.to_bits() + 1), x.next_down()]);
                }
            }
        }
        xs.extend([1e6 * PI, 1.6e6, -1_647_098.9, 823_549.6]);
        xs
    }

    /// musl's `sincos` bit for bit where both take the same path, within an ulp where musl
    /// takes its shortcut for π/4 < |x| ≤ 9π/4 — and the case count of those, so that a
    /// change of the shortcut's share shows.
    #[test]
    fn sin_cos_is_musls_bit_for_bit_off_its_shortcut_and_within_an_ulp_on_it() {
        let mut xs = samples(400_000, -40.0, 40.0, 1);
        xs.extend(samples(100_000, -FRAC_PI_4, FRAC_PI_4, 2));
        xs.extend(samples(50_000, -1.6e6, 1.6e6, 3));
        xs.extend(samples(50_000, -1e-6, 1e-6, 4));
        xs.extend(near_multiples());
        xs.extend([0.0, 1e-300, 5e-324, FRAC_PI_4, -FRAC_PI_4, 2.0f64.powi(-27)]);
        let (mut shortcut, mut differ) = (0, 0);
        for &x in &xs {
            let (s, c) = sin_cos(x);
            let (ws, wc) = libm::sincos(x);
            // musl's own test: the high word above π/4's and up to 9π/4's.
            let hi = (x.to_bits() >> 32) as u32 & 0x7fff_ffff;
            let on_shortcut = hi > 0x3fe9_21fb && hi <= 0x401c_463b;
            if on_shortcut {
                shortcut += 1;
                assert!(ulps(s, ws) <= 1 && ulps(c, wc) <= 1, "{x:e}: {s:e} {c:e}");
                differ += usize::from(s != ws || c != wc);
            } else {
                assert!(
                    s.to_bits() == ws.to_bits() && c.to_bits() == wc.to_bits(),
                    "{x:e}: ({s:e}, {c:e}) against musl's ({ws:e}, {wc:e})"
                );
            }
        }
        // Most shortcut inputs agree too: the shortcut is the first round musl's medium
        // path takes as well, and the rounds differ only within 2^-16 of n·π/2.
        assert!(
            shortcut > 50_000 && differ * 100 < shortcut,
            "{differ} of {shortcut}"
        );
    }

    /// sin(−x) = −sin x and cos(−x) = cos x exactly, Pythagoras to an ulp, the exact values
    /// where they are representable, NaN and infinities through musl.
    #[test]
    fn sin_cos_identities_and_special_values() {
        for &x in &samples(100_000, 0.0, 2e4, 5) {
            let (s, c) = sin_cos(x);
            let (sn, cn) = sin_cos(-x);
            assert_eq!(sn.to_bits(), (-s).to_bits(), "{x}");
            assert_eq!(cn.to_bits(), c.to_bits(), "{x}");
            assert!((s * s + c * c - 1.0).abs() <= 4.0 * f64::EPSILON, "{x}");
            assert_eq!((sin(x), cos(x)), (s, c));
        }
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        assert_eq!(sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
        assert_eq!(sin_cos(1e-300), (1e-300, 1.0));
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan());
        }
        // A huge argument goes through musl's full reduction.
        assert_eq!(sin_cos(1e22), libm::sincos(1e22));
    }

    /// Each lane is [`sin_cos`] of it, bit for bit, in and out of the reduction's range.
    #[test]
    fn lanes_are_the_scalar_function_bit_for_bit() {
        let mut xs = samples(4_000, -50.0, 50.0, 6);
        xs.extend(near_multiples());
        xs.extend([
            f64::NAN,
            1e22,
            -3e7,
            f64::INFINITY,
            -0.0,
            0.0,
            5e-324,
            1.7e6,
        ]);
        // Four lanes take the AVX2 form on a CPU with it, three the loop over the lanes.
        check_lanes::<4>(&xs, sin_cos_lanes_avx2);
        check_lanes::<3>(&xs, sin_cos_lanes_avx2);
        check_lanes::<4>(&xs, sin_cos_lanes);
    }

    /// `(sin, cos)` of lanes.
    type LanesFn<const N: usize> = fn([f64; N]) -> ([f64; N], [f64; N]);

    fn check_lanes<const N: usize>(xs: &[f64], f: LanesFn<N>) {
        let bits = |v: (f64, f64)| (v.0.to_bits(), v.1.to_bits());
        for chunk in xs.chunks(N) {
            let mut x = [0.25; N];
            x[..chunk.len()].copy_from_slice(chunk);
            let (s, c) = f(x);
            for i in 0..N {
                let want = sin_cos(x[i]);
                if want.0.is_nan() {
                    assert!(s[i].is_nan() && c[i].is_nan());
                } else {
                    assert_eq!(bits((s[i], c[i])), bits(want), "{:e}", x[i]);
                }
            }
        }
    }

    /// The wrappers are musl's functions (the crate's bits do not depend on the C library).
    #[test]
    fn the_other_functions_are_musls() {
        for &x in &samples(10_000, -30.0, 30.0, 7) {
            assert_eq!(exp(x).to_bits(), libm::exp(x).to_bits());
            assert_eq!(exp_m1(x).to_bits(), libm::expm1(x).to_bits());
            assert_eq!(tanh(x).to_bits(), libm::tanh(x).to_bits());
            assert_eq!(atan2(x, 1.3).to_bits(), libm::atan2(x, 1.3).to_bits());
            assert_eq!(hypot(x, 0.7).to_bits(), libm::hypot(x, 0.7).to_bits());
            let u = x / 30.0;
            assert_eq!(asin(u).to_bits(), libm::asin(u).to_bits());
            assert_eq!(acos(u).to_bits(), libm::acos(u).to_bits());
            assert_eq!(ln(x.abs()).to_bits(), libm::log(x.abs()).to_bits());
            // And within an ulp or two of the C library's, whichever variant it picked.
            #[allow(clippy::disallowed_methods)]
            let libc = [x.exp(), x.tanh(), x.atan2(1.3), u.asin(), u.acos()];
            for (ours, theirs) in [exp(x), tanh(x), atan2(x, 1.3), asin(u), acos(u)]
                .into_iter()
                .zip(libc)
            {
                assert!(ulps(ours, theirs) <= 2, "{x}: {ours:e} {theirs:e}");
            }
        }
    }
}
