//! The number type the kernels are generic over: `f64` for one pose, [`F8`] for eight.
//!
//! [`F8`] is eight `f64` lanes whose every operation is an element-wise loop over a fixed
//! array; compiled inside a [`pulp`] dispatch with AVX-512 (or AVX2) enabled, each becomes one
//! (or two) vector instructions. IEEE arithmetic, `sqrt`, `floor` and `ceil` are exact per
//! element, and Rust never fuses multiply-adds on its own, so a kernel run on `F8` gives bit
//! for bit the results of the same kernel run on `f64` eight times.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// Lanes processed together by the batch kernels.
pub const LANES: usize = 8;

/// A real number type of one or more lanes.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// Per-lane booleans.
    type Mask: Copy + BitAnd<Output = Self::Mask> + BitOr<Output = Self::Mask> + Not<Output = Self::Mask>;
    /// Per-lane status words.
    type Bits: Copy + BitOr<Output = Self::Bits>;
    /// Every lane `x`.
    fn splat(x: f64) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Minimum (the other operand where one is NaN, as `f64::min`).
    fn min(self, o: Self) -> Self;
    /// Maximum (as `f64::max`).
    fn max(self, o: Self) -> Self;
    /// Floor.
    fn floor(self) -> Self;
    /// Ceiling.
    fn ceil(self) -> Self;
    /// `self < o`.
    fn lt(self, o: Self) -> Self::Mask;
    /// `self <= o`.
    fn le(self, o: Self) -> Self::Mask;
    /// `self > o`.
    fn gt(self, o: Self) -> Self::Mask;
    /// `self >= o`.
    fn ge(self, o: Self) -> Self::Mask;
    /// NaN lanes.
    fn is_nan(self) -> Self::Mask;
    /// Finite lanes.
    fn is_finite(self) -> Self::Mask;
    /// `a` where `m`, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// All lanes true.
    fn all_true() -> Self::Mask;
    /// No flag in any lane.
    fn no_bits() -> Self::Bits;
    /// `bit` in the lanes where `m`, else 0.
    fn bits_if(m: Self::Mask, bit: u32) -> Self::Bits;
    /// `a` where `m`, else `b`.
    fn select_bits(m: Self::Mask, a: Self::Bits, b: Self::Bits) -> Self::Bits;
}

impl Real for f64 {
    type Mask = bool;
    type Bits = u32;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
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
    fn floor(self) -> Self {
        f64::floor(self)
    }
    #[inline(always)]
    fn ceil(self) -> Self {
        f64::ceil(self)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn is_nan(self) -> bool {
        f64::is_nan(self)
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m { a } else { b }
    }
    #[inline(always)]
    fn all_true() -> bool {
        true
    }
    #[inline(always)]
    fn no_bits() -> u32 {
        0
    }
    #[inline(always)]
    fn bits_if(m: bool, bit: u32) -> u32 {
        bit * m as u32
    }
    #[inline(always)]
    fn select_bits(m: bool, a: u32, b: u32) -> u32 {
        if m { a } else { b }
    }
}

/// Eight `f64` lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct F8(pub [f64; LANES]);

/// Eight lane masks (`[bool; 8]` maps onto AVX-512 mask registers; measured faster here
/// than all-ones `u64` lanes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct M8(pub [bool; LANES]);

/// Eight status words.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(32))]
pub struct B8(pub [u32; LANES]);

macro_rules! lanewise {
    ($t:ident, $tr:ident, $f:ident, $op:tt) => {
        impl $tr for $t {
            type Output = $t;
            #[inline(always)]
            fn $f(self, o: $t) -> $t {
                $t(std::array::from_fn(|i| self.0[i] $op o.0[i]))
            }
        }
    };
}
lanewise!(F8, Add, add, +);
lanewise!(F8, Sub, sub, -);
lanewise!(F8, Mul, mul, *);
lanewise!(F8, Div, div, /);
lanewise!(M8, BitAnd, bitand, &);
lanewise!(M8, BitOr, bitor, |);
lanewise!(B8, BitOr, bitor, |);

impl Neg for F8 {
    type Output = F8;
    #[inline(always)]
    fn neg(self) -> F8 {
        F8(self.0.map(|x| -x))
    }
}

impl Not for M8 {
    type Output = M8;
    #[inline(always)]
    fn not(self) -> M8 {
        M8(self.0.map(|x| !x))
    }
}

#[inline(always)]
fn mask(b: bool) -> bool {
    b
}

impl Real for F8 {
    type Mask = M8;
    type Bits = B8;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        F8([x; LANES])
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        F8(self.0.map(f64::sqrt))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        F8(self.0.map(f64::abs))
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        F8(std::array::from_fn(|i| self.0[i].min(o.0[i])))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        F8(std::array::from_fn(|i| self.0[i].max(o.0[i])))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        F8(self.0.map(f64::floor))
    }
    #[inline(always)]
    fn ceil(self) -> Self {
        F8(self.0.map(f64::ceil))
    }
    #[inline(always)]
    fn lt(self, o: Self) -> M8 {
        M8(std::array::from_fn(|i| mask(self.0[i] < o.0[i])))
    }
    #[inline(always)]
    fn le(self, o: Self) -> M8 {
        M8(std::array::from_fn(|i| mask(self.0[i] <= o.0[i])))
    }
    #[inline(always)]
    fn gt(self, o: Self) -> M8 {
        M8(std::array::from_fn(|i| mask(self.0[i] > o.0[i])))
    }
    #[inline(always)]
    fn ge(self, o: Self) -> M8 {
        M8(std::array::from_fn(|i| mask(self.0[i] >= o.0[i])))
    }
    #[inline(always)]
    fn is_nan(self) -> M8 {
        M8(self.0.map(|x| mask(x.is_nan())))
    }
    #[inline(always)]
    fn is_finite(self) -> M8 {
        M8(self.0.map(|x| mask(x.is_finite())))
    }
    #[inline(always)]
    fn select(m: M8, a: Self, b: Self) -> Self {
        F8(std::array::from_fn(|i| if m.0[i] { a.0[i] } else { b.0[i] }))
    }
    #[inline(always)]
    fn all_true() -> M8 {
        M8([true; LANES])
    }
    #[inline(always)]
    fn no_bits() -> B8 {
        B8([0; LANES])
    }
    #[inline(always)]
    fn bits_if(m: M8, bit: u32) -> B8 {
        B8(std::array::from_fn(|i| if m.0[i] { bit } else { 0 }))
    }
    #[inline(always)]
    fn select_bits(m: M8, a: B8, b: B8) -> B8 {
        B8(std::array::from_fn(|i| if m.0[i] { a.0[i] } else { b.0[i] }))
    }
}
