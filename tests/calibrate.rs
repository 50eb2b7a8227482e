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

fn example(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/calibration").join(name).to_string_lossy().into_owned()
}

fn json(args: &[&str]) -> Value {
    serde_json::from_str(&ok(args)).unwrap_or_else(|e| panic!("tlpm {args:?}: not JSON: {e}"))
}

/// Plan 200 poses and 100 held-out ones; simulate both with a tracker in a random frame.
fn tracker_data(dir: &Path, targets: bool) -> (String, String) {
    let p = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let truth = truth_file().to_string_lossy().into_owned();
    ok(&["calibrate", "--plan", "200", "--output", &p("poses.csv")]);
    ok(&["calibrate", "--plan", "100", "--seed", "9", "--output", &p("held.csv")]);
    let true_targets = example("targets-true.toml");
    for (poses, out) in [("poses.csv", "meas.csv"), ("held.csv", "fresh.csv")] {
        let mut args = vec!["calibrate", "--simulate", &truth, "--poses", &*Box::leak(p(poses).into_boxed_str())];
        args.extend(["--random-frame", "--seed", "5", "--noise-mm", "0.01", "--output"]);
        args.push(Box::leak(p(out).into_boxed_str()));
        if targets {
            args.extend(["--targets", &*Box::leak(true_targets.clone().into_boxed_str())]);
        }
        ok(&args);
    }
    (p("meas.csv"), p("fresh.csv"))
}

#[test]
fn targets_in_a_tracker_frame_calibrate_ten_times_closer_than_registration_alone() {
    let dir = tempdir("calibrate-targets");
    let p = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let (meas, fresh) = tracker_data(&dir, true);
    let head = std::fs::read_to_string(&meas).unwrap();
    assert!(head.starts_with("l1,l2,l3,phi1,phi2,phi3,t1_x,t1_y,t1_z,t2_x,t2_y,t2_z,t3_x,t3_y,t3_z\n"), "{head:.120}");
    let drawing = example("targets.toml");
    let j = json(&[
        "calibrate",
        "--input",
        &meas,
        "--targets",
        &drawing,
        "--output",
        &p("cal.toml"),
        "--targets-out",
        &p("ids.toml"),
        "--residuals",
        &p("res.csv"),
        "--json",
    ]);
    assert_eq!(j["residual"], "forward");
    assert_eq!(j["frame"]["fitted"], true);
    let conv: Vec<&str> = j["convention"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert_eq!(conv.len(), 5, "{conv:?}");
    for name in ["eta1_deg[1]", "h[1]", "eta2_deg[1]", "beta2_deg[1]", "eta2_deg[2]"] {
        assert!(conv.contains(&name), "{name} not held by the convention: {conv:?}");
        assert!(j["std"][name].is_null(), "{name} is held: no std");
    }
    let targets = j["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 3);
    for t in targets {
        for k in 0..3 {
            let s = t["std"][k].as_f64().unwrap();
            assert!(s > 0.0 && s < 0.05, "{t}");
        }
    }
    assert!(j["frame"]["base_in_world_std"]["position_mm"][0].as_f64().unwrap() < 0.1);
    assert!(j["rms_after"]["target_mm"].as_f64().unwrap() < 0.03, "{}", j["rms_after"]);
    let res = std::fs::read_to_string(p("res.csv")).unwrap();
    assert!(res.starts_with("row,used,before_t1_x_mm"), "{res:.80}");
    let cal = std::fs::read_to_string(p("cal.toml")).unwrap();
    assert!(cal.contains("[frame]") && cal.contains("base_in_world"), "{cal}");

    // Held-out rows: the calibrated file and identified targets predict the targets within
    // 0.05 mm RMS, ten times closer than the registration alone on the nominal geometry.
    let v = json(&[
        "calibrate",
        "--validate",
        "--geometry",
        &p("cal.toml"),
        "--targets",
        &p("ids.toml"),
        "--input",
        &fresh,
        "--json",
    ]);
    let reg = json(&[
        "calibrate",
        "--input",
        &meas,
        "--targets",
        &drawing,
        "--params",
        "frame",
        "--output",
        &p("reg.toml"),
        "--targets-out",
        &p("reg-targets.toml"),
        "--json",
    ]);
    assert!(reg["unidentifiable"].as_array().unwrap().is_empty() && reg["fixed"].as_array().unwrap().len() == 27);
    let r = json(&[
        "calibrate",
        "--validate",
        "--geometry",
        &p("reg.toml"),
        "--targets",
        &p("reg-targets.toml"),
        "--input",
        &fresh,
        "--json",
    ]);
    let (a, b) = (v["rms_target_mm"].as_f64().unwrap(), r["rms_target_mm"].as_f64().unwrap());
    assert!(a < 0.05 && 10.0 * a < b, "calibrated {a} mm, registration alone {b} mm");
    assert!(v["worst_target_mm"].as_f64().unwrap() < 0.1, "{v}");
    assert!(v["rows_used"].as_u64().unwrap() >= 95);

    // The calibrated file serves: the server's world-frame IK of a measured pose's TCP equals
    // the in-process one.
    let service = unique("cal-targets");
    let _server = Server::start(&service, Some(&dir.join("cal.toml")));
    let held = p("held.csv");
    let served = readings(&["ik", "--service", &service, "--input", &held]);
    let local = readings(&["ik", "--local", "--geometry", &p("cal.toml"), "--input", &held]);
    assert_eq!(served, local);
}

#[test]
fn a_6dof_probe_in_a_tracker_frame_calibrates_with_both_residuals() {
    let dir = tempdir("calibrate-probe");
    let p = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let (meas, fresh) = tracker_data(&dir, false);
    let reg = json(&["calibrate", "--input", &meas, "--params", "frame", "--output", &p("reg.toml"), "--json"]);
    assert_eq!(reg["frame"]["fitted"], true);
    let r = json(&["calibrate", "--validate", "--geometry", &p("reg.toml"), "--input", &fresh, "--json"]);
    for residual in ["inverse", "forward"] {
        let out = p(&format!("cal-{residual}.toml"));
        // auto: the registration is far from the nominal frames, so the frames are fitted.
        let j = json(&["calibrate", "--input", &meas, "--residual", residual, "--output", &out, "--json"]);
        assert_eq!(j["frame"]["fitted"], true, "{residual}");
        assert_eq!(j["residual"], residual);
        assert!(j["frame"]["tool_std"]["position_mm"][0].as_f64().unwrap() < 0.1, "{}", j["frame"]);
        let v = json(&["calibrate", "--validate", "--geometry", &out, "--input", &fresh, "--json"]);
        let (a, b) = (v["rms_position_mm"].as_f64().unwrap(), r["rms_position_mm"].as_f64().unwrap());
        assert!(a < 0.05 && 10.0 * a < b, "{residual}: calibrated {a} mm, registration alone {b} mm");
        assert!(v["rms_orientation_deg"].as_f64().unwrap() < 0.01, "{v}");
        assert!(v["rms_stroke_mm"].as_f64().unwrap() < 0.03, "{v}");
    }
    // --frame nominal on tracker data: every pose is out of reach of the base frame.
    let (code, _, err) = tlpm(&["calibrate", "--input", &meas, "--frame", "nominal"], "");
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("usable measurement rows"), "{err}");
}

#[test]
fn bad_tracker_rows_are_rejected_with_reasons_and_bad_inputs_exit_1() {
    let dir = tempdir("calibrate-tracker-bad");
    let p = |f: &str| dir.join(f).to_string_lossy().into_owned();
    let (meas, _) = tracker_data(&dir, true);
    let drawing = example("targets.toml");
    let text = std::fs::read_to_string(&meas).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let n = lines.len() - 1;
    let good: Vec<String> = lines[1].split(',').map(String::from).collect();
    let with = |k: usize, v: &str| {
        let mut f = good.clone();
        f[k] = v.to_string();
        f.join(",")
    };
    let same_point = {
        let mut f = good.clone();
        for k in 0..3 {
            f[9 + k] = f[6 + k].clone();
        }
        f.join(",")
    };
    let bad_rows = [
        with(7, "nan"),
        with(9, ""),
        good[..12].join(","),
        same_point,
        with(12, &(good[12].parse::<f64>().unwrap() + 30.0).to_string()),
        with(0, "5000"),
    ];
    lines.extend(bad_rows.iter().cloned());
    std::fs::write(p("bad.csv"), lines.join("\n") + "\n").unwrap();
    let j = json(&["calibrate", "--input", &p("bad.csv"), "--targets", &drawing, "--json"]);
    let rejected = j["rows_rejected"].as_array().unwrap();
    let rows: Vec<u64> = rejected.iter().map(|r| r["row"].as_u64().unwrap()).collect();
    let want: Vec<u64> = (n as u64 + 1..=n as u64 + 6).collect();
    assert_eq!(rows, want, "{rejected:?}");
    let reasons: Vec<&str> = rejected.iter().map(|r| r["reason"].as_str().unwrap()).collect();
    for (reason, want) in reasons.iter().zip([
        "finite",
        "`t2_x` is empty",
        "missing",
        "closer than their noise",
        "the drawing says",
        "outside the stroke",
    ]) {
        assert!(reason.contains(want), "{reason:?} should say {want:?}");
    }
    assert!(j["rows_used"].as_u64().unwrap() >= n as u64 - 3);

    // Whole-input errors exit 1 with why.
    let close = p("close.toml");
    std::fs::write(
        &close,
        "[[target]]\nname = \"a\"\nposition = [0, 0, 0]\n[[target]]\nname = \"b\"\nposition = [0, 0, 0.05]\n",
    )
    .unwrap();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--targets".into(), close.clone()], "closer than their noise"),
        (vec!["--targets".into(), drawing.clone(), "--residual".into(), "inverse".into()], "forward"),
        (vec!["--targets".into(), drawing.clone(), "--frame".into(), "nominal".into()], "always fitted"),
        (vec!["--targets".into(), p("none.toml")], "cannot read"),
    ];
    for (extra, want) in cases {
        let mut args = vec!["calibrate".to_string(), "--input".into(), meas.clone()];
        args.extend(extra);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = tlpm(&args, "");
        assert_eq!(code, Some(1), "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
    }
    // A missing target column; too few rows; one target measured at one place (a line).
    let header_less = text.replacen("t3_z", "t3_w", 1);
    std::fs::write(p("nocol.csv"), header_less).unwrap();
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("nocol.csv"), "--targets", &drawing], "");
    assert_eq!(code, Some(1));
    assert!(err.contains("lacks column `t3_z`"), "{err}");
    let few: Vec<&str> = text.lines().take(4).collect();
    std::fs::write(p("few.csv"), few.join("\n") + "\n").unwrap();
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("few.csv"), "--targets", &drawing], "");
    assert_eq!(code, Some(1));
    assert!(err.contains("3 usable measurement rows for 42 parameters; at least 5 are needed"), "{err}");
    let one = p("one.toml");
    std::fs::write(&one, "[[target]]\nname = \"t1\"\nposition = [80, 0, 25]\n").unwrap();
    let row = lines[1].split(',').take(9).collect::<Vec<_>>().join(",");
    let still: Vec<String> = std::iter::once("l1,l2,l3,phi1,phi2,phi3,t1_x,t1_y,t1_z".to_string())
        .chain(std::iter::repeat_n(row, 40))
        .collect();
    std::fs::write(p("still.csv"), still.join("\n") + "\n").unwrap();
    let (code, _, err) = tlpm(&["calibrate", "--input", &p("still.csv"), "--targets", &one, "--params", "frame"], "");
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("cannot be registered") && err.contains("one line"), "{err}");
}
