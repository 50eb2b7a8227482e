//! `tlpm demo`: IK, FK and Jacobians on a few poses, including the paper's Table 1.

use crate::error::CliError;
use crate::stats::Percentiles;
use crate::text::fmt_pose;
use nalgebra::{UnitQuaternion, Vector3};
use std::fmt::Write as _;
use tlpm_client::{Client, Op, Transport};
use tlpm_core::{Geometry, Pose};

/// Prints the demo for `g` to standard output.
pub fn run(g: &Geometry) -> Result<(), CliError> {
    crate::text::print(&report(g))
}

/// The demo's text.
pub fn report(g: &Geometry) -> String {
    let mut o = String::new();
    writeln!(
        o,
        "tlpm demo: TLPM kinematics on geometry {:016x} (kernels: {})",
        g.fingerprint(),
        tlpm_core::batch::instruction_set()
    )
    .unwrap();
    for (name, pose) in demo_poses() {
        writeln!(o, "\n== {name}: {}", fmt_pose(&pose)).unwrap();
        let ik = g.ik(&pose);
        let i = ik.inputs;
        writeln!(
            o,
            "IK   l = ({:.6}, {:.6}, {:.6}) mm, phi = ({:.6}, {:.6}, {:.6}) rad  [{}]",
            i.l[0], i.l[1], i.l[2], i.phi[0], i.phi[1], i.phi[2], ik.status
        )
        .unwrap();
        let fk = g.fk_all(&ik.inputs);
        writeln!(o, "FK   {} assembly modes  [{}]", fk.modes.len(), fk.status).unwrap();
        for m in &fk.modes {
            let back = (m.pose.position - pose.position).norm() < 1e-6
                && m.pose.orientation.angle_to(&pose.orientation) < 1e-6;
            writeln!(
                o,
                "     {:<4} {}{}",
                m.branch.as_str(),
                fmt_pose(&m.pose),
                if back { "   <- the IK pose" } else { "" }
            )
            .unwrap();
        }
        let jac = g.jacobian(&pose);
        writeln!(
            o,
            "J    det J_dir = {:.6}, det D = {:.6}, det B = {:.6}, cond J_dir = {:.4}, cond orient = {:.4}  [{}]",
            jac.det_jdir, jac.det_d, jac.det_b, jac.cond_jdir, jac.cond_orient, jac.status
        )
        .unwrap();
        if let Some(j) = jac.j {
            for r in 0..6 {
                let row: Vec<String> = (0..6).map(|c| format!("{:+.5}", j[(r, c)])).collect();
                writeln!(o, "     [{}]", row.join(" ")).unwrap();
            }
        }
        let c = g.check(&pose);
        writeln!(
            o,
            "chk  theta1 = ({:.4}, {:.4}, {:.4}), theta2 = ({:.4}, {:.4}, {:.4}), angle_ok = {}, distance_ok = {}",
            c.theta1[0], c.theta1[1], c.theta1[2], c.theta2[0], c.theta2[1], c.theta2[2], c.angle_ok, c.distance_ok
        )
        .unwrap();
    }
    o
}

/// The demo poses: home, the paper's Table 1 pose, a tilted pose.
fn demo_poses() -> [(&'static str, Pose); 3] {
    [
        ("home", Pose::home()),
        ("Table 1 of the paper", Pose::new(Vector3::new(100.0, 100.0, 100.0), UnitQuaternion::identity())),
        (
            "tilted 10° about x",
            Pose::new(Vector3::new(-40.0, 25.0, 60.0), UnitQuaternion::from_euler_angles(10f64.to_radians(), 0.0, 0.0)),
        ),
    ]
}

/// The demo through a running server: IK, FK and Jacobian of the demo poses computed by the
/// server, then a short latency run of single-pose IK round trips and 4096-pose batches.
pub fn report_service(c: &mut Client) -> Result<String, CliError> {
    let mut o = String::new();
    writeln!(o, "tlpm demo through tlpm-server (geometry {:016x})", c.fingerprint()).unwrap();
    for (name, pose) in demo_poses() {
        let x = pose.to_array();
        writeln!(o, "\n== {name}: {}", fmt_pose(&pose)).unwrap();
        let ik = c.call(Op::Ik, 1, &x)?;
        writeln!(
            o,
            "IK   l = ({:.6}, {:.6}, {:.6}) mm, phi = ({:.6}, {:.6}, {:.6}) rad  [{}]",
            ik[0],
            ik[1],
            ik[2],
            ik[3],
            ik[4],
            ik[5],
            tlpm_core::Status(ik[6] as u32)
        )
        .unwrap();
        let fk = c.call(Op::FkAll, 1, &ik[..6])?;
        let mut n = 0;
        for s in 0..16 {
            let st = tlpm_core::Status(fk[7 * 16 + s] as u32);
            if st.contains(tlpm_core::Status::NO_ASSEMBLY) {
                continue;
            }
            n += 1;
            let p: [f64; 7] = std::array::from_fn(|k| fk[k * 16 + s]);
            let back = (0..3).all(|k| (p[k] - x[k]).abs() < 1e-6)
                && ((0..4).all(|k| (p[3 + k] - x[3 + k]).abs() < 1e-6)
                    || (0..4).all(|k| (p[3 + k] + x[3 + k]).abs() < 1e-6));
            let mode = Pose::from_array(p).map(|q| fmt_pose(&q)).unwrap_or_default();
            writeln!(
                o,
                "     {:<4} {mode}{}",
                if s < 8 { "up" } else { "down" },
                if back { "   <- the IK pose" } else { "" }
            )
            .unwrap();
        }
        writeln!(o, "FK   {n} assembly modes").unwrap();
        let j = c.call(Op::Jacobian, 1, &x)?;
        writeln!(
            o,
            "J    det J_dir = {:.6}, det D = {:.6}, det B = {:.6}, cond J_dir = {:.4}, cond orient = {:.4}  [{}]",
            j[36],
            j[37],
            j[38],
            j[39],
            j[40],
            tlpm_core::Status(j[41] as u32)
        )
        .unwrap();
    }
    // Latency: single-pose IK round trips.
    let pose = [10.0, -20.0, 30.0, 1.0, 0.0, 0.0, 0.0];
    for _ in 0..200 {
        c.call(Op::Ik, 1, &pose)?;
    }
    let mut t = Vec::with_capacity(5000);
    for _ in 0..5000 {
        let t0 = std::time::Instant::now();
        c.call(Op::Ik, 1, &pose)?;
        t.push(t0.elapsed().as_nanos() as u64);
    }
    let q = Percentiles::of(&mut t);
    writeln!(
        o,
        "\nlatency of 5000 single-pose IK round trips: p50 {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
        q.p50, q.p99, q.p999, q.max
    )
    .unwrap();
    let poses = tlpm_core::sample::pose_columns(&tlpm_core::sample::sample_poses(4096, 3, 120.0, 0.3));
    let mut best = f64::INFINITY;
    for _ in 0..20 {
        let t0 = std::time::Instant::now();
        c.call(Op::Ik, 4096, &poses)?;
        best = best.min(t0.elapsed().as_secs_f64());
    }
    writeln!(
        o,
        "4096-pose IK batches: best of 20 {:.1} µs, {:.1} M poses/s end to end",
        best * 1e6,
        4096.0 / best / 1e6
    )
    .unwrap();
    Ok(o)
}
