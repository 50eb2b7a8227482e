//! The `tlpm` command line (cli-contract.md): batch commands over CSV, a demo and info.
//!
//! Exit codes: 0 done (even with flagged rows), 1 the input (CSV, geometry, arguments) could
//! not be read or parsed, 2 no server / server gone / service mismatch.

use crate::csvio::{CsvError, CsvOut, read_columns};
use crate::protocol::{MAX_BATCH, Op, Scratch, compute};
use crate::service::{CallError, Client, ConnectError};
use clap::{Args, Parser, Subcommand};
use faer::{MatMut, MatRef};
use std::io::{Read, Write};
use std::path::PathBuf;
use tlpm_core::batch;
use tlpm_core::{Geometry, Pose, Status};

/// The default service name used when neither `--local` nor `--service` is given.
pub const DEFAULT_SERVICE: &str = "tlpm";

/// `tlpm`: kinematics of the TLPM parallel robot, in process (`--local`) or through a
/// `tlpm-server`. (`tlpm serve …` runs a server: see `tlpm serve --help`.)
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
    /// IK, FK and Jacobians for a few poses (the paper's Table 1 among them) and a short latency
    /// run. Without `--local` or `--service` it starts a private `tlpm-server`, uses it and
    /// stops it.
    Demo {
        #[command(flatten)]
        conn: ConnArgs,
    },
    /// IK round trips through a server (p50/p99/p99.9/max, poses/s) next to a raw iceoryx2
    /// echo, a Unix-socket echo of the same bytes and the in-process kernel. Without
    /// `--service` it starts a private `tlpm-server` for the run.
    Bench {
        /// The service to measure (default: a private server).
        #[arg(long)]
        service: Option<String>,
        /// Batch sizes.
        #[arg(long, value_delimiter = ',', default_value = "1,64,4096,65536")]
        sizes: Vec<usize>,
        /// Scale the iteration counts (e.g. 0.1 for a quick run).
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
        /// Print a JSON list of `{name, batch, p50_ns, p99_ns, p999_ns, max_ns, poses_per_s}`.
        #[arg(long)]
        json: bool,
    },
    /// Load run against a server: every response checked against the in-process core.
    Soak {
        /// The service to load.
        #[arg(long, default_value = DEFAULT_SERVICE)]
        service: String,
        /// Client threads, each with its own connection.
        #[arg(long, default_value_t = 1)]
        clients: usize,
        /// Requests per client (ignored with --seconds).
        #[arg(long, default_value_t = 10_000)]
        requests: u64,
        /// Run for this long instead of a request count.
        #[arg(long)]
        seconds: Option<f64>,
        /// Seed of the random requests.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Compare every N-th response with the in-process core (every response is checked by
        /// sequence id, op, count and length).
        #[arg(long, default_value_t = 1)]
        sample: u64,
        /// Print the figures as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Reachable and usable workspace on a grid: volumes, bounds, what each criterion removes,
    /// the GCI; `--json`, a PNG (3-D view and z-slices), a CSV of the cells.
    Workspace {
        #[command(flatten)]
        conn: ConnArgs,
        #[command(flatten)]
        sample: crate::analysis::SampleArgs,
        /// Print `{reachable_volume_m3, usable_volume_m3, gci, bounds_mm, …}` as JSON.
        #[arg(long)]
        json: bool,
        /// Draw a 3-D view and z-slices to this PNG.
        #[arg(long, value_name = "FILE.png")]
        out: Option<PathBuf>,
        /// Write the reachable cells (x,y,z,usable,kappa_jdir,kappa_orient,fails) to this CSV.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// z-slices in the picture.
        #[arg(long, default_value_t = 6)]
        slices: usize,
        /// Picture size.
        #[arg(long, default_value = "1800x1000", value_parser = crate::analysis::parse_size)]
        size: (u32, u32),
    },
    /// A plane slice at one orientation coloured by an index (κ of J_dir, κ of the orientation
    /// block, dexterity, interference margins), with the singular curves; prints the GCI.
    Map {
        #[command(flatten)]
        conn: ConnArgs,
        #[command(flatten)]
        orient: crate::analysis::OrientationArgs,
        /// The plane: x=VALUE, y=VALUE or z=VALUE (mm).
        #[arg(long, default_value = "y=0", value_parser = crate::analysis::parse_plane)]
        plane: tlpm_core::workspace::Plane,
        /// Cells per in-plane axis.
        #[arg(long, default_value_t = 200)]
        resolution: usize,
        /// kappa-jdir, kappa-orient, dexterity, margin-theta1, margin-theta2, margin-distance,
        /// margin-dz, margin-ds, margin-dzs.
        #[arg(long, default_value = "dexterity", value_parser = crate::analysis::parse_index)]
        index: tlpm_core::workspace::MapIndex,
        /// Grid per axis of the 3-D sample behind the workspace GCI.
        #[arg(long, default_value_t = 50)]
        gci_resolution: usize,
        /// Print the figures as JSON.
        #[arg(long)]
        json: bool,
        /// Draw the map to this PNG.
        #[arg(long, value_name = "FILE.png")]
        out: Option<PathBuf>,
        /// Write every cell's indices to this CSV.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// Picture size.
        #[arg(long, default_value = "1100x900", value_parser = crate::analysis::parse_size)]
        size: (u32, u32),
    },
    /// Renders a configuration (base, limbs, R1/R2 axes, links, platform) from two viewpoints;
    /// with `--fk`, every assembly mode of the inputs side by side.
    Draw {
        #[command(flatten)]
        conn: ConnArgs,
        /// The pose x,y,z,qw,qx,qy,qz (default: home).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true, conflicts_with = "fk")]
        pose: Option<Vec<f64>>,
        /// Inputs l1,l2,l3,phi1,phi2,phi3 (mm, rad): draw every assembly mode.
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        fk: Option<Vec<f64>>,
        /// The PNG to write.
        #[arg(long, value_name = "FILE.png", default_value = "tlpm-draw.png")]
        out: PathBuf,
        /// Picture size.
        #[arg(long, default_value = "1600x800", value_parser = crate::analysis::parse_size)]
        size: (u32, u32),
    },
    /// Design study: varies geometry keys over ranges and writes reachable and usable volume and
    /// GCI per design as CSV (in process: a server serves one fixed geometry).
    Sweep {
        /// The base design (geometry TOML; default: the defaults).
        #[arg(long, value_name = "FILE")]
        geometry: Option<PathBuf>,
        /// Computes in this process (the only way a sweep runs; accepted for symmetry).
        #[arg(long)]
        local: bool,
        /// Not supported: a server serves one geometry, a sweep needs many.
        #[arg(long, value_name = "NAME", hide = true)]
        service: Option<String>,
        /// KEY=START:STOP:COUNT or KEY=V1,V2,… over a scalar geometry key (repeatable).
        #[arg(long, value_name = "KEY=RANGE", value_parser = crate::analysis::parse_vary)]
        vary: Vec<crate::analysis::Vary>,
        #[command(flatten)]
        sample: crate::analysis::SampleArgs,
        /// The CSV to write (default: standard output).
        #[arg(long, value_name = "FILE")]
        output: Option<PathBuf>,
        /// Refuse sweeps of more designs than this.
        #[arg(long, default_value_t = 10_000)]
        max_designs: usize,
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

/// Where the kinematics run: in process, or through a `tlpm-server`. Both produce the same
/// response layout ([`Op`]), so the CSV writers below serve both.
enum Backend {
    Local(Box<Geometry>, Scratch),
    Service(Box<Client>),
}

impl Backend {
    fn geometry(&self) -> &Geometry {
        match self {
            Backend::Local(g, _) => g,
            Backend::Service(c) => c.geometry(),
        }
    }

    /// Runs `op` on `n` rows of SoA `input`; batches above the service limit are split.
    fn run(&mut self, op: Op, n: usize, input: &[f64]) -> Result<Vec<f64>, CliError> {
        let mut out = vec![0.0; op.output_len(n)];
        self.run_into(op, n, input, &mut out)?;
        Ok(out)
    }

    /// [`Backend::run`] into `out` (`op.output_len(n)` values).
    fn run_into(&mut self, op: Op, n: usize, input: &[f64], out: &mut [f64]) -> Result<(), CliError> {
        match self {
            Backend::Local(g, scratch) => compute(g, op, n, input, out, scratch),
            Backend::Service(c) => {
                let mut r0 = 0;
                while r0 < n {
                    let r1 = (r0 + MAX_BATCH).min(n);
                    let m = r1 - r0;
                    let chunk_in = gather(input, n, r0, r1, &[(1, op.input_cols())]);
                    let chunk_out = c.call(op, m, &chunk_in).map_err(service_error)?;
                    scatter(&chunk_out, out, n, r0, r1, output_blocks(op));
                    r0 = r1;
                }
            }
        }
        Ok(())
    }
}

impl Backend {
    fn describe(&self) -> String {
        match self {
            Backend::Local(..) => "in process".into(),
            Backend::Service(c) => format!("through service `{}`", c.service_name()),
        }
    }
}

impl tlpm_core::workspace::Evaluator for Backend {
    type Error = CliError;

    fn geometry(&self) -> &Geometry {
        Backend::geometry(self)
    }

    fn eval(
        &mut self,
        eval: tlpm_core::workspace::Eval,
        poses: &[f64],
        n: usize,
        out: &mut [f64],
    ) -> Result<(), CliError> {
        use tlpm_core::workspace::Eval;
        let op = match eval {
            Eval::Ik => Op::Ik,
            Eval::Jacobian => Op::Jacobian,
            Eval::Check => Op::Check,
        };
        self.run_into(op, n, &poses[..7 * n], &mut out[..op.output_len(n)])
    }
}

/// `tlpm draw`: one pose from two viewpoints, or every assembly mode of `--fk` inputs.
fn cmd_draw(
    b: &mut Backend,
    pose: Option<Vec<f64>>,
    fk: Option<Vec<f64>>,
    out: &std::path::Path,
    size: (u32, u32),
) -> Result<(), CliError> {
    use crate::plot::Panel;
    crate::analysis::check_png(out)?;
    let (panels, title) = match fk {
        Some(x) => {
            if x.len() != 6 {
                return Err(CliError::Input(format!("--fk takes six values l1,l2,l3,phi1,phi2,phi3, got {}", x.len())));
            }
            if !x.iter().all(|v| v.is_finite()) {
                return Err(CliError::Input(format!("--fk {x:?}: inputs must be finite")));
            }
            let r = b.run(Op::FkAll, 1, &x)?;
            let slots = batch::FK_SLOTS;
            let mut panels = vec![];
            for s in 0..slots {
                let st = Status(r[7 * slots + s] as u32);
                if st.contains(Status::NO_ASSEMBLY) {
                    continue;
                }
                let a: [f64; 7] = std::array::from_fn(|c| r[c * slots + s]);
                let Some(pose) = Pose::from_array(a) else { continue };
                let branch = if s < 8 { "up" } else { "down" };
                let k = panels.len() + 1;
                println!("mode {k:2} ({branch}): {}  status {st}", fmt_pose(&pose));
                panels.push(Panel { label: format!("mode {k} ({branch})"), pose });
            }
            if panels.is_empty() {
                return Err(CliError::Input(format!("--fk {x:?}: no assembly mode ({})", Status(r[8 * slots] as u32))));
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
            let r = b.run(Op::Ik, 1, &a)?;
            let st = Status(r[6] as u32);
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

/// Output column blocks of an op: `(rows per input row, columns)`.
fn output_blocks(op: Op) -> &'static [(usize, usize)] {
    match op {
        Op::Ik => &[(1, 7)],
        Op::Jacobian => &[(1, 42)],
        Op::Check => &[(1, 18)],
        Op::FkTrack => &[(1, 8)],
        Op::FkAll => &[(16, 8), (1, 1)],
        Op::Info => &[],
    }
}

/// Rows `r0..r1` of SoA blocks over `n` rows, as a compact SoA buffer.
fn gather(full: &[f64], n: usize, r0: usize, r1: usize, blocks: &[(usize, usize)]) -> Vec<f64> {
    let mut out = Vec::new();
    let mut base = 0;
    for &(f, cols) in blocks {
        for c in 0..cols {
            out.extend_from_slice(&full[base + c * f * n + f * r0..base + c * f * n + f * r1]);
        }
        base += cols * f * n;
    }
    out
}

/// The inverse of [`gather`]: writes a chunk's SoA blocks into the full buffer.
fn scatter(chunk: &[f64], full: &mut [f64], n: usize, r0: usize, r1: usize, blocks: &[(usize, usize)]) {
    let m = r1 - r0;
    let (mut base, mut cbase) = (0, 0);
    for &(f, cols) in blocks {
        for c in 0..cols {
            full[base + c * f * n + f * r0..base + c * f * n + f * r1]
                .copy_from_slice(&chunk[cbase + c * f * m..cbase + (c + 1) * f * m]);
        }
        base += cols * f * n;
        cbase += cols * f * m;
    }
}

fn service_error(e: CallError) -> CliError {
    match e {
        CallError::BadInput(m) => CliError::Input(m),
        other => CliError::Service(other.to_string()),
    }
}

fn load_geometry(path: &Option<PathBuf>) -> Result<Geometry, CliError> {
    match path {
        None => Ok(Geometry::default()),
        Some(p) => Geometry::from_toml_file(p).map_err(|e| CliError::Input(e.to_string())),
    }
}

fn backend(conn: &ConnArgs) -> Result<Backend, CliError> {
    if conn.local {
        return Ok(Backend::Local(Box::new(load_geometry(&conn.geometry)?), Scratch::default()));
    }
    let wanted = match &conn.geometry {
        Some(_) => Some(load_geometry(&conn.geometry)?),
        None => None,
    };
    let name = conn.service.as_deref().unwrap_or(DEFAULT_SERVICE);
    let client = Client::connect(name).map_err(|e| match e {
        ConnectError::NoServer(_) => CliError::Service(format!(
            "no tlpm-server answers on service `{name}` (start one with `tlpm-server --service {name}`, or use --local)"
        )),
        ConnectError::BadName(m) => CliError::Input(format!("--service: {m}")),
        other => CliError::Service(other.to_string()),
    })?;
    if let Some(g) = wanted
        && g.fingerprint() != client.fingerprint()
    {
        return Err(CliError::Service(format!(
            "service `{name}` serves geometry {:016x}, but --geometry gives {:016x}",
            client.fingerprint(),
            g.fingerprint()
        )));
    }
    Ok(Backend::Service(Box::new(client)))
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
            let mut b = backend(&io.conn)?;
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
            cmd_ik(&mut b, &io, modes)
        }
        Command::Fk { io, hint, .. } => {
            let mut b = backend(&io.conn)?;
            match hint {
                Some(h) => cmd_fk_track(&mut b, &io, &h),
                None => cmd_fk_all(&mut b, &io),
            }
        }
        Command::Jacobian { io } => cmd_jacobian(&mut backend(&io.conn)?, &io),
        Command::Check { io } => cmd_check(&mut backend(&io.conn)?, &io),
        Command::Demo { conn } => {
            if conn.local {
                return crate::demo::run(backend(&conn)?.geometry());
            }
            // Without --service: a private server as a child process, stopped afterwards.
            let child = match conn.service {
                Some(_) => None,
                None => Some(crate::demo::ChildServer::start()?),
            };
            let name = child.as_ref().map_or_else(|| conn.service.clone().unwrap_or_default(), |c| c.service.clone());
            let mut client = Client::connect(&name).map_err(|e| CliError::Service(e.to_string()))?;
            let text = crate::demo::report_service(&mut client)?;
            drop(client);
            drop(child);
            crate::demo::print(&text)
        }
        Command::Bench { service, sizes, scale, json } => {
            let child = match service {
                Some(_) => None,
                None => Some(crate::demo::ChildServer::start()?),
            };
            let name = child.as_ref().map_or_else(|| service.clone().unwrap_or_default(), |c| c.service.clone());
            let mut client = Client::connect(&name).map_err(|e| CliError::Service(e.to_string()))?;
            if let Some(&big) = sizes.iter().find(|&&n| n == 0 || n > MAX_BATCH) {
                return Err(CliError::Input(format!("--sizes: {big} is outside 1..={MAX_BATCH}")));
            }
            let cases = crate::bench::run_cases(&mut client, &sizes, scale)?;
            drop(client);
            drop(child);
            crate::bench::print(&cases, json);
            Ok(())
        }
        Command::Soak { service, clients, requests, seconds, seed, sample, json } => {
            if sample == 0 {
                return Err(CliError::Input("--sample must be at least 1".into()));
            }
            crate::soak::run(&service, clients.max(1), requests, seconds, seed, sample, json)
        }
        Command::Workspace { conn, sample, json, out, csv, slices, size } => {
            let mut b = backend(&conn)?;
            let via = b.describe();
            crate::analysis::cmd_workspace(&mut b, &sample, json, out.as_deref(), csv.as_deref(), slices, size, &via)
        }
        Command::Map { conn, orient, plane, resolution, index, gci_resolution, json, out, csv, size } => {
            let mut b = backend(&conn)?;
            crate::analysis::cmd_map(
                &mut b,
                &orient,
                plane,
                resolution,
                index,
                gci_resolution,
                json,
                out.as_deref(),
                csv.as_deref(),
                size,
            )
        }
        Command::Draw { conn, pose, fk, out, size } => cmd_draw(&mut backend(&conn)?, pose, fk, &out, size),
        Command::Sweep { geometry, local: _, service, vary, sample, output, max_designs } => {
            if let Some(name) = service {
                return Err(CliError::Input(format!(
                    "sweep does not run through a server (`--service {name}`): a tlpm-server serves one fixed \
                     geometry and a sweep evaluates many; it runs in process on every core. Drop --service and \
                     give the base design with --geometry"
                )));
            }
            crate::analysis::cmd_sweep(&load_geometry(&geometry)?, &vary, &sample, output.as_ref(), max_designs)
        }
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

fn status_at(out: &[f64], k: usize) -> String {
    Status(out[k] as u32).to_string()
}

fn cmd_ik(b: &mut Backend, io: &BatchArgs, modes: Option<[i8; 3]>) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &POSE_HEADER)?;
    let (data, n) = soa(&cols);
    let out = match modes {
        None => b.run(Op::Ik, n, &data)?,
        Some(m) => {
            let Backend::Local(g, _) = b else {
                return Err(CliError::Input(
                    "--modes needs --local (the service answers with its configured modes)".into(),
                ));
            };
            let mut out = vec![0.0; Op::Ik.output_len(n)];
            let mut st = vec![0u32; n];
            let (cols_out, status) = out.split_at_mut(6 * n);
            batch::ik_with_modes(
                g,
                MatRef::from_column_major_slice(&data, n, 7),
                MatMut::from_column_major_slice_mut(cols_out, n, 6),
                &mut st,
                m,
            )
            .map_err(|e| CliError::Input(e.to_string()))?;
            for (o, s) in status.iter_mut().zip(&st) {
                *o = *s as f64;
            }
            out
        }
    };
    let mut w = CsvOut::new(open_output(&io.output)?, &["l1", "l2", "l3", "phi1", "phi2", "phi3", "status"])?;
    for r in 0..n {
        let row: [f64; 6] = std::array::from_fn(|k| out[k * n + r]);
        w.row(&row, &[&status_at(&out, 6 * n + r)])?;
    }
    Ok(w.finish()?)
}

fn cmd_fk_all(b: &mut Backend, io: &BatchArgs) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &INPUT_HEADER)?;
    let (data, n) = soa(&cols);
    let out = b.run(Op::FkAll, n, &data)?;
    let slots = batch::FK_SLOTS * n;
    let mut w =
        CsvOut::new(open_output(&io.output)?, &["row", "branch", "x", "y", "z", "qw", "qx", "qy", "qz", "status"])?;
    for r in 0..n {
        let mut any = false;
        for s in 0..batch::FK_SLOTS {
            let k = batch::FK_SLOTS * r + s;
            let st = Status(out[7 * slots + k] as u32);
            if st.contains(Status::NO_ASSEMBLY) {
                continue;
            }
            any = true;
            let pose: [f64; 7] = std::array::from_fn(|c| out[c * slots + k]);
            let branch = if s < 8 { "up" } else { "down" };
            w.row_prefixed(&[&r.to_string(), branch], &pose, &[&st.to_string()])?;
        }
        if !any {
            w.row_prefixed(&[&r.to_string(), "none"], &[f64::NAN; 7], &[&status_at(&out, 8 * slots + r)])?;
        }
    }
    Ok(w.finish()?)
}

fn cmd_fk_track(b: &mut Backend, io: &BatchArgs, hint: &PathBuf) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &INPUT_HEADER)?;
    let hint_file =
        std::fs::File::open(hint).map_err(|e| CliError::Input(format!("cannot open {}: {e}", hint.display())))?;
    let hcols = read_columns(hint_file, &POSE_HEADER)
        .map_err(|e| CliError::Input(format!("hint file {}: {e}", hint.display())))?;
    let (mut data, n) = soa(&cols);
    let (hdata, hn) = soa(&hcols);
    if hn != n {
        return Err(CliError::Input(format!("the hint file has {hn} poses for {n} input rows")));
    }
    data.extend_from_slice(&hdata);
    let out = b.run(Op::FkTrack, n, &data)?;
    let h = b.geometry().params().h;
    let mut w =
        CsvOut::new(open_output(&io.output)?, &["row", "branch", "x", "y", "z", "qw", "qx", "qy", "qz", "status"])?;
    for r in 0..n {
        let pose: [f64; 7] = std::array::from_fn(|c| out[c * n + r]);
        let branch = if hdata[2 * n + r] >= -h { "up" } else { "down" };
        w.row_prefixed(&[&r.to_string(), branch], &pose, &[&status_at(&out, 7 * n + r)])?;
    }
    Ok(w.finish()?)
}

fn cmd_jacobian(b: &mut Backend, io: &BatchArgs) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &POSE_HEADER)?;
    let (data, n) = soa(&cols);
    let out = b.run(Op::Jacobian, n, &data)?;
    let k = batch::JACOBIAN_COLS;
    let mut header: Vec<String> = (1..=6).flat_map(|r| (1..=6).map(move |c| format!("j{r}{c}"))).collect();
    header.extend(["det_jdir", "det_d", "det_b", "cond_jdir", "cond_orient", "status"].map(String::from));
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut w = CsvOut::new(open_output(&io.output)?, &header)?;
    let mut row = vec![0.0; k];
    for r in 0..n {
        for (c, v) in row.iter_mut().enumerate() {
            *v = out[c * n + r];
        }
        w.row(&row, &[&status_at(&out, k * n + r)])?;
    }
    Ok(w.finish()?)
}

fn cmd_check(b: &mut Backend, io: &BatchArgs) -> Result<(), CliError> {
    let cols = read_columns(open_input(&io.input)?, &POSE_HEADER)?;
    let (data, n) = soa(&cols);
    let out = b.run(Op::Check, n, &data)?;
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
        w.row(&row, &[flag(15), flag(16), &status_at(&out, 17 * n + r)])?;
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
