//! The free parameters of the geometry (model.md §2) and why a set of them is refused.

use std::f64::consts::PI;
use std::fmt;

/// The free parameters of the geometry (model.md §2), in radians and millimetres.
#[derive(Clone, Debug, PartialEq)]
pub struct GeometryParams {
    /// Base circle radius `L`.
    pub l_base: f64,
    /// Height `h` of the home `p` above the base plane.
    pub h: f64,
    /// Base azimuths `η_i1` of `q_i`.
    pub eta1: [f64; 3],
    /// Platform azimuths `η_i2` of `v_i'`.
    pub eta2: [f64; 3],
    /// Angle `α1` between limb axis `u_i` and R1 axis `w_i`.
    pub alpha1: f64,
    /// Angle `α2` between R1 axis `w_i` and R2 axis `v_i`.
    pub alpha2: f64,
    /// Polar angle `β2` of `v_i'` from the platform `z'` axis.
    pub beta2: f64,
    /// Lower stroke limit of each prismatic input (relative to `l_i0`).
    pub l_min: f64,
    /// Upper stroke limit.
    pub l_max: f64,
    /// Lower limit of each rotary input (relative to home).
    pub phi_min: f64,
    /// Upper limit of each rotary input.
    pub phi_max: f64,
    /// R1 joint angle open interval, lower end.
    pub theta1_min: f64,
    /// R1 joint angle open interval, upper end.
    pub theta1_max: f64,
    /// R2 joint angle open interval, lower end.
    pub theta2_min: f64,
    /// R2 joint angle open interval, upper end.
    pub theta2_max: f64,
    /// Side `a` of the links' square cross-section.
    pub a: f64,
    /// Where the limb tube ends, measured back from `p` along `u_i`.
    pub d_tip: f64,
    /// Distance of the R1 joint body from `p` along `w_i`.
    pub r1: f64,
    /// Distance of the R2 joint body from `p` along `v_i`.
    pub r2: f64,
    /// Working mode `σ_i ∈ {+1, -1}` of each limb's IK branch.
    pub modes: [i8; 3],
}

/// Number of values in [`GeometryParams::to_values`].
pub const PARAM_VALUES: usize = 26;

impl GeometryParams {
    /// Every parameter as one flat list, in the TOML contract's key order (lengths in mm,
    /// angles in radians, the three `eta1`, `eta2` and `modes` entries each, modes as ±1.0).
    pub fn to_values(&self) -> [f64; PARAM_VALUES] {
        let p = self;
        [
            p.l_base,
            p.h,
            p.eta1[0],
            p.eta1[1],
            p.eta1[2],
            p.eta2[0],
            p.eta2[1],
            p.eta2[2],
            p.alpha1,
            p.alpha2,
            p.beta2,
            p.l_min,
            p.l_max,
            p.phi_min,
            p.phi_max,
            p.theta1_min,
            p.theta1_max,
            p.theta2_min,
            p.theta2_max,
            p.a,
            p.d_tip,
            p.r1,
            p.r2,
            p.modes[0] as f64,
            p.modes[1] as f64,
            p.modes[2] as f64,
        ]
    }

    /// The inverse of [`GeometryParams::to_values`] (a mode below zero is -1, else +1).
    pub fn from_values(v: &[f64; PARAM_VALUES]) -> GeometryParams {
        let m = |x: f64| if x < 0.0 { -1 } else { 1 };
        GeometryParams {
            l_base: v[0],
            h: v[1],
            eta1: [v[2], v[3], v[4]],
            eta2: [v[5], v[6], v[7]],
            alpha1: v[8],
            alpha2: v[9],
            beta2: v[10],
            l_min: v[11],
            l_max: v[12],
            phi_min: v[13],
            phi_max: v[14],
            theta1_min: v[15],
            theta1_max: v[16],
            theta2_min: v[17],
            theta2_max: v[18],
            a: v[19],
            d_tip: v[20],
            r1: v[21],
            r2: v[22],
            modes: [m(v[23]), m(v[24]), m(v[25])],
        }
    }
}

impl Default for GeometryParams {
    fn default() -> Self {
        let third = 2.0 * PI / 3.0;
        GeometryParams {
            l_base: 300.0,
            h: 590.0,
            eta1: [0.0, third, 2.0 * third],
            eta2: [0.0, third, 2.0 * third],
            alpha1: PI / 2.0,
            alpha2: PI / 2.0,
            beta2: PI / 4.0,
            l_min: -150.0,
            l_max: 250.0,
            phi_min: -PI,
            phi_max: PI,
            theta1_min: PI / 10.0,
            theta1_max: PI,
            theta2_min: PI / 6.0,
            theta2_max: PI,
            a: 40.0,
            d_tip: 100.0,
            r1: 120.0,
            r2: 120.0,
            modes: [1, 1, 1],
        }
    }
}

/// Why a geometry was rejected; always names the offending key (the TOML key of
/// cli-contract.md).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GeometryError {
    /// The TOML key at fault (empty for a syntax error of the whole file).
    pub key: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "geometry: {}", self.message)
        } else {
            write!(f, "geometry key `{}`: {}", self.key, self.message)
        }
    }
}

impl std::error::Error for GeometryError {}

pub(crate) fn err(key: &str, message: impl Into<String>) -> GeometryError {
    GeometryError { key: key.to_string(), message: message.into() }
}
