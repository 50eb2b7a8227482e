//! The task: the poses a robot must serve, and what counts as serving them (docs/design.md,
//! "Task file").
//!
//! ```toml
//! kappa_max = 100        # the usable criterion's bound, as in `tlpm workspace`
//! [positions]            # one of: box, cylinder, file (mm, base frame)
//! box = { min = [-100, -100, 50], max = [100, 100, 250], resolution = 5 }
//! [orientations]         # identity plus tilt_dirs tilts of tilt_deg
//! tilt_deg = 10
//! tilt_dirs = 8
//! ```

use nalgebra::UnitQuaternion;
use std::path::Path;

/// Most task poses (positions × orientations).
pub const MAX_POSES: usize = 1_000_000;

/// A task file that cannot be used: the key at fault and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("task key `{key}`: {message}")]
pub struct TaskError {
    /// The key at fault (`positions.box.min`, …; empty for the whole file).
    pub key: String,
    /// Why.
    pub message: String,
}

fn err(key: &str, message: impl Into<String>) -> TaskError {
    TaskError { key: key.to_string(), message: message.into() }
}

/// The volumes of the workspace to compute too (`[volumes]`), on a `resolution`³ grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Volumes {
    /// Grid points per axis (as `tlpm workspace --resolution`).
    pub resolution: usize,
}

/// The parameter errors of `tolerance_mm_task` (`[tolerance]`): each length parameter (`L`,
/// `h`, `l_offset`) off by up to `mm`, each angle by up to `deg`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Length tolerance, mm.
    pub mm: f64,
    /// Angle tolerance, degrees.
    pub deg: f64,
}

/// A task: platform poses in the base frame (x y z mm, qw qx qy qz), the usable criterion's
/// bound, and what else to compute.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    /// The poses, row by row.
    pub poses: Vec<[f64; 7]>,
    /// The largest condition number that counts as usable (of `J_dir` and of the orientation
    /// block, as the workspace command).
    pub kappa_max: f64,
    /// The orientation set the positions were combined with (for the volumes).
    pub orientations: Vec<UnitQuaternion<f64>>,
    /// Whether the poses are positions × `orientations` (not a file of whole poses).
    pub from_positions: bool,
    /// The workspace volumes, when asked for.
    pub volumes: Option<Volumes>,
    /// The tolerance index, when asked for.
    pub tolerance: Option<Tolerance>,
}

fn number(key: &str, v: &toml::Value) -> Result<f64, TaskError> {
    let x = match v {
        toml::Value::Float(x) => *x,
        toml::Value::Integer(i) => *i as f64,
        other => return Err(err(key, format!("must be a number, found {}", other.type_str()))),
    };
    if x.is_finite() { Ok(x) } else { Err(err(key, format!("must be a finite number, found {x}"))) }
}

fn count(key: &str, v: &toml::Value, lo: usize, hi: usize) -> Result<usize, TaskError> {
    match v {
        toml::Value::Integer(i) if (lo as i64..=hi as i64).contains(i) => Ok(*i as usize),
        toml::Value::Integer(i) => Err(err(key, format!("must be within {lo}..={hi}, found {i}"))),
        other => Err(err(key, format!("must be an integer, found {}", other.type_str()))),
    }
}

fn triple(key: &str, v: &toml::Value) -> Result<[f64; 3], TaskError> {
    let a = v.as_array().ok_or_else(|| err(key, "must be an array of 3 numbers"))?;
    if a.len() != 3 {
        return Err(err(key, format!("must be an array of 3 numbers, found {}", a.len())));
    }
    let mut out = [0.0; 3];
    for (k, x) in a.iter().enumerate() {
        out[k] = number(key, x)?;
    }
    Ok(out)
}

fn table<'a>(key: &str, v: &'a toml::Value) -> Result<&'a toml::Table, TaskError> {
    v.as_table().ok_or_else(|| err(key, format!("must be a table, found {}", v.type_str())))
}

/// Refuses keys of `t` not in `known`.
fn only(prefix: &str, t: &toml::Table, known: &[&str]) -> Result<(), TaskError> {
    for k in t.keys() {
        if !known.contains(&k.as_str()) {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            return Err(err(&key, format!("unknown key (known: {})", known.join(", "))));
        }
    }
    Ok(())
}

/// `resolution` values from `a` to `b`, ends included (one value: the midpoint).
fn values(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n == 1 { vec![0.5 * (a + b)] } else { (0..n).map(|k| a + (b - a) * k as f64 / (n - 1) as f64).collect() }
}

impl Task {
    /// Parses a task file's text; `dir` resolves a relative `positions.file`.
    pub fn from_toml_str(text: &str, dir: &Path) -> Result<Task, TaskError> {
        let t: toml::Table =
            text.parse().map_err(|e: toml::de::Error| err("", format!("not valid TOML: {}", e.message().trim())))?;
        only("", &t, &["kappa_max", "positions", "orientations", "volumes", "tolerance"])?;
        let kappa_max = match t.get("kappa_max") {
            Some(v) => number("kappa_max", v)?,
            None => 100.0,
        };
        if !(kappa_max >= 1.0) {
            return Err(err("kappa_max", format!("must be at least 1 (a condition number), found {kappa_max}")));
        }
        let (tilt_deg, tilt_dirs, orient_given) = match t.get("orientations") {
            None => (0.0, 8, false),
            Some(v) => {
                let o = table("orientations", v)?;
                only("orientations", o, &["tilt_deg", "tilt_dirs"])?;
                let tilt = o.get("tilt_deg").map(|v| number("orientations.tilt_deg", v)).transpose()?.unwrap_or(0.0);
                if !(0.0..90.0).contains(&tilt) {
                    return Err(err("orientations.tilt_deg", format!("must be within [0, 90), found {tilt}")));
                }
                let dirs =
                    o.get("tilt_dirs").map(|v| count("orientations.tilt_dirs", v, 1, 360)).transpose()?.unwrap_or(8);
                (tilt, dirs, true)
            }
        };
        let orientations = tlpm_core::workspace::tilt_set(tilt_deg.to_radians(), tilt_dirs);
        let pos = t.get("positions").ok_or_else(|| err("positions", "missing: give box, cylinder or file"))?;
        let pos = table("positions", pos)?;
        only("positions", pos, &["box", "cylinder", "file"])?;
        if pos.len() != 1 {
            return Err(err("positions", format!("give exactly one of box, cylinder or file, found {}", pos.len())));
        }
        let (kind, spec) = pos.iter().next().expect("one entry");
        let key = format!("positions.{kind}");
        let mut points: Vec<[f64; 3]> = Vec::new();
        let mut whole: Option<Vec<[f64; 7]>> = None;
        match kind.as_str() {
            "box" => {
                let b = table(&key, spec)?;
                only(&key, b, &["min", "max", "resolution"])?;
                let get = |k: &str| b.get(k).ok_or_else(|| err(&format!("{key}.{k}"), "missing"));
                let lo = triple(&format!("{key}.min"), get("min")?)?;
                let hi = triple(&format!("{key}.max"), get("max")?)?;
                let n = count(&format!("{key}.resolution"), get("resolution")?, 1, 1000)?;
                for k in 0..3 {
                    if lo[k] > hi[k] {
                        return Err(err(
                            &format!("{key}.min"),
                            format!("min[{k}] = {} exceeds max[{k}] = {}", lo[k], hi[k]),
                        ));
                    }
                }
                let axes: Vec<Vec<f64>> = (0..3).map(|k| values(lo[k], hi[k], n)).collect();
                for &z in &axes[2] {
                    for &y in &axes[1] {
                        for &x in &axes[0] {
                            points.push([x, y, z]);
                        }
                    }
                }
            }
            "cylinder" => {
                let c = table(&key, spec)?;
                only(&key, c, &["radius", "z", "resolution", "center"])?;
                let get = |k: &str| c.get(k).ok_or_else(|| err(&format!("{key}.{k}"), "missing"));
                let r = number(&format!("{key}.radius"), get("radius")?)?;
                if !(r >= 0.0) {
                    return Err(err(&format!("{key}.radius"), format!("must be ≥ 0, found {r}")));
                }
                let zk = format!("{key}.z");
                let z = get("z")?.as_array().ok_or_else(|| err(&zk, "must be [z_min, z_max]"))?;
                if z.len() != 2 {
                    return Err(err(&zk, "must be [z_min, z_max]"));
                }
                let (z0, z1) = (number(&zk, &z[0])?, number(&zk, &z[1])?);
                if z0 > z1 {
                    return Err(err(&zk, format!("z_min = {z0} exceeds z_max = {z1}")));
                }
                let centre = match c.get("center") {
                    Some(v) => {
                        let a = v
                            .as_array()
                            .filter(|a| a.len() == 2)
                            .ok_or_else(|| err(&format!("{key}.center"), "must be [x, y]"))?;
                        [number(&format!("{key}.center"), &a[0])?, number(&format!("{key}.center"), &a[1])?]
                    }
                    None => [0.0, 0.0],
                };
                let n = count(&format!("{key}.resolution"), get("resolution")?, 1, 1000)?;
                let across = values(-r, r, n);
                for &zv in &values(z0, z1, n) {
                    for &y in &across {
                        for &x in &across {
                            if x * x + y * y <= r * r * (1.0 + 1e-12) {
                                points.push([centre[0] + x, centre[1] + y, zv]);
                            }
                        }
                    }
                }
            }
            _ => {
                let name = spec.as_str().ok_or_else(|| err(&key, "must be a file name (CSV)"))?;
                let path = dir.join(name);
                let (p, w) = read_pose_file(&path).map_err(|m| err(&key, m))?;
                if w.is_some() && orient_given {
                    return Err(err(
                        "orientations",
                        "the pose file gives each row's orientation (qw..qz): leave out [orientations]",
                    ));
                }
                points = p;
                whole = w;
            }
        }
        let from_positions = whole.is_none();
        let poses = match whole {
            Some(w) => w,
            None => {
                let total = points.len().saturating_mul(orientations.len());
                if total > MAX_POSES {
                    return Err(err("positions", format!("{total} task poses exceed {MAX_POSES}")));
                }
                let mut out = Vec::with_capacity(total);
                for p in &points {
                    for q in &orientations {
                        let q = q.quaternion();
                        out.push([p[0], p[1], p[2], q.w, q.i, q.j, q.k]);
                    }
                }
                out
            }
        };
        if poses.is_empty() {
            return Err(err(&key, "the task has no poses"));
        }
        let volumes = match t.get("volumes") {
            None => None,
            Some(v) => {
                let v = table("volumes", v)?;
                only("volumes", v, &["resolution"])?;
                let r = v.get("resolution").ok_or_else(|| err("volumes.resolution", "missing"))?;
                Some(Volumes { resolution: count("volumes.resolution", r, 2, 400)? })
            }
        };
        let tolerance = match t.get("tolerance") {
            None => None,
            Some(v) => {
                let v = table("tolerance", v)?;
                only("tolerance", v, &["mm", "deg"])?;
                let get = |k: &str| -> Result<f64, TaskError> {
                    let key = format!("tolerance.{k}");
                    let x = number(&key, v.get(k).ok_or_else(|| err(&key, "missing"))?)?;
                    if x >= 0.0 { Ok(x) } else { Err(err(&key, format!("must be ≥ 0, found {x}"))) }
                };
                Some(Tolerance { mm: get("mm")?, deg: get("deg")? })
            }
        };
        Ok(Task { poses, kappa_max, orientations, from_positions, volumes, tolerance })
    }

    /// Reads a task file (a relative `positions.file` is taken from the task file's folder).
    pub fn from_file(path: &Path) -> Result<Task, TaskError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| err("", format!("cannot read {}: {e}", path.display())))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Task::from_toml_str(&text, dir).map_err(|mut e| {
            e.message = format!("{} (in {})", e.message, path.display());
            e
        })
    }

    /// The poses as SoA columns (x, y, z, qw, qx, qy, qz; `n` each).
    pub fn columns(&self) -> Vec<f64> {
        let n = self.poses.len();
        let mut out = vec![0.0; 7 * n];
        for (r, p) in self.poses.iter().enumerate() {
            for k in 0..7 {
                out[k * n + r] = p[k];
            }
        }
        out
    }
}

/// A pose file's positions, or its whole poses (when it has quaternions).
type PoseFile = (Vec<[f64; 3]>, Option<Vec<[f64; 7]>>);

/// A pose file: a header naming x, y, z (and optionally qw, qx, qy, qz), a row each; the
/// positions, or the whole poses when it names the quaternion. A row that does not parse, or
/// a quaternion that is not of unit length, is an error naming its line.
fn read_pose_file(path: &Path) -> Result<PoseFile, String> {
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let header = rdr.headers().map_err(|e| format!("{}: {e}", path.display()))?.clone();
    let find = |c: &str| header.iter().position(|h| h.eq_ignore_ascii_case(c));
    let pos: Vec<usize> = ["x", "y", "z"]
        .iter()
        .map(|c| find(c).ok_or_else(|| format!("{}: the header lacks column `{c}`", path.display())))
        .collect::<Result<_, _>>()?;
    let quat: Option<Vec<usize>> = ["qw", "qx", "qy", "qz"].iter().map(|c| find(c)).collect();
    let (mut points, mut poses) = (vec![], vec![]);
    for (k, rec) in rdr.records().enumerate() {
        let line = k + 2;
        let rec = rec.map_err(|e| format!("{} line {line}: {e}", path.display()))?;
        let get = |i: usize| -> Result<f64, String> {
            let text = rec.get(i).unwrap_or("");
            let x: f64 =
                text.parse().map_err(|_| format!("{} line {line}: `{text}` is not a number", path.display()))?;
            if x.is_finite() { Ok(x) } else { Err(format!("{} line {line}: `{text}` is not finite", path.display())) }
        };
        let p = [get(pos[0])?, get(pos[1])?, get(pos[2])?];
        match &quat {
            None => points.push(p),
            Some(q) => {
                let q = [get(q[0])?, get(q[1])?, get(q[2])?, get(q[3])?];
                let norm = q.iter().map(|x| x * x).sum::<f64>().sqrt();
                if (norm - 1.0).abs() > 1e-6 {
                    return Err(format!("{} line {line}: the quaternion's norm is {norm}, not 1", path.display()));
                }
                poses.push([p[0], p[1], p[2], q[0], q[1], q[2], q[3]]);
            }
        }
        if points.len() + poses.len() > MAX_POSES {
            return Err(format!("{}: over {MAX_POSES} rows", path.display()));
        }
    }
    Ok(if quat.is_some() { (vec![], Some(poses)) } else { (points, None) })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Task, TaskError> {
        Task::from_toml_str(text, Path::new("."))
    }

    #[test]
    fn a_box_with_tilts_gives_positions_times_orientations() {
        let t = parse(
            "kappa_max = 80\n[positions]\nbox = { min = [-100, -100, 50], max = [100, 100, 250], resolution = 5 }\n\
             [orientations]\ntilt_deg = 10\ntilt_dirs = 8\n",
        )
        .unwrap();
        assert_eq!(t.poses.len(), 125 * 9);
        assert_eq!(t.kappa_max, 80.0);
        assert_eq!(t.poses[0], [-100.0, -100.0, 50.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(t.poses.last().unwrap()[..3], [100.0, 100.0, 250.0]);
        let c = parse("[positions]\ncylinder = { radius = 150, z = [50, 250], resolution = 5 }").unwrap();
        // 5 × 5 across, 12 of them (|x| or |y| = 150 off an axis) outside the circle.
        assert_eq!(c.poses.len(), 13 * 5);
        assert!(c.poses.iter().all(|p| p[0].hypot(p[1]) <= 150.0 + 1e-9));
    }

    #[test]
    fn bad_tasks_name_the_key() {
        for (text, key) in [
            ("kappa_max = 100", "positions"),
            ("[positions]\nbox = { min = [0, 0, 0], max = [1, 1], resolution = 2 }", "positions.box.max"),
            ("[positions]\nbox = { min = [0, 0, 5], max = [1, 1, 1], resolution = 2 }", "positions.box.min"),
            ("[positions]\nbox = { min = [0, 0, nan], max = [1, 1, 1], resolution = 2 }", "positions.box.min"),
            ("[positions]\nbox = { min = [0, 0, 0], max = [1, 1, 1], resolution = 0 }", "positions.box.resolution"),
            ("[positions]\nsphere = 3", "positions.sphere"),
            ("[positions]\ncylinder = { radius = -1, z = [0, 1], resolution = 2 }", "positions.cylinder.radius"),
            ("[positions]\nfile = \"/nonexistent/poses.csv\"", "positions.file"),
            ("kappa_max = 0.5\n[positions]\nbox = { min = [0, 0, 0], max = [1, 1, 1], resolution = 2 }", "kappa_max"),
            ("speed = 1\n[positions]\nbox = { min = [0, 0, 0], max = [1, 1, 1], resolution = 2 }", "speed"),
            (
                "[positions]\nbox = { min = [0, 0, 0], max = [1, 1, 1], resolution = 2 }\n[orientations]\ntilt_deg = 95",
                "orientations.tilt_deg",
            ),
        ] {
            let e = parse(text).unwrap_err();
            assert_eq!(e.key, key, "{text}: {e}");
        }
    }
}
