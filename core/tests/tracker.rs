//! Calibration in a laser tracker's frame on simulated data: three targets 0.5 mm off their
//! drawing, or a 6-DOF probe, the base frame anywhere within 2 m at any orientation, noise
//! 0.01 mm a coordinate; the identified geometry predicts held-out measurements.

use tlpm_core::calib::plan::random_usable_poses;
use tlpm_core::calib::tracker::{
    Probe, ResidualKind, Target, TrackerOptions, calibrate_tracker, simulate_tracker, validate,
};
use tlpm_core::calib::{CalOptions, ParamStatus};
use tlpm_core::{Geometry, GeometryParams};

const TRUTH: &str = include_str!("../../examples/calibration/truth.toml");

fn drawing() -> Vec<Target> {
    [("t1", [80.0, 0.0, 25.0]), ("t2", [-40.0, 69.3, 25.0]), ("t3", [-40.0, -69.3, 30.0])]
        .map(|(n, p)| Target { name: n.into(), position: p })
        .to_vec()
}

/// The truth geometry in a random tracker frame (and with a probe offset).
fn truth(seed: u64) -> Geometry {
    let mut p: GeometryParams = Geometry::from_toml_str(TRUTH).unwrap().params().clone();
    p.frames = tlpm_core::sample::sample_frames(seed);
    Geometry::new(p).unwrap()
}

fn off_drawing(seed: u64) -> Vec<Target> {
    let mut rng = tlpm_core::sample::SplitMix(seed);
    drawing()
        .into_iter()
        .map(|t| {
            let d = [rng.normal(), rng.normal(), rng.normal()];
            let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            Target { name: t.name, position: std::array::from_fn(|k| t.position[k] + 0.5 * d[k] / n) }
        })
        .collect()
}

fn figure(v: &tlpm_core::calib::tracker::Validation, name: &str) -> f64 {
    v.figures.iter().find(|(n, _)| n == name).map(|(_, x)| *x).unwrap()
}

#[test]
fn targets_in_a_tracker_frame_are_calibrated_ten_times_closer_than_registration_alone() {
    for seed in [1u64, 2] {
        let g = truth(seed);
        let true_targets = Probe::Targets(off_drawing(seed + 10));
        let poses = random_usable_poses(&g, 300, 0.5, seed + 20);
        let meas = simulate_tracker(&g, &true_targets, &poses[..200], 0.01, 0.0, seed + 30);
        let held = simulate_tracker(&g, &true_targets, &poses[200..], 0.01, 0.0, seed + 40);
        let drawn = Probe::Targets(drawing());
        let opts = TrackerOptions { cal: CalOptions::default(), residual: ResidualKind::Forward };
        let t0 = std::time::Instant::now();
        let cal = calibrate_tracker(&Geometry::default(), &drawn, &meas, &opts).unwrap();
        eprintln!("seed {seed}: {:?} {:?}, {} it, {:?}", cal.rms_before, cal.rms_after, cal.iterations, t0.elapsed());
        eprintln!("held {:?} combos {:?}", cal.unidentifiable, cal.combinations);
        let reg_opts = TrackerOptions { cal: CalOptions { free: [[false; 9]; 3], ..CalOptions::default() }, ..opts };
        let reg = calibrate_tracker(&Geometry::default(), &drawn, &meas, &reg_opts).unwrap();
        let ids =
            Probe::Targets(cal.targets.iter().map(|t| Target { name: t.name.clone(), position: t.position }).collect());
        let reg_ids =
            Probe::Targets(reg.targets.iter().map(|t| Target { name: t.name.clone(), position: t.position }).collect());
        let v = validate(&cal.geometry, &ids, &held);
        let r = validate(&reg.geometry, &reg_ids, &held);
        let (a, b) = (figure(&v, "rms_target_mm"), figure(&r, "rms_target_mm"));
        eprintln!("seed {seed}: held-out rms {a} mm, registration alone {b} mm; {} rows", v.rows_used);
        assert!(a < 0.05 && a * 10.0 < b, "{a} vs {b}");
        assert!(cal.params.iter().filter(|p| p.status == ParamStatus::Held).count() >= 5);
    }
}

#[test]
fn a_6dof_probe_in_a_tracker_frame_is_calibrated_ten_times_closer_than_registration_alone() {
    for (seed, residual) in [(3u64, ResidualKind::Inverse), (4, ResidualKind::Forward)] {
        let g = truth(seed);
        let poses = random_usable_poses(&g, 300, 0.5, seed + 20);
        let meas = simulate_tracker(&g, &Probe::Pose, &poses[..200], 0.01, 0.001, seed + 30);
        let held = simulate_tracker(&g, &Probe::Pose, &poses[200..], 0.01, 0.001, seed + 40);
        let opts = TrackerOptions { cal: CalOptions::default(), residual };
        let t0 = std::time::Instant::now();
        let cal = calibrate_tracker(&Geometry::default(), &Probe::Pose, &meas, &opts).unwrap();
        eprintln!(
            "seed {seed} {residual:?}: {:?} {:?}, {} it, {:?}",
            cal.rms_before,
            cal.rms_after,
            cal.iterations,
            t0.elapsed()
        );
        eprintln!("held {:?}", cal.unidentifiable);
        let reg_opts = TrackerOptions { cal: CalOptions { free: [[false; 9]; 3], ..CalOptions::default() }, ..opts };
        let reg = calibrate_tracker(&Geometry::default(), &Probe::Pose, &meas, &reg_opts).unwrap();
        let v = validate(&cal.geometry, &Probe::Pose, &held);
        let r = validate(&reg.geometry, &Probe::Pose, &held);
        let (a, b) = (figure(&v, "rms_position_mm"), figure(&r, "rms_position_mm"));
        eprintln!("{:?}\n{:?}", v.figures, r.figures);
        assert!(a < 0.05 && a * 10.0 < b, "{a} vs {b}");
    }
}
