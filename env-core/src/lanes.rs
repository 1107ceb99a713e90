//! Number types the physics is written over: `f64` (one env) and [`Lanes<N>`] (N envs side
//! by side, structure of arrays), so that one source serves the single-env path and the
//! grouped path of the batch.
//!
//! [`Lanes<N>`] is `[f64; N]` with every operation applied lane by lane — the same IEEE
//! operation as on `f64` (Rust never contracts `a * b + c` into a fused multiply-add), so a
//! lane of a grouped computation is bit for bit the single-env computation of that env. The
//! compiler turns the lane loops into vector instructions: SSE2 pairs on baseline x86-64, AVX2
//! inside the `#[target_feature]` entry point of [`crate::dynamics::group`], chosen at run
//! time. The transcendental functions are the crate's own ([`crate::math`]): `sin_cos` one
//! branch-free pass over the lanes (four lanes in AVX2 intrinsics where the CPU has them,
//! [`crate::math::sin_cos_lanes_avx2`]), `exp` lane by lane, each lane bit for bit the scalar
//! function of it.
//!
//! Branches become masks: [`Real::select`] picks per lane, [`Mask`] combines lane predicates.

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Sub, SubAssign};

use num_traits::{One, Zero};

use crate::math;

/// A per-lane predicate: `bool` for `f64`, [`LaneMask<N>`] for [`Lanes<N>`].
pub trait Mask: Copy + Debug + PartialEq {
    /// Lane-wise and.
    fn and(self, o: Self) -> Self;
    /// Lane-wise not.
    fn not(self) -> Self;
    /// Whether any lane is set.
    fn any(self) -> bool;
    /// Whether every lane is set.
    fn all(self) -> bool;
}

impl Mask for bool {
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        self && o
    }
    #[inline(always)]
    fn not(self) -> Self {
        !self
    }
    #[inline(always)]
    fn any(self) -> bool {
        self
    }
    #[inline(always)]
    fn all(self) -> bool {
        self
    }
}

/// The real numbers of the physics, one lane or several.
pub trait Real:
    nalgebra::Scalar
    + Copy
    + Default
    + Zero
    + One
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// Per-lane predicate type.
    type Mask: Mask;
    /// Number of lanes.
    const LANES: usize;
    /// `v` in every lane.
    fn splat(v: f64) -> Self;
    /// Square root per lane.
    fn sqrt(self) -> Self;
    /// `eˣ` per lane ([`crate::math::exp`]).
    fn exp(self) -> Self;
    /// `(sin, cos)` per lane ([`crate::math::sin_cos`]).
    fn sin_cos(self) -> (Self, Self);
    /// `f64::min` per lane.
    fn min(self, o: Self) -> Self;
    /// `f64::max` per lane.
    fn max(self, o: Self) -> Self;
    /// `self < o` per lane.
    fn lt(self, o: Self) -> Self::Mask;
    /// `self > o` per lane.
    fn gt(self, o: Self) -> Self::Mask;
    /// Finite per lane.
    fn finite(self) -> Self::Mask;
    /// Per lane: `a` where `m` is set, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
}

impl Real for f64 {
    type Mask = bool;
    const LANES: usize = 1;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn exp(self) -> Self {
        math::exp(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        math::sin_cos(self)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        f64::min(self, o)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        f64::max(self, o)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m { a } else { b }
    }
}

/// `N` values of `f64`, one per env of a group (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct Lanes<const N: usize>(pub [f64; N]);

/// `N` booleans, one per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneMask<const N: usize>(pub [bool; N]);

impl<const N: usize> Mask for LaneMask<N> {
    #[inline(always)]
    fn and(self, o: Self) -> Self {
        LaneMask(std::array::from_fn(|i| self.0[i] & o.0[i]))
    }
    #[inline(always)]
    fn not(self) -> Self {
        LaneMask(self.0.map(|b| !b))
    }
    #[inline(always)]
    fn any(self) -> bool {
        self.0.iter().any(|b| *b)
    }
    #[inline(always)]
    fn all(self) -> bool {
        self.0.iter().all(|b| *b)
    }
}

impl<const N: usize> Lanes<N> {
    /// Lane `i`.
    #[inline(always)]
    pub fn lane(self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Lanes(self.0.map(f))
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Lanes(std::array::from_fn(|i| f(self.0[i], o.0[i])))
    }
    #[inline(always)]
    fn test(self, o: Self, f: impl Fn(f64, f64) -> bool) -> LaneMask<N> {
        LaneMask(std::array::from_fn(|i| f(self.0[i], o.0[i])))
    }
}

impl<const N: usize> Default for Lanes<N> {
    fn default() -> Self {
        Lanes([0.0; N])
    }
}

macro_rules! lane_op {
    ($tr:ident, $f:ident, $atr:ident, $af:ident, $op:tt) => {
        impl<const N: usize> $tr for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl<const N: usize> $atr for Lanes<N> {
            #[inline(always)]
            fn $af(&mut self, o: Self) {
                *self = self.zip(o, |a, b| a $op b);
            }
        }
    };
}
lane_op!(Add, add, AddAssign, add_assign, +);
lane_op!(Sub, sub, SubAssign, sub_assign, -);
lane_op!(Mul, mul, MulAssign, mul_assign, *);
lane_op!(Div, div, DivAssign, div_assign, /);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

impl<const N: usize> Zero for Lanes<N> {
    #[inline(always)]
    fn zero() -> Self {
        Lanes([0.0; N])
    }
    #[inline(always)]
    fn is_zero(&self) -> bool {
        self.0.iter().all(|v| *v == 0.0)
    }
}

impl<const N: usize> One for Lanes<N> {
    #[inline(always)]
    fn one() -> Self {
        Lanes([1.0; N])
    }
}

impl<const N: usize> Real for Lanes<N> {
    type Mask = LaneMask<N>;
    const LANES: usize = N;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Lanes([v; N])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    #[inline(always)]
    fn exp(self) -> Self {
        self.map(math::exp)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        // The group RK4 is compiled for AVX2 where the CPU has it.
        let (s, c) = math::sin_cos_lanes_avx2(self.0);
        (Lanes(s), Lanes(c))
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        self.zip(o, f64::min)
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        self.zip(o, f64::max)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> LaneMask<N> {
        self.test(o, |a, b| a < b)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> LaneMask<N> {
        self.test(o, |a, b| a > b)
    }
    #[inline(always)]
    fn finite(self) -> LaneMask<N> {
        LaneMask(self.0.map(f64::is_finite))
    }
    #[inline(always)]
    fn select(m: LaneMask<N>, a: Self, b: Self) -> Self {
        Lanes(std::array::from_fn(
            |i| if m.0[i] { a.0[i] } else { b.0[i] },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every lane operation is the `f64` operation, bit for bit, including signed zeros,
    /// subnormals, infinities and the NaN handling of `min`/`max`.
    #[test]
    fn lanes_agree_with_f64_bit_for_bit() {
        let xs = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e-310,
            -3.7e300,
            f64::INFINITY,
            f64::NAN,
            0.1,
            7.25,
            -1e-3,
            f64::NEG_INFINITY,
        ];
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        for w in xs.windows(4) {
            let a = Lanes::<4>([w[0], w[1], w[2], w[3]]);
            let b = Lanes::<4>([w[3], w[0], w[2], w[1]]);
            type Op = fn(f64, f64) -> f64;
            let ops: [(Lanes<4>, Op); 6] = [
                (a + b, |x, y| x + y),
                (a - b, |x, y| x - y),
                (a * b, |x, y| x * y),
                (a / b, |x, y| x / y),
                (Real::min(a, b), f64::min),
                (Real::max(a, b), f64::max),
            ];
            for (k, (got, f)) in ops.iter().enumerate() {
                for i in 0..4 {
                    assert!(same(got.0[i], f(a.0[i], b.0[i])), "op {k} lane {i}");
                }
            }
            let (s, c) = Real::sin_cos(a);
            let m = Real::lt(a, b);
            let pick = Lanes::select(m, a, b);
            for i in 0..4 {
                assert!(same(s.0[i], math::sin(a.0[i])) && same(c.0[i], math::cos(a.0[i])));
                assert!(same(Real::sqrt(a).0[i], a.0[i].sqrt()));
                assert!(same(Real::exp(a).0[i], math::exp(a.0[i])));
                assert!(same((-a).0[i], -a.0[i]));
                assert_eq!(m.0[i], a.0[i] < b.0[i]);
                assert!(same(
                    pick.0[i],
                    if a.0[i] < b.0[i] { a.0[i] } else { b.0[i] }
                ));
                assert_eq!(Real::finite(a).0[i], a.0[i].is_finite());
            }
        }
    }

    #[test]
    fn masks_combine_per_lane() {
        let a = LaneMask([true, false, true, false]);
        let b = LaneMask([true, true, false, false]);
        assert_eq!(a.and(b), LaneMask([true, false, false, false]));
        assert_eq!(a.not(), LaneMask([false, true, false, true]));
        assert!(a.any() && !a.all() && LaneMask([true; 4]).all() && !LaneMask([false; 4]).any());
    }
}
