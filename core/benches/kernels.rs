//! Criterion benchmarks of the batch kernels (poses/s), with two baselines in the same run:
//! a memcpy of the same bytes (input + output) and the scalar per-pose path.
//!
//! `cargo bench -p tlpm-core --bench kernels`; `scripts/bench-table` turns the results into
//! the README table.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use faer::{MatMut, MatRef};
use std::hint::black_box;
use std::time::Duration;
use tlpm_core::batch::{self, Dispatch};
use tlpm_core::sample::{pose_columns, sample_poses};
use tlpm_core::{Geometry, Inputs, Pose, TrackParams};

const SIZES: [usize; 4] = [1, 64, 4096, 65536];

struct Data {
    n: usize,
    poses: Vec<Pose>,
    pose_cols: Vec<f64>,
    input_cols: Vec<f64>,
    inputs: Vec<Inputs>,
}

fn data(g: &Geometry, n: usize) -> Data {
    let poses = sample_poses(n, 7, 120.0, 0.3);
    let pose_cols = pose_columns(&poses);
    let inputs: Vec<Inputs> = poses.iter().map(|p| g.ik(p).inputs).collect();
    let mut input_cols = vec![0.0; 6 * n];
    for (r, i) in inputs.iter().enumerate() {
        for (k, x) in i.to_array().into_iter().enumerate() {
            input_cols[k * n + r] = x;
        }
    }
    Data { n, poses, pose_cols, input_cols, inputs }
}

fn memcpy_baseline(c: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>, n: usize, cols: usize) {
    let src = vec![1.0f64; cols * n];
    let mut dst = vec![0.0f64; cols * n];
    c.bench_with_input(BenchmarkId::new("memcpy", n), &n, |b, _| {
        b.iter(|| {
            dst.copy_from_slice(black_box(&src));
            black_box(&mut dst);
        })
    });
}

fn group<'a>(
    c: &'a mut Criterion,
    name: &str,
    n: usize,
) -> criterion::BenchmarkGroup<'a, criterion::measurement::WallTime> {
    let mut grp = c.benchmark_group(name);
    grp.throughput(Throughput::Elements(n as u64));
    grp.warm_up_time(Duration::from_millis(300));
    grp.measurement_time(Duration::from_millis(if n >= 4096 { 1500 } else { 800 }));
    grp.sample_size(20);
    grp
}

/// A batch kernel on poses with an explicit dispatch (`batch::ik_with`, `jacobian_with`, …).
type PoseBatch = fn(&Geometry, MatRef<'_, f64>, MatMut<'_, f64>, &mut [u32], Dispatch) -> Result<(), batch::BatchError>;

/// Benchmarks a pose-input kernel with `cols` outputs: dispatched batch, scalar-ISA batch,
/// the per-pose API in a loop, and a memcpy of the same bytes.
fn bench_pose_kernel<R>(
    c: &mut Criterion,
    name: &str,
    cols: usize,
    kernel: PoseBatch,
    per_pose: impl Fn(&Geometry, &Pose) -> R,
) {
    let g = Geometry::default();
    for n in SIZES {
        let d = data(&g, n);
        let mut out = vec![0.0; cols * n];
        let mut st = vec![0u32; n];
        let mut grp = group(c, name, n);
        for (id, scalar) in [("batch", false), ("batch_scalar_isa", true)] {
            grp.bench_with_input(BenchmarkId::new(id, n), &n, |b, _| {
                b.iter(|| {
                    let poses = MatRef::from_column_major_slice(&d.pose_cols, d.n, 7);
                    let o = MatMut::from_column_major_slice_mut(&mut out, d.n, cols);
                    kernel(&g, poses, o, &mut st, Dispatch { scalar }).unwrap();
                })
            });
        }
        grp.bench_with_input(BenchmarkId::new("per_pose", n), &n, |b, _| {
            b.iter(|| {
                for p in &d.poses {
                    black_box(per_pose(&g, black_box(p)));
                }
            })
        });
        memcpy_baseline(&mut grp, n, 7 + cols);
        grp.finish();
    }
}

fn bench_ik(c: &mut Criterion) {
    bench_pose_kernel(c, "ik", batch::IK_COLS, batch::ik_with, |g, p| g.ik(p));
}

fn bench_jacobian(c: &mut Criterion) {
    bench_pose_kernel(c, "jacobian", batch::JACOBIAN_COLS, batch::jacobian_with, |g, p| g.jacobian(p));
}

fn bench_check(c: &mut Criterion) {
    bench_pose_kernel(c, "check", batch::CHECK_COLS, batch::check_with, |g, p| g.check(p));
}

fn bench_fk_position(c: &mut Criterion) {
    let g = Geometry::default();
    for n in SIZES {
        let d = data(&g, n);
        let mut out = vec![0.0; 3 * n];
        let mut st = vec![0u32; n];
        let mut grp = group(c, "fk_position", n);
        grp.bench_with_input(BenchmarkId::new("batch", n), &n, |b, _| {
            b.iter(|| {
                batch::fk_position(
                    &g,
                    MatRef::from_column_major_slice(&d.input_cols, d.n, 6),
                    true,
                    MatMut::from_column_major_slice_mut(&mut out, d.n, 3),
                    &mut st,
                )
                .unwrap();
            })
        });
        grp.bench_with_input(BenchmarkId::new("per_pose", n), &n, |b, _| {
            b.iter(|| {
                for i in &d.inputs {
                    black_box(g.fk_position(black_box(i.l), tlpm_core::Branch::Up));
                }
            })
        });
        memcpy_baseline(&mut grp, n, 3 + 3);
        grp.finish();
    }
}

/// FK inputs (column-major `n × 6`) of poses within ±150 mm and 0.6 rad of home, with the
/// rotary inputs of every other row drawn over ±3 rad where `rotary`.
fn wide_inputs(g: &Geometry, n: usize, rotary: bool) -> Vec<f64> {
    let mut rng = tlpm_core::sample::SplitMix(8);
    let mut cols = vec![0.0; 6 * n];
    for (r, p) in sample_poses(n, 7, 150.0, 0.6).iter().enumerate() {
        let mut x = g.ik(p).inputs.to_array();
        if rotary && r % 2 == 1 {
            for v in &mut x[3..] {
                *v = rng.uniform(-3.0, 3.0);
            }
        }
        for (k, v) in x.into_iter().enumerate() {
            cols[k * n + r] = v;
        }
    }
    cols
}

fn bench_fk_all(c: &mut Criterion) {
    let g = Geometry::default();
    for n in SIZES {
        let d = data(&g, n);
        let mut out = vec![0.0; 16 * 7 * n];
        let mut slot = vec![0u32; 16 * n];
        let mut st = vec![0u32; n];
        let mut grp = group(c, "fk_all", n);
        grp.sample_size(10);
        // The speed depends on the inputs (how many roots are real, how many sweeps
        // Aberth–Ehrlich takes), so at n = 4096 two wider mixes too: wider poses, and every
        // other input's rotary values drawn at random over ±3 rad.
        let mut mixes = vec![("batch", d.input_cols.clone())];
        if n == 4096 {
            mixes.push(("batch_wide", wide_inputs(&g, n, false)));
            mixes.push(("batch_rotary", wide_inputs(&g, n, true)));
        }
        for (name, cols) in mixes {
            grp.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                b.iter(|| {
                    batch::fk_all(
                        &g,
                        MatRef::from_column_major_slice(&cols, n, 6),
                        MatMut::from_column_major_slice_mut(&mut out, 16 * n, 7),
                        &mut slot,
                        &mut st,
                    )
                    .unwrap();
                })
            });
        }
        if n <= 4096 {
            grp.bench_with_input(BenchmarkId::new("per_pose", n), &n, |b, _| {
                b.iter(|| {
                    for i in &d.inputs {
                        black_box(g.fk_all(black_box(i)));
                    }
                })
            });
        }
        memcpy_baseline(&mut grp, n, 6 + 16 * 7);
        grp.finish();
    }
}

fn bench_fk_track(c: &mut Criterion) {
    let g = Geometry::default();
    let tp = TrackParams::default();
    for n in SIZES {
        let d = data(&g, n);
        // Hints: the true poses perturbed by ~0.01 rad, as from the previous control cycle.
        let hints: Vec<Pose> = d
            .poses
            .iter()
            .map(|p| {
                Pose::new(
                    p.position,
                    nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(0.01, -0.007, 0.004))
                        * p.orientation,
                )
            })
            .collect();
        let hint_cols = pose_columns(&hints);
        let mut out = vec![0.0; 7 * n];
        let mut st = vec![0u32; n];
        let mut grp = group(c, "fk_track", n);
        grp.bench_with_input(BenchmarkId::new("batch", n), &n, |b, _| {
            b.iter(|| {
                batch::fk_track(
                    &g,
                    MatRef::from_column_major_slice(&d.input_cols, d.n, 6),
                    MatRef::from_column_major_slice(&hint_cols, d.n, 7),
                    &tp,
                    MatMut::from_column_major_slice_mut(&mut out, d.n, 7),
                    &mut st,
                )
                .unwrap();
            })
        });
        grp.bench_with_input(BenchmarkId::new("batch_scalar_isa", n), &n, |b, _| {
            b.iter(|| {
                batch::fk_track_with(
                    &g,
                    MatRef::from_column_major_slice(&d.input_cols, d.n, 6),
                    MatRef::from_column_major_slice(&hint_cols, d.n, 7),
                    &tp,
                    MatMut::from_column_major_slice_mut(&mut out, d.n, 7),
                    &mut st,
                    Dispatch { scalar: true },
                )
                .unwrap();
            })
        });
        grp.bench_with_input(BenchmarkId::new("per_pose", n), &n, |b, _| {
            b.iter(|| {
                for (i, h) in d.inputs.iter().zip(&hints) {
                    black_box(g.fk_track(black_box(i), h, &tp));
                }
            })
        });
        memcpy_baseline(&mut grp, n, 6 + 7 + 7);
        grp.finish();
    }
}

criterion_group!(benches, bench_ik, bench_fk_position, bench_fk_track, bench_jacobian, bench_check, bench_fk_all);
criterion_main!(benches);
