//! Text for humans: poses, and standard output that tolerates a closed pipe.

use crate::error::CliError;
use tlpm_core::Pose;

/// Formats a pose for humans.
pub fn fmt_pose(p: &Pose) -> String {
    let a = p.to_array();
    format!(
        "p = ({:9.3}, {:9.3}, {:9.3}) mm, q = ({:+.5}, {:+.5}, {:+.5}, {:+.5})",
        a[0], a[1], a[2], a[3], a[4], a[5], a[6]
    )
}

/// Writes `text` to standard output (a closed pipe is not an error).
pub fn print(text: &str) -> Result<(), CliError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
