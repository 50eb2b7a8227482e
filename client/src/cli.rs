//! The `tlpm` command line (cli-contract.md): batch commands over CSV, a demo and info.
//!
//! Exit codes: 0 done (even with flagged rows), 1 the input (CSV, geometry, arguments) could
//! not be read or parsed, 2 no server / server gone / service mismatch.

use crate::csvio::{CsvError, CsvOut, read_columns};
use clap::{Args, Parser, Subcommand};
use faer::{MatMut, MatRef};
use std::io::{Read, Write};
use std::path::PathBuf;
use tlpm_core::batch;
use tlpm_core::{Geometry, Pose, Status, TrackParams};

/// The default service name used when neither `--local` nor `--service` is given.
pub const DEFAULT_SERVICE: &str = "tlpm";

/// `tlpm`: kinematics of the TLPM parallel robot, in process (`--local`) or through a
/// `tlpm-server`.
#[derive(Parser, Debug)]
#[command(name = "tlpm", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Inverse kinematics: CSV x,y,z,qw,qx,qy,qz → l1,l2,l3,phi1,phi2,phi3,status.
    Ik {
        #[command(flatten)]
        io: BatchArgs,
        /// Working modes σ_i (IK branches), e.g. `--modes=1,-1,1`; default: the geometry's.
        #[arg(long, value_delimiter = ',', num_args = 3, allow_negative_numbers = true)]
        modes: Option<Vec<i8>>,
    },
    /// Forward kinematics: CSV l1,l2,l3,phi1,phi2,phi3 → row,branch,x,y,z,qw,qx,qy,qz,status.
    Fk {
        #[command(flatten)]
        io: BatchArgs,
        /// Write every real assembly mode (the default).
        #[arg(long, conflicts_with = "hint")]
        all: bool,
        /// Track from hint poses instead (CSV x,y,z,qw,qx,qy,qz, one per input row).
        #[arg(long, value_name = "FILE")]
        hint: Option<PathBuf>,
    },
    /// Jacobian J = A⁻¹B, determinants and condition numbers per pose.
    Jacobian {
        #[command(flatten)]
        io: BatchArgs,
    },
    /// Joint-angle and link-distance interference per pose.
    Check {
        #[command(flatten)]
        io: BatchArgs,
    },
    /// Prints IK, FK and Jacobians for a few poses, including the paper's Table 1.
    Demo {
        #[command(flatten)]
        conn: ConnArgs,
    },
    /// Prints the geometry (as TOML), its fingerprint and the kernels' instruction set.
    Info {
        #[command(flatten)]
        conn: ConnArgs,
    },
}

#[derive(Args, Debug, Clone)]
struct ConnArgs {
    /// Compute in this process (no server).
    #[arg(long, conflicts_with = "service")]
    local: bool,
    /// Use the `tlpm-server` on this iceoryx2 service.
    #[arg(long, value_name = "NAME")]
    service: Option<String>,
    /// Geometry file (TOML, cli-contract.md); with `--service` it must match the server's.
    #[arg(long, value_name = "FILE")]
    geometry: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
struct BatchArgs {
    #[command(flatten)]
    conn: ConnArgs,
    /// Input CSV (default: standard input).
    #[arg(long, value_name = "FILE")]
    input: Option<PathBuf>,
    /// Output CSV (default: standard output).
    #[arg(long, value_name = "FILE")]
    output: Option<PathBuf>,
}

/// A failed command, with its exit code.
#[derive(Debug)]
pub enum CliError {
    /// Exit 1: input, geometry or arguments unreadable.
    Input(String),
    /// Exit 2: no server, server gone, service mismatch.
    Service(String),
}

impl CliError {
    /// The documented exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 1,
            CliError::Service(_) => 2,
        }
    }
}

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CliError::Input(m) | CliError::Service(m) => f.write_str(m),
        }
    }
}

impl From<CsvError> for CliError {
    fn from(e: CsvError) -> Self {
        CliError::Input(e.to_string())
    }
}

impl From<std::io::Error> for CliError {
    fn from(e: std::io::Error) -> Self {
        CliError::Input(format!("i/o error: {e}"))
    }
}

/// Where the kinematics run.
enum Backend {
    Local(Geometry),
}

impl Backend {
    fn geometry(&self) -> &Geometry {
        match self {
            Backend::Local(g) => g,
        }
    }
}

fn load_geometry(path: &Option<PathBuf>) -> Result<Geometry, CliError> {
    match path {
        None => Ok(Geometry::default()),
        Some(p) => Geometry::from_toml_file(p).map_err(|e| CliError::Input(e.to_string())),
    }
}

fn backend(conn: &ConnArgs) -> Result<Backend, CliError> {
    let geometry = load_geometry(&conn.geometry)?;
    if conn.local {
        return Ok(Backend::Local(geometry));
    }
    let name = conn.service.as_deref().unwrap_or(DEFAULT_SERVICE);
    Err(CliError::Service(format!(
        "no tlpm-server answers on service `{name}`: this build of tlpm has no service client yet \
         (it arrives with the server); use --local to compute in process"
    )))
}

fn open_input(path: &Option<PathBuf>) -> Result<Box<dyn Read>, CliError> {
    match path {
        None => Ok(Box::new(std::io::stdin().lock())),
        Some(p) => {
            let f = std::fs::File::open(p).map_err(|e| CliError::Input(format!("cannot open {}: {e}", p.display())))?;
            Ok(Box::new(f))
        }
    }
}

fn open_output(path: &Option<PathBuf>) -> Result<Box<dyn Write>, CliError> {
    match path {
        None => Ok(Box::new(std::io::stdout().lock())),
        Some(p) => {
            let f =
                std::fs::File::create(p).map_err(|e| CliError::Input(format!("cannot create {}: {e}", p.display())))?;
            Ok(Box::new(f))
        }
    }
}

const POSE_HEADER: [&str; 7] = ["x", "y", "z", "qw", "qx", "qy", "qz"];
const INPUT_HEADER: [&str; 6] = ["l1", "l2", "l3", "phi1", "phi2", "phi3"];

/// Concatenates columns into one column-major buffer (the SoA layout of the kernels).
fn soa(cols: &[Vec<f64>]) -> (Vec<f64>, usize) {
    let n = cols.first().map_or(0, Vec::len);
    let mut out = Vec::with_capacity(n * cols.len());
    for c in cols {
        out.extend_from_slice(c);
    }
    (out, n)
}

/// Runs the command line with `args` (including the program name); returns the exit code.
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 1 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    match run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("tlpm: {e}");
            e.exit_code()
        }
    }
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Ik { io, modes } => {
            let b = backend(&io.conn)?;
            let modes = match modes {
                None => None,
                Some(m) => {
                    let m: [i8; 3] = m.try_into().map_err(|_| CliError::Input("--modes takes three values".into()))?;
                    if m.iter().any(|&x| x != 1 && x != -1) {
                        return Err(CliError::Input(format!("--modes: each mode must be 1 or -1, found {m:?}")));
                    }
                    Some(m)
                }
            };
            cmd_ik(&b, &io, modes)
        }
        Command::Fk { io, hint, .. } => {
            let b = backend(&io.conn)?;
            match hint {
                Some(h) => cmd_fk_track(&b, &io, &h),
                None => cmd_fk_all(&b, &io),
            }
        }
        Command::Jacobian { io } => cmd_jacobian(&backend(&io.conn)?, &io),
        Command::Check { io } => cmd_check(&backend(&io.conn)?, &io),
        Command::Demo { conn } => crate::demo::run(backend(&conn)?.geometry()),
        Command::Info { conn } => {
            let b = backend(&conn)?;
            let g = b.geometry();
            println!("# tlpm geometry, fingerprint {:016x}", g.fingerprint());
            println!("# kernels: {}", batch::instruction_set());
            print!("{}", g.to_toml());
            Ok(())
        }
    }
}

fn cmd_ik(b: &Backend, io: &BatchArgs, modes: Option<[i8; 3]>) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &POSE_HEADER)?;
    let (data, n) = soa(&cols);
    let g = b.geometry();
    let mut out = vec![0.0; 6 * n];
    let mut st = vec![0u32; n];
    let pm = MatRef::from_column_major_slice(&data, n, 7);
    let om = MatMut::from_column_major_slice_mut(&mut out, n, 6);
    let res = match modes {
        None => batch::ik(g, pm, om, &mut st),
        Some(m) => batch::ik_with_modes(g, pm, om, &mut st, m),
    };
    res.map_err(|e| CliError::Input(e.to_string()))?;
    let mut w = CsvOut::new(open_output(&io.output)?, &["l1", "l2", "l3", "phi1", "phi2", "phi3", "status"])?;
    for r in 0..n {
        let row: [f64; 6] = std::array::from_fn(|k| out[k * n + r]);
        w.row(&row, &[&Status(st[r]).to_string()])?;
    }
    Ok(w.finish()?)
}

fn cmd_fk_all(b: &Backend, io: &BatchArgs) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &INPUT_HEADER)?;
    let (data, n) = soa(&cols);
    let g = b.geometry();
    let slots = batch::FK_SLOTS * n;
    let mut out = vec![0.0; 7 * slots];
    let mut slot_st = vec![0u32; slots];
    let mut st = vec![0u32; n];
    batch::fk_all(
        g,
        MatRef::from_column_major_slice(&data, n, 6),
        MatMut::from_column_major_slice_mut(&mut out, slots, 7),
        &mut slot_st,
        &mut st,
    )
    .map_err(|e| CliError::Input(e.to_string()))?;
    let mut w =
        CsvOut::new(open_output(&io.output)?, &["row", "branch", "x", "y", "z", "qw", "qx", "qy", "qz", "status"])?;
    for r in 0..n {
        let mut any = false;
        for s in 0..batch::FK_SLOTS {
            let k = batch::FK_SLOTS * r + s;
            if Status(slot_st[k]).contains(Status::NO_ASSEMBLY) {
                continue;
            }
            any = true;
            let pose: [f64; 7] = std::array::from_fn(|c| out[c * slots + k]);
            let branch = if s < 8 { "up" } else { "down" };
            w.row_prefixed(&[&r.to_string(), branch], &pose, &[&Status(slot_st[k]).to_string()])?;
        }
        if !any {
            w.row_prefixed(&[&r.to_string(), "none"], &[f64::NAN; 7], &[&Status(st[r]).to_string()])?;
        }
    }
    Ok(w.finish()?)
}

fn cmd_fk_track(b: &Backend, io: &BatchArgs, hint: &PathBuf) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &INPUT_HEADER)?;
    let hint_file =
        std::fs::File::open(hint).map_err(|e| CliError::Input(format!("cannot open {}: {e}", hint.display())))?;
    let hcols = read_columns(hint_file, &POSE_HEADER)
        .map_err(|e| CliError::Input(format!("hint file {}: {e}", hint.display())))?;
    let (data, n) = soa(&cols);
    let (hdata, hn) = soa(&hcols);
    if hn != n {
        return Err(CliError::Input(format!("the hint file has {hn} poses for {n} input rows")));
    }
    let g = b.geometry();
    let mut out = vec![0.0; 7 * n];
    let mut st = vec![0u32; n];
    batch::fk_track(
        g,
        MatRef::from_column_major_slice(&data, n, 6),
        MatRef::from_column_major_slice(&hdata, n, 7),
        &TrackParams::default(),
        MatMut::from_column_major_slice_mut(&mut out, n, 7),
        &mut st,
    )
    .map_err(|e| CliError::Input(e.to_string()))?;
    let mut w =
        CsvOut::new(open_output(&io.output)?, &["row", "branch", "x", "y", "z", "qw", "qx", "qy", "qz", "status"])?;
    let h = g.params().h;
    for r in 0..n {
        let pose: [f64; 7] = std::array::from_fn(|c| out[c * n + r]);
        let branch = if hdata[2 * n + r] >= -h { "up" } else { "down" };
        w.row_prefixed(&[&r.to_string(), branch], &pose, &[&Status(st[r]).to_string()])?;
    }
    Ok(w.finish()?)
}

fn cmd_jacobian(b: &Backend, io: &BatchArgs) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &POSE_HEADER)?;
    let (data, n) = soa(&cols);
    let g = b.geometry();
    let k = batch::JACOBIAN_COLS;
    let mut out = vec![0.0; k * n];
    let mut st = vec![0u32; n];
    batch::jacobian(
        g,
        MatRef::from_column_major_slice(&data, n, 7),
        MatMut::from_column_major_slice_mut(&mut out, n, k),
        &mut st,
    )
    .map_err(|e| CliError::Input(e.to_string()))?;
    let mut header: Vec<String> = (1..=6).flat_map(|r| (1..=6).map(move |c| format!("j{r}{c}"))).collect();
    header.extend(["det_jdir", "det_d", "det_b", "cond_jdir", "cond_orient", "status"].map(String::from));
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut w = CsvOut::new(open_output(&io.output)?, &header)?;
    let mut row = vec![0.0; k];
    for r in 0..n {
        for (c, v) in row.iter_mut().enumerate() {
            *v = out[c * n + r];
        }
        w.row(&row, &[&Status(st[r]).to_string()])?;
    }
    Ok(w.finish()?)
}

fn cmd_check(b: &Backend, io: &BatchArgs) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &POSE_HEADER)?;
    let (data, n) = soa(&cols);
    let g = b.geometry();
    let k = batch::CHECK_COLS;
    let mut out = vec![0.0; k * n];
    let mut st = vec![0u32; n];
    batch::check(
        g,
        MatRef::from_column_major_slice(&data, n, 7),
        MatMut::from_column_major_slice_mut(&mut out, n, k),
        &mut st,
    )
    .map_err(|e| CliError::Input(e.to_string()))?;
    let header = [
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
    let mut w = CsvOut::new(open_output(&io.output)?, &header)?;
    for r in 0..n {
        let row: [f64; 15] = std::array::from_fn(|c| out[c * n + r]);
        let flag = |c: usize| if out[c * n + r] == 1.0 { "true" } else { "false" };
        w.row(&row, &[flag(15), flag(16), &Status(st[r]).to_string()])?;
    }
    Ok(w.finish()?)
}

/// Formats a pose for humans.
pub(crate) fn fmt_pose(p: &Pose) -> String {
    let a = p.to_array();
    format!(
        "p = ({:9.3}, {:9.3}, {:9.3}) mm, q = ({:+.5}, {:+.5}, {:+.5}, {:+.5})",
        a[0], a[1], a[2], a[3], a[4], a[5], a[6]
    )
}
