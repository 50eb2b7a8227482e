//! The targets file: reflector targets on the platform, as a drawing gives them or as a
//! calibration identified them.
//!
//! ```toml
//! [[target]]
//! name = "t1"
//! position = [80.0, 0.0, 25.0]   # mm, in the platform frame
//! ```

use super::Target;

/// Parses a targets file (`[[target]]` tables with `name` and `position`; no other keys), or
/// says what is wrong, naming the target and key.
///
/// ```
/// let t = tlpm_core::calib::tracker::parse_targets("[[target]]\nname = \"t1\"\nposition = [1, 2, 3.5]\n").unwrap();
/// assert_eq!(t[0].position, [1.0, 2.0, 3.5]);
/// assert!(tlpm_core::calib::tracker::parse_targets("[[target]]\nname = \"t1\"\n").is_err());
/// ```
pub fn parse_targets(text: &str) -> Result<Vec<Target>, String> {
    let table: toml::Table =
        text.parse().map_err(|e: toml::de::Error| format!("not valid TOML: {}", e.message().trim()))?;
    if let Some(k) = table.keys().find(|k| *k != "target") {
        return Err(format!("unknown key `{k}` (a targets file holds [[target]] tables)"));
    }
    let list = table.get("target").and_then(|t| t.as_array()).ok_or("no [[target]] table")?;
    let mut out = Vec::with_capacity(list.len());
    for (k, item) in list.iter().enumerate() {
        let t = item.as_table().ok_or_else(|| format!("target {}: not a table", k + 1))?;
        let name = t
            .get("name")
            .and_then(|v| v.as_str())
            .ok_or_else(|| format!("target {}: `name` is missing or not a string", k + 1))?
            .to_string();
        if let Some(extra) = t.keys().find(|key| *key != "name" && *key != "position") {
            return Err(format!("target `{name}`: unknown key `{extra}` (known: name, position)"));
        }
        let pos = t
            .get("position")
            .and_then(|v| v.as_array())
            .filter(|a| a.len() == 3)
            .ok_or_else(|| format!("target `{name}`: `position` must be an array of 3 numbers (mm)"))?;
        let mut position = [0.0; 3];
        for (slot, v) in position.iter_mut().zip(pos) {
            *slot = v
                .as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("target `{name}`: `position` must hold finite numbers"))?;
        }
        out.push(Target { name, position });
    }
    Ok(out)
}

/// Writes targets in the format [`parse_targets`] reads, each with a comment (e.g. its
/// standard deviations) when `notes` has one.
pub fn targets_to_toml(targets: &[Target], notes: &[String]) -> String {
    let mut s = String::new();
    for (k, t) in targets.iter().enumerate() {
        s.push_str("[[target]]\n");
        if let Some(n) = notes.get(k).filter(|n| !n.is_empty()) {
            s.push_str(&format!("# {n}\n"));
        }
        s.push_str(&format!("name = \"{}\"\n", t.name));
        s.push_str(&format!("position = [{:?}, {:?}, {:?}]\n\n", t.position[0], t.position[1], t.position[2]));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_round_trip_and_bad_files_name_what_is_wrong() {
        let t = vec![
            Target { name: "t1".into(), position: [80.0, 0.0, 25.000000000000004] },
            Target { name: "b".into(), position: [-40.0, 69.3, 25.0] },
        ];
        assert_eq!(parse_targets(&targets_to_toml(&t, &["std 0.01".into()])).unwrap(), t);
        for (text, want) in [
            ("x = 1", "unknown key `x`"),
            ("[[target]]\nposition = [1, 2, 3]", "`name`"),
            ("[[target]]\nname = \"a\"\nposition = [1, 2]", "array of 3"),
            ("[[target]]\nname = \"a\"\nposition = [1, 2, 3]\nsize = 2", "unknown key `size`"),
            ("[[target]]\nname = \"a\"\nposition = [1, \"x\", 3]", "finite numbers"),
            ("not toml [", "not valid TOML"),
        ] {
            let e = parse_targets(text).unwrap_err();
            assert!(e.contains(want), "{text:?}: {e}");
        }
    }
}
