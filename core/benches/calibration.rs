//! Criterion benchmark of calibration: `calibrate` of all 27 parameters from N = 200,
//! 10 000 and 100 000 simulated measurements of a perturbed robot (the geometry of
//! `examples/calibration/truth.toml`), pose noise 0.005 mm and 0.001°, starting from the
//! nominal geometry. The target: 10 000 measurements in under 1 s on the project's 2-core VM.
//!
//! `cargo bench -p tlpm-core --bench calibration`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;
use tlpm_core::Geometry;
use tlpm_core::calib::plan::random_usable_poses;
use tlpm_core::calib::{CalOptions, calibrate, simulate};

const TRUTH: &str = include_str!("../../examples/calibration/truth.toml");

fn bench(c: &mut Criterion) {
    let truth = Geometry::from_toml_str(TRUTH).expect("the example geometry parses");
    let nominal = Geometry::default();
    let poses = random_usable_poses(&truth, 100_000, 0.5, 3);
    let meas = simulate(&truth, &poses, 0.005, 0.001, 4);
    let mut group = c.benchmark_group("calibrate");
    group.sample_size(10).measurement_time(Duration::from_secs(20)).warm_up_time(Duration::from_secs(1));
    for n in [200usize, 10_000, 100_000] {
        let m = &meas[..n.min(meas.len())];
        let cal = calibrate(&nominal, m, &CalOptions::default()).expect("the simulated data calibrate");
        eprintln!(
            "n = {n}: {} rows used, {} iterations, RMS after {:.4} mm {:.5}°",
            cal.rows_used, cal.iterations, cal.rms_after.l_mm, cal.rms_after.phi_deg
        );
        group.bench_with_input(BenchmarkId::from_parameter(n), &m, |b, m| {
            b.iter(|| black_box(calibrate(&nominal, m, &CalOptions::default()).expect("calibrates")))
        });
    }
    group.finish();
}

/// Calibration in a tracker's frame: three targets 0.5 mm off their drawing and a 6-DOF
/// probe, the truth in a random tracker frame, noise 0.01 mm a coordinate (and 0.001°).
fn bench_tracker(c: &mut Criterion) {
    use tlpm_core::calib::tracker::{Probe, ResidualKind, Target, TrackerOptions, calibrate_tracker, simulate_tracker};
    let mut p = Geometry::from_toml_str(TRUTH).expect("the example geometry parses").params().clone();
    p.frames = tlpm_core::sample::sample_frames(5);
    let truth = Geometry::new(p).expect("a geometry");
    let drawing = [("t1", [80.0, 0.0, 25.0]), ("t2", [-40.0, 69.3, 25.0]), ("t3", [-40.0, -69.3, 30.0])]
        .map(|(n, p)| Target { name: n.into(), position: p });
    let true_targets: Vec<Target> =
        drawing.iter().map(|t| Target { name: t.name.clone(), position: t.position.map(|v| v + 0.29) }).collect();
    let poses = random_usable_poses(&truth, 10_000, 0.5, 6);
    let mut group = c.benchmark_group("calibrate_tracker");
    group.sample_size(10).measurement_time(Duration::from_secs(20)).warm_up_time(Duration::from_secs(1));
    let nominal = Geometry::default();
    for (name, probe, truth_probe, residual) in [
        ("targets", Probe::Targets(drawing.to_vec()), Probe::Targets(true_targets), ResidualKind::Forward),
        ("probe-inverse", Probe::Pose, Probe::Pose, ResidualKind::Inverse),
        ("probe-forward", Probe::Pose, Probe::Pose, ResidualKind::Forward),
    ] {
        let meas = simulate_tracker(&truth, &truth_probe, &poses, 0.01, 0.001, 7);
        let opts = TrackerOptions { cal: CalOptions::default(), residual };
        for n in [200usize, 10_000] {
            let m = &meas[..n.min(meas.len())];
            let cal = calibrate_tracker(&nominal, &probe, m, &opts).expect("the simulated data calibrate");
            eprintln!(
                "{name} n = {n}: {} rows used, {} iterations, {:?}",
                cal.rows_used, cal.iterations, cal.rms_after
            );
            group.bench_with_input(BenchmarkId::new(name, n), &m, |b, m| {
                b.iter(|| black_box(calibrate_tracker(&nominal, &probe, m, &opts).expect("calibrates")))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench, bench_tracker);
criterion_main!(benches);
