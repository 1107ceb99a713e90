//! Deterministic random numbers: xoshiro256++ seeded by SplitMix64, and standard normals by
//! the polar Box–Muller method. Streams are derived from `(seed, stream)` so that every env
//! of a batch, and the measurement noise of a run, is reproducible bit for bit on any machine
//! and thread count.

use crate::math;

/// xoshiro256++ generator (Blackman & Vigna).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Rng {
    s: [u64; 4],
    spare_normal: Option<u64>,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    fmix64(*state)
}

/// The SplitMix64 finaliser: a bijection of `u64` with `fmix64(0) = 0`.
fn fmix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// Generator for `(seed, stream)`; distinct streams are independent for practical use.
    /// The same as [`Rng::derive`] in domain 0.
    pub fn new(seed: u64, stream: u64) -> Self {
        Self::derive(seed, stream, 0)
    }

    /// Generator for `(seed, stream)` in `domain`. Generators of different domains never
    /// start from the same state, whatever seeds and streams are chosen: the first state word
    /// determines the SplitMix64 input `sm` (each word is a bijection of it), hence the other
    /// three words too, and the last word carries `fmix(domain)`, which is distinct for
    /// distinct domains (and 0 for domain 0, so domain 0 is [`Rng::new`] bit for bit). The
    /// environments draw training and evaluation episodes from different domains
    /// (`SeedStream`), so that no evaluation episode can be a training episode.
    pub fn derive(seed: u64, stream: u64, domain: u64) -> Self {
        let mut st = stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut sm = seed ^ splitmix64(&mut st);
        let s = [
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm),
            splitmix64(&mut sm) ^ fmix64(domain),
        ];
        Self {
            s,
            spare_normal: None,
        }
    }

    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1).
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    #[inline]
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal N(0, 1).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        if let Some(bits) = self.spare_normal.take() {
            return f64::from_bits(bits);
        }
        loop {
            let u = 2.0 * self.uniform() - 1.0;
            let v = 2.0 * self.uniform() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let m = (-2.0 * math::ln(s) / s).sqrt();
                self.spare_normal = Some((v * m).to_bits());
                return u * m;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..4).map(|_| Rng::new(7, 0).next_u64()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]));
        assert_ne!(Rng::new(7, 0).next_u64(), Rng::new(7, 1).next_u64());
        assert_ne!(Rng::new(7, 0).next_u64(), Rng::new(8, 0).next_u64());
    }

    #[test]
    fn domain_zero_is_new() {
        for (seed, stream) in [(0, 0), (7, 3), (u64::MAX, 12345)] {
            assert_eq!(Rng::new(seed, stream), Rng::derive(seed, stream, 0));
        }
    }

    /// Two (seed, stream) pairs of one domain can share a generator: `sm = seed ^ f(stream)`
    /// collides for `seed2 = seed1 ^ f(stream1) ^ f(stream2)`. Across domains they cannot.
    #[test]
    fn domains_never_share_a_start_state() {
        let f = |stream: u64| {
            let mut st = stream.wrapping_mul(0xD1B5_4A32_D192_ED03);
            splitmix64(&mut st)
        };
        let mut r = Rng::new(99, 1);
        for _ in 0..2000 {
            let (s1, t1, t2) = (r.next_u64(), r.next_u64() % 4096, r.next_u64() % 4096);
            let s2 = s1 ^ f(t1) ^ f(t2);
            // The constructed collision within one domain...
            assert_eq!(Rng::derive(s1, t1, 0).s, Rng::derive(s2, t2, 0).s);
            assert_eq!(Rng::derive(s1, t1, 2).s, Rng::derive(s2, t2, 2).s);
            // ...never crosses domains.
            for (a, b) in [(0, 2), (0, 1), (1, 3), (2, 3), (0, 3), (1, 2)] {
                assert_ne!(Rng::derive(s1, t1, a).s, Rng::derive(s2, t2, b).s);
            }
        }
    }

    #[test]
    fn normal_moments() {
        let mut r = Rng::new(1, 2);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }
}
