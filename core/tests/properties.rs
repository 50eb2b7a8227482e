//! Property tests (proptest) of the model: FK∘IK = id, FK solutions satisfy the closures,
//! no FK solution is missed (brute-force multi-start Newton), Jacobians match central
//! differences, J·J⁻¹ = I, batch = per-pose, and no input (any f64 bits) panics.

mod common;
use common::*;
use faer::{MatMut, MatRef};
use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};
use proptest::prelude::*;
use tlpm_core::sample::SplitMix;
use tlpm_core::{Geometry, Inputs, Pose, Status, TrackParams, batch};

fn geometries() -> Vec<Geometry> {
    SETS.iter().map(|s| geometry(&vectors(s, "ik"))).collect()
}

/// A random pose well inside the workspace (strokes and orientation reachable, not singular).
fn pose_strategy() -> impl Strategy<Value = Pose> {
    (-120.0..120.0f64, -120.0..120.0f64, -100.0..150.0f64, prop::array::uniform3(-1.0..1.0f64), 0.0..0.5f64)
        .prop_filter("axis", |(_, _, _, a, _)| a.iter().map(|x| x * x).sum::<f64>() > 1e-3)
        .prop_map(|(x, y, z, a, ang)| {
            let axis = Vector3::new(a[0], a[1], a[2]).normalize();
            Pose::new(Vector3::new(x, y, z), UnitQuaternion::from_scaled_axis(axis * ang))
        })
}

fn same_pose(a: &Pose, b: &Pose, tol_p: f64, tol_r: f64) -> bool {
    (a.position - b.position).norm() <= tol_p && a.orientation.angle_to(&b.orientation) <= tol_r
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn fk_of_ik_contains_the_pose_and_every_solution_closes(pose in pose_strategy(), which in 0usize..3) {
        let g = &geometries()[which];
        let ik = g.ik(&pose);
        prop_assume!(!ik.status.intersects(Status::UNREACHABLE | Status::INVALID_INPUT));
        let fk = g.fk_all(&ik.inputs);
        prop_assert!(fk.modes.iter().any(|m| same_pose(&m.pose, &pose, 1e-7, 1e-8)),
            "pose {:?} not among {} solutions", pose.to_array(), fk.modes.len());
        prop_assert!(fk.modes.len() <= 16);
        for m in &fk.modes {
            let c = g.closure_residuals(&ik.inputs, &m.pose);
            let l = g.length_residuals(&ik.inputs, &m.pose);
            prop_assert!(c.iter().all(|r| r.abs() <= 1e-10), "closure residuals {c:?}");
            prop_assert!(l.iter().all(|r| r.abs() <= 1e-8), "length residuals {l:?}");
        }
    }

    #[test]
    fn jacobians_match_central_differences_and_invert_each_other(pose in pose_strategy(), which in 0usize..3) {
        let g = &geometries()[which];
        let jac = g.jacobian(&pose);
        prop_assume!(jac.status.is_ok() && jac.cond_jdir < 50.0 && jac.cond_orient < 50.0);
        let j = jac.j.unwrap();
        let ji = jac.j_inv.unwrap();
        prop_assert!((j * ji - Matrix6::identity()).norm() < 1e-9);
        // J⁻¹ against IK: perturb the pose along each twist direction.
        let h = 1e-5;
        let mut num_ji = Matrix6::zeros();
        for k in 0..6 {
            let mut tw = Vector6::zeros();
            tw[k] = 1.0;
            let step = |s: f64| {
                let p = pose.position + Vector3::new(tw[0], tw[1], tw[2]) * s;
                let r = UnitQuaternion::from_scaled_axis(Vector3::new(tw[3], tw[4], tw[5]) * s) * pose.orientation;
                g.ik(&Pose::new(p, r)).inputs.to_array()
            };
            let (a, b) = (step(h), step(-h));
            for r in 0..6 {
                let mut d = a[r] - b[r];
                if r >= 3 { d = (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI; }
                num_ji[(r, k)] = d / (2.0 * h);
            }
        }
        let scale = ji.abs().max();
        prop_assert!((num_ji - ji).abs().max() <= 1e-6 * scale.max(1.0), "J⁻¹ vs IK differences:\n{ji}\n{num_ji}");
        // J against tracking FK: perturb each input.
        let inp = g.ik(&pose).inputs.to_array();
        let mut num_j = Matrix6::zeros();
        let tp = TrackParams::default();
        for k in 0..6 {
            let step = |s: f64| {
                let mut x = inp;
                x[k] += s;
                let (p, st) = g.fk_track(&Inputs::from_array(x), &pose, &tp);
                assert!(st.is_ok() || !st.intersects(Status::NOT_CONVERGED), "{st}");
                p.unwrap()
            };
            let (a, b) = (step(h), step(-h));
            let dp = (a.position - b.position) / (2.0 * h);
            let dr = (a.orientation * b.orientation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 { num_j[(r, k)] = dp[r]; num_j[(3 + r, k)] = dr[r]; }
        }
        let scale = j.abs().max();
        prop_assert!((num_j - j).abs().max() <= 1e-6 * scale.max(1.0), "J vs FK differences:\n{j}\n{num_j}");
    }

    #[test]
    fn tracking_fk_returns_the_pose_from_a_nearby_hint(pose in pose_strategy(), which in 0usize..3,
                                                       dx in prop::array::uniform3(-0.05..0.05f64)) {
        let g = &geometries()[which];
        let ik = g.ik(&pose);
        prop_assume!(ik.status.is_ok());
        let hint = Pose::new(pose.position + Vector3::new(3.0, -2.0, 1.0),
            UnitQuaternion::from_scaled_axis(Vector3::new(dx[0], dx[1], dx[2])) * pose.orientation);
        let (got, st) = g.fk_track(&ik.inputs, &hint, &TrackParams::default());
        prop_assert!(st.is_ok(), "{st}");
        prop_assert!(same_pose(&got.unwrap(), &pose, 1e-7, 1e-9));
    }

    #[test]
    fn tracking_fk_never_returns_a_pose_that_does_not_close(pose in pose_strategy(), which in 0usize..3,
                                                           axis in prop::array::uniform3(-3.0..3.0f64)) {
        let g = &geometries()[which];
        let ik = g.ik(&pose);
        prop_assume!(ik.status.is_ok());
        // A hint up to ~5 rad away: Newton may fail, but must then say so.
        let hint = Pose::new(pose.position, UnitQuaternion::from_scaled_axis(Vector3::new(axis[0], axis[1], axis[2])) * pose.orientation);
        let (got, st) = g.fk_track(&ik.inputs, &hint, &TrackParams::default());
        match got {
            Some(p) => {
                prop_assert!(!st.contains(Status::NOT_CONVERGED));
                let c = g.closure_residuals(&ik.inputs, &p);
                prop_assert!(c.iter().all(|r| r.abs() <= 1e-10), "{c:?}");
                prop_assert!(p.orientation.angle_to(&hint.orientation) <= TrackParams::default().max_rotation + 1e-12);
            }
            None => prop_assert!(st.contains(Status::NOT_CONVERGED), "{st}"),
        }
    }

    #[test]
    fn no_input_bits_panic_and_non_finite_rows_are_flagged(bits in prop::array::uniform7(any::<u64>()), which in 0usize..3) {
        let g = &geometries()[which];
        let x: [f64; 7] = bits.map(f64::from_bits);
        let ik = g.ik_array(&x);
        if x.iter().any(|v| !v.is_finite()) {
            prop_assert_eq!(ik.status, Status::INVALID_INPUT);
        }
        let pose = Pose::new(Vector3::new(x[0], x[1], x[2]), UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(x[3], x[4], x[5], x[6])));
        let _ = g.jacobian(&pose);
        let _ = g.check(&pose);
        let inp = Inputs::from_array([x[0], x[1], x[2], x[3], x[4], x[5]]);
        let fk = g.fk_all(&inp);
        for m in &fk.modes { prop_assert!(m.pose.to_array().iter().all(|v| v.is_finite())); }
        let (p, st) = g.fk_track(&inp, &pose, &TrackParams::default());
        let failed = st.intersects(Status::NOT_CONVERGED | Status::NO_ASSEMBLY | Status::INVALID_INPUT);
        prop_assert_eq!(p.is_some(), !failed);
    }
}

fn brute_force_orientations(g: &Geometry, inp: &Inputs, branch: tlpm_core::Branch, rng: &mut SplitMix) -> Vec<Pose> {
    let Some(p) = g.fk_position(inp.l, branch) else { return vec![] };
    let mut found: Vec<Pose> = Vec::new();
    let tp = TrackParams { iterations: 60, tolerance: 1e-11, max_rotation: 10.0 };
    for _ in 0..400 {
        // Uniform random rotation (Shoemake).
        let (u1, u2, u3) = (rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
        let tau = std::f64::consts::TAU;
        let q = nalgebra::Quaternion::new(
            (1.0 - u1).sqrt() * (tau * u2).sin(),
            (1.0 - u1).sqrt() * (tau * u2).cos(),
            u1.sqrt() * (tau * u3).sin(),
            u1.sqrt() * (tau * u3).cos(),
        );
        let start = Pose::new(p, UnitQuaternion::from_quaternion(q));
        if let (Some(sol), _) = g.fk_track(inp, &start, &tp)
            && !found.iter().any(|f| f.orientation.angle_to(&sol.orientation) < 1e-6)
        {
            found.push(sol);
        }
    }
    found
}

#[test]
fn fk_misses_no_solution_that_multi_start_newton_finds() {
    let gs = geometries();
    let mut rng = SplitMix(2024);
    let mut inputs_checked = 0;
    let mut brute_total = 0;
    for k in 0..220 {
        let g = &gs[k % gs.len()];
        // Random inputs from random poses, plus some wide random rotary inputs.
        let poses = tlpm_core::sample::sample_poses(1, 1000 + k as u64, 130.0, 1.2);
        let mut inp = g.ik(&poses[0]).inputs;
        if k % 3 == 0 {
            for v in inp.phi.iter_mut() {
                *v = rng.uniform(-3.0, 3.0);
            }
        }
        if inp.phi.iter().any(|v| !v.is_finite()) {
            continue;
        }
        inputs_checked += 1;
        let fk = g.fk_all(&inp);
        for branch in [tlpm_core::Branch::Up, tlpm_core::Branch::Down] {
            let brute = brute_force_orientations(g, &inp, branch, &mut rng);
            brute_total += brute.len();
            for b in &brute {
                assert!(
                    fk.modes.iter().any(|m| m.branch == branch && same_pose(&m.pose, b, 1e-6, 1e-6)),
                    "input {k} {:?}: brute-force solution {:?} ({branch:?}) missed; fk has {}",
                    inp.to_array(),
                    b.to_array(),
                    fk.modes.len()
                );
            }
        }
    }
    eprintln!("brute force: {inputs_checked} inputs, {brute_total} solutions");
    assert!(inputs_checked >= 200, "{inputs_checked}");
    assert!(brute_total > 2 * inputs_checked, "brute force found only {brute_total} solutions");
}

#[test]
fn batch_results_equal_the_per_pose_path_bit_for_bit() {
    // Rows are compared with the `*_array` per-pose calls on the very same f64 values.
    for g in geometries() {
        let mut poses = tlpm_core::sample::sample_poses(203, 5, 200.0, 1.0);
        // Garbage rows in the batch: NaN, infinite, non-unit quaternion.
        poses[7].position.x = f64::NAN;
        poses[50].position.z = f64::INFINITY;
        let mut cols = tlpm_core::sample::pose_columns(&poses);
        let n = poses.len();
        cols[3 * n + 99] = 1.5; // qw of row 99: not a unit quaternion
        let pm = MatRef::from_column_major_slice(&cols, n, 7);
        let row = |r: usize| -> [f64; 7] { std::array::from_fn(|k| cols[k * n + r]) };

        let mut out = vec![0.0; 6 * n];
        let mut st = vec![0u32; n];
        batch::ik(&g, pm, MatMut::from_column_major_slice_mut(&mut out, n, 6), &mut st).unwrap();
        for r in 0..n {
            let one = g.ik_array(&row(r));
            let a = one.inputs.to_array();
            for k in 0..6 {
                assert_eq!(out[k * n + r].to_bits(), a[k].to_bits(), "ik row {r} col {k}");
            }
            assert_eq!(st[r], one.status.0);
        }
        assert_eq!(Status(st[7]), Status::INVALID_INPUT);
        assert_eq!(Status(st[99]), Status::INVALID_INPUT);

        let mut out = vec![0.0; batch::JACOBIAN_COLS * n];
        batch::jacobian(&g, pm, MatMut::from_column_major_slice_mut(&mut out, n, batch::JACOBIAN_COLS), &mut st)
            .unwrap();
        for r in 0..n {
            let one = g.jacobian_array(&row(r));
            if let Some(j) = one.j {
                for k in 0..36 {
                    let v = out[k * n + r];
                    let e = j[(k / 6, k % 6)];
                    assert_eq!(v.to_bits(), e.to_bits(), "jacobian row {r} entry {k}: {v} vs {e}");
                }
            }
            assert_eq!(out[39 * n + r].to_bits(), one.cond_jdir.to_bits());
            assert_eq!(out[40 * n + r].to_bits(), one.cond_orient.to_bits());
            assert_eq!(st[r], one.status.0);
        }

        let mut out = vec![0.0; batch::CHECK_COLS * n];
        batch::check(&g, pm, MatMut::from_column_major_slice_mut(&mut out, n, batch::CHECK_COLS), &mut st).unwrap();
        for r in 0..n {
            {
                let one = g.check_array(&row(r));
                let all = [one.theta1, one.theta2, one.dz, one.ds, one.dzs].concat();
                for (k, e) in all.iter().enumerate() {
                    assert_eq!(out[k * n + r].to_bits(), e.to_bits(), "check row {r} col {k}");
                }
                assert_eq!(out[15 * n + r] == 1.0, one.angle_ok);
                assert_eq!(out[16 * n + r] == 1.0, one.distance_ok);
                assert_eq!(st[r], one.status.0);
            }
        }

        // Tracking FK batch vs per-pose.
        let inputs: Vec<f64> = {
            let mut v = vec![0.0; 6 * n];
            for r in 0..n {
                let a = g.ik_array(&row(r)).inputs.to_array();
                for k in 0..6 {
                    v[k * n + r] = a[k];
                }
            }
            v
        };
        let mut out = vec![0.0; 7 * n];
        let tp = TrackParams::default();
        batch::fk_track(
            &g,
            MatRef::from_column_major_slice(&inputs, n, 6),
            pm,
            &tp,
            MatMut::from_column_major_slice_mut(&mut out, n, 7),
            &mut st,
        )
        .unwrap();
        let mut converged = 0;
        for r in 0..n {
            let inp = Inputs::from_array(std::array::from_fn(|k| inputs[k * n + r]));
            let x = row(r);
            let hint = Pose::new(
                Vector3::new(x[0], x[1], x[2]),
                UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(x[3], x[4], x[5], x[6])),
            );
            let (p, s) = g.fk_track(&inp, &hint, &tp);
            assert_eq!(st[r], s.0, "track row {r}");
            if let Some(p) = p {
                converged += 1;
                let a = p.to_array();
                for k in 0..7 {
                    assert_eq!(out[k * n + r].to_bits(), a[k].to_bits(), "track row {r} col {k}");
                }
            }
        }
        assert!(converged > n / 2);

        // All-solution FK batch (one register of resultants at a time, a ragged tail) vs
        // per-pose, slot by slot; a third of the rows with wide random rotary inputs.
        let mut fk_in = inputs.clone();
        let mut rng = SplitMix(77);
        for r in (0..n).step_by(3) {
            for k in 3..6 {
                fk_in[k * n + r] = rng.uniform(-3.0, 3.0);
            }
        }
        let slots = batch::FK_SLOTS * n;
        let mut out = vec![0.0; 7 * slots];
        let mut slot_st = vec![0u32; slots];
        let total = batch::fk_all(
            &g,
            MatRef::from_column_major_slice(&fk_in, n, 6),
            MatMut::from_column_major_slice_mut(&mut out, slots, 7),
            &mut slot_st,
            &mut st,
        )
        .unwrap();
        let mut modes = 0;
        for r in 0..n {
            let inp = Inputs::from_array(std::array::from_fn(|k| fk_in[k * n + r]));
            modes += assert_fk_all_row(&g.fk_all(&inp), r, &out, slots, &slot_st, &st, "fk_all");
        }
        assert_eq!(total, modes);
        assert!(modes > 4 * n, "{modes} modes for {n} inputs");
    }
}

#[test]
fn a_restricted_rotary_range_is_flagged_alike_by_ik_jacobian_and_check() {
    let g = Geometry::from_toml_str("phi_min_deg = -10\nphi_max_deg = 10").unwrap();
    let mut flagged = 0;
    for p in tlpm_core::sample::sample_poses(300, 9, 100.0, 0.6) {
        let ik = g.ik(&p);
        let out = ik.inputs.phi.iter().any(|f| f.abs() > 10f64.to_radians());
        if !ik.status.contains(Status::UNREACHABLE) {
            assert_eq!(ik.status.contains(Status::ANGLE_OUT_OF_RANGE), out);
        }
        let want = ik.status.contains(Status::ANGLE_OUT_OF_RANGE);
        assert_eq!(g.jacobian(&p).status.contains(Status::ANGLE_OUT_OF_RANGE), want);
        assert_eq!(g.check(&p).status.contains(Status::ANGLE_OUT_OF_RANGE), want);
        flagged += want as usize;
    }
    assert!(flagged > 10 && flagged < 290, "{flagged}");
}

/// Asserts that batch FK-all's output for input row `r` (`out` column-major with `slots` rows,
/// `slot_st`, `st`) equals the per-pose `one`, slot by slot and bit for bit; returns its modes.
fn assert_fk_all_row(
    one: &tlpm_core::FkSolutions,
    r: usize,
    out: &[f64],
    slots: usize,
    slot_st: &[u32],
    st: &[u32],
    what: &str,
) -> usize {
    assert_eq!(st[r], one.status.0, "{what} row {r}");
    for (half, branch) in [(0, tlpm_core::Branch::Up), (1, tlpm_core::Branch::Down)] {
        let mine: Vec<_> = one.modes.iter().filter(|m| m.branch == branch).collect();
        for slot in 0..8 {
            let row = batch::FK_SLOTS * r + 8 * half + slot;
            match mine.get(slot) {
                Some(m) => {
                    let a = m.pose.to_array();
                    for k in 0..7 {
                        assert_eq!(out[k * slots + row].to_bits(), a[k].to_bits(), "{what} row {r} slot {slot}");
                    }
                    assert_eq!(slot_st[row], m.status.0, "{what} row {r} slot {slot}");
                }
                None => assert_eq!(Status(slot_st[row]), Status::NO_ASSEMBLY, "{what} row {r} slot {slot}"),
            }
        }
    }
    one.modes.len()
}

#[test]
fn fk_all_batches_of_every_tail_length_equal_the_per_pose_path() {
    // 1 to 17 rows: a lone row goes the f64 way, a ragged register repeats its first row in
    // the idle lanes; both must give the per-pose bits, slot by slot.
    let g = Geometry::default();
    let poses = tlpm_core::sample::sample_poses(17, 31, 150.0, 0.8);
    let all: Vec<[f64; 6]> = poses.iter().map(|p| g.ik(p).inputs.to_array()).collect();
    for n in 1..=17 {
        let mut cols = vec![0.0; 6 * n];
        for (r, x) in all.iter().take(n).enumerate() {
            for k in 0..6 {
                cols[k * n + r] = x[k];
            }
        }
        let slots = batch::FK_SLOTS * n;
        let (mut out, mut slot_st, mut st) = (vec![0.0; 7 * slots], vec![0u32; slots], vec![0u32; n]);
        batch::fk_all(
            &g,
            MatRef::from_column_major_slice(&cols, n, 6),
            MatMut::from_column_major_slice_mut(&mut out, slots, 7),
            &mut slot_st,
            &mut st,
        )
        .unwrap();
        for (r, x) in all.iter().take(n).enumerate() {
            let modes =
                assert_fk_all_row(&g.fk_all(&Inputs::from_array(*x)), r, &out, slots, &slot_st, &st, &format!("n {n}"));
            assert!(modes >= 2, "n {n} row {r}: {modes} modes");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// A geometry file written by `to_toml` loads back to the same values bit for bit (the
    /// same fingerprint), whatever the angles' radians: a calibrated or optimised geometry
    /// written to a file is the geometry a server of that file serves. (Before, angles went
    /// through degrees and back, an ulp off about one time in twenty: `cal.toml` had another
    /// fingerprint than the calibration's report.)
    #[test]
    fn to_toml_loads_back_bit_for_bit(nudges in prop::array::uniform32(-1e-3..1e-3f64), offsets in any::<bool>()) {
        let mut v = Geometry::default().params().to_values();
        for (k, key) in tlpm_core::geometry::KEYS.iter().enumerate().filter(|(_, k)| k.degrees) {
            for j in 0..key.len() {
                let n = nudges[(k * 3 + j) % 32];
                // Joint limits move inwards (the default's lie at ±180°).
                let n = if key.name.ends_with("_max_deg") { -n.abs() } else if key.name.ends_with("_min_deg") { n.abs() } else { n };
                if key.design || offsets {
                    v[key.at + j] += n;
                }
            }
        }
        let g = Geometry::new(tlpm_core::geometry::GeometryParams::from_values(&v));
        prop_assume!(g.is_ok());
        let g = g.unwrap();
        let text = g.to_toml();
        let back = Geometry::from_toml_str(&text).unwrap();
        let (a, b) = (g.params().to_values(), back.params().to_values());
        prop_assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "{text}");
        prop_assert_eq!(back.fingerprint(), g.fingerprint());
        prop_assert_eq!(Geometry::from_toml_str(&back.to_toml()).unwrap().to_toml(), text);
    }
}

/// Angle keys in radians (`NAME_rad`) load as the degrees would; both spellings of one key are
/// refused.
#[test]
fn angle_keys_load_in_radians_and_not_twice() {
    let deg = Geometry::from_toml_str("alpha1_deg = 50\nphi_max_deg = 80").unwrap();
    let rad = Geometry::from_toml_str(&format!(
        "alpha1_rad = {:?}\nphi_max_rad = {:?}",
        50f64.to_radians(),
        80f64.to_radians()
    ))
    .unwrap();
    assert_eq!(deg.fingerprint(), rad.fingerprint());
    let e = Geometry::from_toml_str("alpha1_deg = 50\nalpha1_rad = 0.87").unwrap_err();
    assert!(e.key.starts_with("alpha1_") && e.message.contains("twice"), "{e}");
    let e = Geometry::from_toml_str("L_rad = 3").unwrap_err();
    assert_eq!(e.key, "L_rad");
    // The default geometry's file keeps its round degrees.
    assert!(Geometry::default().to_toml().contains("alpha1_deg"));
}
