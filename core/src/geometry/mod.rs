//! Robot geometry (model.md §2) and its TOML form (cli-contract.md).

pub mod frame;
pub(crate) mod params;

use crate::frame::{FRAME_KEYS, FRAME_QUAT_TOL, FrameMap, Frames};
use crate::limb::{Derived, derive};
use crate::math::V3;
use crate::params::err;
pub use crate::params::{GeometryError, GeometryParams, KEY_VALUES, KEYS, Key, PARAM_VALUES, Shape, key_named};
use std::f64::consts::PI;

/// Every parameter of model.md §2, angles in radians, lengths in millimetres, plus the
/// quantities derived from them once at construction (`q_i`, `a_i`, `v_i'`, `l_i0`, `ψ_home`).
///
/// Build one with [`Geometry::default`], [`Geometry::from_toml_str`] or
/// [`Geometry::new`] from [`GeometryParams`]; the fields are read-only through
/// [`Geometry::params`] so the derived quantities can never go stale.
#[derive(Clone, Debug, PartialEq)]
pub struct Geometry {
    params: GeometryParams,
    derived: Derived,
    frames: FrameMap,
}

/// Largest geometry file read (a geometry has 22 keys; anything this size is not one).
pub const MAX_TOML_BYTES: u64 = 1 << 20;

impl Default for Geometry {
    /// The project's default geometry (model.md §2).
    fn default() -> Self {
        Geometry::new(GeometryParams::default()).expect("the default geometry is valid")
    }
}

impl Geometry {
    /// Validates `params` and derives the constant quantities.
    ///
    /// ```
    /// use tlpm_core::{Geometry, GeometryParams};
    /// let g = Geometry::new(GeometryParams::default()).unwrap();
    /// assert!((g.psi_home()[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    /// let bad = GeometryParams { l_min: 300.0, ..GeometryParams::default() };
    /// assert_eq!(Geometry::new(bad).unwrap_err().key, "l_min");
    /// ```
    pub fn new(params: GeometryParams) -> Result<Geometry, GeometryError> {
        validate(&params)?;
        validate_frames(&params.frames)?;
        let derived = derive(&params)?;
        let frames = FrameMap::new(&params.frames);
        Ok(Geometry { params, derived, frames })
    }

    /// Parses the TOML geometry file format of cli-contract.md: flat keys, lengths in mm,
    /// angles in degrees (`_deg`), and an optional `[frame]` table (`base_in_world`, `tool`:
    /// `{ position = [x, y, z], orientation = [qw, qx, qy, qz] }`). Missing keys take their
    /// defaults; unknown keys, wrong types and impossible values are errors naming the key.
    ///
    /// ```
    /// use tlpm_core::Geometry;
    /// let g = Geometry::from_toml_str("L = 250.0\nmodes = [1, -1, 1]").unwrap();
    /// assert_eq!(g.params().l_base, [250.0; 3]);
    /// assert_eq!(Geometry::from_toml_str("Q = 1").unwrap_err().key, "Q");
    /// let back = Geometry::from_toml_str(&g.to_toml()).unwrap();
    /// assert_eq!(back.params().modes, [1, -1, 1]);
    /// assert!((back.params().alpha1[0] - g.params().alpha1[0]).abs() < 1e-15);
    /// ```
    pub fn from_toml_str(text: &str) -> Result<Geometry, GeometryError> {
        let table: toml::Table =
            text.parse().map_err(|e: toml::de::Error| err("", format!("not valid TOML: {}", e.message().trim())))?;
        let mut v = GeometryParams::default().to_values();
        let mut seen = std::collections::HashSet::new();
        for (name, value) in &table {
            if name == "frame" {
                let f = frames(value)?;
                v[KEY_VALUES..].copy_from_slice(&f.to_values());
                continue;
            }
            // An angle key in radians (`eta1_rad` for `eta1_deg`): what `to_toml` writes for an
            // angle that no decimal number of degrees converts to exactly.
            let radians_of = name.strip_suffix("_rad").and_then(|stem| key_named(&format!("{stem}_deg")));
            let Some(k) = key_named(name).or(radians_of) else {
                let names: Vec<&str> = KEYS.iter().map(|k| k.name).chain(["[frame]"]).collect();
                return Err(err(
                    name,
                    format!(
                        "unknown key (known keys: {}; an angle key may be given in radians as NAME_rad)",
                        names.join(", ")
                    ),
                ));
            };
            let in_radians = radians_of.is_some();
            if !seen.insert(k.name) {
                let stem = k.name.trim_end_matches("_deg");
                return Err(err(name, format!("given twice (as {stem}_deg and {stem}_rad)")));
            }
            let xs = match k.shape {
                Shape::Scalar => [number(name, value)?; 3],
                Shape::PerLimb => per_limb(name, value)?,
                Shape::Triple => triple(name, value)?,
                Shape::Modes => modes(name, value)?.map(f64::from),
            };
            let conv = |x: f64| if k.degrees && !in_radians { x.to_radians() } else { x };
            for (slot, x) in v[k.at..k.at + k.len()].iter_mut().zip(xs) {
                *slot = conv(x);
            }
        }
        let p = GeometryParams::from_values(&v);
        Geometry::new(p)
    }

    /// Reads and parses a geometry file; errors name the path or the key.
    pub fn from_toml_file(path: &std::path::Path) -> Result<Geometry, GeometryError> {
        let meta = std::fs::metadata(path).map_err(|e| err("", format!("cannot read {}: {e}", path.display())))?;
        if !meta.is_file() {
            return Err(err("", format!("{} is not a regular file", path.display())));
        }
        if meta.len() > MAX_TOML_BYTES {
            return Err(err(
                "",
                format!("{} has {} bytes; a geometry file has at most {MAX_TOML_BYTES}", path.display(), meta.len()),
            ));
        }
        let text =
            std::fs::read_to_string(path).map_err(|e| err("", format!("cannot read {}: {e}", path.display())))?;
        Geometry::from_toml_str(&text).map_err(|mut e| {
            e.message = format!("{} (in {})", e.message, path.display());
            e
        })
    }

    /// The TOML form of this geometry: it reads back to the same values, bit for bit (the
    /// same fingerprint). Angles are in degrees (the shortest decimal that converts back
    /// exactly), or, for the rare angle that no number of degrees converts to exactly, the key
    /// in radians (`eta1_rad` for `eta1_deg`). A per-limb key whose three values are equal is
    /// written as one number; the encoder offsets only when some is set.
    ///
    /// ```
    /// use tlpm_core::Geometry;
    /// let g = Geometry::from_toml_str("h = [590, 600, 584]\nl_offset = [1.5, 0, 0]").unwrap();
    /// let text = g.to_toml();
    /// assert!(text.contains("h = [590.0, 600.0, 584.0]") && text.contains("L = 300.0"));
    /// assert_eq!(Geometry::from_toml_str(&text).unwrap().params().l_offset, [1.5, 0.0, 0.0]);
    /// ```
    pub fn to_toml(&self) -> String {
        let v = self.params.to_values();
        let arr = |a: &[f64]| format!("[{:?}, {:?}, {:?}]", a[0], a[1], a[2]);
        let offsets_set = KEYS.iter().filter(|k| !k.design).any(|k| v[k.at..k.at + k.len()].iter().any(|&x| x != 0.0));
        let mut out = String::new();
        for k in KEYS.iter().filter(|k| k.design || offsets_set) {
            let raw = &v[k.at..k.at + k.len()];
            // Angles in degrees when every value has a decimal number of degrees that loads
            // back to it exactly, else in radians (`NAME_rad`): the file always loads back to
            // the same values, bit for bit, and so to the same fingerprint.
            let degrees: Option<Vec<f64>> =
                if k.degrees { raw.iter().map(|&x| exact_degrees(x)).collect() } else { Some(raw.to_vec()) };
            let (name, xs, note) = match degrees {
                Some(xs) => (k.name.to_string(), xs, String::new()),
                None => {
                    // The degrees beside, for the reader (rounded: the radians are the value).
                    let deg: Vec<String> = raw.iter().map(|x| format!("{:.9}", x.to_degrees())).collect();
                    let note = format!(
                        "  # {} deg",
                        if raw.len() == 1 { deg[0].clone() } else { format!("[{}]", deg.join(", ")) }
                    );
                    (format!("{}_rad", k.name.trim_end_matches("_deg")), raw.to_vec(), note)
                }
            };
            let text = match k.shape {
                Shape::Scalar => format!("{:?}", xs[0]),
                Shape::PerLimb if k.design && xs[0] == xs[1] && xs[1] == xs[2] => format!("{:?}", xs[0]),
                Shape::PerLimb | Shape::Triple => arr(&xs),
                Shape::Modes => format!("[{}, {}, {}]", xs[0] as i8, xs[1] as i8, xs[2] as i8),
            };
            out.push_str(&format!("{name} = {text}{note}\n"));
        }
        let f = &self.params.frames;
        if !f.is_identity() {
            out.push_str("\n[frame]\n");
            for (name, x) in FRAME_KEYS.iter().zip([&f.base_in_world, &f.tool]) {
                out.push_str(&format!(
                    "{name} = {{ position = [{:?}, {:?}, {:?}], orientation = [{:?}, {:?}, {:?}, {:?}] }}\n",
                    x[0], x[1], x[2], x[3], x[4], x[5], x[6]
                ));
            }
        }
        out
    }

    /// The parameters this geometry was built from.
    pub fn params(&self) -> &GeometryParams {
        &self.params
    }

    /// A copy of this geometry with other working modes (IK branches).
    pub fn with_modes(&self, modes: [i8; 3]) -> Result<Geometry, GeometryError> {
        Geometry::new(GeometryParams { modes, ..self.params.clone() })
    }

    /// Base points `q_i` (model.md §2).
    pub fn base_points(&self) -> [V3; 3] {
        self.derived.q
    }

    /// Platform axes `v_i'` in the platform frame.
    pub fn platform_axes(&self) -> [V3; 3] {
        self.derived.vp
    }

    /// U-joint fixed axes `a_i`.
    pub fn u_axes(&self) -> [V3; 3] {
        self.derived.ua
    }

    /// Unit upward normal `n` (`n_z > 0`) of the base plane through `q_1, q_2, q_3` and
    /// `n·q_1`: `(0, 0, 1)` and `-h` on a level base.
    pub fn base_plane(&self) -> (V3, f64) {
        (self.derived.base_n, self.derived.base_d)
    }

    /// Whether `p` is on the upward side of the base plane (or in it): where the **up**
    /// branch of position FK lies (model.md §8a; `z ≥ -h` on a level base).
    pub fn above_base(&self, p: &nalgebra::Vector3<f64>) -> bool {
        self.derived.above_base([p.x, p.y, p.z])
    }

    /// Whether the model length of prismatic reading `l` of limb `i` (`l + l_offset_i`) is
    /// within the stroke.
    pub fn in_stroke(&self, i: usize, l: f64) -> bool {
        let m = l + self.params.l_offset[i];
        m >= self.params.l_min && m <= self.params.l_max
    }

    /// The highest base point's `z` (`-h` on a level base): the base plane's top.
    pub fn base_top(&self) -> f64 {
        self.derived.q.iter().map(|q| q[2]).fold(f64::NEG_INFINITY, f64::max)
    }

    /// Home limb lengths `l_i0 = |q_i|`.
    pub fn l0(&self) -> [f64; 3] {
        self.derived.l0
    }

    /// `ψ_i` of the home pose with the configured modes (rotary inputs are measured from it).
    pub fn psi_home(&self) -> [f64; 3] {
        self.derived.psi_home
    }

    /// The world and tool frames, ready to apply (model.md §2): the operations of
    /// [`crate::ops::Kernel`] take and return TCP poses in the world frame through them, while
    /// the per-pose methods of `Geometry` ([`Geometry::ik`] and the rest) and the workspace
    /// compute with platform poses in the base frame.
    pub fn frames(&self) -> &FrameMap {
        &self.frames
    }

    /// A 64-bit fingerprint of every parameter's exact bits (FNV-1a), so that two processes
    /// can tell whether they use the same geometry. The frames count only when one is not
    /// the identity, so that a geometry without frames keeps the fingerprint it had before
    /// frames existed.
    pub fn fingerprint(&self) -> u64 {
        let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
        let v = self.params.to_values();
        let n = if self.params.frames.is_identity() { KEY_VALUES } else { PARAM_VALUES };
        for x in &v[..n] {
            for byte in x.to_bits().to_le_bytes() {
                hash ^= byte as u64;
                hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
        hash
    }

    pub(crate) fn derived(&self) -> &Derived {
        &self.derived
    }
}

/// The `[frame]` table: `base_in_world` and `tool`, each `{ position = [x, y, z], orientation
/// = [qw, qx, qy, qz] }`, both optional.
fn frames(v: &toml::Value) -> Result<Frames, GeometryError> {
    let table = v.as_table().ok_or_else(|| err("frame", format!("expected a table, found {}", v.type_str())))?;
    let mut f = Frames::default();
    for (name, value) in table {
        let key = format!("frame.{name}");
        let slot = match name.as_str() {
            "base_in_world" => &mut f.base_in_world,
            "tool" => &mut f.tool,
            _ => return Err(err(&key, "unknown key (known keys: base_in_world, tool)")),
        };
        let t = value.as_table().ok_or_else(|| {
            err(
                &key,
                format!(
                    "expected {{ position = [x, y, z], orientation = [qw, qx, qy, qz] }}, found {}",
                    value.type_str()
                ),
            )
        })?;
        for (part, x) in t {
            let (at, len) = match part.as_str() {
                "position" => (0, 3),
                "orientation" => (3, 4),
                _ => return Err(err(&format!("{key}.{part}"), "unknown key (known keys: position, orientation)")),
            };
            let pkey = format!("{key}.{part}");
            let arr = x
                .as_array()
                .ok_or_else(|| err(&pkey, format!("expected an array of {len} numbers, found {}", x.type_str())))?;
            if arr.len() != len {
                return Err(err(&pkey, format!("expected {len} numbers, found {}", arr.len())));
            }
            for (k, a) in arr.iter().enumerate() {
                slot[at + k] = number(&pkey, a)?;
            }
        }
    }
    Ok(f)
}

/// Refuses a frame with a non-finite value or a quaternion that is not unit within
/// [`FRAME_QUAT_TOL`], naming the key (`frame.tool.orientation`, say).
fn validate_frames(f: &Frames) -> Result<(), GeometryError> {
    for (name, x) in FRAME_KEYS.iter().zip([&f.base_in_world, &f.tool]) {
        if let Some(k) = x.iter().position(|v| !v.is_finite()) {
            let part = if k < 3 { "position" } else { "orientation" };
            return Err(err(&format!("frame.{name}.{part}"), format!("value {} is not finite", x[k])));
        }
        let norm = x[3..].iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > FRAME_QUAT_TOL {
            return Err(err(
                &format!("frame.{name}.orientation"),
                format!("the quaternion's norm is {norm:.12}; a frame's is 1 within {FRAME_QUAT_TOL:e}"),
            ));
        }
    }
    Ok(())
}

/// The decimal number of degrees that converts (`f64::to_radians`) to exactly `x` radians,
/// the shortest of those within a few ulps of `x.to_degrees()`; `None` when there is none
/// (the conversion skips some values: about one angle in twenty).
fn exact_degrees(x: f64) -> Option<f64> {
    let d0 = x.to_degrees();
    let (mut up, mut down) = (d0, d0);
    let mut best: Option<(usize, f64)> = None;
    let mut consider = |d: f64| {
        if d.to_radians() == x {
            let len = format!("{d:?}").len();
            if best.is_none_or(|(l, _)| len < l) {
                best = Some((len, d));
            }
        }
    };
    consider(d0);
    for _ in 0..16 {
        up = up.next_up();
        down = down.next_down();
        consider(up);
        consider(down);
    }
    best.map(|(_, d)| d)
}

fn number(key: &str, v: &toml::Value) -> Result<f64, GeometryError> {
    match v {
        toml::Value::Float(x) => Ok(*x),
        toml::Value::Integer(i) => Ok(*i as f64),
        other => Err(err(key, format!("expected a number, found {}", other.type_str()))),
    }
}

/// One number for every limb, or an array of 3.
fn per_limb(key: &str, v: &toml::Value) -> Result<[f64; 3], GeometryError> {
    match v {
        toml::Value::Array(_) => triple(key, v),
        _ => Ok([number(key, v)?; 3]),
    }
}

fn triple(key: &str, v: &toml::Value) -> Result<[f64; 3], GeometryError> {
    let arr =
        v.as_array().ok_or_else(|| err(key, format!("expected an array of 3 numbers, found {}", v.type_str())))?;
    if arr.len() != 3 {
        return Err(err(key, format!("expected 3 numbers, found {}", arr.len())));
    }
    Ok([number(key, &arr[0])?, number(key, &arr[1])?, number(key, &arr[2])?])
}

fn modes(key: &str, v: &toml::Value) -> Result<[i8; 3], GeometryError> {
    let arr = v.as_array().ok_or_else(|| err(key, format!("expected an array of 3 modes, found {}", v.type_str())))?;
    if arr.len() != 3 {
        return Err(err(key, format!("expected 3 modes, found {}", arr.len())));
    }
    let mut out = [1i8; 3];
    for (o, x) in out.iter_mut().zip(arr) {
        *o = match x {
            toml::Value::Integer(1) => 1,
            toml::Value::Integer(-1) => -1,
            toml::Value::Float(f) if *f == 1.0 => 1,
            toml::Value::Float(f) if *f == -1.0 => -1,
            other => return Err(err(key, format!("each mode must be 1 or -1, found {other}"))),
        };
    }
    Ok(out)
}

fn open_angle_check(key: &str, x: f64, lo: f64, hi: f64) -> Result<(), GeometryError> {
    if x.is_finite() && x > lo && x < hi {
        Ok(())
    } else {
        Err(err(
            key,
            format!(
                "must lie strictly between {} and {} degrees, found {}",
                lo.to_degrees(),
                hi.to_degrees(),
                x.to_degrees()
            ),
        ))
    }
}

fn validate(p: &GeometryParams) -> Result<(), GeometryError> {
    let finite = |key: &str, x: f64| {
        if x.is_finite() { Ok(()) } else { Err(err(key, format!("must be finite, found {x}"))) }
    };
    let positive = |key: &str, x: f64| {
        finite(key, x)?;
        if x > 0.0 { Ok(()) } else { Err(err(key, format!("must be positive, found {x}"))) }
    };
    for i in 0..3 {
        positive("L", p.l_base[i])?;
        positive("h", p.h[i])?;
    }
    for (key, arr) in [("eta1_deg", p.eta1), ("eta2_deg", p.eta2), ("l_offset", p.l_offset)] {
        for x in arr {
            finite(key, x)?;
        }
    }
    for x in p.phi_offset {
        open_angle_check("phi_offset_deg", x, -PI, PI)?;
    }
    let open_angle = open_angle_check;
    for i in 0..3 {
        open_angle("alpha1_deg", p.alpha1[i], 0.0, PI)?;
        open_angle("alpha2_deg", p.alpha2[i], 0.0, PI)?;
        open_angle("beta2_deg", p.beta2[i], 0.0, PI)?;
    }
    finite("l_min", p.l_min)?;
    finite("l_max", p.l_max)?;
    if p.l_min >= p.l_max {
        return Err(err("l_min", format!("must be below l_max ({} >= {})", p.l_min, p.l_max)));
    }
    finite("phi_min_deg", p.phi_min)?;
    finite("phi_max_deg", p.phi_max)?;
    if p.phi_min < -PI - 1e-12 {
        return Err(err("phi_min_deg", "must be at least -180 (inputs are wrapped into (-180, 180])"));
    }
    if p.phi_max > PI + 1e-12 {
        return Err(err("phi_max_deg", "must be at most 180 (inputs are wrapped into (-180, 180])"));
    }
    if p.phi_min >= p.phi_max {
        return Err(err("phi_min_deg", "must be below phi_max_deg"));
    }
    for (kmin, kmax, lo, hi) in [
        ("theta1_min_deg", "theta1_max_deg", p.theta1_min, p.theta1_max),
        ("theta2_min_deg", "theta2_max_deg", p.theta2_min, p.theta2_max),
    ] {
        finite(kmin, lo)?;
        finite(kmax, hi)?;
        if lo >= hi {
            return Err(err(kmin, format!("must be below {kmax}")));
        }
        if lo < -PI - 1e-12 {
            return Err(err(kmin, "must be at least -180 (joint angles lie in (-180, 180])"));
        }
        if hi > PI + 1e-12 {
            return Err(err(kmax, "must be at most 180 (joint angles lie in (-180, 180])"));
        }
    }
    positive("a", p.a)?;
    finite("d_tip", p.d_tip)?;
    if p.d_tip < 0.0 {
        return Err(err("d_tip", format!("must not be negative, found {}", p.d_tip)));
    }
    positive("r1", p.r1)?;
    positive("r2", p.r2)?;
    for m in p.modes {
        if m != 1 && m != -1 {
            return Err(err("modes", format!("each mode must be 1 or -1, found {m}")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The key table tiles `to_values` in order, and every key round-trips through the flat
    /// values and through the TOML text (a per-limb value of each key set apart).
    #[test]
    fn the_key_table_tiles_the_values_and_round_trips() {
        let mut end = 0;
        for k in KEYS {
            assert_eq!(k.at, end, "{}", k.name);
            end += k.len();
        }
        assert_eq!((end, end + 14), (KEY_VALUES, PARAM_VALUES));
        let p = GeometryParams {
            frames: crate::sample::sample_frames(3),
            h: [590.0, 600.5, 584.25],
            alpha1: [1.5, 1.55, 1.6],
            l_offset: [0.5, -0.25, 0.0],
            phi_offset: [0.001, 0.0, -0.002],
            modes: [1, -1, 1],
            ..GeometryParams::default()
        };
        assert_eq!(GeometryParams::from_values(&p.to_values()), p);
        let g = Geometry::new(p.clone()).unwrap();
        let back = Geometry::from_toml_str(&g.to_toml()).unwrap();
        let (a, b) = (back.params().to_values(), p.to_values());
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 1e-12 * y.abs().max(1.0)), "{a:?} vs {b:?}");
        assert_eq!(back.params().modes, [1, -1, 1]);
    }

    #[test]
    fn default_geometry_has_the_model_home_quantities() {
        let g = Geometry::default();
        for i in 0..3 {
            assert!((g.l0()[i] - 661.891_229_734_916_5).abs() < 1e-9);
            assert!((g.psi_home()[i] - PI / 2.0).abs() < 1e-12);
        }
    }

    #[test]
    fn geometry_errors_name_the_key() {
        let cases = [
            ("bogus = 1", "bogus"),
            ("L = -3.0", "L"),
            ("L = \"x\"", "L"),
            ("h = 0", "h"),
            ("l_min = 10\nl_max = 5", "l_min"),
            ("modes = [1, 2, 1]", "modes"),
            ("modes = [1, 1]", "modes"),
            ("eta1_deg = [0, 0, 0]", "eta1_deg"),
            ("alpha1_deg = 0", "alpha1_deg"),
            ("a = nan", "a"),
            ("l_min = -700", "l_min"),
            ("phi_max_deg = 270", "phi_max_deg"),
            ("theta1_min_deg = 90\ntheta1_max_deg = 20", "theta1_min_deg"),
            ("d_tip = -1", "d_tip"),
        ];
        for (text, key) in cases {
            let e = Geometry::from_toml_str(text).unwrap_err();
            assert_eq!(e.key, key, "{text:?} gave {e}");
            assert!(e.to_string().contains(key));
        }
        assert_eq!(Geometry::from_toml_str("L = [").unwrap_err().key, "");
    }

    #[test]
    fn toml_round_trip_and_fingerprint_tell_geometries_apart() {
        let g = Geometry::default();
        let a = Geometry::from_toml_str(&g.to_toml()).unwrap();
        let b = Geometry::from_toml_str(&a.to_toml()).unwrap();
        assert_eq!(a.fingerprint(), b.fingerprint());
        assert!((a.params().beta2[1] - g.params().beta2[1]).abs() < 1e-15);
        let other = Geometry::from_toml_str("L = 301").unwrap();
        assert_ne!(other.fingerprint(), g.fingerprint());
        assert_eq!(Geometry::from_toml_str("").unwrap(), g);
    }
}
