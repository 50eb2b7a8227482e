//! Helpers shared by the core's integration tests: loading the reference vectors.
#![allow(dead_code)]

use serde_json::Value;
use tlpm_core::{Geometry, GeometryParams};

/// `tests/vectors/<set>/<file>.json` of the repository (the public reference vectors).
pub fn vectors(set: &str, file: &str) -> Value {
    let path = format!("{}/../tests/vectors/{set}/{file}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    // The reference files are Python's JSON, which writes non-finite numbers bare.
    let text = text.replace("-Infinity", "\"-inf\"").replace("Infinity", "\"inf\"").replace("NaN", "\"nan\"");
    serde_json::from_str(&text).unwrap()
}

pub fn f(v: &Value) -> f64 {
    match v {
        Value::String(s) => s.parse().unwrap_or(f64::NAN),
        _ => v.as_f64().unwrap_or(f64::NAN),
    }
}

pub fn arr<const N: usize>(v: &Value) -> [f64; N] {
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), N);
    std::array::from_fn(|i| f(&a[i]))
}

/// A per-limb value: one number (every limb) or an array of 3; absent → `default`.
pub fn limb(v: &Value, default: f64) -> [f64; 3] {
    match v {
        Value::Array(_) => arr(v),
        Value::Null => [default; 3],
        _ => [f(v); 3],
    }
}

/// The geometry a vector file was made with.
pub fn geometry(v: &Value) -> Geometry {
    let g = &v["geometry"];
    let m = g["modes"].as_array().unwrap();
    let p = GeometryParams {
        l_base: limb(&g["L"], f64::NAN),
        h: limb(&g["h"], f64::NAN),
        eta1: arr(&g["eta1"]),
        eta2: arr(&g["eta2"]),
        alpha1: limb(&g["alpha1"], f64::NAN),
        alpha2: limb(&g["alpha2"], f64::NAN),
        beta2: limb(&g["beta2"], f64::NAN),
        l_min: f(&g["l_min"]),
        l_max: f(&g["l_max"]),
        phi_min: f(&g["phi_min"]),
        phi_max: f(&g["phi_max"]),
        theta1_min: f(&g["theta1_min"]),
        theta1_max: f(&g["theta1_max"]),
        theta2_min: f(&g["theta2_min"]),
        theta2_max: f(&g["theta2_max"]),
        a: f(&g["a"]),
        d_tip: f(&g["d_tip"]),
        r1: f(&g["r1"]),
        r2: f(&g["r2"]),
        modes: std::array::from_fn(|i| m[i].as_i64().unwrap() as i8),
        l_offset: limb(&g["l_offset"], 0.0),
        phi_offset: limb(&g["phi_offset"], 0.0),
        frames: frames(&g["frame"]),
    };
    Geometry::new(p).unwrap()
}

/// A vector file's `frame` object (`base_in_world`, `tool`: `position`, `orientation`), each
/// part the identity where it is missing.
fn frames(v: &Value) -> tlpm_core::frame::Frames {
    let mut f = tlpm_core::frame::Frames::default();
    for (name, slot) in [("base_in_world", &mut f.base_in_world), ("tool", &mut f.tool)] {
        for (part, at) in [("position", 0), ("orientation", 3)] {
            if let Some(a) = v[name][part].as_array() {
                for (k, x) in a.iter().enumerate() {
                    slot[at + k] = x.as_f64().unwrap();
                }
            }
        }
    }
    f
}

pub fn angdiff(a: f64, b: f64) -> f64 {
    ((a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI).abs()
}

pub const SETS: [&str; 3] = ["default", "alt", "perlimb"];
