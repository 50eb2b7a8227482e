//! Criterion benchmark of the design indices: one design on a 1000-pose task (a 10³ box, one
//! orientation; no volumes, no tolerance index), on one core, beside the three kernels the
//! evaluation runs (IK, Jacobian, check on the same 1000 poses) as the baseline of the same
//! run. designs/s = 1 / (time per design).
//!
//! `cargo bench -p tlpm-design --bench evaluate` (the target: ≥ 1000 designs/s).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Duration;
use tlpm_core::Geometry;
use tlpm_core::ops::{Kernel, Scratch};
use tlpm_design::{Task, evaluate};

fn bench(c: &mut Criterion) {
    let task = Task::from_toml_str(
        "[positions]\nbox = { min = [-100, -100, 50], max = [100, 100, 200], resolution = 10 }\n",
        std::path::Path::new("."),
    )
    .expect("a valid task");
    assert_eq!(task.poses.len(), 1000);
    let g = Geometry::default();
    let mut group = c.benchmark_group("design");
    group.measurement_time(Duration::from_secs(5));
    group.bench_function("evaluate-1000-poses", |b| b.iter(|| black_box(evaluate(black_box(&g), &task))));
    let cols = task.columns();
    let mut scratch = Scratch::default();
    let mut outs: Vec<Vec<f64>> =
        [Kernel::Ik, Kernel::Jacobian, Kernel::Check].iter().map(|k| vec![0.0; k.output_len(1000)]).collect();
    group.bench_function("kernels-ik-jacobian-check-1000", |b| {
        b.iter(|| {
            for (k, out) in [Kernel::Ik, Kernel::Jacobian, Kernel::Check].iter().zip(outs.iter_mut()) {
                k.run(&g, 1000, black_box(&cols), out, &mut scratch);
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
