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

criterion_group!(benches, bench);
criterion_main!(benches);
