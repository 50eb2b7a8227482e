//! `tlpm calibrate` end to end through the real binaries: plan, simulate, calibrate, then the
//! identified geometry file used by `tlpm ik --geometry` and by a `tlpm-server`.

mod common;
use common::*;
use serde_json::Value;
use std::path::Path;

fn truth_file() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/calibration/truth.toml")
}

fn ok(args: &[&str]) -> String {
    let (code, out, err) = tlpm(args, "");
    assert_eq!(code, Some(0), "tlpm {args:?}: {err}");
    out
}

/// `tlpm ik` of a pose file → the six readings of every row.
fn readings(args: &[&str]) -> Vec<[f64; 6]> {
    ok(args)
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<f64> = l.split(',').take(6).map(|x| x.parse().unwrap()).collect();
            std::array::from_fn(|k| f[k])
        })
        .collect()
}

fn rms(a: &[[f64; 6]], b: &[[f64; 6]], range: std::ops::Range<usize>) -> f64 {
    let s: f64 = a.iter().zip(b).map(|(x, y)| range.clone().map(|k| (x[k] - y[k]).powi(2)).sum::<f64>()).sum();
    (s / (range.len() * a.len()) as f64).sqrt()
}

#[test]
fn plan_simulate_calibrate_and_the_geometry_file_predicts_held_out_readings() {
    let dir = tempdir("calibrate");
    let p = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let truth = truth_file().to_string_lossy().into_owned();
    let summary = ok(&["calibrate", "--plan", "200", "--output", &p("poses.csv"), "--json"]);
    let plan: Value = serde_json::from_str(summary.trim()).unwrap();
    assert!(plan["index"].as_f64().unwrap() > plan["random_index"].as_f64().unwrap(), "{plan}");
    ok(&["calibrate", "--simulate", &truth, "--poses", &p("poses.csv"), "--output", &p("meas.csv")]);
    let out = ok(&[
        "calibrate",
        "--input",
        &p("meas.csv"),
        "--output",
        &p("cal.toml"),
        "--residuals",
        &p("res.csv"),
        "--json",
    ]);
    let j: Value = serde_json::from_str(&out).unwrap();
    for key in [
        "params",
        "std",
        "rms_before",
        "rms_after",
        "iterations",
        "singular_values",
        "condition",
        "unidentifiable",
        "outliers",
        "rows_used",
        "rows_rejected",
    ] {
        assert!(j.get(key).is_some(), "no `{key}` in {j}");
    }
    assert_eq!(j["params"].as_object().unwrap().len(), 27);
    assert!(j["rows_used"].as_u64().unwrap() >= 190, "{}", j["rows_used"]);
    assert!(j["unidentifiable"].as_array().unwrap().is_empty());
    assert!(j["rms_before"]["l_mm"].as_f64().unwrap() > 0.2 && j["rms_after"]["l_mm"].as_f64().unwrap() < 0.01);
    // Every parameter recovered: the truth file's values, within 0.1 mm and 0.02°.
    let t = tlpm_core::Geometry::from_toml_file(&truth_file()).unwrap();
    for i in 0..3 {
        let x = tlpm_core::calib::model::limb_params(&t, i);
        for (k, key) in tlpm_core::calib::model::PARAM_KEYS.iter().enumerate() {
            let name = format!("{key}[{}]", i + 1);
            let got = j["params"][&name].as_f64().unwrap();
            let want = if tlpm_core::calib::model::is_angle(k) { x[k].to_degrees() } else { x[k] };
            let tol = if tlpm_core::calib::model::is_angle(k) { 0.02 } else { 0.1 };
            assert!((got - want).abs() < tol, "{name}: {got} vs {want}");
            let std = j["std"][&name].as_f64().unwrap();
            assert!(std > 0.0 && std < tol, "{name}: std {std}");
        }
    }
    let res = std::fs::read_to_string(p("res.csv")).unwrap();
    assert!(res.starts_with("row,used,before_l1_mm"), "{res}");
    assert!(res.lines().count() > 190);

    // Held-out poses: the identified file predicts the true readings at the noise level, and
    // ten times closer than the nominal geometry.
    ok(&["calibrate", "--plan", "60", "--seed", "9", "--output", &p("held.csv")]);
    let held = p("held.csv");
    let truth_r = readings(&["ik", "--local", "--geometry", &truth, "--input", &held]);
    let cal_r = readings(&["ik", "--local", "--geometry", &p("cal.toml"), "--input", &held]);
    let nom_r = readings(&["ik", "--local", "--input", &held]);
    let (cl, nl) = (rms(&cal_r, &truth_r, 0..3), rms(&nom_r, &truth_r, 0..3));
    let (cp, np) = (rms(&cal_r, &truth_r, 3..6), rms(&nom_r, &truth_r, 3..6));
    assert!(cl < 0.01 && cl * 10.0 < nl, "l: calibrated {cl} mm, nominal {nl} mm");
    assert!(cp < 2e-4 && cp * 10.0 < np, "phi: calibrated {cp} rad, nominal {np} rad");

    // The file serves: a tlpm-server on it answers as `--local --geometry` does.
    let service = unique("cal");
    let _server = Server::start(&service, Some(&dir.join("cal.toml")));
    let served = readings(&["ik", "--service", &service, "--input", &held]);
    assert_eq!(served, cal_r);
}

#[test]
fn bad_rows_are_rejected_with_reasons_and_bad_files_are_exit_1() {
    let dir = tempdir("calibrate-bad");
    let p = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let truth = truth_file().to_string_lossy().into_owned();
    ok(&["calibrate", "--plan", "80", "--output", &p("poses.csv")]);
    ok(&["calibrate", "--simulate", &truth, "--poses", &p("poses.csv"), "--output", &p("meas.csv")]);
    let text = std::fs::read_to_string(p("meas.csv")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let n = lines.len() - 1;
    let bad_rows = [
        "nan,0,0,0,0,0,0,0,0,1,0,0,0",
        "0,0,0,0,0,0,0,0,0,1.2,0,0,0",
        "0,0,0,0,0,0,abc,0,0,1,0,0,0",
        "0,0,0",
        "0,0,0,0,0,0,0,0,4000,1,0,0,0",
    ];
    lines.extend(bad_rows.iter().map(|s| s.to_string()));
    std::fs::write(p("bad.csv"), lines.join("\n") + "\n").unwrap();
    let j: Value = serde_json::from_str(&ok(&["calibrate", "--input", &p("bad.csv"), "--json"])).unwrap();
    let rejected = j["rows_rejected"].as_array().unwrap();
    let rows: Vec<u64> = rejected.iter().map(|r| r["row"].as_u64().unwrap()).collect();
    let want: Vec<u64> = (n as u64 + 1..=n as u64 + 5).collect();
    assert_eq!(rows, want, "{rejected:?}");
    let reasons: Vec<&str> = rejected.iter().map(|r| r["reason"].as_str().unwrap()).collect();
    for (reason, want) in reasons.iter().zip(["finite", "quaternion", "not a number", "missing", "not reachable"]) {
        assert!(reason.contains(want), "{reason:?} should say {want:?}");
    }
    assert!(j["rows_used"].as_u64().unwrap() >= n as u64 - 3);

    // Fewer usable rows than parameters, a missing column, no file, a fit stopped early.
    let few: Vec<String> = text.lines().take(11).map(String::from).collect();
    std::fs::write(p("few.csv"), few.join("\n") + "\n").unwrap();
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("few.csv")], "");
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("10 usable measurement rows for 27 parameters"), "{err}");
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("few.csv"), "--params", "offsets"], "");
    assert_eq!(code, Some(0), "6 parameters from 10 rows: {err}");
    std::fs::write(p("nocol.csv"), "l1,l2,l3,phi1,phi2,phi3,x,y,z,qw,qx,qy\n0,0,0,0,0,0,0,0,0,1,0,0\n").unwrap();
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("nocol.csv")], "");
    assert_eq!(code, Some(1));
    assert!(err.contains("lacks column `qz`"), "{err}");
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("none.csv")], "");
    assert_eq!(code, Some(1));
    assert!(err.contains("cannot read"), "{err}");
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("meas.csv"), "--max-iterations", "1"], "");
    assert_eq!(code, Some(1));
    assert!(err.contains("diverged") && err.contains("did not converge"), "{err}");
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("meas.csv"), "--params", "L[4]"], "");
    assert_eq!(code, Some(1));
    assert!(err.contains("limb index"), "{err}");
}
