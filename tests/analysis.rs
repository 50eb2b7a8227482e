//! The analysis commands (`tlpm workspace`, `map`, `draw`, `sweep`) run as processes, in
//! process and through a real `tlpm-server`: figures equal either way and agree with
//! independent per-pose computations; every picture decodes, has its size and is not blank.

mod common;
use common::*;
use nalgebra::{UnitQuaternion, Vector3};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use tlpm_core::{Geometry, Pose};

fn json(out: &str) -> Value {
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("not JSON ({e}): {out}"))
}

/// Decodes a PNG and checks its size and that it shows something: at least `min_ink` of the
/// pixels are not white and there are many colours.
fn check_image(path: &Path, size: (u32, u32), min_ink: f64) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8();
    assert_eq!(img.dimensions(), size, "{}", path.display());
    let total = (size.0 * size.1) as f64;
    let ink = img.pixels().filter(|p| p.0 != [255, 255, 255]).count() as f64;
    let colours: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    assert!(ink / total >= min_ink, "{}: only {:.3} of the pixels are drawn", path.display(), ink / total);
    assert!(colours.len() >= 20, "{}: only {} colours", path.display(), colours.len());
}

#[test]
fn workspace_figures_are_the_same_in_process_and_through_the_server() {
    let service = unique("ws");
    let _server = Server::start(&service, None);
    let args = ["workspace", "--json", "--resolution", "40", "--tilt-deg", "10", "--tilt-dirs", "4"];
    let (code, local, err) = tlpm(&[&args[..], &["--local"]].concat(), "");
    assert_eq!(code, Some(0), "{err}");
    let (code, remote, err) = tlpm(&[&args[..], &["--service", &service]].concat(), "");
    assert_eq!(code, Some(0), "{err}");
    let (l, r) = (json(&local), json(&remote));
    assert_eq!(l, r, "local and service figures differ");
    for key in ["reachable_volume_m3", "usable_volume_m3", "gci"] {
        assert!(l[key].as_f64().unwrap() > 0.0, "{key}: {l}");
    }
    assert_eq!(l["bounds_mm"].as_array().unwrap().len(), 3);
    assert_eq!(l["orientations"].as_array().unwrap().len(), 5);
    // Against the core's own sample (the library path the command is built on).
    let g = Geometry::default();
    let params = tlpm_core::workspace::WorkspaceParams {
        resolution: 40,
        orientations: tlpm_core::workspace::tilt_set(10f64.to_radians(), 4),
        ..Default::default()
    };
    let rep = tlpm_core::workspace::sample(&g, &params);
    assert_eq!(l["usable_cells"].as_u64().unwrap() as usize, rep.usable_points);
    assert_eq!(l["gci"].as_f64().unwrap(), rep.gci);
}

#[test]
fn the_default_workspace_agrees_with_monte_carlo_and_its_picture_and_csv_are_right() {
    let dir = tempdir("ws-png");
    let png = dir.join("ws.png");
    let csv = dir.join("ws.csv");
    let (code, out, err) = tlpm(
        &[
            "workspace",
            "--local",
            "--json",
            "--out",
            png.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
            "--size",
            "1200x700",
        ],
        "",
    );
    assert_eq!(code, Some(0), "{err}");
    let v = json(&out);
    assert_eq!(v["resolution"], 100);
    // Independent Monte Carlo of the stroke condition over the reported bounding box.
    let g = Geometry::default();
    let bb = tlpm_core::workspace::bounding_box(&g);
    let mut rng = tlpm_core::sample::SplitMix(99);
    let n = 2_000_000;
    let mut hit = 0;
    for _ in 0..n {
        let p = Vector3::new(
            rng.uniform(bb[0][0], bb[0][1]),
            rng.uniform(bb[1][0], bb[1][1]),
            rng.uniform(bb[2][0], bb[2][1]),
        );
        hit += (0..3).all(|i| {
            let q = g.base_points()[i];
            let l = (p - Vector3::new(q[0], q[1], q[2])).norm() - g.l0()[i];
            (g.params().l_min..=g.params().l_max).contains(&l)
        }) as usize;
    }
    let vol: f64 = (0..3).map(|k| bb[k][1] - bb[k][0]).product::<f64>() * 1e-9;
    let mc = hit as f64 / n as f64 * vol;
    let grid = v["reachable_volume_m3"].as_f64().unwrap();
    assert!((grid - mc).abs() / mc < 0.01, "grid {grid} m³ vs Monte Carlo {mc} m³");
    check_image(&png, (1200, 700), 0.05);
    // The CSV lists exactly the reachable cells, and its usable rows match the count.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "x,y,z,usable,kappa_jdir,kappa_orient,fails");
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len() as u64, v["reachable_cells"].as_u64().unwrap());
    for kind in ["position", "orientation"] {
        let (mean, worst) = (
            v[&format!("accuracy_{kind}_mean")].as_f64().unwrap(),
            v[&format!("accuracy_{kind}_worst")].as_f64().unwrap(),
        );
        assert!(mean > 0.1 && mean <= worst && worst.is_finite(), "accuracy {kind}: mean {mean}, worst {worst}");
    }
    let usable = rows.iter().filter(|r| r.split(',').nth(3) == Some("true")).count();
    assert_eq!(usable as u64, v["usable_cells"].as_u64().unwrap());
    // A usable row checked with the per-pose API.
    let row = rows.iter().find(|r| r.split(',').nth(3) == Some("true")).unwrap();
    let f: Vec<f64> = row.split(',').take(3).map(|x| x.parse().unwrap()).collect();
    let j = g.jacobian(&Pose::new(Vector3::new(f[0], f[1], f[2]), UnitQuaternion::identity()));
    assert_eq!(row.split(',').nth(4).unwrap().parse::<f64>().unwrap(), j.cond_jdir);
    assert!(g.check(&Pose::new(Vector3::new(f[0], f[1], f[2]), UnitQuaternion::identity())).distance_ok);
}

#[test]
fn map_indices_equal_the_per_pose_path_and_the_gci_an_independent_mean() {
    let service = unique("map");
    let _server = Server::start(&service, None);
    let dir = tempdir("map");
    let csv = dir.join("map.csv");
    let png = dir.join("map.png");
    let args =
        ["map", "--plane", "y=25", "--resolution", "60", "--rpy-deg", "5,15,0", "--index", "kappa-orient", "--json"];
    let (code, out, err) = tlpm(
        &[&args[..], &["--service", &service, "--csv", csv.to_str().unwrap(), "--out", png.to_str().unwrap()]].concat(),
        "",
    );
    assert_eq!(code, Some(0), "{err}");
    let v = json(&out);
    let (code, local, err) = tlpm(&[&args[..], &["--local"]].concat(), "");
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(json(&local), v, "local and service maps differ");
    check_image(&png, (1100, 900), 0.3);
    let g = Geometry::default();
    let q = UnitQuaternion::from_euler_angles(5f64.to_radians(), 15f64.to_radians(), 0.0);
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(&header[..4], &["x", "z", "reachable", "usable"]);
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (mut sum, mut count) = (0.0, 0);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 60 * 60);
    for (k, r) in rows.iter().enumerate() {
        let (x, z): (f64, f64) = (r[0].parse().unwrap(), r[1].parse().unwrap());
        let pose = Pose::new(Vector3::new(x, 25.0, z), q);
        if r[col("usable")] == "true" {
            // Independent: usable by the per-pose API, and its 1/κ into the mean.
            let j = g.jacobian(&pose);
            let c = g.check(&pose);
            assert!(j.cond_jdir <= 100.0 && j.cond_orient <= 100.0 && c.angle_ok && c.distance_ok);
            sum += 1.0 / j.cond_jdir;
            count += 1;
        }
        if k % 97 == 0 {
            let j = g.jacobian(&pose);
            let got: f64 = r[col("kappa-orient")].parse().unwrap();
            assert!(got == j.cond_orient || (got.is_nan() && j.cond_orient.is_nan()), "{got} vs {}", j.cond_orient);
            // Accuracy indices against an SVD of J's rows (inputs in mm and degrees).
            if let (Some(jm), true) = (j.j, r[col("reachable")] == "true") {
                let d = std::f64::consts::PI / 180.0;
                let rows = |r0: usize, k: f64| {
                    nalgebra::SMatrix::<f64, 3, 6>::from_fn(|a, b| jm[(r0 + a, b)] * k * if b >= 3 { d } else { 1.0 })
                };
                for (name, m) in [("accuracy-position", rows(0, 1.0)), ("accuracy-orientation", rows(3, 1.0 / d))] {
                    let want = m.svd(false, false).singular_values.max();
                    let got: f64 = r[col(name)].parse().unwrap();
                    assert!((got - want).abs() <= 1e-9 * want, "{name}: {got} vs {want}");
                }
            }
        }
    }
    assert_eq!(count as u64, v["usable_cells"].as_u64().unwrap());
    let gci = v["plane_gci"].as_f64().unwrap();
    assert!((gci - sum / count as f64).abs() < 1e-12, "{gci} vs {}", sum / count as f64);
    assert!(v["gci"].as_f64().unwrap() > 0.0);
}

#[test]
fn draw_renders_a_pose_and_every_assembly_mode_through_the_server() {
    let service = unique("draw");
    let _server = Server::start(&service, None);
    let dir = tempdir("draw");
    let one = dir.join("pose.png");
    let (code, out, err) = tlpm(
        &[
            "draw",
            "--service",
            &service,
            "--pose",
            "20,-10,50,1,0,0,0",
            "--out",
            one.to_str().unwrap(),
            "--size",
            "1000x500",
        ],
        "",
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("1 panel(s)"), "{out}");
    check_image(&one, (1000, 500), 0.1);
    let all = dir.join("fk.png");
    let (code, out, err) = tlpm(&["draw", "--local", "--fk", "100,100,100,0,0,0", "--out", all.to_str().unwrap()], "");
    assert_eq!(code, Some(0), "{err}");
    // The paper's Table 1: both position branches, 16 modes in all on the default geometry.
    assert!(out.contains("16 panel(s)"), "{out}");
    assert_eq!(out.lines().filter(|l| l.contains("(up)")).count(), 8);
    assert_eq!(out.lines().filter(|l| l.contains("(down)")).count(), 8);
    check_image(&all, (1600, 800), 0.1);
}

#[test]
fn sweep_tabulates_designs_flags_impossible_ones_and_matches_workspace() {
    let dir = tempdir("sweep");
    let csv = dir.join("designs.csv");
    let (code, _, err) = tlpm(
        &[
            "sweep",
            "--vary",
            "l_max=150:250:3",
            "--vary",
            "l_min=-150,300",
            "--resolution",
            "30",
            "--output",
            csv.to_str().unwrap(),
        ],
        "",
    );
    assert_eq!(code, Some(0), "{err}");
    // Not a terminal: no progress bar drawn, only the summary line.
    assert!(!err.contains('\u{1b}') && err.contains("6 designs (3 invalid)"), "{err}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(
        text.lines().next().unwrap(),
        "design,l_max,l_min,reachable_volume_m3,usable_volume_m3,gci,gci_orient,usable_fraction,status"
    );
    assert_eq!(rows.len(), 6);
    // l_min = 300 is above l_max for every l_max here: flagged, the rest answered.
    for r in &rows {
        let invalid = r[2].parse::<f64>().unwrap() == 300.0;
        assert_eq!(r[8].starts_with("invalid"), invalid, "{r:?}");
        assert_eq!(r[3] == "nan", invalid);
    }
    // A longer stroke reaches more.
    let vols: Vec<f64> =
        rows.iter().filter(|r| r[2].parse::<f64>().unwrap() == -150.0).map(|r| r[3].parse().unwrap()).collect();
    assert!(vols[0] < vols[1] && vols[1] < vols[2], "{vols:?}");
    // The default design (l_max = 250, l_min = -150) equals `tlpm workspace` on the same grid.
    let (code, out, err) = tlpm(&["workspace", "--local", "--json", "--resolution", "30"], "");
    assert_eq!(code, Some(0), "{err}");
    let v = json(&out);
    let base =
        rows.iter().find(|r| r[1].parse::<f64>().unwrap() == 250.0 && r[2].parse::<f64>().unwrap() == -150.0).unwrap();
    assert_eq!(base[3].parse::<f64>().unwrap(), v["reachable_volume_m3"].as_f64().unwrap());
    assert_eq!(base[5].parse::<f64>().unwrap(), v["gci"].as_f64().unwrap());
}

#[test]
fn bad_analysis_input_gets_a_clear_error() {
    let cases: [(&[&str], i32, &str); 9] = [
        (&["workspace", "--local", "--resolution", "0"], 1, "--resolution"),
        (&["workspace", "--local", "--resolution", "1000", "--csv", "/tmp/never.csv"], 1, "at most 400"),
        (&["workspace", "--local", "--out", "/tmp/x.txt"], 1, ".png"),
        (&["workspace", "--local", "--orientation", "1,1,0,0"], 1, "not a unit quaternion"),
        (&["map", "--local", "--plane", "w=3"], 1, "unknown axis"),
        (&["map", "--local", "--index", "nope"], 1, "kappa-jdir"),
        (&["draw", "--local", "--fk", "1,2,3"], 1, "six values"),
        (&["sweep", "--vary", "eta1_deg=0:1:2"], 1, "not a scalar geometry key"),
        (&["sweep", "--service", "x", "--vary", "L=1,2"], 1, "does not run through a server"),
    ];
    for (args, want, text) in cases {
        let (code, _, err) = tlpm(args, "");
        assert_eq!(code, Some(want), "{args:?}: {err}");
        assert!(err.contains(text), "{args:?}: {err}");
    }
    // No server: exit 2, as for every command.
    let (code, _, err) = tlpm(&["workspace", "--service", &unique("nobody")], "");
    assert_eq!(code, Some(2), "{err}");
}

/// On a terminal (a pseudo-terminal from `script`), `sweep` draws its indicatif progress bar
/// on stderr; the CSV is the same as without one.
#[test]
fn sweep_draws_a_progress_bar_on_a_terminal_only() {
    if !prerequisite(
        "util-linux `script` (for a pseudo-terminal)",
        Command::new("script").arg("--version").output().is_ok(),
    ) {
        return;
    }
    let dir = tempdir("sweep-tty");
    let (tty_csv, plain_csv) = (dir.join("tty.csv"), dir.join("plain.csv"));
    let cmd = format!(
        "{} sweep --vary L=250:350:12 --resolution 24 --output {}",
        env!("CARGO_BIN_EXE_tlpm"),
        tty_csv.display()
    );
    let o = Command::new("script").args(["-qec", &cmd, "/dev/null"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let shown = String::from_utf8_lossy(&o.stdout);
    assert!(shown.contains("/12 [") && shown.contains('\u{1b}'), "no progress bar on a terminal: {shown:?}");
    let (code, _, err) =
        tlpm(&["sweep", "--vary", "L=250:350:12", "--resolution", "24", "--output", plain_csv.to_str().unwrap()], "");
    assert_eq!(code, Some(0), "{err}");
    assert!(!err.contains("/12 ["), "a progress bar off a terminal: {err}");
    assert_eq!(std::fs::read_to_string(&tty_csv).unwrap(), std::fs::read_to_string(&plain_csv).unwrap());
}
