//! Golden tests: every case of `tests/vectors/{default,alt}` through the library.

mod common;
use common::*;
use tlpm_core::{Branch, Inputs, Pose, Status};

#[test]
fn ik_matches_every_reference_case() {
    for set in SETS {
        let v = vectors(set, "ik");
        let g = geometry(&v);
        for (k, psi) in arr::<3>(&v["psi_home"]).iter().enumerate() {
            assert!((g.psi_home()[k] - psi).abs() < 1e-12, "{set} psi_home");
        }
        for (n, c) in v["cases"].as_array().unwrap().iter().enumerate() {
            let s = g.ik_array(&arr::<7>(&c["pose"]));
            let l = arr::<3>(&c["l"]);
            for i in 0..3 {
                assert!((s.inputs.l[i] - l[i]).abs() <= 1e-9 * l[i].abs().max(1.0), "{set} case {n} l{i}");
            }
            if c["orientation_reachable"].as_bool().unwrap() {
                let phi = arr::<3>(&c["phi"]);
                for i in 0..3 {
                    assert!(
                        angdiff(s.inputs.phi[i], phi[i]) <= 1e-9,
                        "{set} case {n} phi{i}: {} vs {}",
                        s.inputs.phi[i],
                        phi[i]
                    );
                }
                assert!(!s.status.contains(Status::UNREACHABLE), "{set} case {n}");
            } else {
                assert!(s.status.contains(Status::UNREACHABLE), "{set} case {n}: {}", s.status);
            }
            let stroke_ok = c["stroke_ok"].as_bool().unwrap();
            assert_eq!(!stroke_ok, s.status.contains(Status::OUT_OF_STROKE), "{set} case {n}");
        }
    }
}

fn quat_close(a: [f64; 4], b: [f64; 4], tol: f64) -> bool {
    let d1 = (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
    let d2 = (0..4).map(|i| (a[i] + b[i]).abs()).fold(0.0, f64::max);
    d1.min(d2) <= tol
}

#[test]
fn fk_finds_exactly_the_reference_solutions() {
    for set in SETS {
        let v = vectors(set, "fk");
        let g = geometry(&v);
        for (n, c) in v["cases"].as_array().unwrap().iter().enumerate() {
            let l = arr::<3>(&c["l"]);
            let phi = arr::<3>(&c["phi"]);
            let sol = g.fk_all(&Inputs { l, phi });
            let exp = c["solutions"].as_array().unwrap();
            assert_eq!(
                sol.modes.len(),
                exp.len(),
                "{set} case {n}: {:?}",
                sol.modes.iter().map(|m| (m.branch, m.pose.to_array())).collect::<Vec<_>>()
            );
            if exp.is_empty() {
                assert!(sol.status.contains(Status::NO_ASSEMBLY));
            }
            let mut used = vec![false; sol.modes.len()];
            for e in exp {
                let br = if e["branch"] == "up" { Branch::Up } else { Branch::Down };
                let pe = arr::<7>(&e["pose"]);
                let hit = sol.modes.iter().enumerate().position(|(j, m)| {
                    let a = m.pose.to_array();
                    !used[j]
                        && m.branch == br
                        && (0..3).all(|i| (a[i] - pe[i]).abs() <= 1e-6)
                        && quat_close([a[3], a[4], a[5], a[6]], [pe[3], pe[4], pe[5], pe[6]], 1e-7)
                });
                let hit = hit.unwrap_or_else(|| panic!("{set} case {n}: missing {br:?} {pe:?}"));
                used[hit] = true;
            }
        }
    }
}

#[test]
fn jacobian_matches_every_reference_case() {
    for set in SETS {
        let v = vectors(set, "jacobian");
        let g = geometry(&v);
        for (n, c) in v["cases"].as_array().unwrap().iter().enumerate() {
            let pose = Pose::from_array(arr::<7>(&c["pose"])).unwrap();
            let jac = g.jacobian(&pose);
            let a = c["A"].as_array().unwrap();
            let scale_a = a.iter().flat_map(|r| r.as_array().unwrap()).map(|x| f(x).abs()).fold(0.0, f64::max);
            for r in 0..6 {
                let row = arr::<6>(&a[r]);
                for s in 0..6 {
                    assert!(
                        (jac.a[(r, s)] - row[s]).abs() <= 1e-6 * scale_a,
                        "{set} case {n} A{r}{s}: {} vs {}",
                        jac.a[(r, s)],
                        row[s]
                    );
                }
            }
            if let Some(jref) = c.get("J") {
                let j = jac.j.unwrap_or_else(|| panic!("{set} case {n}: J missing ({})", jac.status));
                let rows = jref.as_array().unwrap();
                let scale = rows.iter().flat_map(|r| r.as_array().unwrap()).map(|x| f(x).abs()).fold(0.0, f64::max);
                for r in 0..6 {
                    let row = arr::<6>(&rows[r]);
                    for s in 0..6 {
                        assert!(
                            (j[(r, s)] - row[s]).abs() <= 1e-6 * scale,
                            "{set} case {n} J{r}{s}: {} vs {}",
                            j[(r, s)],
                            row[s]
                        );
                    }
                }
            }
            for (key, got) in [("det_Jdir", jac.det_jdir), ("det_D", jac.det_d), ("det_B", jac.det_b)] {
                let e = f(&c[key]);
                assert!((got - e).abs() <= 1e-6 * e.abs().max(1.0), "{set} case {n} {key}: {got} vs {e}");
            }
            let e = f(&c["det_Jdir"]);
            if e.abs() > 1e-6 {
                let ce = f(&c["cond_Jdir"]);
                assert!((jac.cond_jdir - ce).abs() <= 1e-6 * ce, "{set} case {n} cond: {} vs {ce}", jac.cond_jdir);
            }
        }
    }
}

#[test]
fn interference_matches_every_reference_case() {
    for set in SETS {
        let v = vectors(set, "interference");
        let g = geometry(&v);
        for (n, c) in v["cases"].as_array().unwrap().iter().enumerate() {
            let pose = Pose::from_array(arr::<7>(&c["pose"])).unwrap();
            let r = g.check(&pose);
            let (t1, t2) = (arr::<3>(&c["theta1"]), arr::<3>(&c["theta2"]));
            let (dz, ds, dzs) = (arr::<3>(&c["Dz"]), arr::<3>(&c["Ds"]), arr::<3>(&c["Dzs"]));
            for i in 0..3 {
                assert!(angdiff(r.theta1[i], t1[i]) <= 1e-9, "{set} case {n} theta1_{i}: {} vs {}", r.theta1[i], t1[i]);
                assert!(angdiff(r.theta2[i], t2[i]) <= 1e-9, "{set} case {n} theta2_{i}: {} vs {}", r.theta2[i], t2[i]);
                assert!((r.dz[i] - dz[i]).abs() <= 1e-7, "{set} case {n} dz{i}: {} vs {}", r.dz[i], dz[i]);
                assert!((r.ds[i] - ds[i]).abs() <= 1e-7, "{set} case {n} ds{i}: {} vs {}", r.ds[i], ds[i]);
                assert!((r.dzs[i] - dzs[i]).abs() <= 1e-7, "{set} case {n} dzs{i}: {} vs {}", r.dzs[i], dzs[i]);
            }
            assert_eq!(r.angle_ok, c["angle_ok"].as_bool().unwrap(), "{set} case {n} angle_ok");
            assert_eq!(r.distance_ok, c["distance_ok"].as_bool().unwrap(), "{set} case {n} distance_ok");
        }
    }
}
