//! Forward-mode automatic differentiation: a number with its gradient in `N` directions, so
//! the calibration Jacobian is exact (no finite differences) and written once with the model.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The arithmetic the calibration model is written in: `f64` for values, [`Dual`] for values
/// with their gradient.
pub(crate) trait Scalar:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// A constant.
    fn c(x: f64) -> Self;
    /// The value.
    fn v(self) -> f64;
    fn sqrt(self) -> Self;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    /// `atan2(self, x)`.
    fn atan2(self, x: Self) -> Self;
    /// `self * k` for a constant `k`.
    fn scale(self, k: f64) -> Self;
}

impl Scalar for f64 {
    fn c(x: f64) -> Self {
        x
    }
    fn v(self) -> f64 {
        self
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
    fn atan2(self, x: Self) -> Self {
        f64::atan2(self, x)
    }
    fn scale(self, k: f64) -> Self {
        self * k
    }
}

/// A value and its partial derivatives with respect to `N` parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Dual<const N: usize> {
    pub v: f64,
    pub d: [f64; N],
}

impl<const N: usize> Dual<N> {
    /// Parameter `k` of the gradient, at value `v`.
    pub fn var(v: f64, k: usize) -> Self {
        let mut d = [0.0; N];
        d[k] = 1.0;
        Dual { v, d }
    }

    /// `f(v)` with derivative `f'(v) = df`: the chain rule.
    #[inline(always)]
    fn chain(self, v: f64, df: f64) -> Self {
        Dual { v, d: self.d.map(|x| x * df) }
    }
}

impl<const N: usize> Add for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Dual { v: self.v + o.v, d: std::array::from_fn(|k| self.d[k] + o.d[k]) }
    }
}

impl<const N: usize> Sub for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Dual { v: self.v - o.v, d: std::array::from_fn(|k| self.d[k] - o.d[k]) }
    }
}

impl<const N: usize> Mul for Dual<N> {
    type Output = Self;
    #[inline(always)]
    #[allow(clippy::suspicious_arithmetic_impl)] // the product rule
    fn mul(self, o: Self) -> Self {
        Dual { v: self.v * o.v, d: std::array::from_fn(|k| self.d[k] * o.v + self.v * o.d[k]) }
    }
}

impl<const N: usize> Div for Dual<N> {
    type Output = Self;
    #[inline(always)]
    #[allow(clippy::suspicious_arithmetic_impl)] // the quotient rule
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        let v = self.v * inv;
        Dual { v, d: std::array::from_fn(|k| (self.d[k] - v * o.d[k]) * inv) }
    }
}

impl<const N: usize> Neg for Dual<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Dual { v: -self.v, d: self.d.map(|x| -x) }
    }
}

impl<const N: usize> Scalar for Dual<N> {
    fn c(x: f64) -> Self {
        Dual { v: x, d: [0.0; N] }
    }
    fn v(self) -> f64 {
        self.v
    }
    fn sqrt(self) -> Self {
        let s = self.v.sqrt();
        self.chain(s, 0.5 / s)
    }
    fn sin(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(s, c)
    }
    fn cos(self) -> Self {
        let (s, c) = self.v.sin_cos();
        self.chain(c, -s)
    }
    fn atan2(self, x: Self) -> Self {
        let r2 = x.v * x.v + self.v * self.v;
        let (a, b) = (x.v / r2, -self.v / r2);
        Dual { v: self.v.atan2(x.v), d: std::array::from_fn(|k| a * self.d[k] + b * x.d[k]) }
    }
    fn scale(self, k: f64) -> Self {
        Dual { v: self.v * k, d: self.d.map(|x| x * k) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every operation's derivative against a central difference.
    #[test]
    fn dual_derivatives_match_central_differences() {
        fn f<S: Scalar>(x: S, y: S) -> S {
            let a = (x * y + S::c(2.0)).sqrt() / (x - y.sin());
            a.atan2(x.cos() + y.scale(0.3)) - (-a)
        }
        let (x0, y0) = (1.3, -0.4);
        let d = f(Dual::<2>::var(x0, 0), Dual::<2>::var(y0, 1));
        assert_eq!(d.v, f(x0, y0));
        let h = 1e-6;
        let dx = (f(x0 + h, y0) - f(x0 - h, y0)) / (2.0 * h);
        let dy = (f(x0, y0 + h) - f(x0, y0 - h)) / (2.0 * h);
        assert!((d.d[0] - dx).abs() < 1e-8, "{} vs {dx}", d.d[0]);
        assert!((d.d[1] - dy).abs() < 1e-8, "{} vs {dy}", d.d[1]);
    }
}
