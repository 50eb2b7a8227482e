//! The CSV batch commands `ik`, `fk`, `jacobian`, `check` (docs/cli.md). Each streams: it
//! reads a chunk of rows, runs it (in process or through the server) and writes its rows
//! before it reads the next, so memory stays flat whatever the input size.

use super::args::BatchArgs;
use crate::backend::Backend;
use crate::csvio::{ColumnReader, CsvOut};
use crate::error::CliError;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use tlpm_core::ops::view::{CheckOut, FkAllOut, FkTrackOut, IkOut, JacobianOut, PoseCols};
use tlpm_core::ops::{Kernel, Options};
use tlpm_core::{Status, batch};

/// Rows per chunk (one server request each); all-solution FK answers 16 slots a row, so its
/// chunks are smaller.
fn chunk_rows(kernel: Kernel) -> usize {
    match kernel {
        Kernel::FkAll => 4096,
        _ => tlpm_wire::MAX_BATCH,
    }
}

/// Column names of a pose.
pub const POSE_HEADER: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];
/// Column names of the six inputs.
pub const INPUT_HEADER: [&str; 6] = ["l1", "l2", "l3", "phi1", "phi2", "phi3"];
const FK_HEADER: [&str; 10] = ["row", "branch", "x", "y", "z", "qw", "qx", "qy", "qz", "status"];
const CHECK_HEADER: [&str; 18] = [
    "theta1_1",
    "theta1_2",
    "theta1_3",
    "theta2_1",
    "theta2_2",
    "theta2_3",
    "dz_12",
    "dz_23",
    "dz_31",
    "ds_12",
    "ds_23",
    "ds_31",
    "dzs_12",
    "dzs_23",
    "dzs_31",
    "angle_ok",
    "distance_ok",
    "status",
];

fn open_input(path: &Option<PathBuf>) -> Result<Box<dyn Read>, CliError> {
    match path {
        None => Ok(Box::new(std::io::stdin().lock())),
        Some(p) => open_file(p),
    }
}

fn open_file(p: &Path) -> Result<Box<dyn Read>, CliError> {
    let f = std::fs::File::open(p).map_err(|e| CliError::Input(format!("cannot open {}: {e}", p.display())))?;
    Ok(Box::new(f))
}

/// The output of a command: the file `path`, or standard output.
pub(crate) fn open_output(path: &Option<PathBuf>) -> Result<Box<dyn Write>, CliError> {
    match path {
        None => Ok(Box::new(std::io::stdout().lock())),
        Some(p) => {
            let f =
                std::fs::File::create(p).map_err(|e| CliError::Input(format!("cannot create {}: {e}", p.display())))?;
            Ok(Box::new(f))
        }
    }
}

/// Reads `header` columns from the input chunk by chunk, runs `kernel` on each (through the
/// backend) and hands `(first row, rows, output)` to `write`.
fn stream(
    b: &mut Backend,
    io: &BatchArgs,
    header: &[&str],
    kernel: Kernel,
    write: impl FnMut(usize, usize, &[f64]) -> Result<(), CliError>,
) -> Result<(), CliError> {
    stream_with(io, header, kernel, |n, input, out| b.run(kernel, n, input, out), write)
}

/// [`stream`] with any `run(rows, input, output)` in the layout of `kernel`.
fn stream_with(
    io: &BatchArgs,
    header: &[&str],
    kernel: Kernel,
    mut run: impl FnMut(usize, &[f64], &mut [f64]) -> Result<(), CliError>,
    mut write: impl FnMut(usize, usize, &[f64]) -> Result<(), CliError>,
) -> Result<(), CliError> {
    let mut r = ColumnReader::new(open_input(&io.input)?, header)?;
    let (mut input, mut out) = (Vec::new(), Vec::new());
    loop {
        let r0 = r.rows;
        let n = r.read_chunk(chunk_rows(kernel), &mut input)?;
        if n == 0 {
            return Ok(());
        }
        out.resize(kernel.output_len(n), 0.0);
        run(n, &input, &mut out)?;
        write(r0, n, &out)?;
    }
}

/// `tlpm ik [--modes=…]`: the options go with every chunk, on the same road as plain IK (in
/// process, or in the request to the server or gateway).
pub fn ik(b: &mut Backend, io: &BatchArgs, opts: &Options) -> Result<(), CliError> {
    let mut w = CsvOut::new(open_output(&io.output)?, &["l1", "l2", "l3", "phi1", "phi2", "phi3", "status"])?;
    let rows = |_, n: usize, out: &[f64]| -> Result<(), CliError> {
        let ik = IkOut::new(out, n);
        for r in 0..n {
            w.row(&ik.inputs(r), &[&ik.status(r).to_string()])?;
        }
        Ok(())
    };
    let run = |n: usize, input: &[f64], out: &mut [f64]| b.run_with(Kernel::Ik, opts, n, input, out);
    stream_with(io, &POSE_HEADER, Kernel::Ik, run, rows)?;
    Ok(w.finish()?)
}

/// `tlpm fk [--all]`: every assembly mode, one row each.
pub fn fk_all(b: &mut Backend, io: &BatchArgs) -> Result<(), CliError> {
    let mut w = CsvOut::new(open_output(&io.output)?, &FK_HEADER)?;
    stream(b, io, &INPUT_HEADER, Kernel::FkAll, |r0, n, out| {
        let fk = FkAllOut::new(out, n);
        for r in 0..n {
            let row = (r0 + r).to_string();
            let mut any = false;
            for s in 0..batch::FK_SLOTS {
                let (pose, st) = fk.slot(r, s);
                if st.contains(Status::NO_ASSEMBLY) {
                    continue;
                }
                any = true;
                let branch = if s < batch::FK_SLOTS / 2 { "up" } else { "down" };
                w.row_prefixed(&[&row, branch], &pose, &[&st.to_string()])?;
            }
            if !any {
                w.row_prefixed(&[&row, "none"], &[f64::NAN; 7], &[&fk.status(r).to_string()])?;
            }
        }
        Ok(())
    })?;
    Ok(w.finish()?)
}

/// `tlpm fk --hint FILE`: tracking FK from one hint pose per input row.
pub fn fk_track(b: &mut Backend, io: &BatchArgs, hint: &Path) -> Result<(), CliError> {
    let hint_err = |e: crate::csvio::CsvError| CliError::Input(format!("hint file {}: {e}", hint.display()));
    let mut inputs = ColumnReader::new(open_input(&io.input)?, &INPUT_HEADER)?;
    let mut hints = ColumnReader::new(open_file(hint)?, &POSE_HEADER).map_err(hint_err)?;
    let g = b.geometry().clone();
    let mut w = CsvOut::new(open_output(&io.output)?, &FK_HEADER)?;
    let (mut data, mut hdata, mut out) = (Vec::new(), Vec::new(), Vec::new());
    let chunk = chunk_rows(Kernel::FkTrack);
    loop {
        let r0 = inputs.rows;
        let n = inputs.read_chunk(chunk, &mut data)?;
        let hn = hints.read_chunk(chunk, &mut hdata).map_err(hint_err)?;
        if n != hn {
            // Count the rest of both to name the totals.
            let mut scratch = Vec::new();
            while inputs.read_chunk(chunk, &mut scratch)? > 0 {}
            while hints.read_chunk(chunk, &mut scratch).map_err(hint_err)? > 0 {}
            return Err(CliError::Input(format!(
                "the hint file has {} poses for {} input rows",
                hints.rows, inputs.rows
            )));
        }
        if n == 0 {
            break;
        }
        data.extend_from_slice(&hdata);
        out.resize(Kernel::FkTrack.output_len(n), 0.0);
        b.run(Kernel::FkTrack, n, &data, &mut out)?;
        let (tr, hints) = (FkTrackOut::new(&out, n), PoseCols::new(&hdata, n));
        for r in 0..n {
            let hp = nalgebra::Vector3::from(hints.position.map(|c| c[r]));
            let branch = if g.above_base(&hp) { "up" } else { "down" };
            w.row_prefixed(&[&(r0 + r).to_string(), branch], &tr.pose.row(r), &[&tr.status(r).to_string()])?;
        }
    }
    Ok(w.finish()?)
}

/// `tlpm jacobian`.
pub fn jacobian(b: &mut Backend, io: &BatchArgs) -> Result<(), CliError> {
    let mut header: Vec<String> = (1..=6).flat_map(|r| (1..=6).map(move |c| format!("j{r}{c}"))).collect();
    header.extend(["det_jdir", "det_d", "det_b", "cond_jdir", "cond_orient", "status"].map(String::from));
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut w = CsvOut::new(open_output(&io.output)?, &header)?;
    stream(b, io, &POSE_HEADER, Kernel::Jacobian, |_, n, out| {
        let jac = JacobianOut::new(out, n);
        for r in 0..n {
            w.row(&jac.row(r), &[&jac.status(r).to_string()])?;
        }
        Ok(())
    })?;
    Ok(w.finish()?)
}

/// `tlpm check`.
pub fn check(b: &mut Backend, io: &BatchArgs) -> Result<(), CliError> {
    let mut w = CsvOut::new(open_output(&io.output)?, &CHECK_HEADER)?;
    stream(b, io, &POSE_HEADER, Kernel::Check, |_, n, out| {
        let chk = CheckOut::new(out, n);
        for r in 0..n {
            let flag = |c: &[f64]| if c[r] == 1.0 { "true" } else { "false" };
            w.row(&chk.measures(r), &[flag(chk.angle_ok), flag(chk.distance_ok), &chk.status(r).to_string()])?;
        }
        Ok(())
    })?;
    Ok(w.finish()?)
}
