//! The design space: a base geometry and the bounds of each varied scalar key.
//!
//! ```toml
//! geometry = "robot.toml"     # optional base; fixed keys come from it (default: embedded)
//! [vary]
//! L = [200, 450]              # bounds of each varied scalar key (file units)
//! l_min = [-400, 0]
//! ```

use crate::keys::design_key;
use std::path::{Path, PathBuf};
use tlpm_core::Geometry;
use tlpm_core::geometry::Key;

/// A space file that cannot be used: the key at fault and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("space key `{key}`: {message}")]
pub struct SpaceError {
    /// The key at fault (`vary.L`, `geometry`; empty for the whole file).
    pub key: String,
    /// Why.
    pub message: String,
}

fn err(key: &str, message: impl Into<String>) -> SpaceError {
    SpaceError { key: key.to_string(), message: message.into() }
}

/// A design space.
#[derive(Clone, Debug, PartialEq)]
pub struct Space {
    /// The base geometry (every key not varied).
    pub base: Geometry,
    /// The base geometry's file, when the space names one.
    pub base_file: Option<PathBuf>,
    /// The varied keys, in the file's order.
    pub keys: Vec<&'static Key>,
    /// Their lower bounds.
    pub lower: Vec<f64>,
    /// Their upper bounds.
    pub upper: Vec<f64>,
}

impl Space {
    /// Parses a space file's text; `dir` resolves a relative `geometry`. `base` overrides the
    /// file's base geometry when given.
    pub fn from_toml_str(text: &str, dir: &Path, base: Option<Geometry>) -> Result<Space, SpaceError> {
        let t: toml::Table =
            text.parse().map_err(|e: toml::de::Error| err("", format!("not valid TOML: {}", e.message().trim())))?;
        for k in t.keys() {
            if k != "geometry" && k != "vary" {
                return Err(err(k, "unknown key (known: geometry, vary)"));
            }
        }
        let (base, base_file) = match (base, t.get("geometry")) {
            (Some(g), _) => (g, None),
            (None, None) => (Geometry::default(), None),
            (None, Some(v)) => {
                let name = v.as_str().ok_or_else(|| err("geometry", "must be a file name"))?;
                let path = dir.join(name);
                let g = Geometry::from_toml_file(&path).map_err(|e| err("geometry", e.to_string()))?;
                (g, Some(path))
            }
        };
        let vary = t.get("vary").ok_or_else(|| err("vary", "missing: give [vary] with KEY = [low, high]"))?;
        let vary = vary.as_table().ok_or_else(|| err("vary", "must be a table of KEY = [low, high]"))?;
        if vary.is_empty() {
            return Err(err("vary", "varies no key"));
        }
        let (mut keys, mut lower, mut upper) = (vec![], vec![], vec![]);
        for (name, v) in vary {
            let key = format!("vary.{name}");
            let k = design_key(name).map_err(|m| err(&key, m))?;
            let a = v.as_array().filter(|a| a.len() == 2).ok_or_else(|| err(&key, "must be [low, high]"))?;
            let num = |x: &toml::Value| -> Result<f64, SpaceError> {
                let x = match x {
                    toml::Value::Float(f) => *f,
                    toml::Value::Integer(i) => *i as f64,
                    _ => return Err(err(&key, "bounds must be numbers")),
                };
                if x.is_finite() { Ok(x) } else { Err(err(&key, format!("bound {x} is not finite"))) }
            };
            let (lo, hi) = (num(&a[0])?, num(&a[1])?);
            if lo > hi {
                return Err(err(&key, format!("bounds reversed: low {lo} > high {hi}")));
            }
            keys.push(k);
            lower.push(lo);
            upper.push(hi);
        }
        Ok(Space { base, base_file, keys, lower, upper })
    }

    /// Reads a space file (a relative `geometry` is taken from the space file's folder).
    pub fn from_file(path: &Path, base: Option<Geometry>) -> Result<Space, SpaceError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| err("", format!("cannot read {}: {e}", path.display())))?;
        Space::from_toml_str(&text, path.parent().unwrap_or(Path::new(".")), base).map_err(|mut e| {
            e.message = format!("{} (in {})", e.message, path.display());
            e
        })
    }

    /// The varied keys' names.
    pub fn names(&self) -> Vec<&'static str> {
        self.keys.iter().map(|k| k.name).collect()
    }
}
