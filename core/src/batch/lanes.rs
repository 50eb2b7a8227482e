//! The number type the kernels are generic over: `f64` for one pose, [`Lane<S>`] for one SIMD
//! register of poses (8 with AVX-512, 4 with AVX2, 1 on the scalar instruction set).
//!
//! [`Lane`] wraps a [`pulp`] vector together with its instruction-set token `S` (a zero-sized
//! proof that the instructions exist), so the same kernel source is compiled once per
//! instruction set and picked at run time by [`pulp::Arch::dispatch`], without `unsafe`.
//! Constants are made from a value of the lane type ([`Real::k`]) because a token cannot be
//! conjured out of nothing. IEEE `+ - * /` and `sqrt` are correctly rounded per lane,
//! `floor`/`ceil` exact, and a multiply-add is fused only where a kernel writes
//! [`Real::mul_add`], which is fused on every lane type (the hardware's FMA, or a correctly
//! rounded emulation where there is none), so a kernel on `Lane<S>` gives bit for bit the
//! results of the same kernel on `f64`, lane by lane. (A kernel that uses `mul_add` runs its
//! per-pose `f64` path inside a dispatch too, so that the FMA is an instruction, not a call.)

use pulp::Simd;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// The most `f64` lanes of a register (AVX-512's 8): the size of the arrays that
/// [`Real::to_lanes`] and [`Real::load_lanes`] take.
pub const MAX_LANES: usize = 8;

/// A real number type of one or more lanes.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// Per-lane booleans.
    type Mask: Copy + BitAnd<Output = Self::Mask> + BitOr<Output = Self::Mask> + Not<Output = Self::Mask>;
    /// Per-lane status words.
    type Bits: Copy + BitOr<Output = Self::Bits>;
    /// The constant `x` in every lane (of the same instruction set as `self`).
    fn k(self, x: f64) -> Self;
    /// All lanes true.
    fn true_mask(self) -> Self::Mask;
    /// No flag in any lane.
    fn zero_bits(self) -> Self::Bits;
    /// `self * a + b` with one rounding.
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Minimum: `o` where `o < self` or `self` is NaN, else `self`.
    fn min(self, o: Self) -> Self;
    /// Maximum: `o` where `o > self` or `self` is NaN, else `self`.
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
    /// Whether any lane of `m` is true.
    fn any(m: Self::Mask) -> bool;
    /// `bit` in the lanes where `m`, else 0.
    fn bits_if(m: Self::Mask, bit: u32) -> Self::Bits;
    /// `a` where `m`, else `b`.
    fn select_bits(m: Self::Mask, a: Self::Bits, b: Self::Bits) -> Self::Bits;
    /// The lanes written to the front of `out`; returns how many there are.
    fn to_lanes(self, out: &mut [f64; MAX_LANES]) -> usize;
    /// Lanes from the front of `x`, of the same instruction set as `self`.
    fn load_lanes(self, x: &[f64; MAX_LANES]) -> Self;
}

impl Real for f64 {
    type Mask = bool;
    type Bits = u32;
    #[inline(always)]
    fn k(self, x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn true_mask(self) -> bool {
        true
    }
    #[inline(always)]
    fn zero_bits(self) -> u32 {
        0
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        f64::mul_add(self, a, b)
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
        // Spelled out (not `f64::min`) so that signed zeros resolve as in the lanes.
        if o < self || self.is_nan() { o } else { self }
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        if o > self || self.is_nan() { o } else { self }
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
    fn any(m: bool) -> bool {
        m
    }
    #[inline(always)]
    fn bits_if(m: bool, bit: u32) -> u32 {
        bit * m as u32
    }
    #[inline(always)]
    fn select_bits(m: bool, a: u32, b: u32) -> u32 {
        if m { a } else { b }
    }
    #[inline(always)]
    fn to_lanes(self, out: &mut [f64; MAX_LANES]) -> usize {
        out[0] = self;
        1
    }
    #[inline(always)]
    fn load_lanes(self, x: &[f64; MAX_LANES]) -> Self {
        x[0]
    }
}

/// `v` where `m` holds and `v` is a number, else the quiet NaN `f64::NAN`: how every kernel
/// writes its outputs. The sign and payload of a NaN that arithmetic produces are unspecified
/// (the x86 default NaN has its sign bit set, a NaN that the compiler folds has not, and which
/// of the two a build gives changes with inlining), so a NaN output is always this one, and the
/// batch and per-pose paths agree bit for bit in every build.
#[inline(always)]
pub(crate) fn kept<T: Real>(m: T::Mask, v: T) -> T {
    T::select(m & !v.is_nan(), v, v.k(f64::NAN))
}

/// Runs `f` inside a [`pulp::Arch::dispatch`], so that the [`f64::mul_add`]s it inlines are
/// FMA instructions rather than calls into libm. The per-pose entry points run their `f64`
/// kernel through it: same instructions, and so the same bits, as the batch.
#[inline(always)]
pub(crate) fn fused<R>(f: impl FnOnce() -> R) -> R {
    struct Fused<F>(F);
    impl<R, F: FnOnce() -> R> pulp::WithSimd for Fused<F> {
        type Output = R;
        #[inline(always)]
        fn with_simd<S: Simd>(self, _: S) -> R {
            (self.0)()
        }
    }
    pulp::Arch::new().dispatch(Fused(f))
}

/// One SIMD register of `f64` lanes on the instruction set `S`.
#[derive(Clone, Copy, Debug)]
pub struct Lane<S: Simd>(pub S, pub S::f64s);

/// Lane masks on the instruction set `S`.
#[derive(Clone, Copy, Debug)]
pub struct LaneMask<S: Simd>(pub S, pub S::m64s);

/// Per-lane status words, carried as the raw bits of `f64` lanes (small integers as bit
/// patterns: they are only or-ed, selected and stored, never computed with).
#[derive(Clone, Copy, Debug)]
pub struct LaneBits<S: Simd>(pub S, pub S::f64s);

impl<S: Simd> Lane<S> {
    /// Lanes per register.
    pub const WIDTH: usize = core::mem::size_of::<S::f64s>() / 8;

    /// Loads `WIDTH` values from the front of `x`.
    #[inline(always)]
    pub fn load(simd: S, x: &[f64]) -> Self {
        // A whole register is one plain load; pulp's partial load is a masked one behind a
        // jump table, and a masked store cannot forward to a later load.
        if x.len() >= Self::WIDTH {
            Lane(simd, pulp::bytemuck::pod_read_unaligned(pulp::bytemuck::cast_slice(&x[..Self::WIDTH])))
        } else {
            Lane(simd, simd.partial_load_f64s(x))
        }
    }

    /// Stores the lanes to the front of `x`.
    #[inline(always)]
    pub fn store(self, x: &mut [f64]) {
        if x.len() >= Self::WIDTH {
            pulp::bytemuck::cast_slice_mut(&mut x[..Self::WIDTH]).copy_from_slice(pulp::bytemuck::bytes_of(&self.1));
        } else {
            self.0.partial_store_f64s(x, self.1)
        }
    }
}

impl<S: Simd> LaneBits<S> {
    /// Stores the status words of the lanes to the front of `out`.
    #[inline(always)]
    pub fn store(self, out: &mut [u32]) {
        let mut tmp = [0.0f64; 16];
        let w = Lane::<S>::WIDTH;
        Lane(self.0, self.1).store(&mut tmp[..w]);
        for (o, t) in out.iter_mut().zip(&tmp[..w]) {
            *o = t.to_bits() as u32;
        }
    }

    /// Status words from per-lane `u32`s.
    #[inline(always)]
    pub fn load(simd: S, bits: &[u32]) -> Self {
        let mut tmp = [0.0f64; 16];
        for (t, b) in tmp.iter_mut().zip(bits) {
            *t = f64::from_bits(*b as u64);
        }
        LaneBits(simd, Lane::load(simd, &tmp[..Lane::<S>::WIDTH]).1)
    }
}

macro_rules! lane_binop {
    ($tr:ident, $f:ident, $op:ident) => {
        impl<S: Simd> $tr for Lane<S> {
            type Output = Lane<S>;
            #[inline(always)]
            fn $f(self, o: Lane<S>) -> Lane<S> {
                Lane(self.0, self.0.$op(self.1, o.1))
            }
        }
    };
}
lane_binop!(Add, add, add_f64s);
lane_binop!(Sub, sub, sub_f64s);
lane_binop!(Mul, mul, mul_f64s);
lane_binop!(Div, div, div_f64s);

impl<S: Simd> Neg for Lane<S> {
    type Output = Lane<S>;
    #[inline(always)]
    fn neg(self) -> Lane<S> {
        Lane(self.0, self.0.neg_f64s(self.1))
    }
}

impl<S: Simd> BitAnd for LaneMask<S> {
    type Output = LaneMask<S>;
    #[inline(always)]
    fn bitand(self, o: Self) -> Self {
        LaneMask(self.0, self.0.and_m64s(self.1, o.1))
    }
}

impl<S: Simd> BitOr for LaneMask<S> {
    type Output = LaneMask<S>;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        LaneMask(self.0, self.0.or_m64s(self.1, o.1))
    }
}

impl<S: Simd> Not for LaneMask<S> {
    type Output = LaneMask<S>;
    #[inline(always)]
    fn not(self) -> Self {
        LaneMask(self.0, self.0.not_m64s(self.1))
    }
}

impl<S: Simd> BitOr for LaneBits<S> {
    type Output = LaneBits<S>;
    #[inline(always)]
    fn bitor(self, o: Self) -> Self {
        LaneBits(self.0, self.0.or_f64s(self.1, o.1))
    }
}

/// 2⁵²: for `|x| < 2⁵²`, `(|x| + 2⁵²) - 2⁵²` is `|x|` rounded to an integer.
const TWO52: f64 = 4_503_599_627_370_496.0;

impl<S: Simd> Lane<S> {
    /// Rounds to an integer (ties to even), exact; `|x| ≥ 2⁵²` and NaN pass through.
    #[inline(always)]
    fn round_int(self) -> Self {
        let s = self.0;
        let ax = s.abs_f64s(self.1);
        let t = s.splat_f64s(TWO52);
        let r = s.sub_f64s(s.add_f64s(ax, t), t);
        let small = s.less_than_f64s(ax, t);
        let r = s.select_f64s(small, r, ax);
        let sign = s.and_f64s(self.1, s.splat_f64s(-0.0));
        Lane(s, s.or_f64s(r, sign))
    }
}

impl<S: Simd> Real for Lane<S> {
    type Mask = LaneMask<S>;
    type Bits = LaneBits<S>;
    #[inline(always)]
    fn k(self, x: f64) -> Self {
        Lane(self.0, self.0.splat_f64s(x))
    }
    #[inline(always)]
    fn true_mask(self) -> Self::Mask {
        let s = self.0;
        LaneMask(s, s.equal_f64s(s.splat_f64s(0.0), s.splat_f64s(0.0)))
    }
    #[inline(always)]
    fn zero_bits(self) -> Self::Bits {
        LaneBits(self.0, self.0.splat_f64s(0.0))
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        Lane(self.0, self.0.mul_add_f64s(self.1, a.1, b.1))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Lane(self.0, self.0.sqrt_f64s(self.1))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Lane(self.0, self.0.abs_f64s(self.1))
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        // f64::min: the smaller, or the non-NaN operand.
        let s = self.0;
        let take_o = s.or_m64s(s.less_than_f64s(o.1, self.1), s.not_m64s(s.equal_f64s(self.1, self.1)));
        Lane(s, s.select_f64s(take_o, o.1, self.1))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        let s = self.0;
        let take_o = s.or_m64s(s.greater_than_f64s(o.1, self.1), s.not_m64s(s.equal_f64s(self.1, self.1)));
        Lane(s, s.select_f64s(take_o, o.1, self.1))
    }
    #[inline(always)]
    fn floor(self) -> Self {
        let s = self.0;
        let r = self.round_int();
        let over = s.greater_than_f64s(r.1, self.1);
        Lane(s, s.select_f64s(over, s.sub_f64s(r.1, s.splat_f64s(1.0)), r.1))
    }
    #[inline(always)]
    fn ceil(self) -> Self {
        let s = self.0;
        let r = self.round_int();
        let under = s.less_than_f64s(r.1, self.1);
        Lane(s, s.select_f64s(under, s.add_f64s(r.1, s.splat_f64s(1.0)), r.1))
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self::Mask {
        LaneMask(self.0, self.0.less_than_f64s(self.1, o.1))
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self::Mask {
        LaneMask(self.0, self.0.less_than_or_equal_f64s(self.1, o.1))
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self::Mask {
        LaneMask(self.0, self.0.greater_than_f64s(self.1, o.1))
    }
    #[inline(always)]
    fn ge(self, o: Self) -> Self::Mask {
        LaneMask(self.0, self.0.greater_than_or_equal_f64s(self.1, o.1))
    }
    #[inline(always)]
    fn is_nan(self) -> Self::Mask {
        LaneMask(self.0, self.0.not_m64s(self.0.equal_f64s(self.1, self.1)))
    }
    #[inline(always)]
    fn is_finite(self) -> Self::Mask {
        let s = self.0;
        LaneMask(s, s.less_than_or_equal_f64s(s.abs_f64s(self.1), s.splat_f64s(f64::MAX)))
    }
    #[inline(always)]
    fn select(m: Self::Mask, a: Self, b: Self) -> Self {
        Lane(a.0, a.0.select_f64s(m.1, a.1, b.1))
    }
    #[inline(always)]
    fn any(m: Self::Mask) -> bool {
        m.0.first_true_m64s(m.1) < Lane::<S>::WIDTH
    }
    #[inline(always)]
    fn bits_if(m: Self::Mask, bit: u32) -> Self::Bits {
        let s = m.0;
        LaneBits(s, s.select_f64s(m.1, s.splat_f64s(f64::from_bits(bit as u64)), s.splat_f64s(0.0)))
    }
    #[inline(always)]
    fn select_bits(m: Self::Mask, a: Self::Bits, b: Self::Bits) -> Self::Bits {
        LaneBits(a.0, a.0.select_f64s(m.1, a.1, b.1))
    }
    #[inline(always)]
    fn to_lanes(self, out: &mut [f64; MAX_LANES]) -> usize {
        const { assert!(Self::WIDTH <= MAX_LANES) };
        self.store(&mut out[..Self::WIDTH]);
        Self::WIDTH
    }
    #[inline(always)]
    fn load_lanes(self, x: &[f64; MAX_LANES]) -> Self {
        Lane::load(self.0, &x[..Self::WIDTH])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_floor_ceil_min_max_match_f64_on_every_instruction_set() {
        let xs = [-2.5, -1.0, -0.5, -0.0, 0.0, 0.3, 0.5, 1.5, 2.0, 1e17, -1e300, f64::NAN, f64::INFINITY, -7.0000001];
        struct Check<'a>(&'a [f64]);
        impl pulp::WithSimd for Check<'_> {
            type Output = ();
            #[inline(always)]
            fn with_simd<S: Simd>(self, simd: S) {
                let w = Lane::<S>::WIDTH;
                for chunk in self.0.windows(w) {
                    let a = Lane::load(simd, chunk);
                    let b = Lane::load(simd, &chunk.iter().rev().copied().collect::<Vec<_>>());
                    let mut out = [0.0; 16];
                    let rev: Vec<f64> = chunk.iter().rev().copied().collect();
                    for (f, g) in [
                        (a.floor(), chunk.iter().map(|x| x.floor()).collect::<Vec<_>>()),
                        (a.ceil(), chunk.iter().map(|x| x.ceil()).collect()),
                        (a.min(b), chunk.iter().zip(&rev).map(|(x, y)| Real::min(*x, *y)).collect()),
                        (a.max(b), chunk.iter().zip(&rev).map(|(x, y)| Real::max(*x, *y)).collect()),
                    ] {
                        f.store(&mut out[..w]);
                        for (o, e) in out[..w].iter().zip(&g) {
                            assert!(o.to_bits() == e.to_bits() || (o.is_nan() && e.is_nan()), "{o} vs {e}");
                        }
                    }
                }
            }
        }
        pulp::Arch::new().dispatch(Check(&xs));
        pulp::WithSimd::with_simd(Check(&xs), pulp::Scalar::new());
    }
}
