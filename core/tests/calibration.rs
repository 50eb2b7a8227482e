//! Calibration against a synthetic truth: a perturbed per-limb geometry, measured with noise.

use nalgebra::{UnitQuaternion, Vector3};
use tlpm_core::calib::plan::random_usable_poses;
use tlpm_core::calib::{CalError, CalOptions, Measurement, ParamStatus, calibrate, parse_params, simulate};
use tlpm_core::sample::SplitMix;
use tlpm_core::{Geometry, GeometryParams, Pose};

/// The nominal geometry perturbed limb by limb (≈ 1 mm, 0.2°, encoder zeros ≈ 0.5 mm, 0.3°).
fn truth(seed: u64) -> Geometry {
    let mut rng = SplitMix(seed);
    let mut p = GeometryParams::default();
    let mut pm = |x: &mut f64, s: f64| *x += rng.uniform(-s, s);
    let d = 1f64.to_radians();
    for i in 0..3 {
        pm(&mut p.l_base[i], 1.0);
        pm(&mut p.h[i], 1.0);
        pm(&mut p.eta1[i], 0.2 * d);
        pm(&mut p.eta2[i], 0.2 * d);
        pm(&mut p.alpha1[i], 0.2 * d);
        pm(&mut p.alpha2[i], 0.2 * d);
        pm(&mut p.beta2[i], 0.2 * d);
        pm(&mut p.l_offset[i], 0.5);
        pm(&mut p.phi_offset[i], 0.3 * d);
    }
    Geometry::new(p).unwrap()
}

/// Measurements of `poses` on the true robot (all must be reachable cleanly).
fn measure(g: &Geometry, poses: &[Pose], pos_mm: f64, rot_deg: f64, seed: u64) -> Vec<Measurement> {
    let m = simulate(g, poses, pos_mm, rot_deg, seed);
    assert_eq!(m.len(), poses.len());
    m
}

fn rms_readings(g: &Geometry, truth: &Geometry, poses: &[Pose]) -> (f64, f64) {
    let (mut sl, mut sp) = (0.0, 0.0);
    for p in poses {
        let (a, b) = (g.ik(p).inputs, truth.ik(p).inputs);
        for i in 0..3 {
            sl += (a.l[i] - b.l[i]).powi(2);
            sp += (a.phi[i] - b.phi[i]).to_degrees().powi(2);
        }
    }
    let n = 3.0 * poses.len() as f64;
    ((sl / n).sqrt(), (sp / n).sqrt())
}

#[test]
fn a_perturbed_per_limb_geometry_is_recovered_within_its_standard_deviations() {
    let nominal = Geometry::default();
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    let mut failures = Vec::new();
    let mut zs = Vec::new();
    let seeds: Vec<u64> =
        std::env::var("CAL_SEEDS").map(|s| s.split(",").map(|x| x.parse().unwrap()).collect()).unwrap_or(vec![1, 3, 4]);
    for seed in seeds {
        let truth = truth(seed);
        let poses = random_usable_poses(&truth, 300, 0.5, 100 + seed);
        assert_eq!(poses.len(), 300);
        let meas = measure(&truth, &poses[..200], 0.005, 0.001, 200 + seed);
        let cal = calibrate(&nominal, &meas, &CalOptions::default()).unwrap();
        assert!(cal.rows_rejected.is_empty(), "{:?}", cal.rows_rejected);
        // Valid rows flagged as outliers: the rotary residuals' noise varies from pose to pose
        // (pose noise seen through the IK), so a rare valid row passes 5 robust σ.
        assert!(cal.outliers.len() <= 2, "{:?}", cal.outliers);
        assert!(cal.unidentifiable.is_empty(), "{:?}", cal.combinations);
        for (k, p) in cal.params.iter().enumerate() {
            let (i, j) = (k / 9, k % 9);
            let true_value = tlpm_core::calib::model::limb_params(&truth, i)[j];
            let true_value = if tlpm_core::calib::model::is_angle(j) { true_value.to_degrees() } else { true_value };
            let err = (p.value - true_value).abs();
            assert_eq!(p.status, ParamStatus::Estimated);
            eprintln!("seed {seed} {:>18} err {err:.2e} std {:.2e} ({:.1} σ)", p.name, p.std, err / p.std);
            if err > 3.0 * p.std {
                failures.push(format!("seed {seed} {}: error {err} vs std {}", p.name, p.std));
            }
            let tol = if tlpm_core::calib::model::is_angle(j) { 0.02 } else { 0.1 };
            if err > tol {
                failures.push(format!("seed {seed} {}: error {err} over {tol}", p.name));
            }
            worst.0 = worst.0.max(err / p.std);
            zs.push(err / p.std);
            if tlpm_core::calib::model::is_angle(j) { worst.2 = worst.2.max(err) } else { worst.1 = worst.1.max(err) }
        }
        eprintln!(
            "seed {seed}: rms before {:?} after {:?}, {} iterations, condition {:.3e}, sigma ratio {:.3}",
            cal.rms_before, cal.rms_after, cal.iterations, cal.condition, cal.sigma_ratio
        );
        assert!(cal.rms_before.l_mm > 0.1 && cal.rms_after.l_mm < 0.02, "{:?}", cal.rms_after);
        assert!(cal.rms_after.phi_deg < 0.01, "{:?}", cal.rms_after);
        // Held-out poses: the identified geometry predicts their readings 10× better.
        let (cl, cp) = rms_readings(&cal.geometry, &truth, &poses[200..]);
        let (nl, np) = rms_readings(&nominal, &truth, &poses[200..]);
        eprintln!("held out: calibrated {cl:.2e} mm {cp:.2e}°, nominal {nl:.2e} mm {np:.2e}°");
        assert!(cl * 10.0 < nl && cp * 10.0 < np);
        assert!(cl < 0.02 && cp < 0.01);
    }
    eprintln!("worst: {:.2} σ, {:.3} mm, {:.4}°", worst.0, worst.1, worst.2);
    assert!(failures.is_empty(), "{failures:#?}");
    let z2 = zs.iter().map(|z| z * z).sum::<f64>() / zs.len() as f64;
    eprintln!("mean (error / std)² over {} parameters: {z2:.3}", zs.len());
    assert!(z2 < 2.0, "the standard deviations are too optimistic: mean z² {z2}");
}

fn default_measurements(count: usize, seed: u64) -> (Geometry, Vec<Pose>, Vec<Measurement>) {
    let truth = truth(seed);
    let poses = random_usable_poses(&truth, count, 0.5, 100 + seed);
    let meas = measure(&truth, &poses, 0.005, 0.001, 200 + seed);
    (truth, poses, meas)
}

#[test]
fn degenerate_data_names_and_holds_what_it_cannot_determine_and_estimates_the_rest() {
    let nominal = Geometry::default();
    let truth = truth(5);
    // 40 measurements at one position, the orientation varying.
    let at = Vector3::new(20.0, -10.0, 30.0);
    let mut rng = SplitMix(77);
    let poses: Vec<Pose> = (0..400)
        .map(|_| {
            let axis = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
            Pose::new(at, UnitQuaternion::from_scaled_axis(axis.normalize() * rng.uniform(0.0, 0.5)))
        })
        .filter(|p| tlpm_core::calib::plan::usable(&truth, p))
        .take(40)
        .collect();
    assert_eq!(poses.len(), 40);
    let meas = measure(&truth, &poses, 0.0, 0.0, 1);
    let cal = calibrate(&nominal, &meas, &CalOptions::default()).unwrap();
    eprintln!("held: {:?}\n{:#?}", cal.unidentifiable, cal.combinations);
    assert!(!cal.unidentifiable.is_empty());
    assert_eq!(cal.unidentifiable.len(), cal.combinations.len());
    for p in &cal.params {
        match p.status {
            ParamStatus::Held => {
                assert_eq!(p.value, p.nominal, "{} held but moved", p.name);
                assert!(p.std.is_nan());
            }
            ParamStatus::Estimated => assert!(p.std.is_finite(), "{}", p.name),
            ParamStatus::Fixed => panic!("nothing was fixed"),
        }
    }
    // At one position the three lengths are one number each: L, h, eta1 and l_offset of a
    // limb cannot all be told apart, so each limb holds at least one of them.
    for i in 1..=3 {
        assert!(
            ["L", "h", "eta1_deg", "l_offset"].iter().any(|k| cal.unidentifiable.contains(&format!("{k}[{i}]"))),
            "limb {i}: {:?}",
            cal.unidentifiable
        );
    }
    assert!(cal.params.iter().any(|p| p.status == ParamStatus::Estimated));
    // The data it has are still fitted: exact readings, so the fit closes them.
    assert!(cal.rms_after.l_mm < 1e-6 && cal.rms_after.phi_deg < 1e-6, "{:?}", cal.rms_after);
    // Fewer rows than parameters is refused outright.
    let e = calibrate(&nominal, &meas[..20], &CalOptions::default()).unwrap_err();
    assert!(matches!(e, CalError::TooFewRows { usable: 20, params: 27, .. }), "{e}");
    assert!(e.to_string().contains("at least 27"), "{e}");
}

#[test]
fn outliers_are_found_and_bad_rows_rejected_with_reasons_the_rest_used() {
    let nominal = Geometry::default();
    let (truth, poses, mut meas) = default_measurements(200, 6);
    // Outliers: a reading off by 2 mm, another by 0.5°, a pose off by 1.5 mm.
    meas[10].readings[1] += 2.0;
    meas[50].readings[5] += 0.5f64.to_radians();
    meas[120].pose[2] += 1.5;
    // Bad rows: NaN, a quaternion of norm 1.1, an unreachable pose, a reading far out.
    let mut bad = meas[0];
    bad.row = 1001;
    bad.readings[0] = f64::NAN;
    let mut quat = meas[1];
    quat.row = 1002;
    quat.pose[3..].iter_mut().for_each(|q| *q *= 1.1);
    let mut far = meas[2];
    far.row = 1003;
    far.pose[2] = 5000.0;
    let mut range = meas[3];
    range.row = 1004;
    range.readings[2] = 900.0;
    meas.extend([bad, quat, far, range]);
    let cal = calibrate(&nominal, &meas, &CalOptions::default()).unwrap();
    let rejected: Vec<usize> = cal.rows_rejected.iter().map(|r| r.0).collect();
    assert_eq!(rejected, [1001, 1002, 1003, 1004], "{:?}", cal.rows_rejected);
    assert!(cal.rows_rejected[0].1.contains("finite"), "{:?}", cal.rows_rejected);
    assert!(cal.rows_rejected[1].1.contains("quaternion"), "{:?}", cal.rows_rejected);
    assert!(cal.rows_rejected[2].1.contains("not reachable"), "{:?}", cal.rows_rejected);
    assert!(cal.rows_rejected[3].1.contains("outside the stroke"), "{:?}", cal.rows_rejected);
    for row in [11, 51, 121] {
        assert!(cal.outliers.contains(&row), "row {row} not found: {:?}", cal.outliers);
    }
    assert!(cal.outliers.len() <= 5, "{:?}", cal.outliers);
    assert_eq!(cal.rows_used, 200 - cal.outliers.len());
    // The fit without them is as good as on clean data.
    let (cl, _) = rms_readings(&cal.geometry, &truth, &poses);
    assert!(cl < 0.01, "{cl}");
}

#[test]
fn a_parameter_subset_moves_only_those_and_a_fit_that_cannot_converge_says_so() {
    let nominal = Geometry::default();
    let (_, _, meas) = default_measurements(100, 7);
    let opts = CalOptions { free: parse_params("offsets").unwrap(), ..CalOptions::default() };
    let cal = calibrate(&nominal, &meas, &opts).unwrap();
    for p in &cal.params {
        let offset = p.name.starts_with("l_offset") || p.name.starts_with("phi_offset");
        assert_eq!(p.status == ParamStatus::Estimated, offset, "{}", p.name);
        if !offset {
            assert_eq!(p.value, p.nominal);
        }
    }
    assert_eq!(cal.singular_values.len(), 6);
    let opts = CalOptions { max_iterations: 1, ..CalOptions::default() };
    let e = calibrate(&nominal, &meas, &opts).unwrap_err();
    assert!(matches!(e, CalError::Diverged(_)) && e.to_string().contains("did not converge"), "{e}");
}
