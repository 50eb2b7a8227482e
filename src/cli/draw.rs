//! `tlpm draw`: a configuration from two viewpoints, or every assembly mode of some inputs.

use crate::backend::Backend;
use crate::error::CliError;
use crate::text::fmt_pose;
use tlpm_core::{Pose, Status, batch};

/// `tlpm draw`: one pose from two viewpoints, or every assembly mode of `--fk` inputs.
pub fn draw(
    b: &mut Backend,
    pose: Option<Vec<f64>>,
    fk: Option<Vec<f64>>,
    out: &std::path::Path,
    size: (u32, u32),
) -> Result<(), CliError> {
    use crate::plot::Panel;
    super::analysis::check_png(out)?;
    let (panels, title) = match fk {
        Some(x) => {
            if x.len() != 6 {
                return Err(CliError::Input(format!("--fk takes six values l1,l2,l3,phi1,phi2,phi3, got {}", x.len())));
            }
            if !x.iter().all(|v| v.is_finite()) {
                return Err(CliError::Input(format!("--fk {x:?}: inputs must be finite")));
            }
            let mut out = Vec::new();
            let fk = b.fk_all(&x, 1, &mut out)?;
            let mut panels = vec![];
            for s in 0..batch::FK_SLOTS {
                let (a, st) = fk.slot(0, s);
                if st.contains(Status::NO_ASSEMBLY) {
                    continue;
                }
                let Some(pose) = Pose::from_array(a) else { continue };
                let branch = if s < batch::FK_SLOTS / 2 { "up" } else { "down" };
                let k = panels.len() + 1;
                println!("mode {k:2} ({branch}): {}  status {st}", fmt_pose(&pose));
                panels.push(Panel { label: format!("mode {k} ({branch})"), pose });
            }
            if panels.is_empty() {
                return Err(CliError::Input(format!("--fk {x:?}: no assembly mode ({})", fk.status(0))));
            }
            let title = format!(
                "{} assembly modes of l = ({}, {}, {}) mm, φ = ({}, {}, {}) rad",
                panels.len(),
                x[0],
                x[1],
                x[2],
                x[3],
                x[4],
                x[5]
            );
            (panels, title)
        }
        None => {
            let a: [f64; 7] = match pose {
                Some(p) => p.try_into().map_err(|p: Vec<f64>| {
                    CliError::Input(format!("--pose takes seven values x,y,z,qw,qx,qy,qz, got {}", p.len()))
                })?,
                None => Pose::home().to_array(),
            };
            let pose = Pose::from_array(a).ok_or_else(|| {
                CliError::Input(format!("--pose {a:?}: not a valid pose (finite values and a unit quaternion)"))
            })?;
            let mut out = Vec::new();
            let ik = b.ik(&a, 1, &mut out)?;
            let (r, st) = (ik.inputs(0), ik.status(0));
            println!(
                "{}  l = ({:.3}, {:.3}, {:.3}) mm  φ = ({:.4}, {:.4}, {:.4}) rad  status {st}",
                fmt_pose(&pose),
                r[0],
                r[1],
                r[2],
                r[3],
                r[4],
                r[5]
            );
            (vec![Panel { label: format!("status {st}"), pose }], format!("TLPM at {}", fmt_pose(&pose)))
        }
    };
    let g = b.geometry().clone();
    crate::plot::draw_png(out, size, &g, &panels, &title)
        .map_err(|e| CliError::Input(format!("cannot write {}: {e}", out.display())))?;
    println!("wrote {} ({}×{}, {} panel(s))", out.display(), size.0, size.1, panels.len());
    Ok(())
}
