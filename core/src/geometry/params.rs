//! The free parameters of the geometry (model.md §2) and why a set of them is refused.

use crate::frame::Frames;
use std::f64::consts::PI;
use std::fmt;

/// The free parameters of the geometry (model.md §2), in radians and millimetres.
#[derive(Clone, Debug, PartialEq)]
pub struct GeometryParams {
    /// Base circle radius `L_i` of each limb's base point (model.md §8a: one value per limb;
    /// the drawing has all three equal).
    pub l_base: [f64; 3],
    /// Height `h_i` of the home `p` above each limb's base point.
    pub h: [f64; 3],
    /// Base azimuths `η_i1` of `q_i`.
    pub eta1: [f64; 3],
    /// Platform azimuths `η_i2` of `v_i'`.
    pub eta2: [f64; 3],
    /// Angle `α1_i` between limb axis `u_i` and R1 axis `w_i`, per limb.
    pub alpha1: [f64; 3],
    /// Angle `α2_i` between R1 axis `w_i` and R2 axis `v_i`, per limb.
    pub alpha2: [f64; 3],
    /// Polar angle `β2_i` of `v_i'` from the platform `z'` axis, per limb.
    pub beta2: [f64; 3],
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
    /// Prismatic encoder offsets (mm): model length = reading + offset (model.md §8a).
    pub l_offset: [f64; 3],
    /// Rotary encoder offsets (rad): model angle = reading + offset.
    pub phi_offset: [f64; 3],
    /// Where the base frame sits in the world and the TCP on the platform (the geometry
    /// file's `[frame]` table; both the identity by default).
    pub frames: Frames,
}

/// How a geometry key holds its value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    /// One number.
    Scalar,
    /// One number for every limb, or an array of 3 (per limb, model.md §8a).
    PerLimb,
    /// Always an array of 3.
    Triple,
    /// The working modes: an array of 3 integers ±1.
    Modes,
}

/// One key of the geometry file: the one table that parsing, writing, the INFO payload and the
/// fingerprint (through [`GeometryParams::to_values`]), `tlpm sweep --vary` and the docs' key
/// list read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Key {
    /// The TOML key.
    pub name: &'static str,
    /// How it holds its value.
    pub shape: Shape,
    /// Whether the file gives it in degrees (`_deg`; radians inside).
    pub degrees: bool,
    /// Where its values start in [`GeometryParams::to_values`].
    pub at: usize,
    /// Whether it describes the design (`tlpm sweep --vary` takes it) rather than a built
    /// robot's encoder zeros.
    pub design: bool,
}

impl Key {
    /// Values it holds in [`GeometryParams::to_values`] (1 or 3).
    pub fn len(&self) -> usize {
        if self.shape == Shape::Scalar { 1 } else { 3 }
    }

    /// Whether it holds no value (never: every key holds 1 or 3).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Whether `tlpm sweep --vary` takes it: a design key of one value for every limb.
    pub fn sweepable(&self) -> bool {
        self.design && matches!(self.shape, Shape::Scalar | Shape::PerLimb)
    }
}

const fn key(name: &'static str, shape: Shape, degrees: bool, at: usize, design: bool) -> Key {
    Key { name, shape, degrees, at, design }
}

/// Every key of the geometry file, in contract order (the encoder offsets of model.md §8a
/// last), with its place in [`GeometryParams::to_values`].
pub const KEYS: [Key; 22] = {
    use Shape::*;
    [
        key("L", PerLimb, false, 0, true),
        key("h", PerLimb, false, 3, true),
        key("eta1_deg", Triple, true, 6, true),
        key("eta2_deg", Triple, true, 9, true),
        key("alpha1_deg", PerLimb, true, 12, true),
        key("alpha2_deg", PerLimb, true, 15, true),
        key("beta2_deg", PerLimb, true, 18, true),
        key("l_min", Scalar, false, 21, true),
        key("l_max", Scalar, false, 22, true),
        key("phi_min_deg", Scalar, true, 23, true),
        key("phi_max_deg", Scalar, true, 24, true),
        key("theta1_min_deg", Scalar, true, 25, true),
        key("theta1_max_deg", Scalar, true, 26, true),
        key("theta2_min_deg", Scalar, true, 27, true),
        key("theta2_max_deg", Scalar, true, 28, true),
        key("a", Scalar, false, 29, true),
        key("d_tip", Scalar, false, 30, true),
        key("r1", Scalar, false, 31, true),
        key("r2", Scalar, false, 32, true),
        key("modes", Modes, false, 33, true),
        key("l_offset", PerLimb, false, 36, false),
        key("phi_offset_deg", PerLimb, true, 39, false),
    ]
};

/// The key named `name`.
pub fn key_named(name: &str) -> Option<&'static Key> {
    KEYS.iter().find(|k| k.name == name)
}

/// Number of values in [`GeometryParams::to_values`]: the [`KEYS`]' 42, then the frames' 14.
pub const PARAM_VALUES: usize = KEY_VALUES + 14;

/// Number of values the [`KEYS`] hold (the frames follow them in [`GeometryParams::to_values`]).
pub const KEY_VALUES: usize = 42;

impl GeometryParams {
    /// Every parameter as one flat list, in the TOML contract's key order, every per-limb key
    /// as its three values (lengths in mm, angles in radians, modes as ±1.0), then
    /// `l_offset` and `phi_offset`, then the frames `base_in_world` and `tool` (7 values each:
    /// `x, y, z, qw, qx, qy, qz`).
    pub fn to_values(&self) -> [f64; PARAM_VALUES] {
        let p = self;
        let mut v = [0.0; PARAM_VALUES];
        let mut k = 0;
        let mut put = |xs: &[f64]| {
            v[k..k + xs.len()].copy_from_slice(xs);
            k += xs.len();
        };
        put(&p.l_base);
        put(&p.h);
        put(&p.eta1);
        put(&p.eta2);
        put(&p.alpha1);
        put(&p.alpha2);
        put(&p.beta2);
        put(&[p.l_min, p.l_max, p.phi_min, p.phi_max, p.theta1_min, p.theta1_max, p.theta2_min, p.theta2_max]);
        put(&[p.a, p.d_tip, p.r1, p.r2]);
        put(&p.modes.map(f64::from));
        put(&p.l_offset);
        put(&p.phi_offset);
        put(&p.frames.to_values());
        v
    }

    /// The inverse of [`GeometryParams::to_values`] (a mode below zero is -1, else +1). The
    /// places of the values are the geometry keys' ([`KEYS`]).
    pub fn from_values(v: &[f64; PARAM_VALUES]) -> GeometryParams {
        let at = |name: &str| key_named(name).map_or(0, |k| k.at);
        let t = |name: &str| {
            let k = at(name);
            [v[k], v[k + 1], v[k + 2]]
        };
        let x = |name: &str| v[at(name)];
        let m = |x: f64| if x < 0.0 { -1 } else { 1 };
        GeometryParams {
            l_base: t("L"),
            h: t("h"),
            eta1: t("eta1_deg"),
            eta2: t("eta2_deg"),
            alpha1: t("alpha1_deg"),
            alpha2: t("alpha2_deg"),
            beta2: t("beta2_deg"),
            l_min: x("l_min"),
            l_max: x("l_max"),
            phi_min: x("phi_min_deg"),
            phi_max: x("phi_max_deg"),
            theta1_min: x("theta1_min_deg"),
            theta1_max: x("theta1_max_deg"),
            theta2_min: x("theta2_min_deg"),
            theta2_max: x("theta2_max_deg"),
            a: x("a"),
            d_tip: x("d_tip"),
            r1: x("r1"),
            r2: x("r2"),
            modes: t("modes").map(m),
            l_offset: t("l_offset"),
            phi_offset: t("phi_offset_deg"),
            frames: Frames::from_values(v[KEY_VALUES..].try_into().expect("14 frame values")),
        }
    }

    /// Whether every per-limb value is the same for the three limbs and no encoder offset is
    /// set: the drawing's symmetric form, which the geometry file writes with single numbers.
    pub fn is_uniform(&self) -> bool {
        let same = |a: [f64; 3]| a[0] == a[1] && a[1] == a[2];
        same(self.l_base)
            && same(self.h)
            && same(self.alpha1)
            && same(self.alpha2)
            && same(self.beta2)
            && self.l_offset == [0.0; 3]
            && self.phi_offset == [0.0; 3]
    }
}

impl Default for GeometryParams {
    fn default() -> Self {
        let third = 2.0 * PI / 3.0;
        GeometryParams {
            l_base: [300.0; 3],
            h: [590.0; 3],
            eta1: [0.0, third, 2.0 * third],
            eta2: [0.0, third, 2.0 * third],
            alpha1: [PI / 2.0; 3],
            alpha2: [PI / 2.0; 3],
            beta2: [PI / 4.0; 3],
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
            l_offset: [0.0; 3],
            phi_offset: [0.0; 3],
            frames: Frames::default(),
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
