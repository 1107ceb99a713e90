//! A prototype measured by the benchmarks, not used by the crate: the three Euler angles'
//! `(sin, cos)` of a DOB call ([`quadmanip_core::kinematics::EulerTrig::of`], three calls to
//! the C library's `sincos`) as one branch-free polynomial evaluation over four lanes, to
//! know what issue #15's "own vectorised `sin_cos`" would save before deciding to change the
//! controller's last bits for it. The reduction and kernels are fdlibm's (Cody–Waite with
//! π/2 in three parts; `__kernel_sin` / `__kernel_cos` without the reduction's tail term), so
//! it is within about an ulp of the library's, not bit for bit; [`max_ulps`] measures how far.

/// [`sin_cos4`] compiled for AVX2 (no FMA, so the same bits as the baseline build), where
/// the CPU has it.
#[allow(unsafe_code)]
#[inline]
pub fn sin_cos4_dispatch(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked above.
        return unsafe { sin_cos4_avx2(x) };
    }
    sin_cos4(x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sin_cos4_avx2(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
    sin_cos4(x)
}

/// `(sin, cos)` of each of `x`'s four lanes; for |x| < 2^19·π/2 (the reduction's range).
#[inline(always)]
pub fn sin_cos4(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
    const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
    const PIO2_1: f64 = 1.570_796_326_734_125_6; // first 33 bits of π/2
    const PIO2_2: f64 = 6.077_100_506_303_966e-11; // next 33 bits
    const PIO2_3: f64 = 2.022_266_248_711_166_5e-21; // the next 33 (the rest, ~8.5e-32, dropped)
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5·2^52: adding it rounds to an integer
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
    let mut s = [0.0; 4];
    let mut c = [0.0; 4];
    for i in 0..4 {
        let shifted = x[i] * TWO_OVER_PI + ROUND;
        let k = shifted - ROUND;
        // The integer k sits in the low mantissa bits of `shifted` (two's complement mod 4).
        let q = shifted.to_bits() & 3;
        let r = ((x[i] - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
        let z = r * r;
        let ps = S[1] + z * (S[2] + z * (S[3] + z * (S[4] + z * S[5])));
        let sin_r = r + r * z * (S[0] + z * ps);
        let pc = z * (C[0] + z * (C[1] + z * (C[2] + z * (C[3] + z * (C[4] + z * C[5])))));
        let hz = 0.5 * z;
        let w = 1.0 - hz;
        let cos_r = w + (((1.0 - w) - hz) + z * pc);
        // Quadrant k mod 4: (sin, cos) = (s, c), (c, −s), (−s, −c), (−c, s).
        // Branch-free: swap by a mask of q's bit 0, negate by flipping sign bits.
        let swap = (q & 1).wrapping_neg();
        let (sb, cb) = (sin_r.to_bits(), cos_r.to_bits());
        let sv = (sb & !swap) | (cb & swap);
        let cv = (cb & !swap) | ((sb ^ (1 << 63)) & swap);
        let flip = (q & 2) << 62;
        s[i] = f64::from_bits(sv ^ flip);
        c[i] = f64::from_bits(cv ^ flip);
    }
    (s, c)
}

/// The largest distance, in units in the last place, of [`sin_cos4_dispatch`]'s sines and cosines from
/// `f64::sin_cos`'s over `xs`, and how many of the results differ in any bit (checking that
/// the AVX2 build and the baseline one agree bit for bit).
pub fn max_ulps(xs: &[f64]) -> (u64, usize) {
    let ulps = |a: f64, b: f64| {
        let key = |v: f64| {
            let i = v.to_bits() as i64;
            if i < 0 { i64::MIN - i } else { i }
        };
        key(a).abs_diff(key(b))
    };
    let (mut worst, mut differ) = (0, 0);
    for chunk in xs.chunks_exact(4) {
        let lanes = [chunk[0], chunk[1], chunk[2], chunk[3]];
        let (s, c) = sin_cos4_dispatch(lanes);
        let bits = |v: [f64; 4]| v.map(f64::to_bits);
        let (s0, c0) = sin_cos4(lanes);
        assert!(
            bits(s) == bits(s0) && bits(c) == bits(c0),
            "the AVX2 build changed bits"
        );
        for i in 0..4 {
            let (ws, wc) = chunk[i].sin_cos();
            for (got, want) in [(s[i], ws), (c[i], wc)] {
                let d = ulps(got, want);
                worst = worst.max(d);
                differ += usize::from(d != 0);
            }
        }
    }
    (worst, differ)
}
