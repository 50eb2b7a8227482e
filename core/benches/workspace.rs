//! Criterion benchmark of the workspace sample: a 100³ grid (the default resolution) at one
//! orientation and with a tilt set of 9 orientations, next to the per-pose path on a 30³ grid
//! as the baseline of the same run (scale its time by (100/30)³ to compare).
//!
//! `cargo bench -p tlpm-core --bench workspace` (the target: 100³ under 2 s).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use std::hint::black_box;
use std::time::Duration;
use tlpm_core::workspace::{Grid, WorkspaceParams, sample, tilt_set};
use tlpm_core::{Geometry, Pose};

fn per_pose_reachable_and_usable(g: &Geometry, n: usize) -> (usize, usize) {
    let grid = Grid::cube(g, n);
    let (mut reach, mut usable) = (0, 0);
    for iz in 0..n {
        for iy in 0..n {
            for ix in 0..n {
                let p = Pose::new(
                    Vector3::new(grid.coord(0, ix), grid.coord(1, iy), grid.coord(2, iz)),
                    UnitQuaternion::identity(),
                );
                let l = g.ik(&p).inputs.l;
                if !(p.position.z > g.base_top() && (0..3).all(|i| g.in_stroke(i, l[i]))) {
                    continue;
                }
                reach += 1;
                let j = g.jacobian(&p);
                let c = g.check(&p);
                usable +=
                    (j.status.is_ok() && j.cond_jdir <= 100.0 && j.cond_orient <= 100.0 && c.status.is_ok()) as usize;
            }
        }
    }
    (reach, usable)
}

fn bench(c: &mut Criterion) {
    let g = Geometry::default();
    let mut group = c.benchmark_group("workspace");
    group.sample_size(10).measurement_time(Duration::from_secs(8));
    let one = WorkspaceParams::default();
    group.bench_function("grid_100_identity", |b| b.iter(|| black_box(sample(&g, &one).usable_points)));
    let tilts = WorkspaceParams { orientations: tilt_set(10f64.to_radians(), 8), ..Default::default() };
    group.bench_function("grid_100_tilts_9", |b| b.iter(|| black_box(sample(&g, &tilts).usable_points)));
    group.bench_function("per_pose_grid_30_identity", |b| b.iter(|| black_box(per_pose_reachable_and_usable(&g, 30))));
    let batch30 = WorkspaceParams { resolution: 30, ..Default::default() };
    group.bench_function("grid_30_identity", |b| b.iter(|| black_box(sample(&g, &batch30).usable_points)));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
