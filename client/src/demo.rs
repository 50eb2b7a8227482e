//! `tlpm demo`: IK, FK and Jacobians on a few poses, including the paper's Table 1.

use crate::cli::{CliError, fmt_pose};
use nalgebra::{UnitQuaternion, Vector3};
use std::fmt::Write as _;
use tlpm_core::{Geometry, Pose};

/// Prints the demo for `g` to standard output.
pub fn run(g: &Geometry) -> Result<(), CliError> {
    let text = report(g);
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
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
    let poses = [
        ("home", Pose::home()),
        ("Table 1 of the paper", Pose::new(Vector3::new(100.0, 100.0, 100.0), UnitQuaternion::identity())),
        (
            "tilted 10° about x",
            Pose::new(Vector3::new(-40.0, 25.0, 60.0), UnitQuaternion::from_euler_angles(10f64.to_radians(), 0.0, 0.0)),
        ),
    ];
    for (name, pose) in poses {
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
