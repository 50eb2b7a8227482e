//! `tlpm verify VECDIR`: checks the batch commands against a directory of reference vectors
//! (`ik.json`, `fk.json`, `jacobian.json`, `interference.json`, as in `tests/vectors/`), in
//! process or through a server, with the tolerances of `docs/model.md` §9.
//!
//! Each op goes through the same path a user's CSV takes: the cases are written as a CSV file,
//! the command reads it and writes its CSV answer, and the answer is read back by column name
//! and compared. The geometry comes from the vector file (written as the geometry TOML of
//! `docs/cli.md`: `--print-geometry` prints it, so that a server can be started on it).

use super::args::BatchArgs;
use super::args::ConnArgs;
use crate::backend::Backend;
use crate::error::CliError;
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use tlpm_core::Geometry;

/// The ops a vector directory holds, with their file names.
pub const OPS: [(&str, &str); 4] =
    [("ik", "ik.json"), ("fk", "fk.json"), ("jacobian", "jacobian.json"), ("check", "interference.json")];

/// Reads a reference vector file (Python's JSON, which writes non-finite numbers bare).
pub fn read_vectors(path: &Path) -> Result<Value, CliError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::Input(format!("cannot read {}: {e}", path.display())))?;
    let text = text.replace("-Infinity", "\"-inf\"").replace("Infinity", "\"inf\"").replace("NaN", "\"nan\"");
    serde_json::from_str(&text).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))
}

fn num(v: &Value) -> f64 {
    match v {
        Value::String(s) => s.parse().unwrap_or(f64::NAN),
        _ => v.as_f64().unwrap_or(f64::NAN),
    }
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array().map(|a| a.iter().map(num).collect()).unwrap_or_default()
}

/// The geometry TOML of a vector file's `geometry` object (radians → `_deg` keys).
pub fn geometry_toml(g: &Value) -> Result<String, CliError> {
    let obj = g.as_object().ok_or_else(|| CliError::Input("the vector file has no `geometry` object".into()))?;
    // The geometry file's keys, in contract order (the encoder offsets last, where present);
    // `_deg` keys hold the vector file's radians (named without the suffix) in degrees.
    let keys = tlpm_core::geometry::KEYS.map(|k| k.name);
    let mut out = String::new();
    for toml_key in keys {
        let (json_key, deg) = match toml_key.strip_suffix("_deg") {
            Some(k) => (k, true),
            None => (toml_key, false),
        };
        let Some(v) = obj.get(json_key) else { continue };
        let conv = |x: f64| if deg { x.to_degrees() } else { x };
        let text = match v {
            Value::Array(a) if toml_key == "modes" => {
                let m: Vec<String> = a.iter().map(|x| format!("{}", num(x) as i64)).collect();
                format!("[{}]", m.join(", "))
            }
            Value::Array(a) => {
                let xs: Vec<String> = a.iter().map(|x| format!("{:?}", conv(num(x)))).collect();
                format!("[{}]", xs.join(", "))
            }
            other => format!("{:?}", conv(num(other))),
        };
        out.push_str(&format!("{toml_key} = {text}\n"));
    }
    // World and tool frames, where the vector file has them: a `frame` object (or top-level
    // keys) `base_in_world` and `tool`, each `{ position, orientation }` or 7 numbers.
    let frame = obj.get("frame").and_then(Value::as_object).unwrap_or(obj);
    let mut lines = Vec::new();
    for name in tlpm_core::frame::FRAME_KEYS {
        let Some(f) = frame.get(name) else { continue };
        let all = nums(f);
        let (p, q) = match f {
            Value::Array(_) if all.len() == 7 => (all[..3].to_vec(), all[3..].to_vec()),
            _ => (nums(&f["position"]), nums(&f["orientation"])),
        };
        let list = |xs: &[f64]| xs.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(", ");
        let mut parts = Vec::new();
        if !p.is_empty() {
            parts.push(format!("position = [{}]", list(&p)));
        }
        if !q.is_empty() {
            parts.push(format!("orientation = [{}]", list(&q)));
        }
        lines.push(format!("{name} = {{ {} }}\n", parts.join(", ")));
    }
    if !lines.is_empty() {
        out.push_str("\n[frame]\n");
        out.extend(lines);
    }
    Ok(out)
}

/// A scratch directory removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Result<TempDir, CliError> {
        static COUNT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let k = COUNT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let d = std::env::temp_dir().join(format!("tlpm-verify-{}-{k}", std::process::id()));
        std::fs::create_dir_all(&d)?;
        Ok(TempDir(d))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One output row, by column name.
type Row = HashMap<String, String>;

/// Runs batch command `op` on CSV `rows` under `header` and reads its CSV answer back.
fn run_op(b: &mut Backend, dir: &Path, op: &str, header: &[&str], rows: &[Vec<f64>]) -> Result<Vec<Row>, CliError> {
    let (input, output) = (dir.join(format!("{op}-in.csv")), dir.join(format!("{op}-out.csv")));
    let mut text = header.join(",") + "\n";
    for r in rows {
        let fields: Vec<String> = r.iter().map(|x| format!("{x:?}")).collect();
        text.push_str(&fields.join(","));
        text.push('\n');
    }
    std::fs::write(&input, text)?;
    let io = BatchArgs {
        conn: ConnArgs { local: false, service: None, remote: None, remote_config: None, geometry: None },
        input: Some(input),
        output: Some(output.clone()),
    };
    match op {
        "ik" => super::batch::ik(b, &io, &tlpm_core::ops::Options::NONE)?,
        "fk" => super::batch::fk_all(b, &io)?,
        "jacobian" => super::batch::jacobian(b, &io)?,
        _ => super::batch::check(b, &io)?,
    }
    let mut rdr = csv::Reader::from_path(&output).map_err(|e| CliError::Input(format!("{op} output: {e}")))?;
    let names: Vec<String> =
        rdr.headers().map_err(|e| CliError::Input(e.to_string()))?.iter().map(String::from).collect();
    rdr.records()
        .map(|r| {
            let r = r.map_err(|e| CliError::Input(format!("{op} output: {e}")))?;
            Ok(names.iter().cloned().zip(r.iter().map(String::from)).collect())
        })
        .collect()
}

fn field(o: &Row, k: &str) -> f64 {
    o.get(k).map_or(f64::NAN, |s| s.parse().unwrap_or(f64::NAN))
}

fn flags(o: &Row) -> Vec<&str> {
    o.get("status").map_or(vec![], |s| s.split('|').filter(|f| !f.is_empty() && *f != "ok").collect())
}

fn angdiff(a: f64, b: f64) -> f64 {
    ((a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI).abs()
}

const POSE: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];
const INPUTS: [&str; 6] = ["l1", "l2", "l3", "phi1", "phi2", "phi3"];

fn check_ik(cases: &[Value], out: &[Row]) -> Vec<String> {
    let mut bad = vec![];
    for (k, (c, o)) in cases.iter().zip(out).enumerate() {
        let fl = flags(o);
        let (l, phi) = (nums(&c["l"]), nums(&c["phi"]));
        for i in 0..3 {
            let got = field(o, &format!("l{}", i + 1));
            if !((got - l[i]).abs() <= 1e-7) {
                bad.push(format!("row {k} l{} {got} != {}", i + 1, l[i]));
            }
        }
        if c["orientation_reachable"].as_bool() == Some(true) {
            for i in 0..3 {
                let got = field(o, &format!("phi{}", i + 1));
                if !(angdiff(got, phi[i]) <= 1e-9) {
                    bad.push(format!("row {k} phi{} {got} != {}", i + 1, phi[i]));
                }
            }
            if fl.contains(&"unreachable") {
                bad.push(format!("row {k} flagged unreachable but is reachable"));
            }
        } else if !fl.contains(&"unreachable") {
            bad.push(format!("row {k} unreachable orientation not flagged ({:?})", o.get("status")));
        }
        if (c["stroke_ok"].as_bool() != Some(true)) != fl.contains(&"out_of_stroke") {
            bad.push(format!("row {k} out_of_stroke flag wrong ({:?})", o.get("status")));
        }
    }
    bad
}

fn quat_close(a: &[f64], b: &[f64], tol: f64) -> bool {
    let d1 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let d2 = a.iter().zip(b).map(|(x, y)| (x + y).abs()).fold(0.0, f64::max);
    d1.min(d2) <= tol
}

fn check_fk(cases: &[Value], out: &[Row]) -> Vec<String> {
    let mut by_row: HashMap<usize, Vec<&Row>> = HashMap::new();
    for o in out {
        let r = o.get("row").and_then(|r| r.parse().ok()).unwrap_or(usize::MAX);
        by_row.entry(r).or_default().push(o);
    }
    let mut bad = vec![];
    for (k, c) in cases.iter().enumerate() {
        let all = by_row.get(&k).cloned().unwrap_or_default();
        let rows: Vec<&Row> = all.iter().copied().filter(|o| !flags(o).contains(&"no_assembly")).collect();
        let exp = c["solutions"].as_array().cloned().unwrap_or_default();
        if rows.len() != exp.len() {
            bad.push(format!("row {k}: {} solutions, expected {}", rows.len(), exp.len()));
            continue;
        }
        let mut used = vec![false; rows.len()];
        for s in &exp {
            let want = nums(&s["pose"]);
            let hit = rows.iter().enumerate().position(|(j, o)| {
                !used[j]
                    && o.get("branch").map(String::as_str) == s["branch"].as_str()
                    && (0..3).all(|i| (field(o, POSE[i]) - want[i]).abs() <= 1e-6)
                    && quat_close(&(3..7).map(|i| field(o, POSE[i])).collect::<Vec<_>>(), &want[3..], 1e-7)
            });
            match hit {
                Some(j) => used[j] = true,
                None => bad.push(format!("row {k}: expected solution {} {want:?} not found", s["branch"])),
            }
        }
        if exp.is_empty() && !all.iter().any(|o| flags(o).contains(&"no_assembly")) {
            bad.push(format!("row {k}: no solution expected and no_assembly not reported"));
        }
    }
    bad
}

fn check_jacobian(cases: &[Value], out: &[Row]) -> Vec<String> {
    let mut bad = vec![];
    for (k, (c, o)) in cases.iter().zip(out).enumerate() {
        if let Some(j) = c.get("J").and_then(Value::as_array) {
            let j: Vec<Vec<f64>> = j.iter().map(nums).collect();
            let scale = j.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
            let err = (0..36).map(|i| (field(o, &format!("j{}{}", i / 6 + 1, i % 6 + 1)) - j[i / 6][i % 6]).abs());
            let err = err.fold(0.0, f64::max);
            if !(err <= 1e-6 * scale) {
                bad.push(format!("row {k} J error {err:.3e} (scale {scale:.3e})"));
            }
        }
        for (key, col) in [("det_Jdir", "det_jdir"), ("det_D", "det_d"), ("det_B", "det_b")] {
            let (e, got) = (num(&c[key]), field(o, col));
            if !((got - e).abs() <= 1e-6 * e.abs().max(1.0)) {
                bad.push(format!("row {k} {col} {got} != {e}"));
            }
        }
        let (det, cond) = (num(&c["det_Jdir"]), num(&c["cond_Jdir"]));
        if det.abs() > 1e-6 && !((field(o, "cond_jdir") - cond).abs() <= 1e-6 * cond) {
            bad.push(format!("row {k} cond_jdir {} != {cond}", field(o, "cond_jdir")));
        }
    }
    bad
}

fn check_check(cases: &[Value], out: &[Row]) -> Vec<String> {
    let mut bad = vec![];
    let pairs = ["12", "23", "31"];
    for (k, (c, o)) in cases.iter().zip(out).enumerate() {
        for i in 0..3 {
            for t in ["theta1", "theta2"] {
                let (got, want) = (field(o, &format!("{t}_{}", i + 1)), nums(&c[t])[i]);
                if !(angdiff(got, want) <= 1e-9) {
                    bad.push(format!("row {k} {t}_{} {got} != {want}", i + 1));
                }
            }
            for (col, key) in [("dz", "Dz"), ("ds", "Ds"), ("dzs", "Dzs")] {
                let (got, want) = (field(o, &format!("{col}_{}", pairs[i])), nums(&c[key])[i]);
                if !((got - want).abs() <= 1e-7) {
                    bad.push(format!("row {k} {col}_{} {got} != {want}", pairs[i]));
                }
            }
        }
        for b in ["angle_ok", "distance_ok"] {
            let got = o.get(b).is_some_and(|v| v.trim().eq_ignore_ascii_case("true"));
            if Some(got) != c[b].as_bool() {
                bad.push(format!("row {k} {b} {:?} != {}", o.get(b), c[b]));
            }
        }
    }
    bad
}

/// `tlpm verify VECDIR`: prints one line per op and a summary; an op that does not match is
/// exit 1 (after every op has run).
pub fn run(dir: &Path, conn: &ConnArgs, ops: &[String], print_geometry: bool) -> Result<(), CliError> {
    let dir_name = dir.file_name().map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into());
    let mut results = vec![];
    let mut current: Option<Backend> = None;
    for (op, file) in OPS {
        if !ops.is_empty() && !ops.iter().any(|o| o == op) {
            continue;
        }
        let vec = read_vectors(&dir.join(file))?;
        let toml = geometry_toml(&vec["geometry"])?;
        if print_geometry {
            return crate::text::print(&toml);
        }
        let g = Geometry::from_toml_str(&toml)
            .map_err(|e| CliError::Input(format!("{}: {e}", dir.join(file).display())))?;
        // One backend (one connection) serves every op of the same geometry.
        if current.as_ref().is_none_or(|b: &Backend| b.geometry().fingerprint() != g.fingerprint()) {
            current = Some(open_for(dir, conn, g)?);
        }
        let b = current.as_mut().expect("opened above");
        let cases = vec["cases"].as_array().cloned().unwrap_or_default();
        let tmp = TempDir::new()?;
        let bad = match op {
            "ik" => {
                let rows: Vec<Vec<f64>> = cases.iter().map(|c| nums(&c["pose"])).collect();
                let out = run_op(b, &tmp.0, op, &POSE, &rows)?;
                count_then(out.len(), cases.len(), || check_ik(&cases, &out))
            }
            "fk" => {
                let rows: Vec<Vec<f64>> =
                    cases.iter().map(|c| nums(&c["l"]).into_iter().chain(nums(&c["phi"])).collect()).collect();
                let out = run_op(b, &tmp.0, op, &INPUTS, &rows)?;
                check_fk(&cases, &out)
            }
            "jacobian" => {
                let rows: Vec<Vec<f64>> = cases.iter().map(|c| nums(&c["pose"])).collect();
                let out = run_op(b, &tmp.0, op, &POSE, &rows)?;
                count_then(out.len(), cases.len(), || check_jacobian(&cases, &out))
            }
            _ => {
                let rows: Vec<Vec<f64>> = cases.iter().map(|c| nums(&c["pose"])).collect();
                let out = run_op(b, &tmp.0, op, &POSE, &rows)?;
                count_then(out.len(), cases.len(), || check_check(&cases, &out))
            }
        };
        match bad.first() {
            None => println!("{op}: ok ({} cases)", cases.len()),
            Some(first) => println!("{op}: {} mismatches, first: {first} ({} cases)", bad.len(), cases.len()),
        }
        results.push(bad.is_empty());
    }
    let ok = results.iter().filter(|&&r| r).count();
    println!("{dir_name}: {ok}/{} ops match the reference", results.len());
    if ok == results.len() {
        Ok(())
    } else {
        Err(CliError::Input(format!("{} of {} ops do not match the reference", results.len() - ok, results.len())))
    }
}

/// The backend `tlpm verify` checks: in process on `g`, or the server of `--service`, which must
/// serve `g`.
fn open_for(dir: &Path, conn: &ConnArgs, g: Geometry) -> Result<Backend, CliError> {
    if conn.local || (conn.service.is_none() && conn.remote.is_none()) {
        return Ok(crate::backend::local(g));
    }
    let remote = conn.remote.as_deref().map(|e| (e, conn.remote_config.as_deref()));
    let b = crate::backend::open(false, conn.service.as_deref(), remote, None)?;
    if b.geometry().fingerprint() != g.fingerprint() {
        return Err(CliError::Service(format!(
            "service `{}` serves geometry {:016x}, the vectors' geometry is {:016x} (start the server with \
             `--geometry` from `tlpm verify {} --print-geometry`)",
            conn.service.as_deref().unwrap_or(crate::backend::DEFAULT_SERVICE),
            b.geometry().fingerprint(),
            g.fingerprint(),
            dir.display()
        )));
    }
    Ok(b)
}

fn count_then(got: usize, want: usize, check: impl FnOnce() -> Vec<String>) -> Vec<String> {
    if got != want { vec![format!("{got} rows for {want} inputs")] } else { check() }
}
