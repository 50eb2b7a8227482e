//! Designs as values of scalar geometry keys over a base geometry: the keys `tlpm sweep
//! --vary` takes (a design key of one value for every limb), in the file's units (mm,
//! degrees for `_deg` keys).

use tlpm_core::Geometry;
use tlpm_core::geometry::{GeometryParams, KEYS, Key};

/// A design that is not a robot: the key at fault and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct DesignError {
    /// The key at fault (empty when no one key is).
    pub key: String,
    /// Why, naming the key.
    pub message: String,
}

/// The scalar design keys (in the geometry file's order).
pub fn design_keys() -> impl Iterator<Item = &'static Key> {
    KEYS.iter().filter(|k| k.sweepable())
}

/// The key named `name`, if it is a scalar design key; else why not.
pub fn design_key(name: &str) -> Result<&'static Key, String> {
    design_keys().find(|k| k.name == name).ok_or_else(|| {
        let known: Vec<&str> = design_keys().map(|k| k.name).collect();
        match KEYS.iter().find(|k| k.name == name) {
            Some(_) => format!("`{name}` is not a scalar design key (one of {})", known.join(", ")),
            None => format!("`{name}` is not a geometry key (the scalar design keys: {})", known.join(", ")),
        }
    })
}

/// Checks a list of key names: each a scalar design key, none twice.
pub fn check_keys(names: &[String]) -> Result<Vec<&'static Key>, String> {
    let mut out: Vec<&'static Key> = Vec::with_capacity(names.len());
    for n in names {
        let k = design_key(n)?;
        if out.iter().any(|o| o.name == k.name) {
            return Err(format!("`{n}` is given twice"));
        }
        out.push(k);
    }
    Ok(out)
}

/// The geometry of `base` with each of `keys` set to its value (file units: degrees for
/// `_deg` keys), every limb alike; validated as a geometry file is (an impossible design is an
/// error naming the key).
pub fn apply(base: &GeometryParams, keys: &[&'static Key], values: &[f64]) -> Result<Geometry, DesignError> {
    let mut v = base.to_values();
    for (k, &x) in keys.iter().zip(values) {
        if !x.is_finite() {
            return Err(DesignError {
                key: k.name.to_string(),
                message: format!("`{}` is {x}, not a finite number", k.name),
            });
        }
        let x = if k.degrees { x.to_radians() } else { x };
        for slot in &mut v[k.at..k.at + k.len()] {
            *slot = x;
        }
    }
    Geometry::new(GeometryParams::from_values(&v)).map_err(|e| DesignError {
        key: e.key.clone(),
        message: if e.key.is_empty() { e.message } else { format!("geometry key `{}`: {}", e.key, e.message) },
    })
}

/// The value of `key` in `g` (file units; limb 1's for a per-limb key).
pub fn value_of(g: &GeometryParams, key: &Key) -> f64 {
    let x = g.to_values()[key.at];
    if key.degrees { x.to_degrees() } else { x }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_apply_in_file_units_and_bad_designs_name_the_key() {
        let base = GeometryParams::default();
        let keys = check_keys(&["L".into(), "alpha1_deg".into()]).unwrap();
        let g = apply(&base, &keys, &[280.0, 85.0]).unwrap();
        assert_eq!(g.params().l_base, [280.0; 3]);
        assert_eq!(g.params().alpha1, [85f64.to_radians(); 3]);
        assert_eq!(value_of(g.params(), keys[1]), 85f64.to_radians().to_degrees());
        let e = apply(&base, &keys, &[-5.0, 85.0]).unwrap_err();
        assert_eq!(e.key, "L", "{e}");
        let e = apply(&base, &keys, &[f64::NAN, 85.0]).unwrap_err();
        assert_eq!(e.key, "L");
        assert!(check_keys(&["eta1_deg".into()]).unwrap_err().contains("not a scalar"));
        assert!(check_keys(&["Q".into()]).unwrap_err().contains("not a geometry key"));
        assert!(check_keys(&["L".into(), "L".into()]).unwrap_err().contains("twice"));
        assert!(check_keys(&["l_offset".into()]).is_err(), "offsets are not design keys");
    }
}
